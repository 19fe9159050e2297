import shutil

import numpy as np
import pytest
import torch

from ledsim.io import write_exr, write_png
from led_depth.data import DepthDataset, even_mix, index_frames, mixed_frames, split_frames, subset, write_synthetic
from led_depth.errors import LedDepthError
from led_depth.masks import region_mask, roi_box, roi_mask
from led_depth.protocol import Protocol


def test_index_and_sample(tiny_root):
    frames = index_frames(tiny_root, "Pattern", "train")
    assert [f.stem for f in frames] == ["0", "1", "2", "3"]
    ds = DepthDataset(frames, Protocol(crop=None, size=None), with_lit=True)
    s = ds[1]
    assert s["image"].shape == (3, 32, 48) and s["image"].dtype == torch.float32
    assert 0.0 <= float(s["image"].min()) and float(s["image"].max()) <= 1.0
    assert s["depth"].shape == (1, 32, 48) and float(s["depth"].max()) == 100.0  # sky -> 100 m
    assert s["lit"].any() and not s["lit"].all()


def _frame(d, stem, value, h=8, w=8, image=True, depth=True):
    if image:
        write_png(d / "ldr_color" / f"{stem}.png", np.full((h, w, 3), value, np.uint8))
    if depth:
        write_exr(d / "distance_to_image_plane" / f"{stem}.exr", np.full((h, w), float(value), np.float32))


def test_pairs_by_stem_not_position(tmp_path):
    d = tmp_path / "HB" / "test" / "m"
    for stem in ("2", "10", "1"):
        _frame(d, stem, int(stem) * 10)
    frames = index_frames(tmp_path, "HB", "test")
    assert [f.stem for f in frames] == ["1", "2", "10"]          # natural order
    ds = DepthDataset(frames, Protocol(crop=None, size=None))
    for i, f in enumerate(frames):
        s = ds[i]
        assert float(s["depth"].mean()) == pytest.approx(float(f.stem) * 10)
        assert float(s["image"].mean()) * 255 == pytest.approx(float(f.stem) * 10, abs=1e-3)


@pytest.mark.parametrize("missing", ["depth", "image"])
def test_mismatch_is_refused_naming_the_frame(tmp_path, missing):
    d = tmp_path / "Pattern" / "train" / "town3"
    for stem in ("0", "1", "3"):
        _frame(d, stem, 5)
    _frame(d, "2", 5, image=missing != "image", depth=missing != "depth")
    with pytest.raises(LedDepthError) as e:
        index_frames(tmp_path, "Pattern", "train")
    msg = str(e.value)
    assert "frame 2" in msg and "town3" in msg and "\n" not in msg
    assert ("distance_to_image_plane/2.exr" if missing == "depth" else "ldr_color/2.png") in msg


def test_missing_root_split_and_empty(tmp_path):
    with pytest.raises(LedDepthError, match="not found"):
        index_frames(tmp_path / "nope", "HB", "train")
    (tmp_path / "HB" / "train").mkdir(parents=True)
    with pytest.raises(LedDepthError, match="Pattern/train"):
        index_frames(tmp_path, "Pattern", "train")
    with pytest.raises(LedDepthError, match="no frames"):
        index_frames(tmp_path, "HB", "train")


def test_paper_protocol_geometry():
    p = Protocol()
    assert p.crop_box(1080, 1920) == (220, 640, 640, 640)
    assert p.out_size(1080, 1920) == (320, 320)
    # the ROI mask[165:210, 20:270] at 320 x 320 is full-frame x 680-1180, y 550-640
    full = np.zeros((1080, 1920), np.float32)
    full[550:640, 680:1180] = 1
    assert torch.equal(p.binary(full)[0], roi_mask(320, 320))
    assert roi_box(320, 320) == (165, 210, 20, 270)
    assert roi_box(640, 640) == (330, 420, 40, 540)


def test_depth_cap_resize_modes_and_sky_mask():
    depth = np.full((8, 8), np.inf, np.float32)
    depth[:, 4:] = 10.0
    depth[:, 3] = 300.0  # beyond the cap
    bil = Protocol(crop=None, size=4).depth(depth)[0][0]
    nn_ = Protocol(crop=None, size=4, depth_resize="nearest").depth(depth)[0][0]
    mn, valid = Protocol(crop=None, size=4, depth_resize="min", sky_mask=True).depth(depth)
    assert float(bil.max()) <= 100.0 and 10.0 < float(bil[0, 2]) < 100.0   # bilinear blends the edge
    assert set(nn_.unique().tolist()) <= {10.0, 100.0}                      # nearest keeps real depths
    assert mn[0, :, 2].tolist() == [10.0] * 4 and mn[0, :, 0].tolist() == [100.0] * 4
    assert valid[0, :, 0].tolist() == [False] * 4 and valid[0, :, 2].all()  # sky columns invalid, depth columns valid
    _, v_bil = Protocol(crop=None, size=4, sky_mask=True).depth(depth)
    assert not v_bil[0, :, 1].any()  # bilinear pixel touching sky is not valid


def test_protocol_rejects_bad_options():
    with pytest.raises(LedDepthError):
        Protocol(depth_resize="bicubic")
    with pytest.raises(LedDepthError):
        Protocol(crop=700).crop_box(480, 640)


