"""Relighting (render/relight.py): one trace of the HD module's light, any pattern composed from it.

Tiny frames (96x54). The composed image is checked against true renders: at the same seed it is the
same estimator, so it must agree to float rounding (bias); at other seeds its error must be the noise
floor of two independent true renders. A white wall beside a lit road makes bounced light matter.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from ledsim_testing import SCENES
from ledsim.headlight import module_preset, parse_illumination
from ledsim.render import SceneRenderer
from ledsim.render.relight import Relighter, capture_hd
from ledsim.render.renderer import RenderSettings
from ledsim.rig import Rig
from ledsim.spectra import luminance

W, H = 96, 54

# A road (rho 0.1) with a white wall (rho 0.8) along its left side from 4 to 60 m ahead: the pattern
# lights both, and light bounced from the road onto the wall (and back) is a large share of the
# wall's light.
WALL_ROAD_XML = """<scene version="3.0.0">
  <shape type="rectangle" id="road.0"><transform name="to_world"><scale value="200"/></transform>
    <bsdf type="diffuse"><rgb name="reflectance" value="0.1"/></bsdf></shape>
  <shape type="rectangle" id="wall.0"><transform name="to_world"><scale x="28" y="2"/>
    <rotate x="1" angle="90"/><translate x="32" y="2.5" z="2"/></transform>
    <bsdf type="diffuse"><rgb name="reflectance" value="0.8"/></bsdf></shape>
</scene>
"""


@pytest.fixture(scope="module")
def wall_road(tmp_path_factory):
    p = tmp_path_factory.mktemp("relight") / "wall_road.xml"
    p.write_text(WALL_ROAD_XML)
    return p


@pytest.fixture(scope="module")
def image_pattern(tmp_path_factory):
    from ledsim.io import write_png

    p = tmp_path_factory.mktemp("pattern") / "stripes.png"
    yy, xx = np.mgrid[0:40, 0:120]
    write_png(p, (((xx // 7 + yy // 5) % 3 == 0) * 255).astype(np.uint8))
    return f"image:{p}"


def _renderer(scene, module="nsdd", spp=16, fov=120.0, **kw):
    rig = Rig.load(None).with_camera(width=W, height=H, fov_h_deg=fov)
    if module != "nsdd":
        rig = rig.with_module(module_preset(module))
    return SceneRenderer(scene, rig, RenderSettings(spp=spp, ambient_lux=0.5, **kw))


def _rgb(path):
    from ledsim.io import read_exr

    ch = read_exr(path)
    return np.stack([ch[c] for c in "RGB"], axis=-1)


def _rel_l1(a, b, mask):
    return float(np.abs(luminance(a) - luminance(b))[mask].sum() / luminance(b)[mask].sum())


@pytest.mark.parametrize("scene", ["demo_street.xml", "flat_road.xml"])
def test_relit_equals_true_render_at_the_same_seed(scene):
    """Same samples, same estimator: relit == render_ego to float rounding, for every pattern; the
    captured all-ones image is reproduced by composing an all-ones texture."""
    r = _renderer(SCENES / scene)
    rel = Relighter(r)
    for spec in ("checker0.5", "hlines0.5", "full"):
        ill = parse_illumination(spec)
        true = r.render_ego(ill)
        relit = rel.hd_image(ill)
        assert luminance(true).mean() > 0
        assert np.abs(relit - true).max() <= 1e-5 * true.max(), spec
        assert abs(relit.mean() / true.mean() - 1) < 1e-5, spec   # mean bias, paired
    capture = rel.capture
    ones = np.ones((*capture.texture_shape, 3), np.float32)
    assert np.allclose(capture.compose(ones), capture.full, rtol=1e-5, atol=1e-6 * capture.full.max())
    assert capture.spp == r.settings.lamp_spp(1) and capture.spp == 4


def test_wall_beside_road_bounced_light_and_noise_floor(wall_road, image_pattern):
    """Five patterns on the DMD module (cell sizes down to 0.125 deg, lines, an image): bias < 0.5 %
    of the module's mean luminance (paired, same seed) and relative L1 over lit pixels <= 1.5x the
    noise floor (other seeds). The scene is one where bounced light matters: the indirect part is
    a large share of the wall's light, and relighting keeps it exactly."""
    r = _renderer(wall_road, module="dmd", fov=30.0)   # the 14 x 7 deg field over ~45 x 22 px
    gt = r.ground_truth()
    lit = gt.headlight_visible > 0.5
    assert lit.sum() > 300
    a, b, c = 11, 12, 13
    capture = capture_hd(r, seed=a)
    # bounced light: every path's second vertex (the first holds all the direct light)
    texels = r.lamps.hd_texture("full").texels
    direct = luminance(capture.compose(texels, vertices=slice(0, 1)))
    total = luminance(capture.compose(texels))
    wall = gt.instance == next(i for i, k in gt.instance_keys.items() if k.startswith("wall"))
    bounced = wall & ~lit   # wall pixels the module does not light: bounced light only
    assert 1 - direct.sum() / total.sum() > 0.1              # measured 0.19 of the module's light
    assert 1 - direct[wall].sum() / total[wall].sum() > 0.2  # measured 0.40 of the wall's
    assert bounced.sum() > 300 and total[bounced].sum() > 0.2 * total[wall].sum()
    for spec in ("checker0.5", "checker0.125", "hlines0.5", "full", image_pattern):
        ill = parse_illumination(spec)
        relit = capture.compose(r.lamps.hd_texture(ill.pattern).texels)
        true_a, true_b, true_c = (r.render_ego(ill, seed=s) for s in (a, b, c))
        mean = luminance(true_a).mean()
        assert abs(luminance(relit).mean() - mean) < 0.005 * mean, spec    # paired: same samples
        assert np.abs(relit - true_a).max() <= 1e-5 * true_a.max(), spec
        for region in (lit, bounced):
            ratio = _rel_l1(relit, true_b, region) / _rel_l1(true_c, true_b, region)
            assert ratio <= 1.5, (spec, ratio)


