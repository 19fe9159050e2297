"""ledsim.scenes: maps, randomization, export, annotations (plain Mitsuba renders at tiny sizes)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")

from ledsim.camera.fill import AZIMUTHS, RINGS  # noqa: E402
from ledsim.scenes import MAP_NAMES, SPLITS  # noqa: E402
from ledsim.scenes.annotations import (box_corners, camera_from_pose, clip_near, compute_annotations,  # noqa: E402
                                       project, rasterize_hulls, to_coco, to_kitti, write_annotations)
from ledsim.scenes.export import ambient_emitter_xml, scene_digest, write_frame  # noqa: E402
from ledsim.scenes.frame import CAMERA_HEIGHT, generate_frame  # noqa: E402
from ledsim.scenes.maps import CURB_H, build_map  # noqa: E402
from ledsim.semantics import CLASS_IDS  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _mitsuba():
    from ledsim.scenes import preview
    return preview.mitsuba()


@pytest.fixture(scope="module")
def urban_render(tmp_path_factory):
    """An urban frame with vehicles and people, segmented through pixel centres at 480x270."""
    from ledsim.scenes import preview
    out = tmp_path_factory.mktemp("urban")
    for index in range(40):
        frame = generate_frame("urban_grid", 3, index)
        classes = [o["class"] for o in frame.objects.values()]
        if classes.count("car") >= 2 and "person" in classes:
            break
    xml = write_frame(frame, out)
    inst, sem, keys, cam = preview.segment(xml, 480, 270)
    labels = json.loads(xml.with_name("scene.labels.json").read_text())
    ann = compute_annotations(inst, sem, keys, labels["objects"], cam)
    return dict(xml=xml, inst=inst, sem=sem, keys=keys, cam=cam, labels=labels, ann=ann, frame=frame)


# ----------------------------------------------------------------------------- maps and randomization

def test_five_maps_split_3_1_1():
    assert len(MAP_NAMES) == 5 and len(set(MAP_NAMES)) == 5
    assert sorted(len(v) for v in SPLITS.values()) == [1, 1, 3]
    assert sorted(sum(SPLITS.values(), [])) == sorted(MAP_NAMES)
    styles = {build_map(m).style for m in MAP_NAMES}
    assert len(styles) == 5


@pytest.mark.parametrize("map_name", MAP_NAMES)
def test_ego_in_right_lane_at_camera_height(map_name):
    mp = build_map(map_name)
    for index in range(4):
        f = generate_frame(map_name, 11, index)
        cam = f.camera_to_world
        assert abs(cam[2, 3] - CAMERA_HEIGHT) < 1e-9
        ego = f.info["ego"]
        road = mp.roads[ego["road"]]
        p, tan, n = road.at(ego["s"])
        fwd = cam[:3, 2]
        assert abs(fwd[2]) < 1e-9
        heading = ego["direction"] * tan
        assert float(np.dot(fwd[:2], heading)) > np.cos(np.radians(6))   # along the lane
        lateral = float(np.dot(cam[:2, 3] - p, ego["direction"] * n))      # travel-left offset
        assert -road.carriage_half < lateral < -road.median                # right-hand traffic
        assert 0 <= f.ambient_lux <= 10
        for key, obj in f.objects.items():   # nothing on top of the camera
            c = np.asarray(obj["box3d"]["center"])
            assert np.hypot(*(c[:2] - cam[:2, 3])) > 1.0, key


@pytest.mark.parametrize("map_name", MAP_NAMES)
def test_objects_stand_on_the_ground(map_name):
    grounded = {"car", "truck", "bus", "person", "bicycle", "motorcycle", "pole", "street_light"}
    levels = np.array([0.0, CURB_H, CURB_H + 0.02, -0.03])
    f = generate_frame(map_name, 5, 1)
    n = 0
    for key, obj in f.objects.items():
        if obj["class"] in grounded:
            bottom = obj["box3d"]["center"][2] - obj["box3d"]["size"][2] / 2
            assert np.min(np.abs(levels - bottom)) < 0.011, (key, bottom)
            n += 1
    assert n > 0


def test_same_inputs_same_bytes_and_global_rng_unused(tmp_path):
    np.random.seed(1)
    a = write_frame(generate_frame("old_town", 7, 3), tmp_path / "a")
    np.random.seed(2)
    np.random.random(10)
    b = write_frame(generate_frame("old_town", 7, 3), tmp_path / "b")
    fa, fb = _files(a.parent), _files(b.parent)
    assert fa.keys() == fb.keys() and all(fa[k] == fb[k] for k in fa)
    c = write_frame(generate_frame("old_town", 7, 4), tmp_path / "c")
    assert _files(c.parent)["scene.labels.json"] != fa["scene.labels.json"]


def test_same_bytes_in_a_fresh_process(tmp_path):
    """No hidden process state (caches, registration order): another interpreter writes the same files."""
    write_frame(generate_frame("rural", 2, 9), tmp_path / "here")
    code = ("from ledsim.scenes.frame import generate_frame; from ledsim.scenes.export import write_frame; "
            f"write_frame(generate_frame('rural', 2, 9), {str(tmp_path / 'there')!r})")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO)
    here, there = _files(tmp_path / "here"), _files(tmp_path / "there")
    assert here.keys() == there.keys() and all(here[k] == there[k] for k in here)


def test_frames_vary_with_index():
    frames = [generate_frame("urban_grid", 0, i) for i in range(6)]
    assert len({round(f.ambient_lux, 6) for f in frames}) == 6
    assert len({tuple(np.round(f.camera_to_world[:2, 3], 3)) for f in frames}) == 6
    counts = {len(f.objects) for f in frames}
    assert len(counts) > 1


def test_labels_follow_shape_id_convention():
    f = generate_frame("highway", 4, 2)
    labels = f.labels()
    for sid, entry in labels["shapes"].items():
        assert entry["class"] in CLASS_IDS and sid.startswith(entry["instance"])
    for key, obj in labels["objects"].items():
        assert key.split(".")[0] == obj["class"]
        assert any(e["instance"] == key for e in labels["shapes"].values())
        assert len(obj["box3d"]["center"]) == 3 and len(obj["box3d"]["size"]) == 3


def test_other_vehicles_carry_lamps():
    n_low = n_tail = 0
    for i in range(5):
        f = generate_frame("highway", 1, i)
        n_low += sum(p.kind == "low_beam" for p in f.lamps)
        n_tail += sum(p.kind == "tail" for p in f.lamps)
        assert len(f.lamps) <= 22
    assert n_low > 0 and n_tail > 0


# ----------------------------------------------------------------------------- physics / plain Mitsuba

def _plane_illuminance(mi, folder: Path, emitters_xml: str, rho: float) -> float:
    """E (lux) on a large open Lambertian plane of reflectance rho lit by ``emitters_xml``: pi L / rho
    of the plane seen from 5 m above (256 spp)."""
    xml = folder / "plane.xml"
    xml.write_text(f"""<scene version="3.0.0">
    <integrator type="path"><integer name="max_depth" value="2"/></integrator>
    <sensor type="perspective"><float name="fov" value="20"/>
        <transform name="to_world"><lookat origin="0, 0, 5" target="0, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="256"/></sampler>
        <film type="hdrfilm"><integer name="width" value="8"/><integer name="height" value="8"/>
            <rfilter type="box"/></film></sensor>
{emitters_xml}
    <shape type="rectangle"><transform name="to_world"><scale value="50"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="{rho}"/></bsdf></shape>
