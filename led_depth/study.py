"""The factor study's instruments on a reproduction: what one run cut short would have given, and how
both domains learn, epoch by epoch.

``led-depth reproduce`` trains each run once. Two TrainConfig fields make one long run answer the
training-length factor without training the shorter runs:

- ``snapshot_epochs``: after epoch N the trainer keeps the best checkpoint so far as
  ``best_e<NNN>.pt``; the learning rate is constant and epoch k's shuffle depends only on (seed, k),
  so that file is the best checkpoint of the same run trained for N epochs. :func:`evaluate_snapshots`
  evaluates it like the run's own best and :func:`budget_table` compares Pattern with HB per budget.
- ``curve_masks``: ``log.csv`` gains the validation RMSE of each region every epoch;
  :func:`learning_curves` averages it over seeds per domain and :func:`led_depth.plots.learning_curves`
  draws it.

Values are mean +- std over seeds and Welch's t (:mod:`led_depth.seedstats`).
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

from .seedstats import compare, mean_std

STUDY_REGIONS = ("roi", "roi_lit", "roi_unlit", "oroi", "full")


def snapshot_runs(trained: dict, epochs) -> dict[int, dict]:
    """Epoch budget -> a ``trained`` record of the run's snapshot at that budget (those that exist)."""
    from .train import load_checkpoint, snapshot_path
    run_dir = Path(trained["best"]).parent
    out = {}
    for e in epochs:
        path = snapshot_path(run_dir, e)
        if path.is_file() and trained["epochs"] >= e:
            ck = load_checkpoint(path)
            out[int(e)] = {"best": str(path), "best_epoch": ck["epoch"], "epochs": int(e)}
    return out


def evaluate_snapshots(run_dir: Path, trained: dict, epochs, evaluate) -> dict[int, dict]:
    """Budget -> {test domain -> metrics}; ``evaluate(run_dir, snapshot_record, tag)`` evaluates one
    snapshot on the run's test domains (the reproduction's cached evaluation)."""
    return {e: evaluate(run_dir, snap, f"_e{e:03d}") for e, snap in snapshot_runs(trained, epochs).items()}


def budget_table(results: dict, hb: str, pattern: str, regions) -> dict:
    """Per epoch budget and region: HB and Pattern in-domain RMSE (mean, std, n) and Pattern vs HB.

    ``results``: run name -> {"run", "train", "eval", "snapshots": {budget: {domain: {"metrics"}}}};
    the full length of the runs is the budget of their own best checkpoint."""
    budgets: dict[int, dict[str, dict[str, list[float]]]] = {}
    for r in results.values():
        dom = r["run"]["illumination"]
        if dom not in (hb, pattern) or r["run"]["fraction"] != 1.0 or r["run"]["hb_share"] is not None:
            continue
        evals = {**r.get("snapshots", {}), r["train"]["epochs"]: r["eval"]}
        for budget, ev in evals.items():
            if dom not in ev:
                continue
            for reg in regions:
                budgets.setdefault(int(budget), {}).setdefault(reg, {hb: [], pattern: []})[dom].append(
                    ev[dom]["metrics"][reg]["rmse"])
    table = {}
    for budget in sorted(budgets):
        table[budget] = {}
        for reg, per in budgets[budget].items():
            h, p = mean_std(per[hb]), mean_std(per[pattern])
            table[budget][reg] = {"hb": h, "pattern": p, "difference": p[0] - h[0], **compare(p, h)}
    return table


def read_log(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return [{k: float(v) for k, v in row.items() if v not in ("", None)} for row in csv.DictReader(fh)]


def learning_curves(results: dict, domains, regions) -> dict:
    """Domain -> region -> {"epoch": [...], "mean": [...], "std": [...], "n": [...]} of the validation RMSE
    in the in-domain full-data runs' log.csv (columns ``val_<region>_rmse``)."""
    curves: dict = {}
    for dom in domains:
        logs = [read_log(Path(r["train"]["best"]).parent / "log.csv") for r in results.values()
                if r["run"]["illumination"] == dom and r["run"]["fraction"] == 1.0 and r["run"]["hb_share"] is None]
        for reg in regions:
            col = f"val_{reg}_rmse"
            by_epoch: dict[int, list[float]] = {}
            for log in logs:
                for row in log:
                    if col in row:
                        by_epoch.setdefault(int(row["epoch"]), []).append(row[col])
            if by_epoch:
                stats = [mean_std(by_epoch[e]) for e in sorted(by_epoch)]
                curves.setdefault(dom, {})[reg] = {"epoch": sorted(by_epoch), "mean": [s[0] for s in stats],
                                                   "std": [s[1] for s in stats], "n": [s[2] for s in stats]}
    return curves


def budget_markdown(table: dict, hb: str, pattern: str, region_labels: dict) -> list[str]:
    """The training-length factor as a table: one row per epoch budget and region."""
    def ms(v):
        return "–" if not v[2] else (f"{v[0]:.2f} ± {v[1]:.2f}" if v[2] > 1 else f"{v[0]:.2f}")

    lines = ["", "## Training length (best checkpoint of the first N epochs; test RMSE, m)", "",
             f"| epochs | region | {hb} | {pattern} | {pattern} − {hb} | change | Welch t |",
             "|---:|---|---:|---:|---:|---:|---:|"]
    for budget, per in table.items():
        for reg, row in per.items():
            t = row.get("welch_t", math.nan)
            rel = row.get("relative_change")
            lines.append(f"| {budget} | {region_labels.get(reg, reg)} | {ms(row['hb'])} | {ms(row['pattern'])} | "
                         f"{row['difference']:+.2f} | {'–' if rel is None else f'{100 * rel:+.1f} %'} | "
                         f"{'–' if math.isnan(t) else f'{t:.2f}'} |")
    return lines
