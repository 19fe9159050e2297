"""Samplers' sample counts, and light groups: scene lights once + ego lamps alone = one pass."""
import json

import numpy as np
import pytest

from ledsim_testing import SCENES
from ledsim.headlight import parse_illumination
from ledsim.render import RigLamps, SceneRenderer
from ledsim.spectra import luminance
from ledsim.render.renderer import RenderSettings, ego_seed
from ledsim.sampling import effective_spp
from ledsim.rig import Rig


@pytest.fixture(scope="module")
def rig():
    return Rig.load(None).with_camera(width=96, height=54)


@pytest.fixture(scope="module")
def lamps(rig):
    return RigLamps(rig)


@pytest.mark.parametrize("sampler", ["multijitter", "ldsampler", "independent"])
def test_effective_spp_is_what_mitsuba_takes(sampler):
    """ledsim's count is one Mitsuba keeps as it is; with ``at_least`` it is Mitsuba's own rounding."""
    import mitsuba as mi

    from ledsim.render.variant import choose_variant

    choose_variant(None)
    mi.set_log_level(mi.LogLevel.Error)   # Mitsuba warns for every count it rounds
    try:
        for n in range(1, 70):
            ours = effective_spp(sampler, n)
            assert mi.load_dict({"type": sampler, "sample_count": ours}).sample_count() == ours, n
            mitsuba_own = mi.load_dict({"type": sampler, "sample_count": n}).sample_count()
            assert effective_spp(sampler, n, at_least=True) == mitsuba_own, n
            if sampler != "ldsampler":
                assert ours == mitsuba_own
    finally:
        mi.set_log_level(mi.LogLevel.Warn)
    assert effective_spp("multijitter", 32) == 35 and effective_spp("multijitter", 36) == 36
    # ldsampler: the nearest power of four in log, ties down
    assert [effective_spp("ldsampler", n) for n in (1, 5, 8, 9, 16, 32, 33, 128, 129)] == [4, 4, 4, 16, 16, 16, 64, 64, 256]


def test_ego_seed_never_a_frame_seed():
    from ledsim.dataset.config import frame_seed

    seeds = [frame_seed(0, "urban_grid", k) for k in range(200)]
    assert all(s < 2**31 for s in seeds)          # frame seeds are 31-bit ...
    assert all(ego_seed(s) >= 2**31 for s in seeds)   # ... ego seeds never are
    assert ego_seed(0) != 0 and ego_seed(ego_seed(5)) == 5


@pytest.mark.parametrize("options, error", [
    ({"relight": True, "light_groups": False}, "relight .* needs light groups"),
    ({"denoise": "scene-lights", "light_groups": False}, "denoise 'scene-lights' .* needs light groups"),
    ({"denoise": "oidn"}, "denoise must be one of none, scene-lights"),
    ({"sampler": "halton"}, "unknown sampler 'halton'"),
])
def test_render_settings_check_their_rules_for_every_builder(tmp_path, options, error):
    """RenderSettings refuses a render that breaks a rule, with the same line whoever builds it:
    Python, ``ledsim render`` (render_setup, as ledsim.api) and a dataset config."""
    from ledsim.dataset.config import parse_config
    from ledsim.errors import LedsimError
    from ledsim.render.cli import render_setup

    with pytest.raises(LedsimError, match=error):
        RenderSettings(**options)
    with pytest.raises(LedsimError, match=error):
        render_setup(["hb"], width=32, height=18, **options)
    (tmp_path / "wall.xml").write_text('<scene version="3.0.0"/>')
    with pytest.raises(LedsimError, match=error):
        parse_config({"maps": [{"name": "w", "split": "train", "scene": "wall.xml"}], **options}, tmp_path)
    assert RenderSettings(denoise=None).denoise == "none"   # checked and normalised in one place


def test_dataset_frame_settings_are_the_configs_with_the_frame_seed(tmp_path):
    from ledsim.dataset.config import parse_config

    (tmp_path / "wall.xml").write_text('<scene version="3.0.0"/>')
    cfg = parse_config({"maps": [{"name": "w", "split": "train", "scene": "wall.xml"}], "spp": 8, "ego_spp": 3,
                        "sampler": "independent", "window": {"crop": 64, "size": 32}, "width": 96, "height": 72}, tmp_path)
    frame = cfg.frame_settings(1234, "scalar_rgb")
    assert (frame.seed, frame.variant, frame.spp, frame.ego_spp, frame.sampler) == (1234, "scalar_rgb", 8, 3, "independent")
    assert frame.window is cfg.render.window and cfg.spp == 8 and cfg.window.size == (32, 32)
    with pytest.raises(AttributeError):
        cfg.no_such_key


def _kernels():
    import drjit as dr

    return [k for k in dr.kernel_history([dr.KernelType.JIT]) if k["operation_count"] > 1000]