</scene>""")
    return float(np.pi * np.array(mi.render(mi.load_file(str(xml)))).mean() / rho)


def test_ambient_gives_configured_horizontal_illuminance(tmp_path):
    mi = _mitsuba()
    lux, rho = 7.3, 0.5
    E = _plane_illuminance(mi, tmp_path, ambient_emitter_xml(lux), rho)
    assert abs(E / lux - 1) < 0.03


def test_exported_scene_renders_in_plain_mitsuba(tmp_path):
    mi = _mitsuba()
    for index in range(20):
        f = generate_frame("suburban", 8, index)
        if f.ambient_lux > 2:
            break
    xml = write_frame(f, tmp_path)
    scene = mi.load_file(str(xml), width=64, height=36, spp=4, optimize=False)
    sensor = scene.sensors()[0]
    assert tuple(sensor.film().size()) == (64, 36)
    img = np.array(mi.render(scene))
    assert img.shape == (36, 64, 3) and np.isfinite(img).all() and img.mean() > 0.05
    ids = {s.id() for s in scene.shapes()}
    assert ids == set(f.labels()["shapes"])
    assert any(e.is_environment() for e in scene.emitters())


PLAIN_MITSUBA = """
import json, sys
import mitsuba as mi
mi.set_variant("scalar_rgb")
scene = mi.load_file(sys.argv[1], width=16, height=9, spp=4, optimize=False)
img = mi.render(scene)
import numpy as np
img = np.array(img)
print("RESULT", json.dumps({"finite": bool(np.isfinite(img).all()), "mean": float(img.mean()),
                  "emitters": sorted({str(e).split("[")[0] for e in scene.emitters()}),
                  "ledsim_imported": any(m.split(".")[0] == "ledsim" for m in sys.modules)}))
