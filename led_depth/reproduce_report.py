"""The report of a `led-depth reproduce` study: tables, figures and results.json, rewritten after
every run from whatever has finished (mean +- std over seeds and Welch t, led_depth/seedstats.py;
the factor table, led_depth/factors.py; training length and learning curves, led_depth/study.py).
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from . import factors as factor_study
from . import study
from .seedstats import compare, mean_std
from .reproduce_config import ReproduceConfig, eval_options, percent


PAPER = {
    ("HB", "HB", "roi"): {"rmse": 6.1204, "abs_rel": 0.0903, "log10": 0.0233, "rmse_log": 0.1353, "silog": 13.4847,
                          "sq_rel": 3.3579, "d1": 0.9489, "d2": 0.9812, "d3": 0.9908},
    ("Pattern", "Pattern", "roi"): {"rmse": 5.4259, "abs_rel": 0.1996, "log10": 0.0188, "rmse_log": 0.1253,
                                    "silog": 12.4900, "sq_rel": 16.1224, "d1": 0.9603, "d2": 0.9846, "d3": 0.9927},
    ("HB", "HB", "oroi"): {"rmse": 9.2533, "abs_rel": 0.1598, "log10": 0.0249, "rmse_log": 0.2047, "silog": 20.4447,
                           "sq_rel": 11.4068, "d1": 0.9385, "d2": 0.9714, "d3": 0.9828},
    ("Pattern", "Pattern", "oroi"): {"rmse": 9.0070, "abs_rel": 0.1295, "log10": 0.0221, "rmse_log": 0.2027,
                                     "silog": 20.2348, "sq_rel": 8.7407, "d1": 0.9427, "d2": 0.9723, "d3": 0.9828},
    ("HB", "HB", "full"): {"rmse": 8.9702, "abs_rel": 0.1521, "log10": 0.0247, "rmse_log": 0.1988, "silog": 19.8572,
                           "sq_rel": 10.5225, "d1": 0.9396, "d2": 0.9725, "d3": 0.9836},
    ("Pattern", "Pattern", "full"): {"rmse": 8.6963, "abs_rel": 0.1371, "log10": 0.0217, "rmse_log": 0.1965,
                                     "silog": 19.6137, "sq_rel": 9.5517, "d1": 0.9446, "d2": 0.9737, "d3": 0.9839},
    ("HB", "Pattern", "roi"): {"rmse": 17.3113, "abs_rel": 0.4479, "log10": 0.1955, "rmse_log": 0.6817,
                               "silog": 52.5132, "sq_rel": 20.0263, "d1": 0.4699, "d2": 0.6652, "d3": 0.7658},
    ("Pattern", "HB", "roi"): {"rmse": 8.0537, "abs_rel": 0.1511, "log10": 0.0338, "rmse_log": 0.2026,
                               "silog": 20.1120, "sq_rel": 8.1999, "d1": 0.9158, "d2": 0.9626, "d3": 0.9796},
}


def _welch_words(t: float) -> str:
    """Welch t as the headline says it; NaN (a side with one seed) has no t to give."""
    return "Welch t needs two seeds a side" if math.isnan(t) else f"Welch t = {t:.2f}"


def dataset_diagnostics(root: Path, base) -> dict:
    """Image statistics of the test split (cached next to the dataset, keyed by its fingerprint)."""
    from .diagnostics import image_statistics
    fingerprint = json.loads((root / "dataset.json").read_text())["fingerprint"]
    cache = root.parent / "report" / "diagnostics.json"
    if cache.is_file():
        cached = json.loads(cache.read_text())
        if cached.get("fingerprint") == fingerprint:
            return cached["stats"]
    stats = image_statistics(root, "test", base.protocol(), box=base.roi_box)
    write_json(cache, {"fingerprint": fingerprint, "stats": stats})
    return stats

def qualitative_figure(out: Path, results: dict, domains, base, n: int = 3) -> None:
    """Test frames under every illumination with the first seed's in-domain predictions."""
    import torch

    from . import plots
    from .data import DepthDataset, index_frames
    from .masks import roi_box
    from .train import model_from_checkpoint, predict
    hb = domains[0]
    seed = min(r["run"]["seed"] for r in results.values())
    runs = {d: results.get(f"{d}_s{seed}") for d in domains}
    if any(r is None for r in runs.values()):
        return
    protocol = base.protocol()
    sets = {d: DepthDataset(index_frames(base.root, d, "test"), protocol) for d in domains}
    count = len(sets[hb])
    picks = sorted({int(round(i)) for i in np.linspace(0, count - 1, min(n, count))})
    models = {d: model_from_checkpoint(runs[d]["train"]["best"])[0] for d in domains}
    rows = []
    for i in picks:
        samples = {d: sets[d][i] for d in domains}
        with torch.no_grad():
            preds = [predict(models[d], samples[d]["image"][None], base.max_depth)[0] for d in domains]
        rows.append({"inputs": [samples[d]["image"] for d in domains], "gt": samples[hb]["depth"], "preds": preds})
    h, w = rows[0]["gt"].shape[-2:]
    plots.domain_comparison(rows, out / "report" / "qualitative.png", tuple(domains), base.max_depth,
                            roi_box(h, w, base.roi_box))

