"""Experiment sweeps of the paper, each a set of training runs plus evaluations:

- ``domain``: train on each illumination, test on each (the cross-domain table) and the
  performance-over-distance curve of the in-domain models (Fig. 6a);
- ``fraction``: data efficiency, training on 10/20/50/100 % of the training set (Fig. 6b);
- ``mix``: a fixed-size training set with a share of HB frames, tested on both domains (Fig. 6c);
- ``loss``: the supplementary loss ablation.

Runs live in ``OUT/<kind>/<run>/`` and are resumed, so an interrupted sweep picks up where it
stopped and a finished run is not trained again.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from . import plots, tables
from .errors import LedDepthError
from .evaluate import REGION_LABEL, EvalOptions, evaluate_checkpoint
from .train import TrainConfig, train

KINDS = ("domain", "fraction", "mix", "loss")
DEFAULT_FRACTIONS = (0.1, 0.2, 0.5, 1.0)
DEFAULT_HB_SHARES = (0.0, 0.1, 0.25, 0.5, 1.0)
# supplementary Table: L_depth, L_grad, L_normal
LOSS_VARIANTS = {
    "L1": {"depth": "l1", "grad": None, "normal": False},
    "LogL1": {"depth": "log_l1", "grad": None, "normal": False},
    "LogL1+gradL1": {"depth": "log_l1", "grad": "l1", "normal": False},
    "LogL1+gradLogL1": {"depth": "log_l1", "grad": "log_l1", "normal": False},
    "LogL1+normal": {"depth": "log_l1", "grad": None, "normal": True},
    "LogL1+gradLogL1+normal": {"depth": "log_l1", "grad": "log_l1", "normal": True},
    "LogL1+gradL1+normal (paper)": {"depth": "log_l1", "grad": "l1", "normal": True},
}


def _run(base: TrainConfig, out: Path, name: str, **changes) -> dict:
    cfg = dataclasses.replace(base, out=str(out / _slug(name)), resume=True, **changes)
    return train(cfg)


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name).strip("_")


def sweep(kind: str, base: TrainConfig, out, *, illuminations=("HB", "Pattern"), values=None,
          opts: EvalOptions | None = None, table_mask: str = "roi", test_split: str = "test") -> dict:
    if kind not in KINDS:
        raise LedDepthError(f"unknown sweep {kind!r}; choose from {', '.join(KINDS)}")
    opts = opts or EvalOptions()
    if table_mask not in opts.masks:
        opts = dataclasses.replace(opts, masks=(*opts.masks, table_mask))
    out = Path(out) / kind
    out.mkdir(parents=True, exist_ok=True)
    lab = REGION_LABEL[table_mask]

    def ev(run: dict, illum: str, name: str) -> dict:
        return evaluate_checkpoint(run["best"], base.root, illum, test_split, out=out / _slug(name) / f"eval_{illum}",
                                   opts=opts, label=name)

    rows, summary = [], {"kind": kind, "mask": table_mask, "runs": {}}
    if kind == "domain":
        curves = {}
        for tr in illuminations:
            run = _run(base, out, f"train_{tr}", train_illumination=tr, val_illumination=tr)
            for te in illuminations:
                res = ev(run, te, f"train_{tr}")
                rows.append((f"({tr}→{te})", res["metrics"][table_mask]))
                summary["runs"][f"{tr}->{te}"] = res["metrics"]
                if te == tr:
                    curves[tr] = res["bins"]
        plots.rmse_over_distance(curves, out / "rmse_over_distance.png")
    elif kind == "fraction":
        fracs = tuple(values or DEFAULT_FRACTIONS)
        curves = {}
        for illum in illuminations:
            xs, ys = [], []
            for f in fracs:
                name = f"{illum}_{int(round(100 * f))}pct"
                run = _run(base, out, name, train_illumination=illum, val_illumination=illum, fraction=f)
                m = ev(run, illum, name)["metrics"][table_mask]
                rows.append((f"{illum} {100 * f:g} %", m))
                summary["runs"][name] = m
                xs.append(f)
                ys.append(m["rmse"])
            curves[illum] = (xs, ys)
        plots.metric_over(curves, out / "rmse_over_training_size.png", "training set (%)",
                          title=f"RMSE ({lab}) over training-set size")
    elif kind == "mix":
        shares = tuple(values or DEFAULT_HB_SHARES)
        curves = {te: ([], []) for te in illuminations}
        hb, pattern = illuminations[0], illuminations[-1]
        for s in shares:
            name = f"hb_{int(round(100 * s))}pct"
            run = _run(base, out, name, hb_share=s, val_illumination=pattern)
            for te in illuminations:
                m = ev(run, te, name)["metrics"][table_mask]
                rows.append((f"{100 * s:g} % {hb} → {te}", m))
                summary["runs"][f"{name}->{te}"] = m
                curves[te][0].append(s)
                curves[te][1].append(m["rmse"])
        plots.metric_over({f"test on {k}": v for k, v in curves.items()}, out / "rmse_over_hb_share.png",
                          f"share of {hb} frames in training (%)", title=f"RMSE ({lab}) across domains")
    elif kind == "loss":
        names = list(values or LOSS_VARIANTS)
        for name in names:
            if name not in LOSS_VARIANTS:
                raise LedDepthError(f"unknown loss variant {name!r}; choose from {', '.join(LOSS_VARIANTS)}")
            run = _run(base, out, name, loss=LOSS_VARIANTS[name])
            m = ev(run, base.train_illumination, name)["metrics"][table_mask]
            rows.append((name, m))
            summary["runs"][name] = m
    note = f"Metrics in the {lab}, pooled over all test pixels." if opts.reduction == "pooled" else \
        f"Metrics in the {lab}, mean over test batches (official)."
    tables.write_csv(out / f"{kind}.csv", rows, label="run")
    tables.write_markdown(out / f"{kind}.md", rows, label="Run", note=note)
    (out / f"{kind}.json").write_text(json.dumps(summary, indent=2))
    summary["rows"] = rows
    return summary
