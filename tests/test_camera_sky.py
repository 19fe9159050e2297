"""Night sky apart from the ambient: what the camera sees vs what lights the scene."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ledsim.camera.config import SkyConfig, parse_sky
from ledsim.camera.sky import ZENITH_RANGE, NightSky, ambient_emitter_dicts, split_ambient
from ledsim.errors import LedsimError
from ledsim.scenes.export import ambient_emitter_xml, scene_xml, write_frame
from ledsim.scenes.frame import generate_frame
from ledsim.scenes.maps import build_map


def _mi():
    from ledsim.scenes import preview
    return preview.mitsuba()


def test_sky_model_ends_and_illuminance():
    sky = NightSky(0.004, 3.0)
    assert sky.luminance(90.0) == pytest.approx(0.004, rel=1e-12)
    assert sky.luminance(0.0) == pytest.approx(0.012, rel=1e-12)
    assert sky.luminance(-20.0) == pytest.approx(0.012, rel=1e-12)        # below the horizon: horizon value
    assert np.all(np.diff(sky.luminance(np.linspace(0, 90, 91))) < 0)     # brighter toward the horizon
    # a flat sky (ratio 1) of radiance L gives a horizontal plane E = pi L
    assert NightSky(0.004, 1.0).horizontal_illuminance() == pytest.approx(np.pi * 0.004, rel=1e-4)
    # between the zenith-only and the horizon-only value
    assert np.pi * 0.004 < sky.horizontal_illuminance() < np.pi * 0.012
    tex = sky.texture()
    assert tex[0, 0, 0] == pytest.approx(0.004, rel=1e-3) and tex[-1, 0, 0] == pytest.approx(0.012, rel=1e-6)


def test_ambient_split_never_below_the_sky():
    sky = NightSky(0.02, 3.0)
    e_sky = sky.horizontal_illuminance()
    assert split_ambient(5.0, sky) == pytest.approx((5.0, 5.0 - e_sky))
    assert split_ambient(0.0, sky) == pytest.approx((e_sky, 0.0))
    assert split_ambient(3.0, None) == (3.0, 0.0)


def test_frames_sample_sky_in_documented_range_and_keep_their_scene():
    for name in ("urban_grid", "rural"):
        style = build_map(name).style
        lo, hi = ZENITH_RANGE[style]
        for index in range(4):
            night = generate_frame(name, 11, index)
            assert lo <= night.sky.zenith_cd_m2 <= hi
            assert 0.0005 <= night.sky.zenith_cd_m2 <= 0.05
            assert generate_frame(name, 11, index).sky == night.sky           # seeded
            uniform = generate_frame(name, 11, index, sky="uniform")
            assert uniform.sky is None
            # the sky has its own random stream: same scene under either sky model
            assert [s.shape_id for s in uniform.shapes] == [s.shape_id for s in night.shapes]
            assert night.ambient_lux == pytest.approx(max(uniform.ambient_lux, night.sky.horizontal_illuminance()))
            assert ambient_emitter_xml(uniform.ambient_lux) in scene_xml(uniform)
            assert 'type="envmap"' in scene_xml(night) and 'type="directional" id="ambient.0"' in scene_xml(night)
            assert 'type="ledsim_' not in scene_xml(night)      # stock plugins only
    with pytest.raises(LedsimError, match="unknown sky model"):
        generate_frame("rural", 1, 0, sky="dusk")


def test_rig_sky_table_parses_and_rejects():
    assert parse_sky(None) == SkyConfig()
    assert parse_sky({"model": "uniform"}).night_sky() is None
    assert parse_sky({"zenith_cd_m2": 0.01}).night_sky() == NightSky(0.01, 3.0)
    for bad, msg in (({"model": "day"}, "model must be one of"), ({"zenith": 1}, "unknown key"),
                     ({"horizon_ratio": 0.5}, "horizon_ratio must be from 1 to 100"), ({"zenith_cd_m2": "x"}, "must be a finite float")):
        with pytest.raises(LedsimError, match=msg):
            parse_sky(bad)


def _plane_scene(mi, emitters: dict):
    """A camera 1.4 m above an endless grey plane (rho 0.5), looking at the horizon (z up)."""
    d = {"type": "scene", "integrator": {"type": "path", "max_depth": 2},
         "sensor": {"type": "perspective", "fov": 60, "fov_axis": "x",
                    "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 1.4], target=[1, 0, 1.4], up=[0, 0, 1]),
                    "film": {"type": "hdrfilm", "width": 40, "height": 40, "rfilter": {"type": "box"}}},
         "plane": {"type": "rectangle", "to_world": mi.ScalarTransform4f().scale(1e4),
                   "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}}}}
    d.update(emitters)
    return mi.load_dict(d)


@pytest.mark.parametrize("lux", [0.0, 1.0, 8.0])
def test_night_sky_is_dark_while_the_ground_gets_the_ambient(lux):
    mi = _mi()
    sky = NightSky(0.01, 3.0)
    scene = _plane_scene(mi, ambient_emitter_dicts(lux, sky))
    img = np.array(mi.render(scene, spp=256, seed=0))[..., 1]
    expected = split_ambient(lux, sky)[0]
    # ground rows (well below the horizon): E = pi L / rho
    assert np.pi * img[28:].mean() / 0.5 == pytest.approx(expected, rel=0.03)
    # sky pixels: the model's luminance at each pixel's elevation (pinhole camera, 60 x 60 deg)
    t = np.tan(np.radians(30))
    v = (1 - (np.arange(14)[:, None] + 0.5) / 20) * t
    u = ((np.arange(40)[None, :] + 0.5) / 20 - 1) * t
    elev = np.degrees(np.arctan(v / np.sqrt(1 + u**2)))
    assert img[:14] == pytest.approx(sky.luminance(elev), rel=0.02)


def test_uniform_sky_is_seen_at_lux_over_pi():
    mi = _mi()
    img = np.array(mi.render(_plane_scene(mi, ambient_emitter_dicts(6.0, None)), spp=64, seed=0))[..., 1]
    assert img[:14].mean() == pytest.approx(6.0 / np.pi, rel=1e-4)
    assert np.pi * img[28:].mean() / 0.5 == pytest.approx(6.0, rel=0.03)


def test_procedural_frame_sky_median_and_unlit_road_illuminance(tmp_path):
    """A rural frame rendered with every lamp off (the frame's own projectors removed too): the
    sky's median luminance lies in the sampled range and the road receives the frame's ambient."""
    from ledsim.headlight.patterns import Illumination
    from ledsim.render.renderer import RenderSettings, SceneRenderer
    from ledsim.rig import Rig
    from ledsim.scenes.materials import MATERIALS
    from ledsim.semantics import CLASS_IDS

    frame = next(f for f in (generate_frame("rural", 3, i) for i in range(40))
                 if f.ambient_lux > 3 and not f.info["wet_road"])
    frame = dataclasses.replace(frame, lamps=[])
    r = SceneRenderer(write_frame(frame, tmp_path), Rig.load().with_camera(width=96, height=54),
                      RenderSettings(spp=16, seed=1))
    gt = r.ground_truth()
    y = r.render(Illumination("off", None, ()))[..., 1]
    sky_px = gt.semantic == CLASS_IDS["sky"]
    assert sky_px.sum() > 500
    assert frame.sky.zenith_cd_m2 <= np.median(y[sky_px]) <= frame.sky.horizon_cd_m2
    road = (gt.semantic == CLASS_IDS["road"]) & (np.arange(54) >= 27)[:, None]
    rho = MATERIALS[frame.info["road_material"]][1]["reflectance"][1]
    assert road.sum() > 500
    assert np.median(np.pi * y[road] / rho) == pytest.approx(frame.ambient_lux, rel=0.10)


def test_scene_cli_sky_option(tmp_path):
    from ledsim.cli import main

    for sky in ("night", "uniform"):
        assert main(["scene", "generate", "rural", "--index", "1", "--sky", sky, "--out", str(tmp_path / sky)]) == 0
    night = (tmp_path / "night" / "scene.xml").read_text()
    uniform = (tmp_path / "uniform" / "scene.xml").read_text()
    assert 'type="directional"' in night and (tmp_path / "night" / "textures" / "sky.exr").is_file()
    assert 'type="constant" id="ambient"' in uniform and not (tmp_path / "uniform" / "textures" / "sky.exr").exists()


@pytest.mark.parametrize("variants", [["scalar_rgb"], ["llvm_ad_rgb", "scalar_rgb", "llvm_ad_rgb"]])
def test_fill_works_in_the_scalar_fallback_variant(variants):
    """scalar_rgb is the renderer's fallback without a usable LLVM: the fill must work there too,
    also in a process that switched variants (llvm -> scalar -> llvm, as a test session or a
    fallback does; own process: the variant is global)."""
    import os
    import subprocess
    import sys

    from ledsim.render.variant import choose_variant

    if "llvm_ad_rgb" in variants and choose_variant(None)[0] != "llvm_ad_rgb":
        pytest.skip("llvm_ad_rgb is not usable here")
    code = """
import sys
import numpy as np, mitsuba as mi
from ledsim.camera.sky import NightSky, ambient_emitter_dicts
for variant in sys.argv[1:]:
  mi.set_variant(variant)
  d = {"type": "scene", "integrator": {"type": "path", "max_depth": 2},
     "sensor": {"type": "perspective", "fov": 60, "to_world": mi.ScalarTransform4f().look_at(
         origin=[0, 0, 1.4], target=[0, 0, 0], up=[0, 1, 0]),
                "film": {"type": "hdrfilm", "width": 8, "height": 8, "rfilter": {"type": "box"}}},
     "plane": {"type": "rectangle", "to_world": mi.ScalarTransform4f().scale(1e4),
               "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}}}}
  d.update(ambient_emitter_dicts(4.0, NightSky(0.01, 3.0)))
  print(np.pi * np.array(mi.render(mi.load_dict(d), spp=64))[..., 1].mean() / 0.5)
"""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    out = subprocess.run([sys.executable, "-c", code, *variants], capture_output=True, text=True, env=env,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-500:]
    values = [float(v) for v in out.stdout.split()]
    assert values == pytest.approx([4.0] * len(variants), rel=0.03)