def cross_pairs(domains) -> list[tuple[str, str]]:
    """(train, test) pairs of the report: every in-domain pair, the baseline vs each pattern domain."""
    hb = domains[0]
    return [(tr, te) for tr in domains for te in domains if tr == te or hb in (tr, te)]

def aggregate(results: dict, train_dom: str | None, test_dom: str, region: str, *, fraction=1.0,
              hb_share=None) -> dict:
    """Metric -> (mean, std, n) over the seeds of one configuration."""
    from .metrics import KEYS
    rows = [r["eval"][test_dom]["metrics"][region] for r in results.values()
            if r["run"]["fraction"] == fraction and r["run"]["hb_share"] == hb_share
            and (hb_share is not None or r["run"]["illumination"] == train_dom) and test_dom in r["eval"]]
    return {k: mean_std([row[k] for row in rows]) for k in KEYS}

def write_report(cfg, out: Path, runs, every, dataset_info, timings, base, final: bool = False) -> dict:
    """``every``: run name -> result, factor runs included; the reproduction's own tables use the
    baseline runs (no factor), the factor table all of them."""
    from . import plots
    from .masks import MASKS
    results = {k: r for k, r in every.items() if r["run"].get("factor") is None}
    rep = out / "report"
    rep.mkdir(parents=True, exist_ok=True)
    hb, pattern = cfg.domains[:2]
    regions = [m for m in MASKS if m in eval_options(cfg, base, False).masks]
    table = {}
    for tr, te in cross_pairs(cfg.domains):
        for reg in regions:
            table[f"{tr}->{te}:{reg}"] = aggregate(results, tr, te, reg)
    headline = _headline(table, hb, pattern)
    eff = {dom: [(f, aggregate(results, dom, dom, "roi", fraction=f)["rmse"])
                 for f in (*cfg.fractions, 1.0)] for dom in (hb, pattern)}
    mix = {f"{h}": {te: aggregate(results, None, te, "roi", hb_share=h)["rmse"] for te in (hb, pattern)}
           for h in cfg.hb_shares}
    summary = {"name": cfg.name, "complete": final and len(every) == len(runs), "runs_done": len(every),
               "runs_total": len(runs), "dataset": dataset_info, "headline": headline, "table": table,
               "data_efficiency_roi_rmse": eff, "mix_roi_rmse": mix, "timings_s": timings,
               "train": {k: v for k, v in dataclasses.asdict(base).items() if k not in ("root", "out")},
               "runs": {k: {"train": v["train"], "eval": {d: e["metrics"] for d, e in v["eval"].items()}}
                        for k, v in every.items()}}
    if len(cfg.domains) > 2:
        summary["domains"] = domain_table(table, results, cfg.domains, regions)
    study_regions = [r for r in study.STUDY_REGIONS if r in regions]
    if any(r.get("snapshots") for r in results.values()):
        summary["training_length"] = study.budget_table(results, hb, pattern, study_regions)
    if cfg.factors:
        summary["factors"] = factor_study.factor_table(every, cfg.factors, hb, pattern, study_regions)
    learning = study.learning_curves(results, cfg.domains, base.curve_masks)
    if learning:
        summary["learning_curves"] = learning
    write_json(rep / "results.json", summary)
    curves = {}
    for dom in cfg.domains:
        per_seed = [r["eval"][dom]["bins"] for r in results.values()
                    if r["run"]["illumination"] == dom and r["run"]["fraction"] == 1.0 and dom in r["eval"]]
        if per_seed:
            curves[f"{dom}→{dom}"] = _mean_bins(per_seed)
    if curves:
        plots.rmse_over_distance(curves, rep / "rmse_over_distance.png")
    if learning:
        from .evaluate import REGION_LABEL
        plots.learning_curves(learning, rep / "learning_curves.png", REGION_LABEL)
    eff_curves = {d: ([f for f, m in v if m[2]], [m[0] for f, m in v if m[2]]) for d, v in eff.items()}
    if cfg.fractions and any(x for x, _ in eff_curves.values()):
        plots.metric_over(eff_curves, rep / "rmse_over_training_size.png", "training set (%)",
                          title="ROI RMSE over training-set size (mean over seeds)")
    (rep / "report.md").write_text(report_markdown(summary, cfg, regions))
    return summary