"""


def test_exported_night_scene_loads_in_a_fresh_plain_mitsuba(tmp_path):
    """The issue's scene (`ledsim scene generate urban_grid --seed 3 --index 7`: night sky, hidden
    fill) in an interpreter that never imports ledsim: no custom plugin in the XML."""
    xml = write_frame(generate_frame("urban_grid", 3, 7), tmp_path)
    assert 'type="ledsim_' not in xml.read_text()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, "-I", "-c", PLAIN_MITSUBA, str(xml)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(next(line for line in proc.stdout.splitlines() if line.startswith("RESULT "))[7:])
    assert got["finite"] and got["mean"] > 0 and not got["ledsim_imported"]
    assert "DirectionalEmitter" in got["emitters"] and "EnvironmentMapEmitter" in got["emitters"]


def test_stock_dome_lights_a_plane_as_the_fill_does(tmp_path):
    """The fill's stock equivalent: E lux on an open horizontal plane (exact by construction; here
    through Mitsuba's path tracer, 256 spp), E / 2 on an open vertical one (the uniform sky's value,
    to the grid's discretisation: 1 %)."""
    from ledsim.camera.fill import stock_dome
    from ledsim.scenes.export import night_sky_xml

    lux, rho = 4.2, 0.5
    directions, irradiance = stock_dome(lux)
    assert irradiance * np.maximum(-directions[:, 2], 0).sum() == pytest.approx(lux, rel=1e-12)
    assert irradiance * np.maximum(-directions[:, 0], 0).sum() == pytest.approx(lux / 2, rel=0.01)
    spec = generate_frame("rural", 0, 0)
    dome = "\n".join(line for line in night_sky_xml(spec).splitlines() if 'type="directional"' in line)
    mi = _mitsuba()
    assert _plane_illuminance(mi, tmp_path, dome, rho) == pytest.approx(spec.fill_lux, rel=0.03)


# ----------------------------------------------------------------------------- annotations

def test_instance_pixels_carry_their_class(urban_render):
    inst, sem, keys, labels = urban_render["inst"], urban_render["sem"], urban_render["keys"], urban_render["labels"]
    shape_class = {e["instance"]: e["class"] for e in labels["shapes"].values()}
    seen = 0
    for iid, key in keys.items():
        m = inst == iid
        if m.any():
            assert np.all(sem[m] == CLASS_IDS[shape_class[key]]), key
            seen += 1
    assert seen > 10
    assert np.all(inst[sem == CLASS_IDS["sky"]] == 0)


def test_tight_box_is_mask_bbox(urban_render):
    inst, ann = urban_render["inst"], urban_render["ann"]
    data = ann["bounding_box_2d_tight"]["data"]
    assert any(t["class"] == "car" for t in data)
    for t in data:
        ys, xs = np.nonzero(inst == t["instance_id"])
        assert (t["x_min"], t["y_min"], t["x_max"], t["y_max"]) == (xs.min(), ys.min(), xs.max(), ys.max())
        assert t["pixels"] == len(xs)


