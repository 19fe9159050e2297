"""Figures: RMSE over distance, RMSE over training-set size (paper Fig. 6 a, b), RMSE over the
HB share of a mixed training set (Fig. 6 c) and a qualitative grid (input, GT, prediction, error)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def rmse_over_distance(curves: dict[str, list[dict]], path, metric: str = "rmse") -> None:
    """curves: label -> rows of MetricAccumulator.compute_bins()."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for label, rows in curves.items():
        x = [0.5 * (r["lo"] + r["hi"]) for r in rows if r["n"]]
        y = [r[metric] for r in rows if r["n"]]
        ax.plot(x, y, marker="o", label=label)
    ax.set_xlabel("distance [m] (GT bin centre)")
    from .metrics import LABELS, UNITS

    unit = UNITS.get(metric)
    ax.set_ylabel(LABELS.get(metric, metric) + (f" [{unit}]" if unit else ""))
    ax.set_title("Performance over distance")
    ax.grid(alpha=0.3)
    ax.legend()
    _save(fig, path)


def metric_over(curves: dict[str, tuple[list[float], list[float]]], path, xlabel: str,
                metric: str = "RMSE", title: str = "", percent: bool = True) -> None:
    """curves: label -> (x values, metric values)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for label, (x, y) in curves.items():
        ax.plot([100 * v for v in x] if percent else x, y, marker="o", label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(metric)
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    _save(fig, path)


def qualitative(examples: list[dict], path, max_depth: float = 100.0, roi_box=None) -> None:
    """examples: dicts with 'image' (3,h,w), 'gt' (1,h,w), 'pred' (1,h,w), optional 'title'."""
    plt = _plt()
    n = len(examples)
    fig, axes = plt.subplots(n, 4, figsize=(12, 3 * n), squeeze=False)
    for row, ex in zip(axes, examples):
        img = np.asarray(ex["image"]).transpose(1, 2, 0)
        gt, pred = np.asarray(ex["gt"])[0], np.asarray(ex["pred"])[0]
        err = np.abs(pred - gt)
        panels = [(img, None, "input"), (gt, "magma_r", "ground truth"), (pred, "magma_r", "prediction"),
                  (err, "inferno", f"|error| (RMSE {np.sqrt(np.mean((pred - gt) ** 2)):.2f} m)")]
        for ax, (data, cmap, title) in zip(row, panels):
            kw = {} if cmap is None else {"cmap": cmap, "vmin": 0, "vmax": max_depth if "error" not in title else None}
            im = ax.imshow(np.clip(data, 0, 1) if cmap is None else data, **kw)
            ax.set_title(f"{ex.get('title', '')} {title}".strip(), fontsize=8)
            ax.axis("off")
            if cmap is not None:
                fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02)
            if roi_box is not None:
                y0, y1, x0, x1 = roi_box
                ax.add_patch(plt.Rectangle((x0 - 0.5, y0 - 0.5), x1 - x0, y1 - y0, fill=False, ec="cyan", lw=0.8))
    _save(fig, path)


def _save(fig, path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt
    plt.close(fig)


def domain_comparison(rows: list[dict], path, labels: tuple[str, ...], max_depth: float = 100.0,
                      roi_box=None) -> None:
    """One row per test frame: every domain's input, GT, and each in-domain model's prediction.

    rows: dicts with 'inputs' (one (3,h,w) image per label), 'gt' (1,h,w) and 'preds' (one (1,h,w) per label)."""
    plt = _plt()
    cols = 2 * len(labels) + 1
    fig, axes = plt.subplots(len(rows), cols, figsize=(3 * cols, 3 * len(rows)), squeeze=False)
    for axrow, r in zip(axes, rows):
        gt = np.asarray(r["gt"])[0]
        panels = [(np.asarray(img).transpose(1, 2, 0), f"{lab} input") for lab, img in zip(labels, r["inputs"])]
        panels.append((gt, "ground truth"))
        for lab, p in zip(labels, r["preds"]):
            p = np.asarray(p)[0]
            panels.append((p, f"{lab}→{lab} (RMSE {np.sqrt(np.mean((p - gt) ** 2)):.2f} m)"))
        for ax, (data, title) in zip(axrow, panels):
            if data.ndim == 3:
                ax.imshow(np.clip(data, 0, 1))
            else:
                ax.imshow(data, cmap="magma_r", vmin=0, vmax=max_depth)
            ax.set_title(title, fontsize=8)
            ax.axis("off")
            if roi_box is not None:
                y0, y1, x0, x1 = roi_box
                ax.add_patch(plt.Rectangle((x0 - 0.5, y0 - 0.5), x1 - x0, y1 - y0, fill=False, ec="cyan", lw=0.8))
    _save(fig, path)


def learning_curves(curves: dict, path, region_labels: dict) -> None:
    """One panel per region: each domain's validation RMSE over epochs, mean over seeds +- std band.
    curves: domain -> region -> {epoch, mean, std, n} (study.learning_curves); region_labels in panel order."""
    plt = _plt()
    order = list(region_labels)
    regions = sorted({reg for per in curves.values() for reg in per},
                     key=lambda r: order.index(r) if r in order else len(order))
    fig, axes = plt.subplots(1, len(regions), figsize=(3.6 * len(regions), 3.2), squeeze=False)
    for ax, reg in zip(axes[0], regions):
        for dom, per in curves.items():
            if reg not in per:
                continue
            c = per[reg]
            ax.plot(c["epoch"], c["mean"], label=f"{dom} (n = {max(c['n'])})")
            lo = [m - s for m, s in zip(c["mean"], c["std"])]
            hi = [m + s for m, s in zip(c["mean"], c["std"])]
            ax.fill_between(c["epoch"], lo, hi, alpha=0.2)
        ax.set_title(f"validation, {region_labels.get(reg, reg)}")
        ax.set_xlabel("epoch")
        ax.set_ylabel("RMSE [m]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    _save(fig, path)


def control_matrix_figure(control: np.ndarray, free: np.ndarray, module, path, title: str = "") -> None:
    """A control matrix P (rows x cols in [0, 1]) over the module's field in degrees (row 0 at the
    top, as seen from behind the lamp), the pixels held off by the glare rules outlined; atomic."""
    from ledsim.io.atomic import atomic_path

    plt = _plt()
    half_h, half_v = module.fov_h_deg / 2, module.fov_v_deg / 2
    fig, ax = plt.subplots(figsize=(8, 2.6))
    im = ax.imshow(control, cmap="gray", vmin=0.0, vmax=1.0, interpolation="nearest",
                   extent=(-half_h, half_h, -half_v, half_v))
    if not free.all():
        ax.contour(np.linspace(-half_h, half_h, control.shape[1]), np.linspace(half_v, -half_v, control.shape[0]),
                   (~free).astype(float), levels=[0.5], colors="tab:red", linewidths=0.8)
    ax.set_xlabel("H [deg] (module axes)")
    ax.set_ylabel("V [deg]")
    ax.set_title(title or "control matrix P", fontsize=9)
    fig.colorbar(im, ax=ax, label="P", fraction=0.03)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
