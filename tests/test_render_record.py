"""The render record (render/record.py) against hand-computed values: the rig's pinhole K from its
FOV, the camera and lamp poses from the rig's offsets, the wall's box from scenes/wall.xml, and
images equal to what SceneRenderer.render returns."""
import numpy as np
import pytest

from ledsim_testing import PHOTOMETRY, SCENES, write_rig
from ledsim.errors import LedsimError
from ledsim.headlight import parse_illumination
from ledsim.render import RenderSettings, SceneRenderer
from ledsim.rig import HD_MODULE, Rig

LAMP = str(PHOTOMETRY / "high_beam_r112.ies")
SETTINGS = RenderSettings(spp=1, max_depth=2, seed=5)
# scenes/wall.xml has no sensor: the rig's camera sits at (0, 0, 1.4) looking down world +x, z up.
# Mitsuba camera axes x left, y up, z forward are world +y, +z, +x.
CAMERA_ROTATION = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    path = tmp_path_factory.mktemp("rig") / "rig.toml"
    return Rig.load(write_rig(path, width=40, height=22, fov=50.0, hd_offset=(0.5, 0.0, -0.4),
                              lamps={"high_beam_left": (LAMP, (1.0, 0.7, -0.6))}))


@pytest.fixture(scope="module")
def renderer(rig):
    return SceneRenderer(SCENES / "wall.xml", rig, SETTINGS, scene_params={"distance": 12})


@pytest.fixture(scope="module")
def record(renderer):
    return renderer.record([parse_illumination("checker0.5"), parse_illumination("hb")])


def test_intrinsics_are_the_pinhole_of_the_fov(record):
    f = 20 / np.tan(np.radians(25.0))           # (W / 2) / tan(fov_h / 2)
    cam = record.camera
    assert (cam.width, cam.height, cam.window) == (40, 22, None)
    np.testing.assert_allclose(cam.K, [[f, 0, 20], [0, f, 11], [0, 0, 1]], rtol=1e-12)
    np.testing.assert_allclose(cam.K_opencv, [[f, 0, 19.5], [0, f, 10.5], [0, 0, 1]], rtol=1e-12)


def test_camera_and_lamp_poses_follow_the_rig_offsets(rig, record):
    cam = record.camera
    np.testing.assert_allclose(cam.camera_to_world[:3, :3], CAMERA_ROTATION, atol=1e-12)
    np.testing.assert_allclose(cam.camera_to_world[:3, 3], [0, 0, 1.4], atol=1e-12)
    # OpenCV axes: x right = world -y, y down = world -z, z forward = world +x
    np.testing.assert_allclose(cam.camera_to_world_opencv[:3, :3], [[0, 0, 1], [-1, 0, 0], [0, -1, 0]], atol=1e-12)
    np.testing.assert_allclose(cam.world_to_camera_opencv @ cam.camera_to_world_opencv, np.eye(4), atol=1e-12)
    # vehicle offsets (forward, left, up) from the camera; no yaw or pitch: lamps aim like the camera
    for name, position in ((HD_MODULE, (0.5, 0.0, 1.0)), ("high_beam_left", (1.0, 0.7, 0.8))):
        to_world = record.lamps[name].to_world
        np.testing.assert_allclose(to_world[:3, 3], position, atol=1e-12)
        np.testing.assert_allclose(to_world[:3, :3], CAMERA_ROTATION, atol=1e-12)
        lamp = rig.hd_module if name == HD_MODULE else rig.lamps[name]
        np.testing.assert_array_equal(record.lamp_to_world[name], rig.lamp_to_world(lamp, cam.camera_to_world))
    assert list(record.lamps) == [HD_MODULE, "high_beam_left"]
    beam = record.lamps["high_beam_left"]
    assert beam.photometry == "high_beam_r112.ies" and len(beam.sha256) == 64 and beam.peak_cd > 1e4