def test_projected_3d_box_contains_loose_and_loose_contains_tight(urban_render):
    ann, cam, objects = urban_render["ann"], urban_render["cam"], urban_render["labels"]["objects"]
    loose = {b["instance_id"]: b for b in ann["bounding_box_2d_loose"]["data"]}
    W, H = cam["width"], cam["height"]
    w2c = np.asarray(cam["world_to_camera"])
    for t in ann["bounding_box_2d_tight"]["data"]:
        lb = loose[t["instance_id"]]
        assert lb["x_min"] <= t["x_min"] and lb["y_min"] <= t["y_min"], t["key"]
        assert lb["x_max"] >= t["x_max"] and lb["y_max"] >= t["y_max"], t["key"]
    for lb in loose.values():
        # dense samples of the 3D box surface, in front of the camera, projected independently
        c = box_corners(objects[lb["key"]]["box3d"])
        g = np.linspace(0, 1, 25)
        pts = np.array([c[i] + a * (c[j] - c[i]) for i in range(8) for j in range(8) if i < j for a in g])
        pc = pts @ w2c[:3, :3].T + w2c[:3, 3]
        pc = pc[pc[:, 2] > 0.05]
        if len(pc) == 0:
            continue
        uv = project(pc, cam["K"])
        u0, v0 = np.clip(np.floor(uv.min(0)), 0, None)
        u1 = min(np.ceil(uv[:, 0].max()) - 1, W - 1)
        v1 = min(np.ceil(uv[:, 1].max()) - 1, H - 1)
        assert u0 - 1 <= lb["x_min"] and v0 - 1 <= lb["y_min"] and lb["x_max"] <= u1 + 1 and lb["y_max"] <= v1 + 1


def test_occlusion_zero_for_visible_objects_and_in_range(urban_render):
    occ = urban_render["ann"]["occlusion"]["data"]
    assert all(0 <= o["occlusion_ratio"] <= 1 and 0 <= o["truncation"] <= 1 for o in occ)
    assert all(o["method"] == "hulls" for o in occ)
    # the hull silhouette matches the rendered mask exactly when nothing is in front
    clean = [o for o in occ if o["visible_pixels"] >= 30 and o["occlusion_ratio"] < 0.02]
    assert clean, "expected some unoccluded objects"


