import csv

import pytest
import torch

from led_depth.train import TrainConfig, load_checkpoint, model_from_checkpoint, train


def _cfg(root, out, **kw):
    base = dict(root=str(root), out=str(out), size=None, epochs=4, batch_size=4, lr=1e-2,
                progress=False, workers=0)
    return TrainConfig.from_preset("tiny", **{**base, **kw})


def test_whole_chain_learns(tiny_root, tmp_path):
    """PNG/EXR files -> protocol -> U-Net -> paper loss -> AdamW: the loss falls by >= 90 %."""
    res = train(_cfg(tiny_root, tmp_path, epochs=80, cache=True))
    losses = [h["loss"] for h in res["history"]]
    assert losses[-1] <= 0.1 * losses[0], (losses[0], losses[-1])
    rmse = [h["val_rmse"] for h in res["history"]]
    assert res["best_rmse"] == min(rmse) and res["best_rmse"] < 0.5 * rmse[0]


def test_resume_equals_uninterrupted(tiny_root, tmp_path):
    full = train(_cfg(tiny_root, tmp_path / "full", batch_size=3, fraction=0.75, seed=7))
    train(_cfg(tiny_root, tmp_path / "cut", batch_size=3, fraction=0.75, seed=7, epochs=2))
    resumed = train(_cfg(tiny_root, tmp_path / "cut", batch_size=3, fraction=0.75, seed=7, resume=True))
    a, b = load_checkpoint(full["last"]), load_checkpoint(resumed["last"])
    assert a["epoch"] == b["epoch"] == 4
    for k, v in a["model"].items():
        assert torch.equal(v, b["model"][k]), k
    sa, sb = a["optimizer"]["state"], b["optimizer"]["state"]
    assert all(torch.equal(sa[i]["exp_avg_sq"], sb[i]["exp_avg_sq"]) for i in sa)
    assert [h["loss"] for h in full["history"]] == [h["loss"] for h in resumed["history"]]
    # and a different seed really gives something else (the comparison can fail)
    other = train(_cfg(tiny_root, tmp_path / "other", batch_size=3, fraction=0.75, seed=8))
    assert [h["loss"] for h in other["history"]] != [h["loss"] for h in full["history"]]


def test_best_checkpoint_and_log(tiny_root, tmp_path):
    res = train(_cfg(tiny_root, tmp_path, epochs=3))
    best = load_checkpoint(res["best"])
    rmse = [h["val_rmse"] for h in res["history"]]
    assert best["epoch"] == 1 + rmse.index(min(rmse))
    with open(tmp_path / "log.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["epoch"]) for r in rows] == [1, 2, 3]
    assert float(rows[-1]["val_rmse"]) == pytest.approx(rmse[-1])
    model, cfg = model_from_checkpoint(res["best"])
    assert cfg.model == "unet_tiny" and not model.training


def test_roi_only_training_and_sky_mask_run(tiny_root, tmp_path):
    res = train(_cfg(tiny_root, tmp_path, epochs=1, train_mask="roi", sky_mask=True, depth_resize="min"))
    assert res["history"][0]["loss"] > 0


def test_resume_refuses_another_model(tiny_root, tmp_path):
    from led_depth.errors import LedDepthError
    train(_cfg(tiny_root, tmp_path, epochs=1, size=(16, 24)))
    res = train(_cfg(tiny_root, tmp_path, epochs=2, size=(16, 24), resume=True))  # same setting: continues
    assert [h["epoch"] for h in res["history"]] == [1, 2]
    with pytest.raises(LedDepthError, match="cannot resume"):
        train(_cfg(tiny_root, tmp_path, epochs=3, size=(16, 24), resume=True, model="unet_small"))
    with pytest.raises(LedDepthError, match="size"):
        train(_cfg(tiny_root, tmp_path, epochs=3, size=(16, 16), resume=True))


def test_tensorboard_optional(tiny_root, tmp_path):
    import importlib.util
    from led_depth.errors import LedDepthError
    cfg = _cfg(tiny_root, tmp_path, epochs=1, tensorboard=True)
    if importlib.util.find_spec("tensorboard") is None:
        with pytest.raises(LedDepthError, match="tensorboard"):
            train(cfg)
    else:
        train(cfg)
        assert any((tmp_path / "tensorboard").iterdir())


def test_curve_masks_log_each_region_every_epoch(tiny_root, tmp_path):
    """log.csv gains val_<region>_rmse per epoch; the last epoch's ROI value is the last model's ROI RMSE on
    the validation frames, recomputed here by hand from its predictions."""
    from led_depth.masks import roi_mask
    from led_depth.train import make_datasets, predict

    cfg = _cfg(tiny_root, tmp_path, epochs=2, curve_masks=("full", "roi"))
    res = train(cfg)
    with open(tmp_path / "log.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["val_full_rmse"]) for r in rows] == pytest.approx([float(r["val_rmse"]) for r in rows])
    last = load_checkpoint(res["last"])
    model, _ = model_from_checkpoint(res["last"])
    _, val = make_datasets(cfg)
    err2, n = 0.0, 0
    for i in range(len(val)):
        s = val[i]
        pred = predict(model, s["image"][None], cfg.max_depth)[0, 0]
        gt = s["depth"][0]
        m = roi_mask(*gt.shape) & (gt > 0) & torch.isfinite(gt)
        err2 += float(((pred - gt)[m].double() ** 2).sum())
        n += int(m.sum())
    assert last["epoch"] == 2
    assert float(rows[-1]["val_roi_rmse"]) == pytest.approx((err2 / n) ** 0.5, rel=1e-5)


def test_curve_masks_checked():
    from led_depth.errors import LedDepthError
    for bad in ("roi", ("roi", "nope")):
        with pytest.raises(LedDepthError, match="curve masks"):
            TrainConfig(curve_masks=bad).check()


def test_snapshot_is_the_shorter_runs_best_checkpoint(tiny_root, tmp_path):
    """best_e002.pt of a 3-epoch run equals best.pt of the same run stopped after 2 epochs."""
    from led_depth.train import snapshot_path
    long = train(_cfg(tiny_root, tmp_path / "long", epochs=3, snapshot_epochs=(2,)))
    short = train(_cfg(tiny_root, tmp_path / "short", epochs=2))
    a, b = load_checkpoint(snapshot_path(tmp_path / "long", 2)), load_checkpoint(short["best"])
    assert a["epoch"] == b["epoch"] <= 2
    assert all(torch.equal(v, b["model"][k]) for k, v in a["model"].items())
    assert not snapshot_path(tmp_path / "long", 3).exists() and load_checkpoint(long["best"])["epoch"] <= 3
    with pytest.raises(Exception, match="snapshot epochs"):
        TrainConfig(snapshot_epochs=(0,)).check()
