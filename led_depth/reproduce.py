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
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import LedDepthError
from . import factors as factor_study
from . import study
from .seedstats import compare, mean_std

# The paper's encoder-decoder (U-Net) on NSDD: Tables 1, 2 (ROI, O-ROI, Full) and 3 (across domains).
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
_TOP_KEYS = {"name", "dataset", "dataset_workers", "seeds", "domains", "fractions", "fraction_seeds",
             "hb_shares", "mix_seeds", "train", "eval", "factors"}
_EVAL_KEYS = {"masks", "bin_size", "batch_size", "workers", "reduction", "examples"}


@dataclass(frozen=True)
class ReproduceConfig:
    name: str
    dataset: Path                          # a ledsim dataset config (TOML)
    dataset_workers: int | None = None
    seeds: tuple[int, ...] = (0, 1, 2)
    domains: tuple[str, ...] = ("HB", "Pattern")   # baseline, then one or more pattern folders
    fractions: tuple[float, ...] = (0.1, 0.25, 0.5)   # data efficiency; 1.0 is the main run
    fraction_seeds: tuple[int, ...] | None = None      # None: every seed
    hb_shares: tuple[float, ...] = (0.1,)              # mixed-domain models (share of HB frames)
    mix_seeds: tuple[int, ...] | None = None           # None: every seed
    train: dict = field(default_factory=dict)          # TrainConfig fields; "preset" first
    eval: dict = field(default_factory=dict)
    factors: tuple = ()                                # factor_study.Factor, one change each from the baseline
    source: str = ""


@dataclass(frozen=True)
class Run:
    name: str
    seed: int
    illumination: str | None = None      # None for a mixed run
    fraction: float = 1.0
    hb_share: float | None = None
    factor: str | None = None            # a factor-study run (the baseline: None)
    folder: str | None = None            # the illumination folder it uses instead of its domain's


def _pct(x: float) -> str:
    return f"{100 * x:g}"


# the lists that name runs: (type, default, lowest, highest); a value given twice would name a run twice
RUN_LISTS = {"seeds": (int, [0, 1, 2], 0, 2**31 - 1), "fraction_seeds": (int, None, 0, 2**31 - 1),
             "mix_seeds": (int, None, 0, 2**31 - 1), "fractions": (float, [0.1, 0.25, 0.5], 0.0, 1.0),
             "hb_shares": (float, [0.1], 0.0, 1.0)}


def load_config(path) -> ReproduceConfig:
    from ledsim.io.toml import read_toml
    path = Path(path)
    data = read_toml(path, "reproduce config")
    where = str(path)
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise LedDepthError(f"unknown key(s) {', '.join(sorted(unknown))} (known: {', '.join(sorted(_TOP_KEYS))})",
                            source=where)
    if "dataset" not in data or not isinstance(data["dataset"], str):
        raise LedDepthError("'dataset' (path of a ledsim dataset config) is required", source=where)
    lists = {key: _run_list(data, key, *spec, where) for key, spec in RUN_LISTS.items()}
    if len(lists["seeds"]) < 2:
        raise LedDepthError(f"'seeds' must name at least two seeds (the report's Welch t compares seed means), "
                            f"got {list(lists['seeds'])}", source=where)
    if 0.0 in lists["fractions"]:
        raise LedDepthError("'fractions' must lie in (0, 1]: a run on no training frames cannot learn", source=where)
    _check_tables(data, where)
    workers = data.get("dataset_workers")
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 1):
        raise LedDepthError("'dataset_workers' must be a positive integer", source=where)
    dataset = Path(data["dataset"])
    if not dataset.is_absolute():
        dataset = path.parent / dataset
    cfg = ReproduceConfig(
        name=str(data.get("name", path.stem)), dataset=dataset.resolve(), dataset_workers=workers,
        seeds=lists["seeds"], domains=_domains(data, where), fractions=tuple(f for f in lists["fractions"] if f < 1.0),
        fraction_seeds=lists["fraction_seeds"], mix_seeds=lists["mix_seeds"], hb_shares=lists["hb_shares"],
        train=dict(data.get("train", {})), eval=dict(data.get("eval", {})), source=where)
    # the whole config is checked before anything runs: training keys, evaluation keys, the domains
    base = base_config(cfg, Path("."))
    eval_options(cfg, base, False)
    check_model(base, cfg.source)
    check_domains(cfg)
    cfg = dataclasses.replace(cfg, factors=parse_factor_table(data.get("factors"), cfg, base))
    return cfg