def _headline(table, hb, pattern) -> dict:
    p, h = table[f"{pattern}->{pattern}:roi"]["rmse"], table[f"{hb}->{hb}:roi"]["rmse"]
    out = {"pattern_roi_rmse": p, "hb_roi_rmse": h}
    change = compare(p, h)
    if change:
        out["relative_change"] = change["relative_change"]
        out["paper_relative_change"] = PAPER[("Pattern", "Pattern", "roi")]["rmse"] / PAPER[("HB", "HB", "roi")]["rmse"] - 1
        out["welch_t"] = change["welch_t"]
    return out

DOMAIN_REGIONS = ("roi", "roi_road_users", "road_users")   # the >2-domain table's columns, where evaluated

def domain_table(table, results, domains, regions) -> dict:
    """Each domain's in-domain RMSE (mean, std, n seeds) per region of DOMAIN_REGIONS, its change vs the
    baseline (domains[0]) and, for domains[2:], vs domains[1] (e.g. masked vs unmasked pattern), and
    the test pixels each region holds."""
    cols = [r for r in DOMAIN_REGIONS if r in regions]
    rows = {}
    for k, dom in enumerate(domains):
        refs = domains[:min(k, 2)]   # the baseline: none; domains[1]: the baseline; the rest: both
        rows[dom] = {reg: table[f"{dom}->{dom}:{reg}"]["rmse"] for reg in cols}
        rows[dom]["vs"] = {ref: {reg: compare(rows[dom][reg], table[f"{ref}->{ref}:{reg}"]["rmse"]) for reg in cols}
                           for ref in refs}
    # ground truth is shared by every domain: any evaluation has the pixel counts
    first = next((ev["metrics"] for r in results.values() for ev in r["eval"].values()), None)
    return {"regions": cols, "rows": rows, "pixels": {reg: first[reg]["n"] for reg in cols} if first else {}}

def _mean_bins(per_seed: list[list[dict]]) -> list[dict]:
    rows = []
    for bins in zip(*per_seed):
        n = min(b["n"] for b in bins)
        rows.append({"lo": bins[0]["lo"], "hi": bins[0]["hi"], "n": n,
                     "rmse": sum(b["rmse"] for b in bins) / len(bins) if n else math.nan})
    return rows

def _fmt(ms, digits=3) -> str:
    m, s, n = ms
    if not n:
        return "–"
    return f"{m:.{digits}f} ± {s:.{digits}f}" if n > 1 else f"{m:.{digits}f}"