# A road, a wall 30 m ahead and a kerb-side box; scene lights of every kind ledsim makes: a
# downward projector (street light), a glowing area quad (lit window) and the ambient sky.
ROAD_XML = """<scene version="3.0.0">
  <shape type="rectangle" id="road.0"><transform name="to_world"><scale value="200"/></transform>
    <bsdf type="diffuse"><rgb name="reflectance" value="0.1"/></bsdf></shape>
  <shape type="rectangle" id="wall.0"><transform name="to_world"><scale x="3" y="20" z="20"/>
    <rotate y="1" angle="-90"/><translate x="30"/></transform>
    <bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf></shape>
  <shape type="cube" id="box.0"><transform name="to_world"><scale value="0.8"/><translate x="12" y="-4" z="0.8"/>
    </transform><bsdf type="diffuse"><rgb name="reflectance" value="0.4"/></bsdf></shape>
  <shape type="rectangle" id="window.0"><transform name="to_world"><rotate y="1" angle="-90"/>
    <translate x="29.9" y="6" z="4"/></transform>
    <bsdf type="diffuse"><rgb name="reflectance" value="0.0"/></bsdf>
    <emitter type="area"><rgb name="radiance" value="20, 14, 7"/></emitter></shape>
  <emitter type="projector" id="street.0"><float name="fov" value="120"/><float name="scale" value="40"/>
    <transform name="to_world"><lookat origin="15, 5, 8" target="15, 5, 0" up="1, 0, 0"/></transform>
  </emitter>
</scene>
"""


def _road(tmp_path, rig, lamps, sampler="ldsampler"):
    xml = tmp_path / "road.xml"
    xml.write_text(ROAD_XML)
    return SceneRenderer(xml, rig, RenderSettings(spp=64, ego_spp=16, seed=3, ambient_lux=0.5, sampler=sampler),
                         lamps=lamps)


def _bias(r, spec, seeds, spp):
    """Mean luminance of scene lights + ego lamps over that of one pass (each averaged over
    ``seeds`` seeds, all distinct), whole image and lower half (where the lamps shine), - 1."""
    ill = parse_illumination(spec)
    comp = sum(r.render_scene_lights(spp, 100 + k) + r.render_ego(ill, spp, 200 + k) for k in range(seeds)) / seeds
    one = sum(r.render_one_pass(ill, spp, 300 + k) for k in range(seeds)) / seeds
    assert not np.array_equal(comp, one)
    h = comp.shape[0] // 2
    return [float(luminance(comp[rows]).mean() / luminance(one[rows]).mean() - 1) for rows in (slice(None), slice(h, None))]


