"""The road-users evaluation masks (``road_users``, ``roi_road_users``) on a hand-built frame whose
semantic segmentation has known pixels of road users and of other classes."""
import math

import numpy as np
import pytest
import torch

from ledsim.io import write_exr, write_png
from ledsim.semantics import CLASS_IDS

from led_depth.data import DepthDataset, index_frames
from led_depth.errors import LedDepthError
from led_depth.evaluate import EvalOptions, evaluate
from led_depth.masks import region_mask, road_user_pixels
from led_depth.protocol import Protocol
from led_depth.train import TrainConfig

H, W = 8, 12
BOX = (2, 6, 0, 6)   # ROI rows 2-5, columns 0-5


def _scene():
    """Class ids: road everywhere, a car (rows 3-4, cols 4-7), a person (rows 5-6, col 10), a pole
    (col 1, a 'thing' but no road user). GT depth 10 m on road users, 20 m elsewhere."""
    sem = np.full((H, W), CLASS_IDS["road"], np.uint8)
    sem[3:5, 4:8] = CLASS_IDS["car"]
    sem[5:7, 10] = CLASS_IDS["person"]
    sem[:, 1] = CLASS_IDS["pole"]
    users = np.zeros((H, W), bool)
    users[3:5, 4:8] = True
    users[5:7, 10] = True
    depth = np.where(users, 10.0, 20.0).astype(np.float32)
    return sem, users, depth


def _write_frame(root, sem=None):
    _, _, depth = _scene()
    d = root / "Pattern" / "test" / "m"
    write_png(d / "ldr_color" / "0.png", np.full((H, W, 3), 80, np.uint8))
    write_exr(d / "distance_to_image_plane" / "0.exr", {"Y": depth})
    if sem is not None:
        write_png(d / "semantic_segmentation" / "0.png", sem)
    return root


class _Constant(torch.nn.Module):
    """Predicts 12 m everywhere."""

    def forward(self, x):
        return torch.full((x.shape[0], 1, *x.shape[-2:]), 12.0)


def test_road_user_pixels_are_the_road_user_classes():
    sem, users, _ = _scene()
    assert np.array_equal(road_user_pixels(sem), users)
    every = np.array([[CLASS_IDS[c] for c in ("car", "truck", "bus", "motorcycle", "bicycle", "person", "rider")]])
    assert road_user_pixels(every).all()
    others = np.array([[CLASS_IDS[c] for c in ("road", "pole", "traffic_sign", "street_light", "sky", "unlabeled")]])
    assert not road_user_pixels(others).any()


def test_loader_reads_the_mask_only_when_asked(tmp_path):
    sem, users, _ = _scene()
    root = _write_frame(tmp_path, sem)
    frames = index_frames(root, "Pattern", "test", require_semantic=True)
    proto = Protocol(crop=None, size=None)
    sample = DepthDataset(frames, proto, with_road_users=True)[0]
    assert sample["road_users"].shape == (1, H, W)
    assert torch.equal(sample["road_users"][0], torch.from_numpy(users))
    assert "road_users" not in DepthDataset(frames, proto)[0]
    shape = (1, 1, H, W)
    roi_users = region_mask("roi_road_users", shape, road_users=sample["road_users"][None], box=BOX)[0, 0]
    expect = users.copy()
    expect[:2], expect[6:], expect[:, 6:] = False, False, False
    assert torch.equal(roi_users, torch.from_numpy(expect)) and int(roi_users.sum()) == 4   # car rows 3-4, cols 4-5


def test_missing_segmentation_is_one_line(tmp_path):
    root = _write_frame(tmp_path)                    # no semantic_segmentation folder
    assert len(index_frames(root, "Pattern", "test")) == 1   # not needed, not read
    with pytest.raises(LedDepthError, match=r"no semantic_segmentation/0.png \(needed by the 'road_users' mask\)"):
        index_frames(root, "Pattern", "test", require_semantic=True)
    with pytest.raises(LedDepthError, match="needs semantic_segmentation"):
        region_mask("road_users", (1, 1, H, W))


def test_metrics_on_road_users_by_hand(tmp_path):
    """A 12 m constant prediction: 2 m error on the road users (10 m), 8 m on the rest (20 m)."""
    sem, users, _ = _scene()
    root = _write_frame(tmp_path, sem)
    ds = DepthDataset(index_frames(root, "Pattern", "test"), Protocol(crop=None, size=None), with_road_users=True)
    opts = EvalOptions(masks=("full", "road_users", "roi_road_users"), roi_box=BOX, workers=0, n_examples=0,
                       progress=False, device="cpu", bin_edges=(0, 50))
    m = evaluate(_Constant(), ds, opts, max_depth=50.0)["metrics"]
    n_users = int(users.sum())
    assert m["road_users"]["n"] == n_users == 10 and m["roi_road_users"]["n"] == 4
    assert m["road_users"]["rmse"] == pytest.approx(2.0) and m["roi_road_users"]["rmse"] == pytest.approx(2.0)
    assert m["road_users"]["abs_rel"] == pytest.approx(0.2)
    assert m["full"]["rmse"] == pytest.approx(math.sqrt((n_users * 4 + (H * W - n_users) * 64) / (H * W)))


def test_binary_mask_follows_a_resize():
    """A 4x4 -> 2x2 resize sets an output pixel where most of its 2x2 source block is set."""
    m = np.zeros((4, 4), bool)
    m[0:2, 0:2] = [[1, 1], [1, 0]]     # 3 of 4: set
    m[2:4, 2:4] = [[1, 0], [0, 0]]     # 1 of 4: not set
    out = Protocol(crop=None, size=2).binary(m)
    assert out.tolist() == [[[True, False], [False, False]]]


def test_road_users_are_no_training_region():
    with pytest.raises(LedDepthError, match="train mask must be one of"):
        TrainConfig(train_mask="road_users").check()


def test_no_road_users_gives_no_value(tmp_path):
    sem = np.full((H, W), CLASS_IDS["road"], np.uint8)
    root = _write_frame(tmp_path, sem)
    ds = DepthDataset(index_frames(root, "Pattern", "test"), Protocol(crop=None, size=None), with_road_users=True)
    opts = EvalOptions(masks=("full", "road_users"), workers=0, n_examples=0, progress=False, device="cpu",
                       bin_edges=(0, 50))
    m = evaluate(_Constant(), ds, opts, max_depth=50.0)["metrics"]
    assert m["road_users"]["n"] == 0 and math.isnan(m["road_users"]["rmse"]) and m["full"]["n"] == H * W