def report_markdown(summary: dict, cfg: ReproduceConfig, regions) -> str:
    from .evaluate import REGION_LABEL
    from .metrics import KEYS, LABELS
    hb, pattern = cfg.domains[:2]
    t = summary["table"]
    lines = [f"# led-depth reproduce: {cfg.name}", "",
             f"{summary['runs_done']} of {summary['runs_total']} runs done"
             + ("" if summary["complete"] else " (partial report: run the command again to continue)") + ".",
             f"Seeds: {', '.join(map(str, cfg.seeds))}; values are mean ± std over seeds; metrics pooled over all "
             "test pixels.", ""]
    hl = summary["headline"]
    if "relative_change" in hl:
        lines += ["## Headline", "",
                  f"ROI RMSE: {pattern}→{pattern} {_fmt(hl['pattern_roi_rmse'])} m vs {hb}→{hb} "
                  f"{_fmt(hl['hb_roi_rmse'])} m: {100 * hl['relative_change']:+.1f} % "
                  f"(paper, NSDD: {100 * hl['paper_relative_change']:+.1f} %); {_welch_words(hl['welch_t'])}.", ""]
    head = "| train → test | region | " + " | ".join(LABELS[k] for k in KEYS) + " |"
    sep = "|---|---|" + "---:|" * len(KEYS)
    lines += ["## In-domain and across domains (ours; paper row below each where it has one)", "", head, sep]
    for tr, te in sorted(cross_pairs(cfg.domains), key=lambda pair: pair[0] != pair[1]):   # in-domain first
        for reg in regions:
            agg = t[f"{tr}->{te}:{reg}"]
            if not agg["rmse"][2]:
                continue
            lines.append(f"| {tr}→{te} | {REGION_LABEL[reg]} | " + " | ".join(_fmt(agg[k]) for k in KEYS) + " |")
            paper = PAPER.get((tr, te, reg)) if (hb, pattern) == ("HB", "Pattern") else None
            if paper:
                lines.append(f"| *paper* | {REGION_LABEL[reg]} | " + " | ".join(f"*{paper[k]:.3f}*" for k in KEYS) + " |")
    if "training_length" in summary:
        lines += study.budget_markdown(summary["training_length"], hb, pattern, REGION_LABEL)
    if "factors" in summary:
        lines += factor_study.factor_markdown(summary["factors"], hb, pattern, REGION_LABEL)
    if "learning_curves" in summary:
        lines += ["", "Validation RMSE every epoch, mean ± std over seeds: `learning_curves.png`."]
    if "domains" in summary:
        lines += domain_markdown(summary["domains"], cfg.domains, summary["dataset"].get("illuminations", {}))
    if cfg.fractions:
        lines += ["", "## Data efficiency (ROI RMSE, m)", "", "| training set | " + " | ".join((hb, pattern)) + " |",
                  "|---:|---:|---:|"]
        eff = summary["data_efficiency_roi_rmse"]
        for i, (f, _) in enumerate(eff[hb]):
            lines.append(f"| {percent(f)} % | {_fmt(eff[hb][i][1])} | {_fmt(eff[pattern][i][1])} |")
    if summary["mix_roi_rmse"]:
        lines += ["", f"## Mixed domain (share of {hb} frames; ROI RMSE, m)", "",
                  f"| {hb} share | test {hb} | test {pattern} |", "|---:|---:|---:|"]
        for h, v in summary["mix_roi_rmse"].items():
            lines.append(f"| {percent(float(h))} % | {_fmt(v[hb])} | {_fmt(v[pattern])} |")
    d = summary["dataset"]
    train_s = sum(v for k, v in summary["timings_s"].items() if k.startswith("train:"))
    eval_s = sum(v for k, v in summary["timings_s"].items() if k.startswith("eval:"))
    images = summary["dataset"].get("images")
    if images:
        from .diagnostics import markdown as image_table
        lines += ["", "## What the network sees (test split, ROI of the protocol)", "", image_table(images).rstrip()]
    lines += ["", "## Cost", "",
              f"Dataset: {', '.join(f'{v} {k}' for k, v in d['frames'].items())} frames per illumination ({', '.join(f'{k} = {v}' for k, v in d['illuminations'].items())}), "
              f"{d['width']}x{d['height']}, {d['spp']} spp, window {d.get('window')}; "
              f"{d['worker_hours']:.2f} worker-hours of rendering.",
              f"Training {train_s / 3600:.2f} h, evaluation {eval_s / 3600:.2f} h (wall, this machine).", ""]
    return "\n".join(lines) + "\n"

def _change(c: dict) -> str:
    return f"{100 * c['relative_change']:+.1f} % (t = {c['welch_t']:.2f})" if c else "–"

def domain_markdown(dt: dict, domains, specs: dict) -> list[str]:
    from .evaluate import REGION_LABEL
    hb, pattern = domains[:2]
    cols = dt["regions"]
    lines = ["", "## Every domain (in-domain models; RMSE, m)", "",
             "| train = test | illumination | " + " | ".join(f"{REGION_LABEL[r]} | vs {hb}" for r in cols) + " |",
             "|---|---|" + "---:|---:|" * len(cols)]
    for dom in domains:
        row = dt["rows"][dom]
        vs = row["vs"].get(hb, {})
        lines.append(f"| {dom} | {specs.get(dom, '')} | "
                     + " | ".join(f"{_fmt(row[r])} | {_change(vs.get(r, {})) if dom != hb else ''}" for r in cols) + " |")
    for dom in domains[2:]:
        vs = dt["rows"][dom]["vs"][pattern]
        lines.append("")
        lines.append(f"{dom} vs {pattern}: " + "; ".join(f"{REGION_LABEL[r]} {_change(vs[r])}" for r in cols) + ".")
    if dt["pixels"]:
        lines += ["", "Test pixels per region (shared by every domain): "
                  + ", ".join(f"{REGION_LABEL[r]} {n:,}" for r, n in dt["pixels"].items()) + "."]
    return lines

def write_json(path: Path, data) -> None:
    from ledsim.io import atomic_write_text
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(data, indent=2, default=str) + "\n")