def test_composed_equals_one_pass_and_no_recompilation(rig, lamps, tmp_path):
    """Scene lights (1024 spp) + ego lamps against one pass (1024 spp), other seeds: mean luminance
    within 0.5 % over the image; the lower half alone is noise-limited here (one seed's mean moves
    by ~0.3 %): within 1 % (the slow test below: within 0.5 % at 8 seeds)."""
    import drjit as dr

    r = _road(tmp_path, rig, lamps)
    assert len(r.groups.scene) == 4             # street projector, window, night sky, hidden fill
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()
        ills = [parse_illumination(s) for s in ("checker0.5", "hb", "checker0.5+lb")]
        r.plan(ills)                  # as SceneRenderer.record plans a frame: one ego trace for all three
        composed = {i.spec: r.render(i) for i in ills}
        first = _kernels()
        r.plan(ills)                  # the next frame's groups switched again: nothing new
        again = [r.render(i) for i in ills][2]
        later = _kernels()
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    # the scene lights' kernel, the joint ego trace's (render/ego_pass.py), and one more for the
    # night sky switched off: Mitsuba's envmap keeps its scale as a scalar, baked into the kernel.
    # At most 3 compiled, then only reused.
    assert len({k["hash"] for k in first}) <= 3
    assert later and all(k["cache_hit"] for k in later)
    assert np.array_equal(again, composed["checker0.5+lb"])   # same seed, same bytes
    del composed["checker0.5+lb"]
    assert luminance(again).mean() > luminance(composed["checker0.5"]).mean()
    scene = r.scene_lights_image()
    assert r.stats.scene_lights_s > 0
    sky = ~np.isfinite(r.ground_truth().depth_z)
    inner = np.zeros_like(sky)   # pixels whose 8 neighbours' centres are sky too: the whole pixel is sky
    inner[1:-1, 1:-1] = np.all([sky[1 + dy:sky.shape[0] - 1 + dy, 1 + dx:sky.shape[1] - 1 + dx]
                                for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=0)
    sky = inner
    ego = r.render_ego(parse_illumination("hb"))
    assert sky.sum() > 100 and np.all(ego[sky] == 0), ego[sky].max()   # lamps cannot light the sky
    assert np.all(scene[sky] > 0), scene[sky].min()
    for spec, img in composed.items():
        share = luminance(img - scene).mean() / luminance(img).mean()
        assert 0.05 < share < 0.95, share    # both groups matter
        whole, lower = _bias(r, spec, 1, 1024)
        assert abs(whole) < 0.005 and abs(lower) < 0.01, (spec, whole, lower)


@pytest.mark.slow
def test_composed_equals_one_pass_precisely(rig, lamps, tmp_path):
    """8 seeds x 1024 spp, independent sampler (seeds give independent estimates): the lower
    half's mean to < 0.5 % (measured: +0.12 % +- 0.13 %)."""
    r = _road(tmp_path, rig, lamps, sampler="independent")
    for spec in ("checker0.5", "hb"):
        whole, lower = _bias(r, spec, 8, 1024)
        assert abs(whole) < 0.005 and abs(lower) < 0.005, (spec, whole, lower)


def test_hd_module_group_alone(rig, lamps):
    """Direct light only, the HD module alone: pixels on the checker's on cells (headlight_uv,
    away from cell edges) are far brighter than those on its off cells."""
    from ledsim.headlight import pattern_matrix

    r = SceneRenderer(SCENES / "demo_street.xml", rig.with_camera(width=384, height=216),
                      RenderSettings(spp=4, max_depth=2), lamps=lamps)
    gt = r.ground_truth()
    img = luminance(r.render_ego(parse_illumination("checker2")))
    m = pattern_matrix("checker2", r.module)
    vis = gt.headlight_visible > 0
    u = np.clip(np.nan_to_num(gt.headlight_u), 0, m.shape[1] - 1).astype(int)
    v = np.clip(np.nan_to_num(gt.headlight_v), 0, m.shape[0] - 1).astype(int)
    cell = np.where(vis, m[v, u], -1.0)
    same = np.zeros_like(vis)
    same[1:-1, 1:-1] = np.all([cell[1 + dy:cell.shape[0] - 1 + dy, 1 + dx:cell.shape[1] - 1 + dx] == cell[1:-1, 1:-1]
                               for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=0)
    on, off = same & (cell == 1), same & (cell == 0)
    assert on.sum() > 20 and off.sum() > 20
    assert img[on].mean() > 5 * img[off].mean()


def test_same_seed_same_bytes_with_groups(rig, lamps):
    s = RenderSettings(spp=4, ego_spp=2, seed=7)
    a = SceneRenderer(SCENES / "demo_street.xml", rig, s, lamps=lamps).render(parse_illumination("hb"))
    b = SceneRenderer(SCENES / "demo_street.xml", rig, s, lamps=lamps).render(parse_illumination("hb"))
    assert np.array_equal(a, b)


def test_cli_sampler_and_groups_recorded(tmp_path):
    from ledsim.cli import main

    out = tmp_path / "r"
    assert main(["render", str(SCENES / "wall.xml"), "-p", "hb", "--width", "32", "--height", "18", "--spp", "5",
                 "--ego-spp", "3", "--no-preview", "-q", "--out", str(out)]) == 0
    cam = json.loads((out / "camera_params.json").read_text())
    assert cam["sampler"] == "ldsampler" and cam["spp"] == 4            # 5 -> the nearest power of 4
    assert cam["light_groups"] == {"scene_spp": 4, "ego_spp_per_lamp": 3, "ego_seed": 2**31}
    out2 = tmp_path / "r2"
    assert main(["render", str(SCENES / "wall.xml"), "-p", "hb", "--width", "32", "--height", "18", "--spp", "5",
                 "--sampler", "independent", "--no-light-groups", "--no-preview", "-q", "--out", str(out2)]) == 0
    cam = json.loads((out2 / "camera_params.json").read_text())
    assert cam["sampler"] == "independent" and cam["spp"] == 5 and cam["light_groups"] is None


def test_cli_bad_ego_spp(tmp_path, capsys):
    from ledsim.cli import main

    assert main(["render", str(SCENES / "wall.xml"), "--ego-spp", "0", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--ego-spp must be at least 1" in err


def test_scene_without_lights_of_its_own(rig, lamps):
    """No sky, no scene emitter: the scene-lights image is black (not rendered) and the frame is
    the ego lamps' alone."""
    r = SceneRenderer(SCENES / "flat_road.xml", rig, RenderSettings(spp=4, ambient_lux=0.0), lamps=lamps)
    assert not r.groups.has_scene_lights
    img = r.render(parse_illumination("hb"))
    assert np.all(r.scene_lights_image() == 0) and luminance(img).mean() > 0
    assert np.array_equal(img, r.ego_image(parse_illumination("hb")))