def test_render_adds_scene_lights_and_other_lamps():
    """Relighter.render = scene lights + relit module (+ the illumination's lamps, rendered truly);
    the high beam is the true render itself."""
    r = _renderer(SCENES / "demo_street.xml")
    rel = Relighter(r)
    hb = parse_illumination("hb")
    assert np.array_equal(rel.render(hb), r.render(hb))
    pat = parse_illumination("checker0.5")
    true = r.render(pat)
    relit = rel.render(pat)
    assert np.abs(relit - true).max() <= 1e-5 * true.max()
    both = parse_illumination("checker0.5+lb")
    relit = rel.render(both)
    lb = r.render_ego(parse_illumination("lb"))
    assert np.allclose(relit, r.scene_lights_image() + rel.hd_image(pat) + lb, rtol=1e-6, atol=1e-7)
    # the same light as a true render of all three lamps at once (other samples: the means agree)
    true = r.render(both)
    assert abs(luminance(relit).mean() / luminance(true).mean() - 1) < 0.03
    assert r.stats.render_s["checker0.5+lb"] > 0


def test_capture_too_large_for_memory_is_refused(monkeypatch):
    """The capture's 20 bytes per sample and bounce are checked against the free memory first."""
    from ledsim.errors import LedsimError
    from ledsim.render import limits

    r = _renderer(SCENES / "flat_road.xml")
    need = W * H * 4 * 2 * 20   # 4 spp, two vertices at max_depth 3
    monkeypatch.setattr(limits, "available_memory", lambda: need - 1)
    with pytest.raises(LedsimError, match="96x54 frame at 4 spp"):
        Relighter(r)
    monkeypatch.setattr(limits, "available_memory", lambda: need)
    Relighter(r)


def test_relight_needs_light_groups():
    from ledsim.errors import LedsimError

    r = _renderer(SCENES / "flat_road.xml", light_groups=False)
    with pytest.raises(LedsimError, match="light groups"):
        Relighter(r)


def test_cli_relight_matches_true_render(tmp_path):
    """``ledsim render --relight``: the pattern image is the true render's (same seed) to rounding,
    the high beam's bytes are identical, camera_params.json says what was relit."""
    from ledsim.cli import main

    args = [str(SCENES / "flat_road.xml"), "-p", "checker0.5", "-p", "hlines0.5", "-p", "hb", "--width", "64",
            "--height", "36", "--spp", "16", "-q", "--no-preview"]
    assert main(["render", *args, "--out", str(tmp_path / "true")]) == 0
    assert main(["render", *args, "--relight", "--out", str(tmp_path / "relit")]) == 0
    for name in ("checker0.5", "hlines0.5"):
        t = _rgb(tmp_path / "true" / name / "hdr_color.exr")
        x = _rgb(tmp_path / "relit" / name / "hdr_color.exr")
        assert np.abs(x - t).max() <= 1e-5 * t.max(), name
    assert ((tmp_path / "true/hb/hdr_color.exr").read_bytes() == (tmp_path / "relit/hb/hdr_color.exr").read_bytes())
    cam = json.loads((tmp_path / "relit/camera_params.json").read_text())
    # the frame's ego count: the high beam's two lamps x --ego-spp 4 = 8 -> 16 (ldsampler)
    assert cam["relight"] == {"hd_spp": 16, "hd_seed": 2**31, "relit": ["checker0.5", "hlines0.5"]}


