"""Issue 22: values that used to reach the renderer (a traceback, a hang, a huge allocation or
inf / NaN images) are refused with one line and exit 2 before any work, and nothing is written."""
from __future__ import annotations

import struct
import zlib
from pathlib import Path

import pytest

from ledsim.errors import LedsimError

REPO = Path(__file__).resolve().parents[1]
WALL = REPO / "scenes" / "wall.xml"


def run_cli(argv, capsys) -> tuple[int, list[str]]:
    from ledsim.cli import main

    code = main([str(a) for a in argv])
    return code, capsys.readouterr().err.strip().splitlines()


def one_line_exit_2(code, err, *needles) -> None:
    assert code == 2 and len(err) == 1 and "Traceback" not in err[0], err
    for needle in needles:
        assert needle in err[0], (needle, err)


def bad_rig(tmp_path: Path, table: str, line: str) -> Path:
    path = tmp_path / "bad_rig.toml"
    path.write_text(f'base = "nsdd"\n[{table}]\n{line}\n')
    return path


ISSUE_RIGS = [
    ("sensor", "exposure_ms = inf", "[sensor].exposure_ms must be a finite float"),
    ("sensor", "pixel_pitch_um = 1e300", "[sensor].pixel_pitch_um must be from 0.1 to 100"),
    ("glare", "core_sigma_px = 1e9", "[glare].core_sigma_px must be from 0 to 100"),
    ("glare", "tail_extent_deg = 1e12", "[glare].tail_extent_deg must be from 1e-06 to 90"),
    ("camera", "position = [nan, 0, 1.4]", "[camera].position must be 3 finite numbers within +-1000 m"),
    ("camera", "position = [5000, 0, 1.4]", "[camera].position must be 3 finite numbers within +-1000 m"),
    ("hd_module", "offset = [inf, 0.7, -0.65]", "[hd_module].offset must be 3 finite numbers within +-20 m"),
    ("lamps.low_beam_left", "offset = [1.1, 0.6, 1e9]", "[lamps.low_beam_left].offset must be 3 finite numbers"),
    ("sky", "zenith_cd_m2 = inf", "[sky].zenith_cd_m2 must be a finite float"),
    ("sky", "zenith_cd_m2 = 1e6", "[sky].zenith_cd_m2 must be from 0 to 100000"),
]


@pytest.mark.parametrize("table, line, message", ISSUE_RIGS)
def test_bad_rig_values_refused_before_the_render(tmp_path, capsys, table, line, message):
    rig = bad_rig(tmp_path, table, line)
    out = tmp_path / "out"
    code, err = run_cli(["render", WALL, "--rig", rig, "--width", 32, "--height", 18, "--spp", 1, "--out", out], capsys)
    one_line_exit_2(code, err, str(rig), message)
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["bad_rig.toml"]


def test_headlight_check_refuses_a_non_finite_lamp_offset(tmp_path, capsys):
    rig = bad_rig(tmp_path, "hd_module", "offset = [1.1565, 0.70, nan]")
    code, err = run_cli(["headlight", "check", "checker0.5", "--rig", rig], capsys)
    one_line_exit_2(code, err, "[hd_module].offset must be 3 finite numbers")


@pytest.mark.parametrize("box", ["50,3.5,nan,4.5,1.8,1.45", "inf,3.5,-0.675,4.5,1.8,1.45", "50,3.5,-0.675,4.5,nan,1.45"])
def test_mask_box_refuses_non_finite_values(tmp_path, capsys, box):
    out = tmp_path / "masked.png"
    code, err = run_cli(["headlight", "show", "-p", "checker1.0", "--mask-box", box, "--out", out], capsys)
    one_line_exit_2(code, err, "--mask-box", "finite")
    assert not out.exists()


