"""DepthDataset's extras (normals, semantics, K) and the paired illumination, against the files'
decoded values through a hand-computed crop and resize."""
import json

import numpy as np
import pytest
import torch

from ledsim.io import read_png, write_exr, write_png

from led_depth.data import DepthDataset, index_frames, write_synthetic
from led_depth.errors import LedDepthError
from led_depth.protocol import Protocol

H, W = 48, 64
K = [[30.0, 0.0, 32.0], [0.0, 30.0, 24.0], [0.0, 0.0, 1.0]]
# crop 32 of the 48x64 frame: top round(8) = 8, left round(16) = 16; then 32 -> 16: scale 1/2
PROTOCOL = Protocol(crop=32, size=16, depth_resize="nearest")


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    root = write_synthetic(tmp_path_factory.mktemp("ds"), splits=("train",), frames=2, size=(H, W))
    yy, xx = np.mgrid[0:H, 0:W]
    for ill in ("HB", "Pattern"):
        d = root / ill / "train" / "town0"
        for k in range(2):
            write_exr(d / "normals" / f"{k}.exr", {"R": np.zeros((H, W), np.float32),
                                                   "G": np.full((H, W), -0.6, np.float32),
                                                   "B": np.full((H, W), -0.8, np.float32)})
            write_png(d / "semantic_segmentation" / f"{k}.png", ((xx + 3 * yy + k) % 21).astype(np.uint8))
            (d / "camera_params").mkdir(exist_ok=True)
            (d / "camera_params" / f"{k}.json").write_text(json.dumps({"K": K, "width": W, "height": H}))
    return root


def test_extras_follow_the_crop_and_resize(root):
    frames = index_frames(root, "Pattern", "train")
    ds = DepthDataset(frames, PROTOCOL, extra=("normals", "semantics", "K"), pair_with="HB")
    s = ds[1]
    # K: principal point moved by the crop (32 - 16, 24 - 8), then everything but the last row halved
    np.testing.assert_allclose(s["K"].numpy(), [[15, 0, 8], [0, 15, 8], [0, 0, 1]], atol=1e-6)
    # semantics: nearest-exact at scale 1/2 takes crop pixel 2i + 1 of each output pixel i
    sem = read_png(root / "Pattern/train/town0/semantic_segmentation/1.png")[8:40, 16:48]
    assert s["semantics"].dtype == torch.int64 and s["semantics"].shape == (1, 16, 16)
    np.testing.assert_array_equal(s["semantics"][0].numpy(), sem[1::2, 1::2])
    # constant normals stay constant (and unit length) through the bilinear resize
    np.testing.assert_allclose(s["normals"].numpy(), np.broadcast_to(np.array([0, -0.6, -0.8])[:, None, None],
                                                                     (3, 16, 16)), atol=1e-6)
    # the paired image is the HB folder's frame through the same transform
    hb = read_png(root / "HB/train/town0/ldr_color/1.png")
    torch.testing.assert_close(s["pair_image"], PROTOCOL.image(hb))
    assert not torch.equal(s["pair_image"], s["image"])


def test_no_extras_no_extra_keys(root):
    s = DepthDataset(index_frames(root, "HB", "train"), PROTOCOL)[0]
    assert set(s) == {"image", "depth", "valid", "lit", "index"}


@pytest.mark.parametrize("kwargs, message", [
    ({"extra": ("normal",)}, "unknown extra 'normal'"),
    ({"extra": "depth2"}, "unknown extra 'depth2'"),
    ({"pair_with": "../HB"}, "pair_with must be an illumination folder name"),
    ({"pair_with": ""}, "pair_with must be an illumination folder name"),
])
def test_bad_requests(root, kwargs, message):
    with pytest.raises(LedDepthError, match=message):
        DepthDataset(index_frames(root, "HB", "train"), PROTOCOL, **kwargs)


def test_missing_files_name_the_frame(root, tmp_path):
    bare = write_synthetic(tmp_path / "bare", splits=("train",), frames=1, size=(H, W))
    frames = index_frames(bare, "HB", "train")
    for kwargs, message in (({"extra": "normals"}, r"no normals/0.exr \(asked for by extra 'normals'\)"),
                            ({"extra": "K"}, "no usable camera_params/0.json for extra 'K'"),
                            ({"extra": "semantics"}, "no semantic_segmentation/0.png for extra 'semantics'"),
                            ({"pair_with": "Night"}, "no Night/train/town0/ldr_color/0.png to pair with")):
        with pytest.raises(LedDepthError, match=message):
            DepthDataset(frames, PROTOCOL, **kwargs)[0]
