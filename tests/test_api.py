"""ledsim.render_scene: the Python entry point against hand-computed ground truth and the CLI's files."""
import json

import numpy as np
import pytest

import ledsim
from ledsim_testing import SCENES
from ledsim.errors import LedsimError
from ledsim.io import read_exr, read_png

TINY = {"width": 48, "height": 27, "spp": 2}


@pytest.fixture(scope="module")
def wall():
    return ledsim.render_scene(SCENES / "wall.xml", ["checker0.5", "hb"], params={"distance": 12.5}, **TINY)


def test_wall_ground_truth(wall):
    # a wall perpendicular to the optical axis at 12.5 m: z-depth 12.5 m in every pixel, radial
    # distance 12.5 / cos(angle off axis), normal facing the camera (OpenCV z forward -> -z)
    assert set(wall.images) == {"checker0.5", "hb"} and wall.images["hb"].shape == (27, 48, 3)
    np.testing.assert_allclose(wall.depth, 12.5, rtol=1e-4)
    K = wall.K
    u, v = np.meshgrid(np.arange(48) + 0.5, np.arange(27) + 0.5)
    ray = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    np.testing.assert_allclose(wall.distance, 12.5 * np.linalg.norm(ray, axis=-1), rtol=1e-4)
    np.testing.assert_allclose(wall.normals[13, 24], [0, 0, -1], atol=1e-4)
    assert (wall.semantic == ledsim.semantics.CLASS_IDS["wall"]).all()
    assert wall.headlight_uv.shape == (27, 48, 2) and wall.headlight_visible.any()
    # the fixed exposure: 120 deg across 48 px -> f = 24 / tan(60 deg)
    assert K[0, 0] == pytest.approx(24 / np.tan(np.radians(60)))
    assert wall.luminance("hb").mean() > 0


def test_write_is_the_cli_layout(wall, tmp_path):
    out = wall.write(tmp_path / "w")
    np.testing.assert_array_equal(read_png(out / "hb" / "ldr_color.png"), wall.ldr["hb"])
    np.testing.assert_array_equal(read_exr(out / "checker0.5" / "hdr_color.exr")["G"], wall.images["checker0.5"][..., 1])
    np.testing.assert_array_equal(read_exr(out / "distance_to_image_plane.exr")["Y"], wall.depth)
    params = json.loads((out / "camera_params.json").read_text())
    assert params["illuminations"] == ["checker0.5", "hb"] and np.allclose(params["K"], wall.K)
    for name in ("normals.exr", "semantic_segmentation.png", "headlight_uv.exr", "preview.png", "hb/glare.json"):
        assert (out / name).is_file()
    with pytest.raises(LedsimError, match="--overwrite|overwrite"):
        wall.write(out)           # a render is there: replaced only when asked
    wall.write(out, overwrite=True)


@pytest.mark.parametrize("kwargs, message", [
    ({"spp": 0}, "--spp must be at least 1"),
    ({"colour": "red"}, "has no option colour"),
    ({"window": "640:160"}, "window crop 640 is larger"),
])
def test_bad_options_are_one_line(kwargs, message):
    with pytest.raises(LedsimError, match=message) as exc:
        ledsim.render_scene(SCENES / "wall.xml", ["hb"], **{**TINY, **kwargs})
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("scene, message", [
    (("no_such_map", 0, 0), "unknown map 'no_such_map'"),
    (42, "scene must be an XML path"),
    (("highway", -1, 0), "seed and index are whole numbers >= 0"),
    (("highway", 0, "3"), "seed and index are whole numbers >= 0"),
])
def test_bad_scenes(scene, message):
    with pytest.raises(LedsimError, match=message):
        ledsim.render_scene(scene, ["hb"], **TINY)


def test_bad_illumination():
    with pytest.raises(LedsimError, match="unknown pattern 'plaid1'"):
        ledsim.render_scene(SCENES / "wall.xml", ["plaid1"], **TINY)


def test_scene_renderer_record_takes_spec_strings():
    # the lower-level call docs/scenes.md shows: spec strings are parsed, as ledsim render does
    from ledsim.render import RenderSettings, SceneRenderer
    from ledsim.rig import Rig

    rig = Rig.load().with_camera(width=24, height=14)
    rec = SceneRenderer(str(SCENES / "wall.xml"), rig, RenderSettings(spp=1)).record(["checker0.5", "hb"])
    assert list(rec.images) == ["checker0.5", "hb"] and rec.images["hb"].shape == (14, 24, 3)


def test_lit_by_follows_the_module_pixels(wall):
    from ledsim.headlight import pattern_matrix

    module = wall.record.module
    on = wall.lit_by(np.ones((module.rows, module.cols)))
    np.testing.assert_array_equal(on, wall.headlight_visible)        # every pixel on: all it reaches
    assert not wall.lit_by(np.zeros((module.rows, module.cols))).any()
    checker = pattern_matrix("checker0.5", module)
    assert (wall.lit_by(checker) | wall.lit_by(1 - checker)).sum() == wall.headlight_visible.sum()
    with pytest.raises(LedsimError, match="the HD module is 28 x 132"):
        wall.lit_by(np.ones((3, 4)))


def test_procedural_frame():
    pytest.importorskip("ledsim.scenes.frame")
    r = ledsim.render_scene(("highway", 3, 0), ["hb"], width=32, height=18, spp=1)
    assert "highway" in r.record.scene_source
    assert (r.semantic == ledsim.semantics.CLASS_IDS["road"]).any()
    assert np.isfinite(r.depth[-1]).all() and r.depth[-1].max() < 20   # the road just ahead of the bonnet