def test_images_equal_what_render_returns(rig, renderer, record):
    again = SceneRenderer(SCENES / "wall.xml", rig, SETTINGS, scene_params={"distance": 12}, lamps=renderer.lamps)
    expected = {spec: again.render(parse_illumination(spec)) for spec in ("checker0.5", "hb")}
    assert list(record.images) == list(expected) == list(record.glare) == list(record.stats.render_s)
    for spec, image in expected.items():
        assert record.images[spec].shape == (22, 40, 3) and record.images[spec].dtype == np.float32
        np.testing.assert_array_equal(record.images[spec], image)
    assert not np.array_equal(record.images["checker0.5"], record.images["hb"])
    gt = again.ground_truth()
    np.testing.assert_array_equal(record.ground_truth.depth_z, gt.depth_z)
    np.testing.assert_allclose(record.ground_truth.depth_z, 12.0, rtol=1e-5)   # the wall is 12 m ahead


def test_wall_box_from_the_scene_file(record):
    # rectangle [-1, 1]^2 scaled (100, 200), turned -90 deg about y (x -> z), moved to x = 12
    shapes = record.shapes
    assert shapes.instance == ("wall.0",) and shapes.semantic == ("wall",)
    np.testing.assert_allclose(shapes.lo, [[12, -200, -100]], atol=1e-4)
    np.testing.assert_allclose(shapes.hi, [[12, 200, 100]], atol=1e-4)
    assert list(shapes.of_classes({"car"})) == [] and len(list(shapes.of_classes({"wall"}))) == 1


def test_the_record_carries_the_counts_rendered_and_camera_params_reads_them(rig, renderer, record):
    """spp 1 on ldsampler renders 4 (its smallest count); ego spp per lamp: spp / 4, at least 1. The
    writer states the record's counts, not the settings' (a record with other counts, other file)."""
    import dataclasses

    from ledsim.render.outputs import camera_params

    assert (record.spp, record.ego_spp_per_lamp) == (4, 1)
    other = camera_params(dataclasses.replace(record, spp=16, ego_spp_per_lamp=5), ["hb"])
    assert other["spp"] == 16 and other["light_groups"]["scene_spp"] == 16
    assert other["light_groups"]["ego_spp_per_lamp"] == 5
    one_pass = SceneRenderer(SCENES / "wall.xml", rig, dataclasses.replace(SETTINGS, spp=5, light_groups=False),
                             scene_params={"distance": 12}, lamps=renderer.lamps).record(["hb"])
    assert (one_pass.spp, one_pass.ego_spp_per_lamp) == (4, None)   # 5 -> the nearest power of 4
    assert camera_params(one_pass, ["hb"])["light_groups"] is None


def test_callbacks_see_the_record_grow_in_order(renderer):
    seen = []
    rec = renderer.record([parse_illumination("hb"), parse_illumination("checker0.5")],
                          on_ground_truth=lambda r: seen.append(("gt", list(r.images), r.ground_truth.depth_z.shape)),
                          on_image=lambda ill, r: seen.append((ill.spec, list(r.images), None)))
    assert seen == [("gt", [], (22, 40)), ("hb", ["hb"], None), ("checker0.5", ["hb", "checker0.5"], None)]
    assert list(rec.images) == ["hb", "checker0.5"]


def test_the_same_illumination_twice_is_refused(renderer):
    with pytest.raises(LedsimError, match="twice"):
        renderer.record([parse_illumination("hb"), parse_illumination("hb")])


def test_only_the_renderer_touches_mitsuba():
    """The writers (ledsim/dataset, led_depth) read RenderRecords: no Mitsuba / drjit import and
    no reach into a renderer's loaded scene or parameters."""
    import re

    from ledsim_testing import REPO

    touch = re.compile(r"^\s*(import|from)\s+(mitsuba|drjit)\b|\.loaded\b|\.shapes\(\)|renderer\.params\b", re.M)
    files = sorted((REPO / "ledsim" / "dataset").rglob("*.py")) + sorted((REPO / "led_depth").rglob("*.py"))
    assert len(files) > 20
    offenders = [f"{p.relative_to(REPO)}: {m.group(0).strip()}" for p in files
                 for m in touch.finditer(p.read_text(encoding="utf-8"))]
    assert not offenders, offenders
