"""A generated frame through ``ledsim render`` (tiny resolution) and ``ledsim scene annotate``."""
from __future__ import annotations

import argparse
import json
import os

import numpy as np
import pytest

os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")

from ledsim.io import read_exr, read_png  # noqa: E402
from ledsim.scenes.annotations import camera_from_pose, compute_annotations  # noqa: E402
from ledsim.scenes.export import write_frame  # noqa: E402
from ledsim.scenes.frame import generate_frame  # noqa: E402
from ledsim.semantics import CLASS_IDS, SKY, instance_numbers, load_sidecar, resolve_labels  # noqa: E402

render_cli = pytest.importorskip("ledsim.render.cli")


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    from ledsim.cli import main
    tmp = tmp_path_factory.mktemp("scene_render")
    for index in range(30):
        frame = generate_frame("urban_grid", 5, index)
        if frame.ambient_lux > 1 and sum(o["class"] == "car" for o in frame.objects.values()) >= 2:
            break
    xml = write_frame(frame, tmp / "scene")
    out = tmp / "render"
    rc = main(["render", str(xml), "--pattern", "checker0.5", "--pattern", "hb", "--width", "96", "--height", "54",
               "--spp", "2", "--no-preview", "--quiet", "--out", str(out)])
    assert rc == 0
    return frame, xml, out


def test_render_outputs_and_camera_convention(rendered):
    frame, xml, out = rendered
    for ill in ("checker0.5", "hb"):
        hdr = read_exr(out / ill / "hdr_color.exr")
        rgb = np.stack([hdr["R"], hdr["G"], hdr["B"]], -1)
        assert rgb.shape == (54, 96, 3) and np.isfinite(rgb).all() and rgb.mean() > 0
    cam = json.loads((out / "camera_params.json").read_text())
    mine = camera_from_pose(frame.camera_to_world, 96, 54, 120.0)
    np.testing.assert_allclose(np.asarray(cam["world_to_camera"]), np.asarray(mine["world_to_camera"]), atol=1e-6)
    np.testing.assert_allclose(np.asarray(cam["K"]), np.asarray(mine["K"]), rtol=1e-6)


def test_pattern_and_high_beam_differ_only_by_the_ego_lamps(rendered):
    frame, xml, out = rendered
    sem = read_png(out / "semantic_segmentation.png")
    a = read_exr(out / "checker0.5" / "hdr_color.exr")["G"]
    b = read_exr(out / "hb" / "hdr_color.exr")["G"]
    from scipy.ndimage import binary_erosion
    sky = binary_erosion(sem == SKY, np.ones((3, 3), bool))   # pixels whose samples all see the sky
    assert sky.sum() > 50
    np.testing.assert_allclose(a[sky], b[sky], rtol=1e-5)   # the sky sees no ego lamp
    assert not np.allclose(a, b)                             # the lit road does


def test_annotations_from_renderer_ground_truth(rendered, tmp_path):
    frame, xml, out = rendered
    inst = read_png(out / "instance_segmentation.png")
    sem = read_png(out / "semantic_segmentation.png")
    cam = json.loads((out / "camera_params.json").read_text())
    labels = json.loads(xml.with_name("scene.labels.json").read_text())
    numbers = instance_numbers(resolve_labels(list(labels["shapes"]), load_sidecar(xml)))
    keys = {v: k for k, v in numbers.items()}
    assert inst.dtype == np.uint16 and set(np.unique(inst)) - {0} <= set(keys)
    shape_class = {e["instance"]: e["class"] for e in labels["shapes"].values()}
    for iid in np.unique(inst):
        if iid:
            assert np.all(sem[inst == iid] == CLASS_IDS[shape_class[keys[int(iid)]]])
    ann = compute_annotations(inst, sem, keys, labels["objects"], cam)
    assert ann["bounding_box_2d_tight"]["data"]
    for t in ann["bounding_box_2d_tight"]["data"]:
        ys, xs = np.nonzero(inst == t["instance_id"])
        assert (t["x_min"], t["y_min"], t["x_max"], t["y_max"]) == (xs.min(), ys.min(), xs.max(), ys.max())
    # the CLI wrapper writes the same plus COCO and KITTI
    from ledsim.scenes import cli
    parser = argparse.ArgumentParser()
    cli.register(parser.add_subparsers())
    args = parser.parse_args(["scene", "annotate", str(out), "--labels", str(xml.with_name("scene.labels.json")),
                              "--out", str(tmp_path)])
    assert args.func(args) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["bounding_box_2d_loose.json", "bounding_box_2d_tight.json", "bounding_box_3d.json",
                     "coco.json", "kitti.txt", "occlusion.json"]
    assert json.loads((tmp_path / "bounding_box_2d_tight.json").read_text()) == json.loads(json.dumps(ann["bounding_box_2d_tight"]))
    coco = json.loads((tmp_path / "coco.json").read_text())
    assert [(out / im["file_name"]).is_file() for im in coco["images"]] == [True]   # relative to the render
