"""Culling (ledsim/scenes/culling.py): what the camera sees and what lamps shadow into it stays."""
from __future__ import annotations

import numpy as np
import pytest

from ledsim.rig import Rig
from ledsim.scenes import geometry as g
from ledsim.scenes.culling import cull_for_rig
from ledsim.scenes.frame import ProceduralScene, camera_matrix
from ledsim.scenes.spec import Lamp, MeshShape


def _frame(shapes, lamps=()):
    cam = camera_matrix((0.0, 0.0), 1.4, 0.0)          # at the origin, looking along +x
    lamps = [Lamp(f"lamp.street.{i}", "street", g.pose(xy, z, 0.0)) for i, (xy, z) in enumerate(lamps)]
    return ProceduralScene("map:urban_grid#0", shapes, lamps, cam, 1.0, map_name="urban_grid")


def _centres(shape):
    """The centre of each convex piece of a MeshShape."""
    return [shape.vertices[a:b].mean(0) for a, b in shape.piece_ranges()]


def _pieces(*boxes):
    """One shape of several boxes (each its own piece), like a map's merged tree crowns."""
    return g.concat([g.box((1.0, 1.0, 1.0), c) for c in boxes])


def test_pieces_outside_the_view_go_those_in_view_or_lamp_reach_stay():
    ahead, behind, shadowing = (20.0, 0.0, 1.4), (-20.0, 15.0, 1.4), (-10.0, 0.0, 5.0)
    lamp = ((-20.0, 0.0), 10.0)    # behind the camera, above the line to the view: `shadowing` is between
    crowns = MeshShape.of("vegetation.0.crowns", _pieces(ahead, behind, shadowing), "foliage")
    all_behind = MeshShape.of("car.0.body", _pieces((-30.0, 5.0, 1.0)), "paint")
    # a lens behind, to the right: its own light could throw shadows of what lies between it and
    # the view (not `behind`, on the left)
    lens = MeshShape.of("car.1.lens", _pieces((-25.0, -5.0, 1.0)), "tail_lens", (1.0, 0.0, 0.0))
    frame = _frame([crowns, all_behind, lens], [lamp])
    culled, rep = cull_for_rig(frame, Rig.load(None))
    centres = _centres(culled.shapes[0])
    assert np.allclose(centres, [ahead, shadowing])     # `behind` removed, the lamp's occluder kept
    assert culled.shapes[1] is all_behind               # every piece would go: kept whole (instance ids)
    assert culled.shapes[2] is lens                     # emitters are never touched
    assert rep.triangles_before - rep.triangles_after == 12 and frame.shapes[0] is crowns   # input unchanged
    # without the lamp the occluder has no shadow to cast into the view: it goes too
    alone, _ = cull_for_rig(_frame([crowns]), Rig.load(None))
    assert np.allclose(_centres(alone.shapes[0]), [ahead])


def test_a_piece_just_outside_the_frame_edge_stays_inside_the_margin():
    # 120 deg horizontal field: the edge is 60 deg off axis; a piece 61 deg off (within the 2 deg
    # margin) stays, one 75 deg off goes
    def at(deg):
        a = np.radians(deg)
        return (30 * np.cos(a), -30 * np.sin(a), 1.4)
    frame = _frame([MeshShape.of("building.0.windows", _pieces(at(0), at(61.5), at(75.0)), "window_glass")])
    culled, _ = cull_for_rig(frame, Rig.load(None))
    kept = _centres(culled.shapes[0])
    assert np.allclose(kept, [at(0), at(61.5)])


def test_window_views_cull_more_than_the_full_frame():
    from ledsim.render.window import Window
    from ledsim.scenes import generate_frame

    rig = Rig.load(None)
    frame = generate_frame("rural", 0, 0)
    _, full = cull_for_rig(frame, rig)
    _, win = cull_for_rig(frame, rig, Window.make(640, 320, rig.camera.width, rig.camera.height).crop_box)
    assert 0.05 < full.share_removed <= win.share_removed < 0.9


