"""A `led-depth reproduce` config: the TOML read and checked whole before the first run.

``load_config`` refuses a bad config with one line naming the key (run lists in range and without
repeats, domains against the dataset's folders, every [train] value typed like TrainConfig's
default and checked by it, the model built on torch's meta device, every [eval] key, every factor's
changes); what it returns plans and runs as it is.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from .errors import LedDepthError
from . import factors as factor_study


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

def percent(x: float) -> str:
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
            _, problem = train_changes(f.overrides(dom, base.input), f"[factors.{f.name}]")
            if problem:
                raise LedDepthError(problem, source=cfg.source)
            run = factor_study.run_config(base, f, dom)
            try:
                run.check()
            except (LedDepthError, TypeError) as exc:
                raise LedDepthError(f"[factors.{f.name}] {exc}", source=cfg.source) from None
            check_model(run, cfg.source)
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
    train, problem = train_changes(train, "[train]")
    if problem:
        raise LedDepthError(problem, source=cfg.source)
    base = TrainConfig.from_preset(preset, root=str(data_root), resume=True, **train)
    try:
        base.check()
    except TypeError as exc:   # a [train] loss = {...} with a key DepthLoss does not take
        raise LedDepthError(f"[train] {exc}", source=cfg.source) from None
    return base



# what reproduce sets per run: a config may not
MANAGED = {"root", "out", "seed", "resume", "train_illumination", "val_illumination", "fraction", "hb_share", "mix_from"}

def train_changes(train: dict, table: str = "[train]") -> tuple[dict, str]:
    """TrainConfig changes from a TOML table ("none" crop / size as None), and what is wrong with them
    ('' when nothing), naming the ``table``."""
    from .train import TrainConfig
    bad = set(train) - (set(TrainConfig.__dataclass_fields__) - MANAGED)
    if bad:
        return train, f"unknown or reproduce-managed {table} key(s) {', '.join(sorted(bad))}"
    train = {k: (None if k in ("crop", "size") and isinstance(v, str) and v.lower() == "none" else v)
             for k, v in train.items()}
    for key, value in train.items():
        problem = _train_type_problem(key, value, getattr(TrainConfig(), key))
        if problem:
            return train, f"{table}.{key} must be {problem}, got {value!r}"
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
