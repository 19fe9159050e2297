import pytest
import torch

from led_depth.data import DepthDataset, index_frames
from led_depth.evaluate import EvalOptions, evaluate
from led_depth.metrics import depth_metrics
from led_depth.models import build_model
from led_depth.protocol import Protocol
from led_depth.sweep import sweep
from led_depth.train import TrainConfig

OPTS = EvalOptions(workers=0, n_examples=0, progress=False)


def _base(root, out):
    return TrainConfig.from_preset("tiny", root=str(root), out=str(out), epochs=1, progress=False)


def test_domain_matrix(tiny_root, tmp_path):
    res = sweep("domain", _base(tiny_root, tmp_path), tmp_path, opts=OPTS)
    assert [r[0] for r in res["rows"]] == ["(HB→HB)", "(HB→Pattern)", "(Pattern→HB)", "(Pattern→Pattern)"]
    assert set(res["runs"]["HB->Pattern"]) == {"roi", "oroi", "full"}
    assert (tmp_path / "domain" / "domain.md").read_text().startswith("| Run | RMSE ↓")
    assert (tmp_path / "domain" / "rmse_over_distance.png").is_file()


def test_mix_and_loss(tiny_root, tmp_path):
    res = sweep("mix", _base(tiny_root, tmp_path), tmp_path, values=[0.0, 0.5], opts=OPTS, table_mask="full")
    assert len(res["rows"]) == 4 and (tmp_path / "mix" / "rmse_over_hb_share.png").is_file()
    res = sweep("loss", _base(tiny_root, tmp_path), tmp_path, values=["L1", "LogL1+normal"], opts=OPTS)
    assert [r[0] for r in res["rows"]] == ["L1", "LogL1+normal"]
    assert res["rows"][0][1]["rmse"] != res["rows"][1][1]["rmse"]


def test_evaluate_pooled_vs_batch_and_regions(tiny_root):
    torch.manual_seed(0)
    model = build_model("unet_tiny")
    proto = Protocol(crop=None, size=None)
    ds = DepthDataset(index_frames(tiny_root, "Pattern", "test"), proto, with_lit=True)
    opts = EvalOptions(masks=("roi", "oroi", "full", "lit"), batch_size=3, workers=0, progress=False, n_examples=2)
    pooled = evaluate(model, ds, opts)
    batch = evaluate(model, ds, EvalOptions(**{**opts.__dict__, "reduction": "batch"}))
    m = pooled["metrics"]
    assert m["roi"]["n"] + m["oroi"]["n"] == m["full"]["n"] == 4 * 32 * 48
    assert 0 < m["lit"]["n"] < m["full"]["n"]
    # pooled == metrics over the stacked predictions
    model.eval()
    with torch.no_grad():
        imgs = torch.stack([ds[i]["image"] for i in range(len(ds))])
        gts = torch.stack([ds[i]["depth"] for i in range(len(ds))])
        ref = depth_metrics(model(imgs).clamp(1e-3, 100), gts)
    assert m["full"]["rmse"] == pytest.approx(ref["rmse"], rel=1e-6)
    assert batch["metrics"]["full"]["rmse"] != pytest.approx(ref["rmse"], rel=1e-9)  # batches of 3 + 1
    assert len(pooled["examples"]) == 2 and sum(r["n"] for r in pooled["bins"]) == m["full"]["n"]
