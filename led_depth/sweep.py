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

from ledsim.io import atomic_write_text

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


@dataclasses.dataclass
class _Sweep:
    """What every run of one sweep shares: the base config, where runs and tables go, how the test
    split is evaluated, and the table rows / JSON summary the runs add to (in run order)."""
    base: TrainConfig
    out: Path
    opts: EvalOptions
    mask: str
    label: str          # the mask's name in tables and plot titles
    test_split: str
    rows: list = dataclasses.field(default_factory=list)
    runs: dict = dataclasses.field(default_factory=dict)

    def train(self, name: str, **changes) -> dict:
        return _run(self.base, self.out, name, **changes)

    def evaluate(self, run: dict, illum: str, name: str) -> dict:
        """``run``'s best checkpoint on the test split of ``illum``, next to the run's folder."""
        return evaluate_checkpoint(run["best"], self.base.root, illum, self.test_split,
                                   out=self.out / _slug(name) / f"eval_{illum}", opts=self.opts, label=name)


def _domain(sw: _Sweep, illuminations, values) -> None:
    """Train on each illumination, test on each; the in-domain pairs give the distance curves."""
    curves = {}
    for tr in illuminations:
        run = sw.train(f"train_{tr}", train_illumination=tr, val_illumination=tr)
        for te in illuminations:
            res = sw.evaluate(run, te, f"train_{tr}")
            sw.rows.append((f"({tr}→{te})", res["metrics"][sw.mask]))
            sw.runs[f"{tr}->{te}"] = res["metrics"]
            if te == tr:
                curves[tr] = res["bins"]
    plots.rmse_over_distance(curves, sw.out / "rmse_over_distance.png")


def _fraction(sw: _Sweep, illuminations, values) -> None:
    """Each illumination trained on a share of the training set, tested in its own domain."""
    fracs = tuple(values or DEFAULT_FRACTIONS)
    curves = {}
    for illum in illuminations:
        xs, ys = [], []
        for f in fracs:
            name = f"{illum}_{int(round(100 * f))}pct"
            run = sw.train(name, train_illumination=illum, val_illumination=illum, fraction=f)
            m = sw.evaluate(run, illum, name)["metrics"][sw.mask]
            sw.rows.append((f"{illum} {100 * f:g} %", m))
            sw.runs[name] = m
            xs.append(f)
            ys.append(m["rmse"])
        curves[illum] = (xs, ys)
    plots.metric_over(curves, sw.out / "rmse_over_training_size.png", "training set (%)",
                      title=f"RMSE ({sw.label}) over training-set size")


def _mix(sw: _Sweep, illuminations, values) -> None:
    """A share of HB frames (the first illumination) in training, validated on the last."""
    shares = tuple(values or DEFAULT_HB_SHARES)
    curves = {te: ([], []) for te in illuminations}
    hb, pattern = illuminations[0], illuminations[-1]
    for s in shares:
        name = f"hb_{int(round(100 * s))}pct"
        run = sw.train(name, hb_share=s, mix_from=hb, train_illumination=pattern, val_illumination=pattern)
        for te in illuminations:
            m = sw.evaluate(run, te, name)["metrics"][sw.mask]
            sw.rows.append((f"{100 * s:g} % {hb} → {te}", m))
            sw.runs[f"{name}->{te}"] = m
            curves[te][0].append(s)
            curves[te][1].append(m["rmse"])
    plots.metric_over({f"test on {k}": v for k, v in curves.items()}, sw.out / "rmse_over_hb_share.png",
                      f"share of {hb} frames in training (%)", title=f"RMSE ({sw.label}) across domains")


def _loss(sw: _Sweep, illuminations, values) -> None:
    """Each loss variant trained and tested on the base config's illumination."""
    for name in list(values or LOSS_VARIANTS):
        if name not in LOSS_VARIANTS:
            raise LedDepthError(f"unknown loss variant {name!r}; choose from {', '.join(LOSS_VARIANTS)}")
        run = sw.train(name, loss=LOSS_VARIANTS[name])
        m = sw.evaluate(run, sw.base.train_illumination, name)["metrics"][sw.mask]
        sw.rows.append((name, m))
        sw.runs[name] = m


_SWEEPS = dict(zip(KINDS, (_domain, _fraction, _mix, _loss)))


def _write_tables(sw: _Sweep, kind: str, summary: dict) -> None:
    note = f"Metrics in the {sw.label}, pooled over all test pixels." if sw.opts.reduction == "pooled" else \
        f"Metrics in the {sw.label}, mean over test batches (official)."
    tables.write_csv(sw.out / f"{kind}.csv", sw.rows, label="run")
    tables.write_markdown(sw.out / f"{kind}.md", sw.rows, label="Run", note=note)
    atomic_write_text(sw.out / f"{kind}.json", json.dumps(summary, indent=2))


def sweep(kind: str, base: TrainConfig, out, *, illuminations=("HB", "Pattern"), values=None,
          opts: EvalOptions | None = None, table_mask: str = "roi", test_split: str = "test") -> dict:
    if kind not in KINDS:
        raise LedDepthError(f"unknown sweep {kind!r}; choose from {', '.join(KINDS)}")
    opts = opts or EvalOptions()
    if table_mask not in opts.masks:   # the table's mask is always evaluated
        opts = dataclasses.replace(opts, masks=(*opts.masks, table_mask))
    out = Path(out) / kind
    out.mkdir(parents=True, exist_ok=True)
    sw = _Sweep(base, out, opts, table_mask, REGION_LABEL[table_mask], test_split)
    _SWEEPS[kind](sw, illuminations, values)
    summary = {"kind": kind, "mask": table_mask, "runs": sw.runs}
    _write_tables(sw, kind, summary)
    summary["rows"] = sw.rows
    return summary
