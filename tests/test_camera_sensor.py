"""The sensor model: photon transfer, SNR against a hand computation, ISP, seeds, rig parsing."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ledsim.camera.config import SensorConfig, parse_sensor
from ledsim.camera.isp import camera_image, develop
from ledsim.camera.sensor import (conversion_gain, electrons_per_cd_m2, expose, photons_per_lumen,
                                  photons_per_lumen_of, sensor_illuminance)
from ledsim.errors import LedsimError
from ledsim.render.outputs import camera_ldr, colour_files, encode_ldr, write_colour_files
from ledsim.rig import Rig

ON = SensorConfig(enabled=True, cfa="none")


def _colour_files(folder, hdr, rig) -> set[str]:
    """The colour files ledsim writes for ``hdr`` through ``rig``'s camera (each one checked to exist)."""
    ldr, raw = camera_ldr(hdr, 5.0, rig, seed=1)
    paths = {modality: folder / f"{modality}{ext}" for modality, ext in colour_files(raw, rig).items()}
    write_colour_files(paths, hdr, ldr, raw)
    assert all(p.is_file() for p in paths.values())
    return {p.name for p in paths.values()}


def _flat(lum, shape=(160, 160)):
    return np.full(shape + (3,), lum, np.float32)


def test_photons_per_lumen_of_a_555nm_line():
    lam = np.arange(540.0, 570.0, 0.01)
    line = np.exp(-0.5 * ((lam - 555.0) / 0.05) ** 2)
    expected = 555e-9 / (683.0 * 6.62607015e-34 * 299792458.0)     # 4.09e15 photons / s / lm
    assert photons_per_lumen_of(lam, line) == pytest.approx(expected, rel=1e-3)
    # white light has lower luminous efficacy than 555 nm: more photons per lumen
    assert 1.5 * expected < photons_per_lumen("LED-B5") < 3 * expected


def test_camera_equation_and_electrons_by_hand():
    cfg = SensorConfig()
    assert sensor_illuminance(5.0, cfg) == pytest.approx(np.pi * 5.0 * 0.9 / (4 * 1.8**2))
    e_green = np.pi * 0.9 / (4 * 1.8**2) * (3e-6) ** 2 * photons_per_lumen("LED-B5") * 0.011 * 0.6
    assert electrons_per_cd_m2(cfg) == pytest.approx(e_green / 0.6 * np.array([0.5, 0.6, 0.45]))
    # derived gain: the exposure white (plus dark signal) on green fills the 12-bit ADC above black
    assert conversion_gain(cfg, 5.0) == pytest.approx((5.0 * e_green + 50 * 0.011) / (4095 - 168))
    assert conversion_gain(dataclasses.replace(cfg, gain_e_per_dn=1.5), 5.0) == 1.5


def test_photon_transfer_is_linear_with_slope_one_over_gain():
    """EMVA 1288 photon transfer: temporal variance (half the variance of the difference of two
    frames, which cancels PRNU/DSNU) vs mean above black, both in DN, over a flat field."""
    cfg = ON
    g = conversion_gain(cfg, 5.0)
    means, variances = [], []
    for lum in (0.0, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 3.0, 4.0):
        a = expose(_flat(lum), cfg, 5.0, seed=(1, "a")).dn[..., 1].astype(float)
        b = expose(_flat(lum), cfg, 5.0, seed=(1, "b")).dn[..., 1].astype(float)
        means.append(a.mean() - cfg.black_level_dn)
        variances.append(np.var(a - b) / 2)
    slope, intercept = np.polyfit(means, variances, 1)
    assert slope == pytest.approx(1 / g, rel=0.03)
    assert intercept == pytest.approx((cfg.read_noise_e / g) ** 2 + 1 / 12, rel=0.10)
    residual = np.array(variances) - (slope * np.array(means) + intercept)
    assert np.abs(residual).max() < 0.02 * max(variances)                            # linear


@pytest.mark.parametrize("lum", [0.1, 1.0, 10.0])
def test_snr_against_hand_computation(lum):
    cfg = ON
    white = 20.0                       # 10 cd/m^2 stays below the ADC's full scale
    est, _ = camera_image(_flat(lum, (200, 200)), cfg, white, seed=7)
    snr = est[..., 1].mean() / est[..., 1].std()
    e = lum * np.pi * 0.9 / (4 * 1.8**2) * (3e-6) ** 2 * photons_per_lumen("LED-B5") * 0.011 * 0.6
    dark = 50 * 0.011
    g = conversion_gain(cfg, white)
    noise = np.sqrt(e + dark + 2.0**2 + (0.01 * e) ** 2 + 0.5**2 + g**2 / 12)
    assert snr == pytest.approx(e / noise, rel=0.05)
    assert est[..., 1].mean() == pytest.approx(lum, rel=0.01)        # the ISP is unbiased


def test_noise_off_or_disabled_is_todays_ldr_bit_exact(tmp_path):
    rng = np.random.default_rng(3)
    hdr = (rng.lognormal(-1.0, 2.0, (54, 96, 3))).astype(np.float32)
    hdr[0, 0] = np.nan
    hdr[0, 1] = np.inf
    today = encode_ldr(hdr, 5.0)
    nsdd = Rig.load("nsdd")
    assert not nsdd.sensor.enabled and not nsdd.glare.enabled      # the shipped NSDD rig: clean
    for rig in (None, nsdd, dataclasses.replace(nsdd, sensor=SensorConfig(enabled=True, noise=False))):
        ldr, raw = camera_ldr(hdr, 5.0, rig, seed=1)
        assert raw is None and ldr.tobytes() == today.tobytes()
    rig = dataclasses.replace(nsdd, sensor=SensorConfig(enabled=True, noise=False))
    assert _colour_files(tmp_path, hdr, rig) == {"hdr_color.exr", "ldr_color.png"}   # no raw: not asked for


