"""`led-depth reproduce CONFIG`: the paper's experiments on ledsim data, end to end, resumable.

One TOML config names a ledsim dataset config, the training settings, the seeds and the
experiments. The command

1. generates the dataset if it is missing or incomplete (``ledsim dataset generate``, resumable);
2. trains every run it needs exactly once (``OUT/runs/<run>/``, resumed from ``last.pt``: a
   finished run is not trained again) and evaluates each on every test domain (cached in
   ``OUT/runs/<run>/eval_<domain>/metrics.json``, redone only when the checkpoint changed);
3. rewrites the report (``OUT/report/``: ``report.md``, ``results.json``, figures) after every
   run, so a report of whatever has finished is always there.

``domains`` names the baseline (``domains[0]``, high beams) and one or more pattern folders. Every
domain gets an in-domain model per seed; the baseline's models are evaluated on every domain and each
pattern domain's on itself and the baseline. Data efficiency and the mixed model compare
``domains[0]`` with ``domains[1]`` only. With more than two domains the report adds one table of
every domain's ROI RMSE, overall and on road users' pixels (e.g. HB vs Pattern vs masked Pattern).

Runs are ordered so that the headline comes first: in-domain models of every domain for every seed,
then data efficiency, then the mixed-domain model. Killing the command at any point and running it
again loses at most the epoch in progress.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

from .errors import LedDepthError
from . import factors as factor_study
from . import study
from .reproduce_config import ReproduceConfig, base_config, eval_options, percent
from .reproduce_report import dataset_diagnostics, qualitative_figure, write_json, write_report


@dataclass(frozen=True)
class Run:
    name: str
    seed: int
    illumination: str | None = None      # None for a mixed run
    fraction: float = 1.0
    hb_share: float | None = None
    factor: str | None = None            # a factor-study run (the baseline: None)
    folder: str | None = None            # the illumination folder it uses instead of its domain's

def plan_runs(cfg: ReproduceConfig) -> list[Run]:
    """The runs in the order that gets the headline first."""
    hb, pattern = cfg.domains[:2]
    runs = [Run(f"{d}_s{s}", s, d) for s in cfg.seeds for d in cfg.domains]
    for s in (cfg.fraction_seeds if cfg.fraction_seeds is not None else cfg.seeds):
        runs += [Run(f"{d}_{percent(f)}pct_s{s}", s, d, fraction=f) for f in cfg.fractions for d in (hb, pattern)]
    runs += [Run(f"mix{percent(h)}pct_s{s}", s, None, hb_share=h) for h in cfg.hb_shares
             for s in (cfg.mix_seeds if cfg.mix_seeds is not None else cfg.seeds)]
    runs += [Run(f"{f.name}/{d}_s{s}", s, d, factor=f.name, folder=f.folders.get(d))
             for f in cfg.factors for s in cfg.seeds for d in (hb, pattern) if f.changes(d)]
    return runs

def run_base(cfg: ReproduceConfig, base, run: Run):
    """The TrainConfig a run starts from: the baseline's, with its factor's changes."""
    factor = next((f for f in cfg.factors if f.name == run.factor), None)
    return base if factor is None else factor_study.run_config(base, factor, run.illumination)

# -- the command --------------------------------------------------------------------------------

def reproduce(cfg: ReproduceConfig, out, *, progress: bool = True, log=print) -> dict:
    out = Path(out)
    data_root = out / "data"
    from .train import make_output_folder
    make_output_folder(out, "study folder")
    timings = _Timings(out / "timings.json")
    with timings.stage("dataset"):
        dataset_info = make_dataset(cfg, data_root, progress=progress, log=log)
    base = dataclasses.replace(base_config(cfg, data_root), progress=progress)   # --quiet: no epoch bars
    with timings.stage("diagnostics"):
        dataset_info["images"] = dataset_diagnostics(data_root, base)
    opts = eval_options(cfg, base, progress)
    runs = plan_runs(cfg)
    results: dict[str, dict] = {}
    t_start = time.perf_counter()
    for k, run in enumerate(runs):
        eta = ""
        if k:
            per_run = (time.perf_counter() - t_start) / k
            eta = f", about {per_run * (len(runs) - k) / 60:.0f} min left"
        log(f"led-depth reproduce: run {k + 1}/{len(runs)} {run.name}{eta}")
        with timings.stage(f"train:{run.name}"):
            trained = train_run(run_base(cfg, base, run), run, out / "runs" / run.name, cfg.domains)
        with timings.stage(f"eval:{run.name}"):
            results[run.name] = {"run": dataclasses.asdict(run), "train": trained,
                                 "eval": evaluate_run(out / "runs" / run.name, trained, data_root,
                                                      eval_domains(run, cfg.domains), opts)}
            if base.snapshot_epochs:
                results[run.name]["snapshots"] = study.evaluate_snapshots(
                    out / "runs" / run.name, trained, base.snapshot_epochs,
                    lambda d, snap, tag: evaluate_run(d, snap, data_root, eval_domains(run, cfg.domains), opts, tag))
        if run.name == f"{cfg.domains[-1]}_s{cfg.seeds[0]}":
            qualitative_figure(out, results, cfg.domains, base)
        write_report(cfg, out, runs, results, dataset_info, timings.data, base)
    return write_report(cfg, out, runs, results, dataset_info, timings.data, base, final=True)

def make_dataset(cfg: ReproduceConfig, root: Path, *, progress: bool, log) -> dict:
    from ledsim.dataset.config import load_config as load_dataset_config
    from ledsim.dataset.generate import generate
    from ledsim.dataset.manifest import read_manifest
    dcfg = load_dataset_config(cfg.dataset)
    summary = generate(dcfg, root, workers=cfg.dataset_workers, progress=progress, log=log)
    if summary.interrupted:   # Ctrl-C / SIGTERM stopped the dataset: stop as the dataset command does (exit 130)
        raise KeyboardInterrupt("interrupted while generating the dataset")
    if not summary.complete:
        raise LedDepthError(f"the dataset is incomplete ({summary.text().strip()}); run again to resume",
                            source=str(root))
    records, _ = read_manifest(root)
    frames = {s: sum(r["split"] == s for r in records) for s in ("train", "val", "test")}
    worker_s = sum(r.get("stats", {}).get("total_s", 0.0) for r in records)
    return {"config": str(cfg.dataset), "root": str(root), "frames": frames,
            "illuminations": dict(dcfg.illuminations), "width": dcfg.width, "height": dcfg.height, "spp": dcfg.spp,
            "window": _plain(getattr(dcfg, "window", None)),
            "worker_hours": worker_s / 3600.0}

def train_run(base, run: Run, out: Path, domains) -> dict:
    from .train import train
    hb, pattern = domains[:2]
    changes = {"out": str(out), "seed": run.seed, "fraction": run.fraction, "resume": True}
    if run.hb_share is not None:
        changes.update(hb_share=run.hb_share, mix_from=hb, train_illumination=pattern, val_illumination=pattern)
    else:
        folder = run.folder or run.illumination
        changes.update(train_illumination=folder, val_illumination=folder)
    res = train(dataclasses.replace(base, **changes))
    hist = res["history"]
    return {"best": res["best"], "best_epoch": res["best_epoch"], "best_val_rmse": res["best_rmse"],
            "epochs": len(hist), "train_seconds": sum(h["seconds"] for h in hist),
            "train_images_per_s": (sum(h["train_images_per_s"] for h in hist) / len(hist)) if hist else None,
            "parameters": res["parameters"]}

def eval_domains(run: Run, domains) -> list[str]:
    """Where a run is evaluated: a baseline model on every domain, a pattern domain's model on itself
    and the baseline; data-efficiency and mixed runs on domains[0] and domains[1] only."""
    hb = domains[0]
    if run.factor is not None:   # its own folder, under its own input
        return [run.folder or run.illumination]
    if run.fraction < 1.0 or run.hb_share is not None:
        return list(domains[:2])
    return [d for d in domains if run.illumination == hb or d in (hb, run.illumination)]

def evaluate_run(run_dir: Path, trained: dict, root: Path, domains, opts, tag: str = "") -> dict:
    """Metrics of the run's best checkpoint (or the one ``trained["best"]`` names, cached under ``tag``) on
    each test domain; cached by checkpoint identity."""
    from .evaluate import evaluate_checkpoint
    best = Path(trained["best"])
    stamp = {"best_epoch": trained["best_epoch"], "epochs": trained["epochs"], "bytes": best.stat().st_size,
             "masks": list(opts.masks), "bins": list(opts.bin_edges), "reduction": opts.reduction}
    out = {}
    for dom in domains:
        cache = run_dir / f"eval_{dom}" / f"result{tag}.json"
        if cache.is_file():
            cached = json.loads(cache.read_text())
            if cached.get("stamp") == stamp:
                out[dom] = cached["result"]
                continue
        res = evaluate_checkpoint(best, root, dom, "test", opts=opts)
        out[dom] = {"metrics": res["metrics"], "bins": res["bins"], "images": res["images"]}
        write_json(cache, {"stamp": stamp, "result": out[dom]})
    return out

class _Timings:
    """Wall seconds per stage, accumulated across resumed invocations (``OUT/timings.json``)."""

    def __init__(self, path: Path):
        self.path = path
        self.data = json.loads(path.read_text()) if path.is_file() else {}

    @contextlib.contextmanager
    def stage(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.data[name] = self.data.get(name, 0.0) + time.perf_counter() - t0
            write_json(self.path, self.data)

def _plain(value):
    return dataclasses.asdict(value) if dataclasses.is_dataclass(value) else value