def parse_factor_table(table, cfg: ReproduceConfig, base) -> tuple:
    """The [factors] table, each factor's [train] changes checked like [train] itself."""
    from ledsim.dataset.config import load_config as load_dataset_config

    folders = list(load_dataset_config(cfg.dataset).illuminations)
    parsed = factor_study.parse_factors(table, cfg.domains[:2], folders, cfg.source)
    for f in parsed:
        for dom in cfg.domains[:2]:
            _, problem = train_changes(f.overrides(dom, base.input))
            if problem:
                raise LedDepthError(f"[factors.{f.name}]{problem}", source=cfg.source)
            try:
                factor_study.run_config(base, f, dom).check()
            except (LedDepthError, TypeError) as exc:
                raise LedDepthError(f"[factors.{f.name}] {exc}", source=cfg.source) from None
            check_model(factor_study.run_config(base, f, dom), cfg.source)
    return tuple(dataclasses.replace(f, train=train_changes(f.train)[0],
                                     per_domain={d: train_changes(t)[0] for d, t in f.per_domain.items()})
                 for f in parsed)


def _run_list(data: dict, key: str, kind, default, lo, hi, where: str):
    v = data.get(key, default)
    if v is None:
        return None
    if not isinstance(v, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise LedDepthError(f"'{key}' must be a list of numbers", source=where)
    if not all(lo <= x <= hi for x in v):
        raise LedDepthError(f"'{key}' values must lie in [{lo}, {hi}], got {v}", source=where)
    if kind is int and not all(float(x).is_integer() for x in v):
        raise LedDepthError(f"'{key}' must be whole numbers, got {v}", source=where)
    if len(set(v)) != len(v):
        raise LedDepthError(f"'{key}' must not repeat a value (each names its own runs), got {v}", source=where)
    return tuple(kind(x) for x in v)


def _domains(data: dict, where: str) -> tuple[str, ...]:
    domains = data.get("domains", ["HB", "Pattern"])
    if (not isinstance(domains, list) or len(domains) < 2 or not all(isinstance(d, str) and d for d in domains)
            or len(set(domains)) != len(domains)):
        raise LedDepthError("'domains' must be a baseline and one or more pattern illumination folders, all "
                            "different, e.g. [\"HB\", \"Pattern\"] or [\"HB\", \"Pattern\", \"Pattern_masked\"]",
                            source=where)
    return tuple(domains)


def _check_tables(data: dict, where: str) -> None:
    for key, table, known in (("train", data.get("train", {}), None), ("eval", data.get("eval", {}), _EVAL_KEYS)):
        if not isinstance(table, dict):
            raise LedDepthError(f"[{key}] must be a table", source=where)
        if known is not None and set(table) - known:
            raise LedDepthError(f"unknown [eval] key(s) {', '.join(sorted(set(table) - known))}", source=where)


def check_model(base, source: str) -> None:
    """The model and its model_kwargs, built on torch's meta device (shapes only, no memory)."""
    import torch

    try:
        with torch.device("meta"):   # a stand-in reference image: its size is the data's, known later
            base.model_of(torch.zeros(1, 1) if "reference" in base.extra_channels else None)
    except LedDepthError as exc:
        raise LedDepthError(f"[train] {exc}", source=source) from None


def check_domains(cfg: ReproduceConfig) -> None:
    """Every domain must be an illumination folder of the dataset config."""
    from ledsim.dataset.config import load_config as load_dataset_config

    folders = load_dataset_config(cfg.dataset).illuminations
    missing = [d for d in cfg.domains if d not in folders]
    if missing:
        raise LedDepthError(f"'domains' {', '.join(missing)} not in the dataset's [illuminations] "
                            f"({', '.join(folders)}) of {cfg.dataset}", source=cfg.source)


def base_config(cfg: ReproduceConfig, data_root: Path):
    from .train import TrainConfig
    train = dict(cfg.train)
    preset = train.pop("preset", "paper")
    if not isinstance(preset, str):
        raise LedDepthError(f"[train].preset must be a preset name, got {preset!r}", source=cfg.source)
    train, problem = train_changes(train)
    if problem:
        raise LedDepthError(f"[train]{problem}", source=cfg.source)
    base = TrainConfig.from_preset(preset, root=str(data_root), resume=True, **train)
    try:
        base.check()
    except TypeError as exc:   # a [train] loss = {...} with a key DepthLoss does not take
        raise LedDepthError(f"[train] {exc}", source=cfg.source) from None
    return base


# what reproduce sets per run: a config may not
MANAGED = {"root", "out", "seed", "resume", "train_illumination", "val_illumination", "fraction", "hb_share", "mix_from"}


def train_changes(train: dict) -> tuple[dict, str]:
    """TrainConfig changes from a TOML table ("none" crop / size as None), and what is wrong with them
    ('' when nothing; else the text after a table's name, e.g. ".epochs must be a whole number")."""
    from .train import TrainConfig
    bad = set(train) - (set(TrainConfig.__dataclass_fields__) - MANAGED)
    if bad:
        return train, f" unknown or reproduce-managed key(s) {', '.join(sorted(bad))}"
    train = {k: (None if k in ("crop", "size") and isinstance(v, str) and v.lower() == "none" else v)
             for k, v in train.items()}
    for key, value in train.items():
        problem = _train_type_problem(key, value, getattr(TrainConfig(), key))
        if problem:
            return train, f".{key} must be {problem}, got {value!r}"
    return train, ""


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _train_type_problem(key: str, value, default) -> str:
    """What a [train] value must be, typed like TrainConfig's default ('' when it is): TOML gives
    any type, where the train CLI's parser already typed each option."""
    if key in ("crop", "size"):
        ok = value is None or _is_int(value) or (isinstance(value, list) and len(value) == 2
                                                 and all(_is_int(x) for x in value))
        return "" if ok else "a whole number of pixels, [height, width] or \"none\""
    if key == "roi_box":
        ok = isinstance(value, list) and len(value) == 4 and all(_is_int(x) for x in value)
        return "" if ok else "[y0, y1, x0, x1] in whole pixels"
    if key == "max_steps" or isinstance(default, bool) or _is_int(default):
        kind = (bool, "true or false") if isinstance(default, bool) else (int, "a whole number")
        ok = isinstance(value, bool) if kind[0] is bool else _is_int(value)
        return "" if ok else kind[1]
    if isinstance(default, float):
        ok = (_is_int(value) or isinstance(value, float)) and math.isfinite(value)
        return "" if ok else "a finite number"
    if isinstance(default, tuple):   # TOML arrays; TrainConfig.check judges the items
        return "" if isinstance(value, (list, tuple)) else "a list"
    if default is None:              # an optional table (input): TrainConfig.check judges it
        return ""
    return "" if isinstance(value, type(default)) else f"a {type(default).__name__}"


def plan_runs(cfg: ReproduceConfig) -> list[Run]:
    """The runs in the order that gets the headline first."""
    hb, pattern = cfg.domains[:2]
    runs = [Run(f"{d}_s{s}", s, d) for s in cfg.seeds for d in cfg.domains]
    for s in (cfg.fraction_seeds if cfg.fraction_seeds is not None else cfg.seeds):
        runs += [Run(f"{d}_{_pct(f)}pct_s{s}", s, d, fraction=f) for f in cfg.fractions for d in (hb, pattern)]
    runs += [Run(f"mix{_pct(h)}pct_s{s}", s, None, hb_share=h) for h in cfg.hb_shares
             for s in (cfg.mix_seeds if cfg.mix_seeds is not None else cfg.seeds)]
    runs += [Run(f"{f.name}/{d}_s{s}", s, d, factor=f.name, folder=f.folders.get(d))
             for f in cfg.factors for s in cfg.seeds for d in (hb, pattern) if f.changes(d)]
    return runs


def run_base(cfg: ReproduceConfig, base, run: Run):
    """The TrainConfig a run starts from: the baseline's, with its factor's changes."""
    factor = next((f for f in cfg.factors if f.name == run.factor), None)
    return base if factor is None else factor_study.run_config(base, factor, run.illumination)


EVAL_DEFAULT_MASKS = ("roi", "oroi", "full")


def eval_options(cfg: ReproduceConfig, base, progress: bool):
    """The [eval] table as EvalOptions, every key checked (one line naming it)."""
    from ledsim.errors import LedsimError
    from ledsim.io.fields import Table

    from .evaluate import EvalOptions
    try:
        t = Table(cfg.eval, "[eval]", _EVAL_KEYS)
        # bins of 0.1 m already resolve depth finer than any metric here reports
        step = t.number("bin_size", 10.0, minimum=0.1, maximum=base.max_depth)
        masks = t.get("masks", list(EVAL_DEFAULT_MASKS))
        if not isinstance(masks, list) or not masks or not all(isinstance(m, str) for m in masks):
            raise LedDepthError(f"[eval].masks must be a list of mask names, got {masks!r}")
        opts = EvalOptions(masks=tuple(masks), reduction=t.string("reduction", "pooled", what="a reduction name"),
                           bin_edges=tuple(_bin_edges(step, base.max_depth)), batch_size=t.integer("batch_size", 8, 1),
                           workers=t.integer("workers", base.workers, 0), device=base.device, roi_box=base.roi_box,
                           sky_mask=base.sky_mask, n_examples=0, progress=progress)
        t.integer("examples", 0, 0)
        opts.check()
    except LedsimError as exc:
        text = str(exc)
        raise LedDepthError(text if text.startswith("[eval]") else f"[eval] {text}", source=cfg.source) from None
    return opts


def _bin_edges(step: float, max_depth: float) -> list[float]:
    return [i * step for i in range(int(math.ceil(max_depth / step - 1e-9)))] + [max_depth]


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
    _write_json(cache, {"fingerprint": fingerprint, "stats": stats})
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


def cross_pairs(domains) -> list[tuple[str, str]]:
    """(train, test) pairs of the report: every in-domain pair, the baseline vs each pattern domain."""
    hb = domains[0]
    return [(tr, te) for tr in domains for te in domains if tr == te or hb in (tr, te)]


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
        _write_json(cache, {"stamp": stamp, "result": out[dom]})
    return out


# -- report ------------------------------------------------------------------------------------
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
    _write_json(rep / "results.json", summary)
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
                  f"(paper, NSDD: {100 * hl['paper_relative_change']:+.1f} %); Welch t = {hl['welch_t']:.2f}.", ""]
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
            lines.append(f"| {_pct(f)} % | {_fmt(eff[hb][i][1])} | {_fmt(eff[pattern][i][1])} |")
    if summary["mix_roi_rmse"]:
        lines += ["", f"## Mixed domain (share of {hb} frames; ROI RMSE, m)", "",
                  f"| {hb} share | test {hb} | test {pattern} |", "|---:|---:|---:|"]
        for h, v in summary["mix_roi_rmse"].items():
            lines.append(f"| {_pct(float(h))} % | {_fmt(v[hb])} | {_fmt(v[pattern])} |")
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
            _write_json(self.path, self.data)


def _plain(value):
    return dataclasses.asdict(value) if dataclasses.is_dataclass(value) else value


def _write_json(path: Path, data) -> None:
    from ledsim.io import atomic_write_text
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(data, indent=2, default=str) + "\n")