def test_the_view_of_a_crop_box_is_its_pixels_tangents():
    """Culling takes the window as plain pixels: the paper's 640 crop of 1920x1080 is the box
    (640, 220)-(1280, 860) (torchvision's centre-crop rounding), and its view pyramid's sides are
    (u - cx) / f of the box's edges."""
    from ledsim.render.window import Window
    from ledsim.scenes.culling import View

    box = Window.make(640, 320, 1920, 1080).crop_box
    assert box == (640, 220, 1280, 860)
    f = 1000.0
    K = np.array([[f, 0, 960.0], [0, f, 540.0], [0, 0, 1]])
    view = View.of_camera(np.eye(4), K, 1920, 1080, box)
    np.testing.assert_allclose([view.x0, view.x1, view.y0, view.y1], [-0.32, 0.32, -0.32, 0.32])
    full = View.of_camera(np.eye(4), K, 1920, 1080)
    np.testing.assert_allclose([full.x0, full.x1, full.y0, full.y1], [-0.96, 0.96, -0.54, 0.54])


def test_ground_truth_is_the_same_with_and_without_culling():
    """The camera's content: classes, instances, normals and the lit mask bit for bit; depth and
    headlight_uv to float rounding (a ray through the shared edge of two triangles of one mesh may
    report either face once the BVH changes)."""
    pytest.importorskip("mitsuba")
    from ledsim.render import SceneRenderer
    from ledsim.render.renderer import RenderSettings
    from ledsim.scenes import generate_frame

    rig = Rig.load(None).with_camera(width=192, height=108)
    frame = generate_frame("rural", 0, 0)
    culled, rep = cull_for_rig(frame, rig)
    assert rep.share_removed > 0.1
    gts = []
    for f in (frame, culled):   # loaded in memory, as the dataset loads them
        r = SceneRenderer(f, rig, RenderSettings(spp=1))
        gts.append(r.ground_truth())
        del r
    a, b = gts
    for field in ("semantic", "instance", "normals", "headlight_visible"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    for field in ("depth_z", "depth_radial", "headlight_u", "headlight_v"):
        np.testing.assert_allclose(getattr(b, field), getattr(a, field), rtol=1e-5, equal_nan=True, err_msg=field)


def test_cull_is_a_dataset_key_outside_the_fingerprint_when_off(tmp_path):
    from ledsim.dataset import load_config

    base = 'frames_per_map = 1\nwidth = 32\nheight = 18\n[[maps]]\nname = "r"\nsplit = "train"\nmap = "rural"\n'
    (tmp_path / "off.toml").write_text(base)
    (tmp_path / "on.toml").write_text("cull = true\n" + base)
    off, on = load_config(tmp_path / "off.toml"), load_config(tmp_path / "on.toml")
    assert not off.cull and on.cull
    assert "cull" not in off.to_json() and on.to_json()["cull"] is True
    assert off.fingerprint() != on.fingerprint()


def test_shapes_carry_their_pieces_and_the_dataset_culls_when_asked():
    """MeshShape.of keeps the trimesh's convex pieces; frame_scene culls a procedural frame only
    with ``cull`` (the dataset's ``cull = true``), for that rig and window."""
    from ledsim.dataset.config import MapConfig
    from ledsim.dataset.frame_scene import frame_scene

    mesh = _pieces((0.0, 0.0, 0.0), (5.0, 0.0, 0.0))
    assert MeshShape.of("vegetation.0.crowns", mesh, "foliage").pieces == ((0, 8), (8, 16))
    assert MeshShape.of("x.0.y", type("M", (), {"vertices": np.zeros((3, 3)), "faces": [[0, 1, 2]]})(),
                        "paint").piece_ranges() == ((0, 3),)    # no pieces recorded: one piece
    rig = Rig.load(None)
    m = MapConfig("r", "train", 1, procedural="rural")
    plain, cut = frame_scene(m, 0, 7), frame_scene(m, 0, 7, cull=(rig, None))
    _, rep = cull_for_rig(plain.spec, rig)
    tris = [sum(len(s.faces) for s in f.spec.shapes) for f in (plain, cut)]
    assert tris == [rep.triangles_before, rep.triangles_after] and tris[1] < tris[0]
    assert cut.spec.info["culled_triangles"] == tris[0] - tris[1] and "culled_triangles" not in plain.spec.info
    assert [s.shape_id for s in cut.spec.shapes] == [s.shape_id for s in plain.spec.shapes]   # instance ids kept
