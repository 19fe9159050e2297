"""The nine depth metrics of the paper's tables, as AdaBins computes them.

With e = ln(pred) - ln(gt) over the valid pixels:
  d_k      = mean(max(gt/pred, pred/gt) < 1.25**k)           k = 1, 2, 3
  abs_rel  = mean(|gt - pred| / gt)        sq_rel = mean((gt - pred)**2 / gt)
  rmse     = sqrt(mean((gt - pred)**2))    rmse_log = sqrt(mean(e**2))
  log10    = mean(|log10 gt - log10 pred|) silog = 100 * sqrt(mean(e**2) - mean(e)**2)

:func:`depth_metrics` pools every pixel it is given. :class:`MetricAccumulator` keeps the sums
behind these means, so metrics pooled over a whole test set (and per distance bin) are exact
whatever the batch size; ``reduction="batch"`` reproduces the official script (the mean of
per-batch values) instead.
"""
from __future__ import annotations

import math

import numpy as np
import torch

KEYS = ("rmse", "abs_rel", "log10", "rmse_log", "silog", "sq_rel", "d1", "d2", "d3")
LABELS = {"rmse": "RMSE", "abs_rel": "Abs Rel", "log10": "Log10", "rmse_log": "RMSE Log",
          "silog": "SILog", "sq_rel": "Sq Rel", "d1": "δ1", "d2": "δ2", "d3": "δ3"}
UNITS = {"rmse": "m", "sq_rel": "m"}   # the others are ratios or logs: no unit
LOWER_IS_BETTER = {k: not k.startswith("d") for k in KEYS}
# sufficient statistics, in this order
_STATS = ("n", "se", "abs_rel", "sq_rel", "log10", "e", "e2", "t1", "t2", "t3")


def _t(x) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x.detach().to(torch.float64)
    return torch.as_tensor(np.asarray(x), dtype=torch.float64)


def valid_pixels(pred, gt, mask=None):
    """Flattened float64 (pred, gt) where gt is finite and > 0 (and mask is set)."""
    pred, gt = _t(pred), _t(gt)
    if pred.shape != gt.shape:
        if pred.numel() == gt.numel():
            pred = pred.reshape(gt.shape)
        else:
            raise ValueError(f"pred {tuple(pred.shape)} and gt {tuple(gt.shape)} differ in shape")
    ok = torch.isfinite(gt) & (gt > 0)
    if mask is not None:
        m = torch.as_tensor(np.asarray(mask)) if not isinstance(mask, torch.Tensor) else mask
        ok &= m.to(torch.bool).expand(gt.shape)
    return pred[ok], gt[ok]


def _stats(pred: torch.Tensor, gt: torch.Tensor, index: torch.Tensor | None = None, n_bins: int = 1):
    """(n_bins, len(_STATS)) float64 sums; ``index`` puts each pixel in a bin."""
    e = torch.log(pred) - torch.log(gt)
    ratio = torch.maximum(gt / pred, pred / gt)
    cols = [torch.ones_like(gt), (gt - pred) ** 2, (gt - pred).abs() / gt, (gt - pred) ** 2 / gt,
            (torch.log10(gt) - torch.log10(pred)).abs(), e, e * e,
            (ratio < 1.25).double(), (ratio < 1.25 ** 2).double(), (ratio < 1.25 ** 3).double()]
    x = torch.stack(cols, 1)
    if index is None:
        return x.sum(0, keepdim=True)
    out = torch.zeros(n_bins, len(_STATS), dtype=torch.float64)
    return out.index_add_(0, index, x)


def _finish(s: torch.Tensor) -> dict:
    s = s.tolist()
    n = s[0]
    if n == 0:
        return {k: float("nan") for k in KEYS} | {"n": 0}
    m = {name: v / n for name, v in zip(_STATS, s)}
    var = max(m["e2"] - m["e"] ** 2, 0.0)
    return {"rmse": math.sqrt(m["se"]), "abs_rel": m["abs_rel"], "log10": m["log10"],
            "rmse_log": math.sqrt(m["e2"]), "silog": 100.0 * math.sqrt(var), "sq_rel": m["sq_rel"],
            "d1": m["t1"], "d2": m["t2"], "d3": m["t3"], "n": int(n)}


def depth_metrics(pred, gt, mask=None) -> dict:
    """The nine metrics pooled over every valid pixel (gt finite and > 0, inside ``mask``).

    ``pred``, ``gt`` and ``mask`` may be numpy arrays or torch tensors of the same shape (mask
    broadcastable). Returns ``{rmse, abs_rel, log10, rmse_log, silog, sq_rel, d1, d2, d3, n}``.
    """
    p, g = valid_pixels(pred, gt, mask)
    return _finish(_stats(p, g)[0])


class MetricAccumulator:
    """Accumulates metrics over batches, overall and per GT-distance bin.

    ``reduction="pooled"`` (default): every pixel of the test set counts once.
    ``reduction="batch"``: the official script's mean of per-batch metrics.
    ``bin_edges``: e.g. 0, 10, ..., 100 -> metrics per [edge_i, edge_i+1) of GT depth (last bin
    closed, so the 100 m placeholder lands in the last one).
    """

    def __init__(self, reduction: str = "pooled", bin_edges=None):
        if reduction not in ("pooled", "batch"):
            raise ValueError(f"reduction must be 'pooled' or 'batch', not {reduction!r}")
        self.reduction = reduction
        self.edges = None if bin_edges is None else torch.as_tensor(list(bin_edges), dtype=torch.float64)
        nb = 0 if self.edges is None else len(self.edges) - 1
        self.sums = torch.zeros(len(_STATS), dtype=torch.float64)
        self.bin_sums = torch.zeros(nb, len(_STATS), dtype=torch.float64)
        self.batch_values: list[dict] = []

    def update(self, pred, gt, mask=None) -> None:
        p, g = valid_pixels(pred, gt, mask)
        s = _stats(p, g)[0]
        self.sums += s
        if self.reduction == "batch" and s[0] > 0:
            self.batch_values.append(_finish(s))
        if self.edges is not None:
            idx = torch.bucketize(g, self.edges, right=True) - 1
            idx[g == self.edges[-1]] = len(self.edges) - 2
            keep = (idx >= 0) & (idx < len(self.edges) - 1)
            self.bin_sums += _stats(p[keep], g[keep], idx[keep], len(self.edges) - 1)

    def compute(self) -> dict:
        if self.reduction == "pooled" or not self.batch_values:
            return _finish(self.sums)
        out = {k: float(np.mean([b[k] for b in self.batch_values])) for k in KEYS}
        out["n"] = int(self.sums[0])
        return out

    def compute_bins(self) -> list[dict]:
        """Pooled metrics per distance bin, each with ``lo``, ``hi``."""
        rows = []
        for i in range(len(self.bin_sums)):
            r = _finish(self.bin_sums[i])
            r["lo"], r["hi"] = float(self.edges[i]), float(self.edges[i + 1])
            rows.append(r)
        return rows
