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


# -- precision and memory layout of the training step ------------------------------------------
def test_cpu_flags_and_auto_precision(tmp_path, monkeypatch):
    from led_depth import train as T
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nflags\t\t: fpu sse2 avx2 fma\n\nprocessor\t: 1\nflags\t\t: fpu sse2 avx2 fma\n")
    assert T.cpu_flags(str(info)) == {"fpu", "sse2", "avx2", "fma"}
    assert T.cpu_flags(str(tmp_path / "missing")) == set()
    cpu = torch.device("cpu")
    monkeypatch.setattr(T, "cpu_flags", lambda: {"avx2", "fma"})   # emulated bf16: slower than fp32
    assert T.resolve_precision("auto", cpu) == "fp32"
    assert T.resolve_precision("bf16", cpu) == "bf16"               # asked for: used even where slow
    for native in ("avx512_bf16", "amx_bf16"):
        monkeypatch.setattr(T, "cpu_flags", lambda: {"avx2", native})
        assert T.resolve_precision("auto", cpu) == "bf16"
        assert T.resolve_precision("fp32", cpu) == "fp32"


@pytest.mark.parametrize("bad", [dict(precision="fp16"), dict(precision="AUTO"), dict(precision=None),
                                 dict(channels_last="yes"), dict(channels_last=1)])
def test_bad_precision_or_layout_is_one_line(bad):
    from led_depth.errors import LedDepthError
    with pytest.raises(LedDepthError, match="precision must be one of auto, fp32, bf16") as exc:
        TrainConfig(**bad).check()
    assert "\n" not in str(exc.value)


def _one_step(precision, channels_last):
    from led_depth.losses import DepthLoss
    from led_depth.models import build_model
    from led_depth.train import train_step
    torch.manual_seed(0)
    model = build_model("unet_tiny")
    if channels_last:
        model = model.to(memory_format=torch.channels_last)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    g = torch.Generator().manual_seed(1)
    img, gt = torch.rand(2, 3, 32, 32, generator=g), 1 + 60 * torch.rand(2, 1, 32, 32, generator=g)
    loss = float(train_step(model, opt, DepthLoss(), img, gt, None, precision, channels_last)["loss"].detach())
    return loss, model


def test_fast_step_keeps_fp32_weights_and_the_loss():
    """bf16 autocast and NHWC change only rounding: the loss of one step stays within bf16's
    relative precision (2^-8) of fp32's, the weights stay float32, and bf16 really ran (the
    losses are not bitwise equal)."""
    ref, ref_model = _one_step("fp32", False)
    for precision, channels_last, tol in [("fp32", True, 1e-5), ("bf16", False, 2 ** -7), ("bf16", True, 2 ** -7)]:
        loss, model = _one_step(precision, channels_last)
        assert abs(loss - ref) <= tol * abs(ref), (precision, channels_last, loss, ref)
        assert all(p.dtype == torch.float32 for p in model.parameters())
        if precision == "bf16":
            assert loss != ref
        moved = [float((p - q).detach().abs().max()) for p, q in zip(model.parameters(), ref_model.parameters())]
        assert max(moved) < 1e-2   # AdamW's first step moves each weight by about lr = 1e-3


def test_fast_path_run_records_resumes_and_loads(tiny_root, tmp_path):
    """A bf16 + channels_last run: config.json says what was used, a resume equals the
    uninterrupted run, the NHWC-saved weights load into a plain (NCHW) model that predicts the same
    in either layout."""
    import json
    fast = dict(precision="bf16", channels_last=True, batch_size=3, seed=3)
    full = train(_cfg(tiny_root, tmp_path / "full", epochs=2, **fast))
    train(_cfg(tiny_root, tmp_path / "cut", epochs=1, **fast))
    resumed = train(_cfg(tiny_root, tmp_path / "cut", epochs=2, resume=True, **fast))
    assert [h["loss"] for h in full["history"]] == [h["loss"] for h in resumed["history"]]
    a, b = load_checkpoint(full["last"]), load_checkpoint(resumed["last"])
    assert all(torch.equal(v, b["model"][k]) for k, v in a["model"].items())
    used = json.loads((tmp_path / "full" / "config.json").read_text())
    assert used["precision"] == "bf16" and used["channels_last"] is True
    auto = train(_cfg(tiny_root, tmp_path / "auto", epochs=1, precision="auto"))
    from led_depth.train import resolve_precision
    assert load_checkpoint(auto["last"])["config"]["precision"] == resolve_precision("auto", torch.device("cpu"))
    model, _ = model_from_checkpoint(full["last"])
    img = torch.rand(2, 3, 32, 48)
    with torch.no_grad():
        plain = model(img)
        model.to(memory_format=torch.channels_last)
        assert torch.allclose(model(img.contiguous(memory_format=torch.channels_last)), plain, atol=1e-4)