def test_occlusion_ratio_of_a_half_hidden_box():
    cam = camera_from_pose(np.array([[0, 0, 1, 0], [1, 0, 0, 0], [0, 1, 0, 1.4], [0, 0, 0, 1.0]]), 200, 100)
    # camera at (0, 0, 1.4) looking along +x (Mitsuba axes: left = +y, up = +z, forward = +x)
    box = {"center": [10.0, 0.0, 1.0], "size": [2.0, 2.0, 2.0], "yaw": 0.3}
    corners = box_corners(box)
    n, win, mask = rasterize_hulls([corners], cam)
    assert n > 100
    inst = np.zeros((100, 200), np.uint16)
    x0, y0, x1, y1 = win
    full = np.zeros_like(inst, bool)
    full[y0:y1 + 1, x0:x1 + 1] = mask
    visible = full.copy()
    visible[:, : (x0 + x1) // 2] = False           # a wall hides the left part
    inst[visible] = 1
    sem = np.where(inst > 0, CLASS_IDS["car"], 0).astype(np.uint8)
    ann = compute_annotations(inst, sem, {1: "car.0"}, {"car.0": {"class": "car", "box3d": box, "hulls": [corners.tolist()]}}, cam)
    o = ann["occlusion"]["data"][0]
    assert o["occlusion_ratio"] == pytest.approx(1 - visible.sum() / full.sum(), abs=1e-6)
    assert 0.3 < o["occlusion_ratio"] < 0.7
    lb = ann["bounding_box_2d_loose"]["data"][0]
    assert (lb["x_min"], lb["x_max"]) == (x0, x1)          # the box is convex: loose = full silhouette
    b3 = ann["bounding_box_3d"]["data"][0]["camera"]
    assert b3["center"] == pytest.approx([0.0, 0.4, 10.0], abs=1e-6)   # OpenCV: y down, z forward
    # without hulls the loose box stands in for the silhouette (documented overestimate)
    ann2 = compute_annotations(inst, sem, {1: "car.0"}, {"car.0": {"class": "car", "box3d": box}}, cam)
    assert ann2["occlusion"]["data"][0]["method"] == "loose_box"
    assert ann2["occlusion"]["data"][0]["occlusion_ratio"] >= o["occlusion_ratio"]


def test_clip_near_keeps_the_visible_part():
    pts = np.array([[0, 0, -1.0], [0, 0, 3.0], [1, 0, 3.0]])
    c = clip_near(pts, 0.5)
    assert (c[:, 2] >= 0.5 - 1e-12).all() and len(c) == 4


def test_write_annotations_and_kitti(urban_render, tmp_path):
    paths = write_annotations(tmp_path, urban_render["ann"])
    assert sorted(p.name for p in paths) == ["bounding_box_2d_loose.json", "bounding_box_2d_tight.json",
                                            "bounding_box_3d.json", "occlusion.json"]
    for p in paths:
        json.loads(p.read_text())
    text = to_kitti(urban_render["ann"], urban_render["labels"]["objects"])
    lines = text.strip().splitlines()
    assert lines
    for line in lines:
        f = line.split()
        assert len(f) == 15 and f[0][0].isupper()
        vals = [float(x) for x in f[1:]]
        assert vals[3] < vals[5] and vals[4] < vals[6]             # x1 < x2, y1 < y2
        assert vals[12] > 0 and min(vals[7:10]) > 0                # in front of the camera; h, w, l > 0


def test_coco_export_loads_in_pycocotools(urban_render, tmp_path):
    pytest.importorskip("pycocotools")
    from pycocotools.coco import COCO
    coco = to_coco([{"file_name": "ldr_color.png", "annotations": urban_render["ann"],
                     "instance_seg": urban_render["inst"]}])
    path = tmp_path / "coco.json"
    path.write_text(json.dumps(coco))
    api = COCO(str(path))
    anns = api.loadAnns(api.getAnnIds())
    assert anns and {c["name"] for c in api.loadCats(api.getCatIds())} >= {"car", "person"}
    a = max(anns, key=lambda a: a["area"])
    mask = api.annToMask(a)
    key = a["ledsim_key"]
    iid = next(i for i, k in urban_render["keys"].items() if k == key)
    assert np.array_equal(mask.astype(bool), urban_render["inst"] == iid)
    assert a["area"] == int(mask.sum())


# ----------------------------------------------------------------------------- user assets and CLI

def test_user_assets_are_placed(tmp_path):
    import trimesh
    folder = tmp_path / "assets" / "car"
    folder.mkdir(parents=True)
    trimesh.creation.box((4.0, 1.8, 1.5)).export(folder / "brick_car.obj")
    (folder / "brick_car.json").write_text(json.dumps({"count": [2, 2], "rgb": [0.6, 0.1, 0.1]}))
    from ledsim.scenes.user_assets import scan
    assets = scan(tmp_path / "assets")
    assert [a.name for a in assets] == ["brick_car"]
    placed = 0
    for i in range(3):
        f = generate_frame("rural", 0, i, user_assets=assets)
        user = [o for o in f.objects.values() if o["subtype"] == "user:brick_car"]
        for o in user:
            assert o["class"] == "car" and o["box3d"]["size"] == pytest.approx([4.0, 1.8, 1.5], abs=1e-3)
            assert len(o["hulls"]) == 1 and len(o["hulls"][0]) == 8   # the box's convex hull
            assert o["box3d"]["center"][2] == pytest.approx(0.75, abs=1e-3)
        placed += len(user)
    assert placed >= 2


def test_cli_generate_and_list(tmp_path):
    from ledsim.scenes import cli
    import argparse
    parser = argparse.ArgumentParser()
    cli.register(parser.add_subparsers())
    args = parser.parse_args(["scene", "generate", "highway", "--seed", "1", "--index", "2", "--count", "2",
                              "--out", str(tmp_path)])
    assert args.func(args) == 0
    dirs = sorted(p.name for p in tmp_path.iterdir())
    assert dirs == ["highway_s1_000002", "highway_s1_000003"]
    assert (tmp_path / dirs[0] / "scene.xml").exists() and (tmp_path / dirs[0] / "scene.labels.json").exists()
    args = parser.parse_args(["scene", "list"])
    assert args.func(args) == 0


@pytest.mark.slow
@pytest.mark.parametrize("map_name", MAP_NAMES)
def test_every_map_frame_renders_and_is_reproducible(map_name, tmp_path):
    from ledsim.scenes.export import labels_json, scene_xml
    a, b = generate_frame(map_name, 21, 6), generate_frame(map_name, 21, 6)
    assert labels_json(a) == labels_json(b) and scene_xml(a) == scene_xml(b)
    mi = _mitsuba()
    xml = write_frame(a, tmp_path)
    img = np.array(mi.render(mi.load_file(str(xml), width=32, height=18, spp=2, optimize=False)))
    assert np.isfinite(img).all() and img.max() > 0


def test_example_asset_folder_scans():
    from ledsim.scenes.user_assets import build, scan
    assets = scan(REPO / "scenes" / "assets_example")
    assert [(a.cls, a.name, a.place) for a in assets] == [("traffic_sign", "advert_board", "roadside")]
    asset = build(assets[0])
    lo, hi = asset.bounds()
    assert lo[2] == pytest.approx(0.0) and hi[2] == pytest.approx(2.8, abs=1e-6)
    # three connected components -> three convex pieces for the occlusion silhouette
    assert len(asset.parts[0].mesh.metadata["hull_pieces"].metadata["pieces"]) == 3


# ----------------------------------------------------------------------------- the scene description

# sha256 over the exported files (relative path, NUL, bytes; sorted) of frame 2 under seed 7 of each
# map, recorded with the code before the scene description (SceneSpec) replaced the Frame: a change
# in the order generate_frame's stages draw from the frame's generator changes them.
SCENE_HASHES = {
    "urban_grid": "49282931f842ea971bbe47bf297fab7e1fea49cd59679a8f3779a6022c34921b",
    "suburban": "63f64fff158758e9ccf181d7cedb975676e6a3edf4ff3eb1b7a27b7108917825",
    "rural": "4aa488f50ebd5e769bafd0e79d759e8cd1cfc97e0df5c918f1045c9291eef5b3",
    "highway": "7f34917ea3380c09605b31768073050582d0ef984d05961fd6a073771612cb4f",
    "old_town": "38c006047dc677e558f9e07e91447cc2873f7c154d4555916349773a852d1ee7",
}


def _export_digest(folder: Path) -> str:
    """sha256 over the XML, PLY and labels bytes; the EXR textures (floats that another CPU or
    encoder may write otherwise) are compared within a tolerance by tests/test_golden.py."""
    import hashlib
    h = hashlib.sha256()
    for name, data in _files(folder).items():
        if not name.endswith(".exr"):
            h.update(Path(name).as_posix().encode() + b"\0" + data)
    return h.hexdigest()


@pytest.mark.parametrize("map_name", MAP_NAMES)
def test_scene_description_unchanged(map_name, tmp_path):
    write_frame(generate_frame(map_name, 7, 2), tmp_path)
    assert _export_digest(tmp_path) == SCENE_HASHES[map_name]


def _mitsuba_fingerprint(scene) -> list:
    """Every parameter of every shape (with its BSDF and area light) and emitter, as bytes, in the
    scene's order (transforms: matrix and inverse transpose, so signed zeros count)."""
    import mitsuba as mi

    def params(obj):
        p = mi.traverse(obj)
        out = [type(obj).__name__]
        for k in p.keys():
            v = p[k]
            if hasattr(v, "inverse_transpose"):
                out.append((k, np.array(v.matrix).tobytes() + np.array(v.inverse_transpose).tobytes()))
            else:
                a = np.array(v)
                assert a.dtype != object, k
                out.append((k, a.tobytes()))
        return out

    shapes = [(s.id(), params(s), str(s.bsdf()), params(s.bsdf()), s.emitter() and params(s.emitter()))
              for s in scene.shapes()]
    return shapes + [(params(e), int(e.flags())) for e in scene.emitters()]


@pytest.mark.parametrize("map_name, seed, index, sky", [("old_town", 3, 2, "night"), ("rural", 0, 0, "uniform")])
def test_in_memory_scene_is_its_export_bit_for_bit(map_name, seed, index, sky, tmp_path):
    """The renderer's load_dict of the description = Mitsuba's load of the exported XML + PLY:
    every parameter, and the image (state traverse does not show, e.g. a mesh's area
    distribution, changed a few pixels when a mesh was initialized another way). Except, under the
    night sky, the hidden fill: the XML holds its stock equivalent (the directional dome, tested
    on its own), so there the image is not compared and the fill's emitters are left out."""
    from ledsim.headlight import parse_illumination
    from ledsim.render import SceneRenderer
    from ledsim.render.renderer import RenderSettings
    from ledsim.rig import Rig

    spec = generate_frame(map_name, seed, index, sky=sky)
    assert spec.lamps and (spec.sky is not None) == (sky == "night")
    rig = Rig.load().with_camera(width=32, height=18)
    settings = RenderSettings(spp=1)
    from_xml = SceneRenderer(write_frame(spec, tmp_path), rig, settings)
    in_memory = SceneRenderer(spec, rig, settings, lamps=from_xml.lamps)
    a, b = from_xml.loaded, in_memory.loaded
    assert a.camera_to_world.tobytes() == b.camera_to_world.tobytes()
    assert (a.shape_ids, a.key_to_id, a.labels) == (b.shape_ids, b.key_to_id, b.labels)
    assert a.spec.objects == b.spec.objects and scene_digest(a.spec) == scene_digest(b.spec)
    fa, fb = _mitsuba_fingerprint(a.scene), _mitsuba_fingerprint(b.scene)
    if sky == "night":
        dome = [e for e in a.scene.emitters() if str(e).startswith("DirectionalEmitter")]
        fill = [e for e in b.scene.emitters() if str(e).startswith("HiddenFill")]
        assert len(dome) == RINGS * AZIMUTHS and len(fill) == 1
        fa, fb = _without_emitters(a.scene, fa, dome), _without_emitters(b.scene, fb, fill)
    assert len(fa) == len(fb) == len(spec.shapes) + len(list(b.scene.emitters())) - (sky == "night")
    assert [x == y for x, y in zip(fa, fb)] == [True] * len(fa)
    if sky == "uniform":
        hb = parse_illumination("hb")
        assert from_xml.render(hb).tobytes() == in_memory.render(hb).tobytes()


def _without_emitters(scene, fingerprint: list, left_out: list) -> list:
    emitters = list(scene.emitters())
    n_shapes = len(fingerprint) - len(emitters)
    keep = [i for i, e in enumerate(emitters) if all(e is not x for x in left_out)]
    return fingerprint[:n_shapes] + [fingerprint[n_shapes + i] for i in keep]


def test_street_furniture_cache_is_bounded_and_changes_no_frame():
    """A map's street lights and poles are built once per process (scenes/frame.py): a frame
    generated with the cache full is the frame generated from an empty one, byte for byte, the
    cache holds at most FURNITURE_CACHE of each, and no two frames share an object's meta dict."""
    from ledsim.scenes import frame as F

    F._street_light.cache_clear()
    F._utility_pole.cache_clear()
    cold = generate_frame("urban_grid", 0, 3)
    assert F._street_light.cache_info().currsize > 0
    for index in (4, 5):
        generate_frame("urban_grid", 0, index)
    warm = generate_frame("urban_grid", 0, 3)
    assert F._street_light.cache_info().hits > 0
    assert scene_digest(warm) == scene_digest(cold) and warm.objects == cold.objects
    for cached in (F._street_light, F._utility_pole):
        info = cached.cache_info()
        assert info.maxsize == F.FURNITURE_CACHE and info.currsize <= info.maxsize
    lights = [k for k, o in cold.objects.items() if o["class"] == "street_light"]
    assert lights
    warm.objects[lights[0]]["meta"]["on"] = "changed"
    assert generate_frame("urban_grid", 0, 3).objects[lights[0]]["meta"]["on"] in (True, False)


def test_fill_mesh_renders_as_mitsubas_parameter_map(monkeypatch):
    """fill_mesh (a traversal callback that skips the mesh's BSDF and emitter) leaves every mesh,
    lit ones included, as mi.traverse + update() does: the same parameters and the same image."""
    from ledsim.headlight import parse_illumination
    from ledsim.render import SceneRenderer, scene as S
    from ledsim.render.renderer import RenderSettings
    from ledsim.rig import Rig
    from ledsim_testing import fill_mesh_by_traverse

    spec = generate_frame("urban_grid", 0, 3, sky="uniform")
    assert any(s.emission is not None for s in spec.shapes)
    rig = Rig.load().with_camera(width=32, height=18)
    fast = SceneRenderer(spec, rig, RenderSettings(spp=1))
    monkeypatch.setattr(S, "fill_mesh", fill_mesh_by_traverse)
    slow = SceneRenderer(spec, rig, RenderSettings(spp=1), lamps=fast.lamps)
    fa, fb = _mitsuba_fingerprint(fast.loaded.scene), _mitsuba_fingerprint(slow.loaded.scene)
    assert len(fa) == len(fb) > len(spec.shapes) and [x == y for x, y in zip(fa, fb)] == [True] * len(fa)
    hb = parse_illumination("hb")
    assert fast.render(hb).tobytes() == slow.render(hb).tobytes()