def png_declaring(path: Path, width: int, height: int) -> Path:
    """A valid-looking PNG header declaring width x height (the data is a few bytes: a 'bomb')."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)   # 8-bit greyscale
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64))
                     + chunk(b"IEND", b""))
    return path


@pytest.mark.parametrize("size", [(15000, 15000), (5000, 4000)])   # past PIL's own bomb limit / past ledsim's
def test_pattern_image_declaring_too_many_pixels_is_refused_everywhere(tmp_path, capsys, size):
    from ledsim.headlight.patterns import MAX_PATTERN_PIXELS

    assert size[0] * size[1] > MAX_PATTERN_PIXELS
    bomb = png_declaring(tmp_path / "bomb.png", *size)
    assert bomb.stat().st_size < 200
    spec = f"image:{bomb}"
    for argv in (["render", WALL, "-p", spec, "--width", 32, "--height", 18, "--spp", 1, "--out", tmp_path / "r"],
                 ["headlight", "show", "-p", spec, "--out", tmp_path / "show.png"],
                 ["headlight", "check", spec]):
        code, err = run_cli(argv, capsys)
        one_line_exit_2(code, err, "bomb.png", "pattern image", f"{MAX_PATTERN_PIXELS:,} px")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bomb.png"]


def test_a_pattern_image_within_the_limit_is_still_read(tmp_path):
    import numpy as np
    from PIL import Image

    from ledsim.headlight import module_preset, pattern_matrix

    grey = np.zeros((56, 264), np.uint8)
    grey[:, 132:] = 255                                  # right half white: the right half of the module on
    Image.fromarray(grey).save(tmp_path / "half.png")
    m = pattern_matrix(f"image:{tmp_path / 'half.png'}", module_preset("nsdd"))
    assert m.shape == (28, 132) and m[:, :66].max() == 0.0 and m[:, 66:].min() == 1.0


# -- samples per pass ----------------------------------------------------------------------------
def test_ego_spp_beyond_2_to_32_samples_is_refused_before_the_render(tmp_path, capsys):
    out = tmp_path / "out"
    code, err = run_cli(["render", WALL, "-p", "hb", "--width", 32, "--height", 18, "--spp", 1, "--ego-spp", 4000000,
                         "--out", out], capsys)
    # hb lights 2 lamps: 8e6 spp rounded up to ldsampler's 4^12 = 16777216; 576 px x that = 9.66e9 > 2^32
    one_line_exit_2(code, err, "ego_spp", "32x18 px at 16777216 spp", "at most 7456540 spp")
    assert not out.exists()


def test_the_window_sets_the_pixels_of_a_pass(tmp_path):
    """A 640x320 window of a 3840x2160 frame renders 204800 px per pass: 16384 spp fits it
    (3.36e9 < 2^32), not the full frame; 65536 spp does not fit even the window."""
    from ledsim.headlight import parse_illumination
    from ledsim.render.limits import check_render_samples
    from ledsim.render.renderer import RenderSettings
    from ledsim.render.window import Window
    from ledsim.rig import Rig

    rig = Rig.load(None).with_camera(width=3840, height=2160)
    window = Window.make([320, 640], [320, 640], 3840, 2160)   # crop = size: 640x320 px rendered
    ills = [parse_illumination("checker0.5")]
    check_render_samples(RenderSettings(spp=16384, ego_spp=4096, window=window, sampler="independent"), rig, ills)
    with pytest.raises(LedsimError, match="spp: 3840x2160 px at 16384 spp"):
        check_render_samples(RenderSettings(spp=16384, ego_spp=4, sampler="independent"), rig, ills)
    with pytest.raises(LedsimError, match="640x320 px at 65536 spp"):
        check_render_samples(RenderSettings(spp=4, ego_spp=65536, window=window, sampler="independent"), rig, ills)


DATASET = """
name = "ranges"
seed = 0
frames_per_map = 3
width = 48
height = 27
spp = 1
ego_spp = 4000000
[illuminations]
HB = "hb"
[[maps]]
name = "wall"
split = "train"
scene = "{scene}"
"""


def test_dataset_with_too_many_ego_samples_writes_no_frame(tmp_path, capsys):
    cfg = tmp_path / "ds.toml"
    cfg.write_text(DATASET.format(scene=WALL))
    root = tmp_path / "root"
    code, err = run_cli(["dataset", "generate", cfg, "--out", root, "--no-progress"], capsys)
    one_line_exit_2(code, err, "ego_spp", "2^32")
    assert not root.exists()


# -- glare PSF against the frame ---------------------------------------------------------------------
def test_glare_psf_must_fit_the_frame():
    """deg per px = fov / width; radius = max(ceil(tail_extent / that), ceil(4 sigma)) px, at most
    the frame's diagonal (ceil(hypot(w, h)))."""
    from ledsim.camera.config import GlareConfig
    from ledsim.camera.lens_glare import check_fits, kernel_radius_px
    from ledsim.rig import Rig

    wide = GlareConfig(tail_fraction=0.02, tail_extent_deg=90.0)
    assert kernel_radius_px(wide, 120.0 / 1920) == 1440                 # 90 / 0.0625
    check_fits(wide, 1920, 1080, 120.0)                                 # 1440 <= 2203
    with pytest.raises(LedsimError, match="5760 px PSF radius, wider than the 1920x1080 frame's 2203 px"):
        check_fits(wide, 1920, 1080, 30.0)                              # 90 / 0.015625
    blur = GlareConfig(core_sigma_px=20.0)
    check_fits(blur, 64, 48, 120.0)                                     # 80 <= 80
    with pytest.raises(LedsimError, match="80 px PSF radius"):
        check_fits(blur, 64, 36, 120.0)                                 # 80 > ceil(73.4) = 74
    rig = Rig.load(None)
    import dataclasses
    blurred = dataclasses.replace(rig, glare=blur)                      # 1920x1080: fits
    with pytest.raises(LedsimError, match="64x36 frame"):
        blurred.with_camera(width=64, height=36)                        # --width / --height: checked too


def test_exr_pattern_size_is_read_from_its_header(tmp_path, monkeypatch):
    """EXR pictures are refused from the header's data window too (here with the limit lowered to
    100 px: a 20 x 10 image is over it, a 10 x 10 one is not)."""
    import numpy as np

    from ledsim.headlight import module_preset, pattern_matrix
    from ledsim.headlight import patterns
    from ledsim.io import write_exr
    from ledsim.io.images import exr_size

    write_exr(tmp_path / "wide.exr", {"Y": np.ones((10, 20), np.float32)})
    write_exr(tmp_path / "square.exr", {"Y": np.ones((10, 10), np.float32)})
    assert exr_size(tmp_path / "wide.exr") == (20, 10)
    monkeypatch.setattr(patterns, "MAX_PATTERN_PIXELS", 100)
    with pytest.raises(LedsimError, match="wide.exr: cannot read pattern image \\(20 x 10 px is more than"):
        pattern_matrix(f"image:{tmp_path / 'wide.exr'}", module_preset("nsdd"))
    assert pattern_matrix(f"image:{tmp_path / 'square.exr'}", module_preset("nsdd")).min() == 1.0
