"""Dataset-level COCO / KITTI export (``ledsim dataset export --format coco|kitti``) and the semantic
palette / Cityscapes mapping, checked against the dataset's own files."""
import json

import numpy as np
import pytest
from PIL import Image

from ledsim_testing import SCENES
from ledsim.cli import main as cli_main
from ledsim.io import read_png
from ledsim.semantics import CITYSCAPES, CLASS_IDS, CLASSES, cityscapes_ids, palette


def _generate(root, text):
    from ledsim.dataset import generate, load_config

    cfg = root.with_suffix(".toml")
    cfg.write_text(text)
    s = generate(load_config(cfg), root, workers=1, progress=False, log=lambda m: None)
    assert s.complete, s.text()
    return root


@pytest.fixture(scope="module")
def procedural(tmp_path_factory):
    pytest.importorskip("ledsim.scenes.frame")
    return _generate(tmp_path_factory.mktemp("p") / "ds",
                     'seed = 3\nframes_per_map = 2\nwidth = 64\nheight = 36\nspp = 1\n'
                     '[[maps]]\nname = "hw"\nsplit = "val"\nmap = "highway"\n')


@pytest.fixture(scope="module")
def fixed(tmp_path_factory):
    return _generate(tmp_path_factory.mktemp("f") / "ds",
                     f'frames_per_map = 1\nwidth = 32\nheight = 18\nspp = 1\n'
                     f'[[maps]]\nname = "car"\nsplit = "train"\nscene = "{SCENES / "oncoming_car.xml"}"\n'
                     '[maps.params]\ndistance = 8\n')   # 8 m ahead: the car covers pixels at 32x18


def test_coco_file_names_exist_and_boxes_are_the_frames(procedural, tmp_path):
    out = tmp_path / "coco"
    assert cli_main(["dataset", "export", str(procedural), "--format", "coco", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["instances_val.json"]
    coco = json.loads((out / "instances_val.json").read_text())
    assert len(coco["images"]) == 2
    for im in coco["images"]:
        assert im["file_name"].startswith("HB/val/hw/ldr_color/")    # the first illumination's image
        img = read_png(procedural / im["file_name"])                  # every file_name opens
        assert img.shape == (im["height"], im["width"], 3)
    anns = coco["annotations"]
    assert anns and {a["category_id"] for a in anns} <= {c["id"] for c in coco["categories"]}
    # each box is the frame's tight box, each RLE mask's area its instance pixels
    first = next(im for im in coco["images"] if im["file_name"].endswith("/0.png"))
    tight = json.loads((procedural / "HB/val/hw/bounding_box_2d_tight/0.json").read_text())["data"]
    inst = read_png(procedural / "HB/val/hw/instance_segmentation/0.png")
    for a in (a for a in anns if a["image_id"] == first["id"]):
        t = next(t for t in tight if t["key"] == a["ledsim_key"])
        assert a["bbox"] == [t["x_min"], t["y_min"], t["x_max"] - t["x_min"] + 1, t["y_max"] - t["y_min"] + 1]
        assert sum(a["segmentation"]["counts"][1::2]) == int((inst == t["instance_id"]).sum()) == a["area"]


def test_coco_of_another_illumination_and_of_fixed_scenes(procedural, fixed, tmp_path):
    assert cli_main(["dataset", "export", str(procedural), "--format", "coco", "--illumination", "Pattern",
                     "--out", str(tmp_path / "p")]) == 0
    names = [im["file_name"] for im in json.loads((tmp_path / "p" / "instances_val.json").read_text())["images"]]
    assert all(n.startswith("Pattern/") and (procedural / n).is_file() for n in names)
    # fixed XML scenes carry the fallback boxes: COCO still has the car
    assert cli_main(["dataset", "export", str(fixed), "--format", "coco", "--out", str(tmp_path / "f")]) == 0
    coco = json.loads((tmp_path / "f" / "instances_train.json").read_text())
    assert (fixed / coco["images"][0]["file_name"]).is_file()
    assert [a["category_id"] for a in coco["annotations"]] == [CLASS_IDS["car"]]


def test_kitti_folders(procedural, tmp_path):
    out = tmp_path / "kitti"
    assert cli_main(["dataset", "export", str(procedural), "--format", "kitti", "--out", str(out)]) == 0
    for sub in ("label_2", "calib", "image_2"):
        assert sorted(p.stem for p in (out / "val" / sub).iterdir()) == ["hw_000000", "hw_000001"]
    cam = json.loads((procedural / "HB/val/hw/camera_params/1.json").read_text())
    p2 = next(line for line in (out / "val/calib/hw_000001.txt").read_text().splitlines() if line.startswith("P2:"))
    np.testing.assert_allclose(np.array(p2.split()[1:], float).reshape(3, 4)[:, :3], cam["K_opencv"], rtol=1e-6)
    np.testing.assert_array_equal(read_png(out / "val/image_2/hw_000001.png"),
                                  read_png(procedural / "HB/val/hw/ldr_color/1.png"))
    for line in (out / "val/label_2/hw_000000.txt").read_text().splitlines():
        assert len(line.split()) == 15


def test_bad_exports_are_one_line_and_write_nothing(procedural, fixed, tmp_path, capsys):
    out = tmp_path / "k"
    assert cli_main(["dataset", "export", str(fixed), "--format", "kitti", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "has no exact 3D boxes" in err and "\n" not in err and not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == []     # no staging folder left behind
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "mine.txt").write_text("keep")
    assert cli_main(["dataset", "export", str(procedural), "--format", "coco", "--out", str(busy)]) == 2
    assert "not empty" in capsys.readouterr().err and (busy / "mine.txt").read_text() == "keep"
    assert cli_main(["dataset", "export", str(procedural), "--format", "coco", "--illumination", "Night",
                     "--out", str(tmp_path / "n")]) == 2
    assert "no illumination folder 'Night'" in capsys.readouterr().err
    assert cli_main(["dataset", "export", str(procedural), "--illumination", "HB", "--out", str(tmp_path / "w")]) == 2


def test_semantic_png_is_a_cityscapes_palette_of_class_ids(procedural):
    path = procedural / "HB/val/hw/semantic_segmentation/0.png"
    with Image.open(path) as im:
        assert im.mode == "P"
        colours = np.asarray(im.convert("RGB"))
        ids = np.asarray(im)
    np.testing.assert_array_equal(read_png(path), ids)                      # the values are the class ids
    np.testing.assert_array_equal(colours, np.array(palette(), np.uint8)[ids])
    assert dict(CLASSES)["car"] == (0, 0, 142) and dict(CLASSES)["road"] == (128, 64, 128)   # Cityscapes'


def test_cityscapes_mapping():
    ids = np.array([[CLASS_IDS["road"], CLASS_IDS["lane_marking"], CLASS_IDS["car"]],
                    [CLASS_IDS["unlabeled"], CLASS_IDS["bicycle"], CLASS_IDS["street_light"]]], np.uint8)
    np.testing.assert_array_equal(cityscapes_ids(ids), [[7, 7, 26], [0, 33, 17]])
    np.testing.assert_array_equal(cityscapes_ids(ids, train_ids=True), [[0, 0, 13], [255, 18, 5]])
    assert set(CITYSCAPES) == {name for name, _ in CLASSES}
    from ledsim.errors import LedsimError

    with pytest.raises(LedsimError, match="class id 40 is not a ledsim class"):
        cityscapes_ids(np.array([40], np.uint8))