def test_cli_relight_without_light_groups_is_one_line(tmp_path, capsys):
    from ledsim.cli import main

    out = tmp_path / "o"
    assert main(["render", str(SCENES / "flat_road.xml"), "--relight", "--no-light-groups", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--no-light-groups" in err and not out.exists()


DATASET = """
seed = 5
frames_per_map = 1
width = 48
height = 27
spp = 16
{extra}
[illuminations]
HB = "hb"
Pattern = "checker0.5"
Lines = "hlines0.5"

[[maps]]
name = "road"
split = "train"
scene = "{scene}"
"""


def test_dataset_relight_option(tmp_path):
    """``relight = true``: pattern images relit (equal to the true ones to rounding), HB bytes identical,
    the fingerprint differs (a resume never mixes the two) and camera_params records it."""
    from ledsim.dataset import generate, load_config

    roots = {}
    for name, extra in (("true", ""), ("relit", "relight = true")):
        cfg = tmp_path / f"{name}.toml"
        cfg.write_text(DATASET.format(extra=extra, scene=SCENES / "flat_road.xml"))
        roots[name] = tmp_path / name
        s = generate(load_config(cfg), roots[name], workers=1, progress=False, log=lambda m: None)
        assert s.complete and not s.failed
    assert load_config(tmp_path / "true.toml").fingerprint() != load_config(tmp_path / "relit.toml").fingerprint()
    t, x = roots["true"], roots["relit"]
    assert (t / "HB/train/road/hdr_color/0.exr").read_bytes() == (x / "HB/train/road/hdr_color/0.exr").read_bytes()
    for folder in ("Pattern", "Lines"):
        a = _rgb(t / folder / "train/road/hdr_color/0.exr")
        b = _rgb(x / folder / "train/road/hdr_color/0.exr")
        assert np.abs(a - b).max() <= 1e-5 * a.max(), folder
    cam = json.loads((x / "HB/train/road/camera_params/0.json").read_text())
    assert cam["relight"]["relit"] == ["checker0.5", "hlines0.5"]


def test_dataset_relight_needs_light_groups(tmp_path):
    from ledsim.dataset import load_config
    from ledsim.errors import LedsimError

    cfg = tmp_path / "c.toml"
    cfg.write_text(DATASET.format(extra="relight = true\nlight_groups = false", scene=SCENES / "flat_road.xml"))
    with pytest.raises(LedsimError, match="light_groups"):
        load_config(cfg)


def test_pattern_study_config():
    """configs/pattern_study.toml: the DMD module, relit, every pattern of the study."""
    from ledsim_testing import REPO
    from ledsim.dataset import load_config

    cfg = load_config(REPO / "configs" / "pattern_study.toml")
    assert cfg.module == "dmd" and cfg.relight
    specs = set(cfg.illuminations.values())
    assert {"hb", "checker0.5", "checker0.25", "checker0.125", "hlines0.5", "vlines0.5", "full"} <= specs


def test_scalar_variant_renders_truly(tmp_path):
    """scalar_rgb has no wavefront to capture: --relight then renders every image truly (and says so
    in camera_params.json: relight null), in a subprocess so this process keeps its variant."""
    import subprocess
    import sys

    from ledsim_testing import REPO

    out = tmp_path / "s"
    proc = subprocess.run([sys.executable, "-m", "ledsim", "render", str(SCENES / "flat_road.xml"), "-p", "checker0.5",
                           "--relight", "--variant", "scalar_rgb", "--width", "16", "--height", "9", "--spp", "4",
                           "-q", "--no-preview", "--out", str(out)], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((out / "camera_params.json").read_text())["relight"] is None
    assert (out / "checker0.5" / "hdr_color.exr").is_file()