def test_masks():
    shape = (2, 1, 320, 320)
    roi, oroi, full = (region_mask(k, shape) for k in ("roi", "oroi", "full"))
    assert int(roi[0, 0].sum()) == 45 * 250 and torch.equal(roi, ~oroi) and full.all()
    lit = torch.zeros(shape, dtype=torch.bool)
    lit[..., 5, 5] = True
    assert int(region_mask("lit", shape, lit=lit).sum()) == 2
    with pytest.raises(LedDepthError, match="headlight_uv"):
        region_mask("lit", shape)
    with pytest.raises(LedDepthError):
        region_mask("sky", shape)
    # the ROI split by the module's light: rows 165-209 x columns 20-269; light the ROI's left half
    lit = torch.zeros(shape, dtype=torch.bool)
    lit[..., 165:210, 20:145] = True
    lit[..., 0:10, 0:10] = True               # lit but outside the ROI: in neither part
    roi_lit, roi_unlit = (region_mask(k, shape, lit=lit) for k in ("roi_lit", "roi_unlit"))
    assert int(roi_lit[0, 0].sum()) == 45 * 125 and int(roi_unlit[0, 0].sum()) == 45 * 125
    assert torch.equal(roi_lit | roi_unlit, roi) and not (roi_lit & roi_unlit).any()
    with pytest.raises(LedDepthError, match="headlight_uv"):
        region_mask("roi_unlit", shape)


def test_lit_needs_headlight_uv(tmp_path):
    root = write_synthetic(tmp_path, illuminations=("Pattern",), splits=("test",), frames=2, size=(16, 16), uv=False)
    with pytest.raises(LedDepthError, match="headlight_uv"):
        index_frames(root, "Pattern", "test", require_uv=True)


def test_subset_and_mixed_domain(tmp_path):
    root = write_synthetic(tmp_path, splits=("train",), frames=10, size=(16, 16), uv=False)
    frames = index_frames(root, "HB", "train")
    half = subset(frames, 0.5, seed=3)
    assert len(half) == 5 and subset(frames, 0.5, seed=3) == half and len(subset(frames, 0.01)) == 1
    with pytest.raises(LedDepthError):
        subset(frames, 0.0)
    mix = mixed_frames(root, "train", hb_share=0.3, seed=1)
    assert len(mix) == 10 and len({f.key for f in mix}) == 10            # each scene once
    assert sum(f.illumination == "HB" for f in mix) == 3
    assert all(f.illumination == "Pattern" for f in mixed_frames(root, "train", hb_share=0.0))
    assert all(f.illumination == "HB" for f in mixed_frames(root, "train", hb_share=1.0))


def test_even_mix_of_patterns(tmp_path):
    """The pattern study's mixed set: each scene once, the illuminations in equal shares (+-1)."""
    root = write_synthetic(tmp_path, illuminations=("HB", "Pattern"), splits=("train",), frames=11, size=(16, 16), uv=False)
    mix = split_frames(root, "HB,Pattern", "train", seed=2)
    assert len(mix) == 11 and len({f.key for f in mix}) == 11
    assert sorted(sum(f.illumination == i for f in mix) for i in ("HB", "Pattern")) == [5, 6]
    assert mix == even_mix(root, ["HB", "Pattern"], "train", seed=2) != even_mix(root, ["HB", "Pattern"], "train", seed=3)
    assert split_frames(root, "HB", "train") == index_frames(root, "HB", "train")
    with pytest.raises(LedDepthError, match="no folder"):
        split_frames(root, "HB,Nope", "train")


def test_fraction_subsets_are_nested(tmp_path):
    root = write_synthetic(tmp_path, illuminations=("HB",), splits=("train",), frames=20, size=(16, 16), uv=False)
    frames = index_frames(root, "HB", "train")
    sets = [set(subset(frames, f, seed=5)) for f in (0.1, 0.2, 0.5, 1.0)]
    assert [len(s) for s in sets] == [2, 4, 10, 20]
    assert sets[0] <= sets[1] <= sets[2] <= sets[3]


def test_mixed_training_set_takes_the_configured_folders(tmp_path):
    """A mixed run draws from ``mix_from`` and ``train_illumination``, whatever the folders are called
    (it used to read "HB" and "Pattern" regardless)."""
    import dataclasses

    from led_depth.train import TrainConfig, make_datasets, protocol_changes

    root = write_synthetic(tmp_path, illuminations=("Beam", "Checker"), splits=("train", "val"), frames=10,
                           size=(16, 16), uv=False)
    cfg = TrainConfig(root=str(root), train_illumination="Checker", mix_from="Beam", hb_share=0.3, seed=1,
                      crop=None, size=None, cache=False)
    train_ds, _ = make_datasets(cfg)
    folders = [f.illumination for f in train_ds.frames]
    assert len(folders) == 10 and folders.count("Beam") == 3 and folders.count("Checker") == 7
    # a checkpoint written before mix_from existed resumes: an absent field means its default
    saved = {k: v for k, v in dataclasses.asdict(TrainConfig(root=str(root))).items() if k != "mix_from"}
    assert protocol_changes(saved, TrainConfig(root=str(root))) == ""
    assert "mix_from" in protocol_changes(saved, TrainConfig(root=str(root), mix_from="Beam"))