def test_seeded_temporal_noise_fixed_pattern_shared():
    cfg = SensorConfig(enabled=True, dsnu_e=10.0, read_noise_e=0.5, dark_current_e_s=3000.0)   # 33 e- dark
    dark = _flat(0.0, (64, 64))
    a1 = expose(dark, cfg, 5.0, seed=(4, "hb")).dn
    a2 = expose(dark, cfg, 5.0, seed=(4, "hb")).dn
    b = expose(dark, cfg, 5.0, seed=(4, "checker")).dn
    assert a1.tobytes() == a2.tobytes()
    assert a1.tobytes() != b.tobytes()
    # the same camera: its DSNU pattern shows in both images, the temporal noise does not:
    # correlation = var(DSNU) / (var(DSNU) + shot + read) = 100 / (100 + 33 + 0.25)
    assert np.corrcoef(a1.ravel().astype(float), b.ravel().astype(float))[0, 1] == pytest.approx(100 / 133.25, abs=0.04)
    other = dataclasses.replace(cfg, fpn_seed=9)
    c = expose(dark, other, 5.0, seed=(4, "checker")).dn
    assert abs(np.corrcoef(a1.ravel().astype(float), c.ravel().astype(float))[0, 1]) < 0.1


def test_rggb_mosaic_white_balanced_and_demosaiced(tmp_path):
    cfg = SensorConfig(enabled=True, read_noise_e=0.0, dark_current_e_s=0.0, prnu=0.0, dsnu_e=0.0)
    grey = _flat(2.0, (64, 64))
    raw = expose(grey, cfg, 5.0, seed=2)
    assert raw.dn.shape == (64, 64) and raw.dn.dtype == np.uint16
    est = develop(raw, cfg)
    assert est.shape == (64, 64, 3)
    assert est.reshape(-1, 3).mean(0) == pytest.approx([2.0, 2.0, 2.0], rel=0.02)     # neutral grey stays grey
    colour_patch = np.zeros((64, 64, 3), np.float32)
    colour_patch[..., 0] = 3.0
    est = develop(expose(colour_patch, cfg, 5.0, seed=2), cfg)
    assert est[..., 0].mean() == pytest.approx(3.0, rel=0.02) and abs(est[..., 1:].mean()) < 0.01
    rig = dataclasses.replace(Rig.load(), sensor=dataclasses.replace(cfg, write_raw=True))
    assert _colour_files(tmp_path, grey, rig) == {"hdr_color.exr", "ldr_color.png", "raw.png"}   # 2-D DN


def test_saturation_and_shot_noise_floor():
    cfg = ON
    est, raw = camera_image(_flat(50.0, (16, 16)), cfg, 5.0, seed=0)
    assert np.all(raw.dn == 4095)
    assert np.all(encode_ldr(est, 5.0) == 255)


def test_sensor_table_parses_and_rejects():
    assert parse_sensor(None) == SensorConfig()
    assert parse_sensor({"enabled": True, "exposure_ms": 20}).exposure_ms == 20.0
    for bad, msg in (({"cfa": "rgbw"}, "cfa must be one of"), ({"iso": 100}, "unknown key"),
                     ({"bit_depth": 20}, "bit_depth must be from 1 to 16"), ({"enabled": 1}, "enabled must be a bool"),
                     ({"f_number": 0}, "f_number must be from 0.5 to 64"), ({"qe_green": 1.5}, "qe_green must be from 1e-06 to 1"),
                     ({"black_level_dn": 5000}, "below the ADC")):
        with pytest.raises(LedsimError, match=msg):
            parse_sensor(bad)


def test_render_cli_through_the_prototype_camera_is_seeded(tmp_path):
    """`ledsim render --rig prototype`: ldr_color.png is the noisy sensor image (not the clean
    encoding of hdr_color.exr), the same bytes on a rerun, and camera_params.json records it."""
    import json

    from ledsim.cli import main
    from ledsim.io import read_exr, read_png

    xml = tmp_path / "wall.xml"
    xml.write_text("""<scene version="3.0.0">
    <shape type="rectangle"><transform name="to_world"><scale value="20"/><rotate x="1" angle="-90"/>
        <translate y="-1.4"/></transform><bsdf type="diffuse"><rgb name="reflectance" value="0.3"/></bsdf></shape>
</scene>""")
    outs = []
    for run in ("a", "b"):
        out = tmp_path / run
        assert main(["render", str(xml), "--rig", "prototype", "--pattern", "hb", "--width", "48", "--height", "27",
                     "--spp", "2", "--ambient-lux", "2", "--no-preview", "--quiet", "--out", str(out)]) == 0
        outs.append((out / "hb" / "ldr_color.png").read_bytes())
    assert outs[0] == outs[1]
    hdr = read_exr(tmp_path / "a" / "hb" / "hdr_color.exr")
    clean = encode_ldr(np.stack([hdr["R"], hdr["G"], hdr["B"]], -1), 5.0)
    assert read_png(tmp_path / "a" / "hb" / "ldr_color.png").tobytes() != clean.tobytes()
    params = json.loads((tmp_path / "a" / "camera_params.json").read_text())
    assert params["sensor"]["enabled"] and params["sensor"]["exposure_ms"] == 11.0
    assert params["glare"]["tail_fraction"] == 0.02
