"""Training loop with the paper's defaults: AdamW, lr 1e-3, batch 32, 70 epochs, best epoch by
validation RMSE. Resumable: ``last.pt`` holds model, optimizer, RNG states and epoch; the shuffle
order of epoch k depends only on (seed, k), so a resumed run equals an uninterrupted one.

Under ``torchrun`` (WORLD_SIZE > 1) it trains with DistributedDataParallel: the global batch is
split over the processes, validation sums are all-reduced, rank 0 writes logs and checkpoints.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import random
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch.utils.data import DataLoader, Dataset, Sampler, Subset

from ledsim.io import atomic_write_text

from .data import DepthDataset, InMemory, mixed_frames, split_frames, subset, window_info
from .errors import LedDepthError
from .inputs import input_loader
from .losses import DepthLoss
from .masks import LIT_MASKS, MASKS, ROAD_USER_MASKS, region_mask
from .metrics import KEYS, MetricAccumulator
from .models import make_model, n_parameters
from .models.position import channel_count
from .protocol import Protocol

# Road users' pixels are an evaluation region: many batches hold none, and a loss or a best-epoch pick
# on them would train for the few frames that do.
TRAIN_MASKS = tuple(m for m in MASKS if m not in ROAD_USER_MASKS)

PRESETS = {
    # the paper's setting (the defaults of TrainConfig)
    "paper": {},
    # trains on a 2-core CPU in minutes per epoch on a few hundred frames (NCHW fp32: neither
    # channels_last nor bf16 was faster on this project's CPU, docs/led_depth.md "Training speed")
    "cpu": {"model": "unet_small", "epochs": 10, "batch_size": 8, "size": 160, "workers": 2},
    # seconds, for smoke tests on tiny frames (no crop)
    "tiny": {"model": "unet_tiny", "epochs": 3, "batch_size": 4, "crop": None, "size": 32, "workers": 0},
}

DEFAULT_WORKERS = 4


def default_workers() -> int:
    """DataLoader workers when none are asked for: 4, or fewer where fewer CPUs are available
    (more workers than CPUs only contend, and torch warns about it)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:   # no affinity on this OS
        cpus = os.cpu_count() or 1
    return max(1, min(DEFAULT_WORKERS, cpus))


@dataclass
class TrainConfig:
    root: str = ""
    out: str = "runs/led_depth"
    train_illumination: str = "Pattern"       # a folder, or several joined by ',' (evenly mixed: data.even_mix)
    val_illumination: str | None = None      # default: the training illumination
    hb_share: float | None = None            # mixed domain: this share of the frames from mix_from,
    mix_from: str = "HB"                     # the rest from train_illumination
    fraction: float = 1.0                    # share of the training set used (data efficiency)
    train_split: str = "train"
    val_split: str = "val"
    model: str = "unet"
    model_kwargs: dict = field(default_factory=dict)
    epochs: int = 70
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 0.01               # AdamW's default
    crop: int | tuple | None = 640
    size: int | tuple | None = 320
    max_depth: float = 100.0
    depth_resize: str = "bilinear"
    sky_mask: bool = False
    loss: dict = field(default_factory=dict)  # DepthLoss kwargs; {} = the paper's
    train_mask: str = "full"                 # "roi": the paper's ROI-only training
    val_mask: str = "full"                   # region whose RMSE selects the best epoch
    curve_masks: tuple = ()                  # regions whose validation RMSE log.csv records every epoch
    snapshot_epochs: tuple = ()              # after these epochs, best.pt so far is kept as best_e<NNN>.pt
    roi_box: tuple | None = None
    workers: int = field(default_factory=default_workers)   # 4, never above the CPUs available
    seed: int = 0
    device: str = "auto"
    resume: bool = False
    tensorboard: bool = False
    progress: bool = True
    cache: bool = False                      # keep decoded samples in memory
    max_steps: int | None = None             # cap on batches per epoch (benchmarks, smoke runs)
    # the image recomposed from the HDR components, e.g. {k_scene = 1, k_ego = 1, camera = "rig"}
    # (led_depth/inputs.py); None: ldr_color as the dataset wrote it
    input: dict | None = None
    # how the training step computes (benchmarks/bench_train.py, docs/led_depth.md "Training speed")
    precision: str = "auto"                  # fp32 | bf16 (autocast) | auto: bf16 where the device has it natively
    channels_last: bool = False              # NHWC memory layout for model and batches
    # position channels appended to the image (led_depth/models/position.py), e.g. ["xy"]
    extra_channels: tuple = ()

    @classmethod
    def from_preset(cls, preset: str = "paper", **overrides) -> "TrainConfig":
        if preset not in PRESETS:
            raise LedDepthError(f"unknown preset {preset!r}; choose from {', '.join(PRESETS)}")
        return cls(**{**PRESETS[preset], **overrides})

    def model_of(self, reference=None) -> torch.nn.Module:
        """A fresh network of this config (weights from ``seed_everything``'s generator);
        ``reference``: the pattern's reference image when ``extra_channels`` has one."""
        return make_model(self.model, tuple(self.extra_channels), reference, max_depth=self.max_depth,
                          **self.model_kwargs)

    def reference(self):
        """The training folder's reference image (led_depth.reference) if the model takes one, else None."""
        if "reference" not in self.extra_channels:
            return None
        from .reference import reference_image
        return reference_image(self.root, self.train_illumination, self.protocol())

    def protocol(self) -> Protocol:
        return Protocol(crop=self.crop, size=self.size, max_depth=self.max_depth,
                        depth_resize=self.depth_resize, sky_mask=self.sky_mask)

    def check(self) -> None:
        for name in ("train_mask", "val_mask"):
            if getattr(self, name) not in TRAIN_MASKS:
                raise LedDepthError(f"{name.replace('_', ' ')} must be one of {', '.join(TRAIN_MASKS)}")
        if isinstance(self.curve_masks, str) or not all(m in TRAIN_MASKS for m in self.curve_masks):
            raise LedDepthError(f"curve masks must be a list of {', '.join(TRAIN_MASKS)}, not {self.curve_masks!r}")
        if isinstance(self.snapshot_epochs, (str, int)) or not all(
                isinstance(e, int) and not isinstance(e, bool) and e >= 1 for e in self.snapshot_epochs):
            raise LedDepthError(f"snapshot epochs must be a list of epoch numbers >= 1, not {self.snapshot_epochs!r}")
        if self.epochs < 1 or self.batch_size < 1 or not self.lr > 0:
            raise LedDepthError("epochs, batch size and learning rate must be positive")
        for name in ("lr", "weight_decay", "max_depth", "fraction", "hb_share"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise LedDepthError(f"{name.replace('_', ' ')} must be a finite number, not {v!r}")
        if not 0 < self.fraction <= 1 or (self.hb_share is not None and not 0 <= self.hb_share <= 1):
            raise LedDepthError(f"training fraction must be in (0, 1] and HB share in [0, 1], not "
                                f"{self.fraction} / {self.hb_share}")
        if self.weight_decay < 0:
            raise LedDepthError(f"weight decay must be >= 0, not {self.weight_decay}")
        if self.workers < 0 or (self.max_steps is not None and self.max_steps < 1):
            raise LedDepthError("workers must be >= 0 and max steps >= 1")
        if self.precision not in PRECISIONS or not isinstance(self.channels_last, bool):
            raise LedDepthError(f"precision must be one of {', '.join(PRECISIONS)} and channels_last true or "
                                f"false, not {self.precision!r} / {self.channels_last!r}")
        self.protocol()
        channel_count(self.extra_channels)
        DepthLoss(**self.loss)
        input_loader(self.input)


# -- the training step: precision and memory layout --------------------------------------------
PRECISIONS = ("auto", "fp32", "bf16")


def cpu_flags(path: str = "/proc/cpuinfo") -> set[str]:
    """The CPU's feature flags (Linux); empty where the file cannot be read."""
    try:
        with open(path) as fh:
            for line in fh:
                if line.startswith("flags"):
                    return set(line.partition(":")[2].split())
    except OSError:
        pass
    return set()


def native_bf16(device: torch.device) -> bool:
    """Whether the device computes bfloat16 in hardware. A CPU without AVX512-BF16 or AMX converts
    to float32 and back around every kernel, which makes autocast slower than float32 there."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    return device.type == "cpu" and bool(cpu_flags() & {"avx512_bf16", "amx_bf16"})


def resolve_precision(precision: str, device: torch.device) -> str:
    if precision == "auto":
        return "bf16" if native_bf16(device) else "fp32"
    return precision


def train_step(model, opt, criterion, img, gt, mask=None, precision: str = "fp32",
               channels_last: bool = False) -> dict:
    """One AdamW step; returns the loss terms. With bf16 only the forward pass runs under autocast
    (weights, gradients and optimizer state stay float32); the loss is taken in float32, as its
    logarithms and normals would lose digits in bfloat16."""
    if channels_last:
        img = img.contiguous(memory_format=torch.channels_last)
    with torch.autocast(img.device.type, dtype=torch.bfloat16, enabled=precision == "bf16"):
        pred = model(img)
    terms = criterion(pred.float(), gt, mask)
    opt.zero_grad(set_to_none=True)
    terms["loss"].backward()
    opt.step()
    return terms


# -- reproducibility --------------------------------------------------------------------------
def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2 ** 32)
    torch.manual_seed(seed)


def rng_state() -> dict:
    s = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        s["cuda"] = torch.cuda.get_rng_state_all()
    return s


def set_rng_state(s: dict) -> None:
    random.setstate(s["python"])
    np.random.set_state(s["numpy"])
    torch.set_rng_state(s["torch"])
    if "cuda" in s and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(s["cuda"])


class EpochSampler(Sampler):
    """Shuffles with a generator seeded by (seed, epoch): the order never depends on history.
    With ``world > 1`` each rank takes every world-th index (DistributedSampler's contract)."""

    def __init__(self, n: int, seed: int, shuffle: bool = True, rank: int = 0, world: int = 1):
        self.n, self.seed, self.shuffle, self.rank, self.world, self.epoch = n, seed, shuffle, rank, world, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __iter__(self):
        if self.shuffle:
            g = torch.Generator().manual_seed(self.seed * 100003 + self.epoch)
            order = torch.randperm(self.n, generator=g).tolist()
        else:
            order = list(range(self.n))
        if self.world > 1:  # pad so every rank gets the same number of batches
            order += order[: (-len(order)) % self.world]
        return iter(order[self.rank::self.world])

    def __len__(self):
        return -(-self.n // self.world)


# -- data ----------------------------------------------------------------------------------------
def make_datasets(cfg: TrainConfig) -> tuple[Dataset, Dataset]:
    proto = cfg.protocol()
    lit = any(m in LIT_MASKS for m in (cfg.train_mask, cfg.val_mask, *cfg.curve_masks))
    if cfg.hb_share is not None:
        train_frames = mixed_frames(cfg.root, cfg.train_split, hb_share=cfg.hb_share, hb=cfg.mix_from,
                                    pattern=cfg.train_illumination, seed=cfg.seed)
    else:
        train_frames = split_frames(cfg.root, cfg.train_illumination, cfg.train_split, seed=cfg.seed, require_uv=lit)
    train_frames = subset(train_frames, cfg.fraction, seed=cfg.seed)
    val_frames = split_frames(cfg.root, cfg.val_illumination or cfg.train_illumination, cfg.val_split,
                              seed=cfg.seed, require_uv=lit)
    # cache: InMemory keeps the finished samples, smaller than the HDR components
    tr, va = (DepthDataset(frames, proto, with_lit=lit, inputs=input_loader(cfg.input))
              for frames in (train_frames, val_frames))
    if cfg.cache:
        tr, va = InMemory(tr), InMemory(va)
    return tr, va


def loss_mask(batch: dict, kind: str, sky_mask: bool, box=None) -> torch.Tensor | None:
    if kind == "full" and not sky_mask:
        return None
    m = region_mask(kind, batch["depth"].shape, lit=batch.get("lit"), box=box).to(batch["depth"].device)
    return m & batch["valid"] if sky_mask else m


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(name)
    except RuntimeError:
        raise LedDepthError(f"bad device {name!r}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise LedDepthError("device 'cuda' asked for but no GPU is available")
    return dev


@torch.no_grad()
def predict(model: torch.nn.Module, image: torch.Tensor, max_depth: float) -> torch.Tensor:
    return model(image).clamp(1e-3, max_depth)


@torch.no_grad()
def validate(model, loader, device, cfg: TrainConfig, world: int = 1) -> dict:
    """Metrics on ``cfg.val_mask``, plus ``<mask>_rmse`` for every curve mask (learning curves)."""
    model.eval()
    regions = (cfg.val_mask, *[m for m in cfg.curve_masks if m != cfg.val_mask])
    accs = {kind: MetricAccumulator() for kind in regions}
    for batch in loader:
        pred = predict(model, batch["image"].to(device, non_blocking=True), cfg.max_depth).cpu()
        for kind, acc in accs.items():
            mask = region_mask(kind, batch["depth"].shape, lit=batch.get("lit"), box=cfg.roi_box)
            if cfg.sky_mask:
                mask = mask & batch["valid"]
            acc.update(pred, batch["depth"], mask)
    if world > 1:
        for acc in accs.values():
            s = acc.sums.to(device)
            dist.all_reduce(s)
            acc.sums = s.cpu()
    val = accs[cfg.val_mask].compute()
    val.update({f"{kind}_rmse": accs[kind].compute()["rmse"] for kind in cfg.curve_masks})
    return val


# -- checkpoints ---------------------------------------------------------------------------------
def _unwrap(model):
    return model.module if hasattr(model, "module") else model


def save_checkpoint(path: Path, **state) -> None:
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


def load_checkpoint(path, map_location="cpu") -> dict:
    path = Path(path)
    if not path.is_file():
        raise LedDepthError("checkpoint not found", source=str(path))
    try:
        return torch.load(path, map_location=map_location, weights_only=False)
    except Exception as exc:  # a truncated or foreign file
        raise LedDepthError(f"not a led_depth checkpoint ({type(exc).__name__})", source=str(path)) from None


def model_from_checkpoint(path, device="cpu") -> tuple[torch.nn.Module, TrainConfig]:
    ck = load_checkpoint(path)
    cfg = TrainConfig(**ck["config"])
    model = cfg.model_of(ck["model"].get("reference"))
    model.load_state_dict(ck["model"])
    return model.to(device).eval(), cfg


LOG_FIELDS = ["epoch", "loss", "loss_depth", "loss_grad", "loss_normal",
              *[f"val_{k}" for k in KEYS], "lr", "seconds", "train_images_per_s"]


def _write_log(path: Path, history: list[dict]) -> None:
    curves = [k for k in (history[0] if history else {}) if k.endswith("_rmse") and k not in LOG_FIELDS]
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, LOG_FIELDS + curves, extrasaction="ignore")
        w.writeheader()
        w.writerows(history)
    os.replace(tmp, path)


def _norm(v):
    """Compare config values whatever their sequence type (tuple in memory, list from JSON)."""
    if isinstance(v, (tuple, list)):
        return [_norm(x) for x in v]
    if isinstance(v, dict):
        return {k: _norm(x) for k, x in v.items()}
    return v


# Options that change how a run is executed or for how long, never what it learns from: a resume
# may change these. Every other TrainConfig field is the training protocol and must match.
# Precision and memory layout are run options like the device: they change rounding, not the protocol.
RUN_ONLY = {"out", "resume", "progress", "tensorboard", "workers", "device", "cache", "epochs", "curve_masks",
            "snapshot_epochs", "precision", "channels_last"}


def protocol_changes(saved: dict, cfg: TrainConfig) -> str:
    """'key (checkpoint -> this run), ...' for every protocol field that differs; '' if none."""
    now, defaults = dataclasses.asdict(cfg), dataclasses.asdict(TrainConfig())
    diffs = []
    for key in sorted(set(now) - RUN_ONLY):
        # a field newer than the checkpoint was added with the old behaviour as its default
        a, b = saved.get(key, defaults[key]), now[key]
        if key == "root":   # the same folder, however it was spelled, or moved together with the run
            if os.path.abspath(str(a)) == os.path.abspath(str(b)) or (
                    saved.get("out") and cfg.out and _from_run(a, saved["out"]) == _from_run(b, cfg.out)):
                continue
        if _norm(a) != _norm(b):
            diffs.append(f"{key} ({a!r} -> {b!r})")
    return ", ".join(diffs)


# -- the loop: setup -> resume -> (train epoch -> validate -> save) per epoch ----------------------
@dataclass
class _Process:
    """Where this process trains: its device and its place among the DDP processes."""
    device: torch.device
    rank: int = 0
    world: int = 1
    own_group: bool = False   # this call started the process group (and ends it)


def _setup_process(cfg: TrainConfig) -> _Process:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    proc = _Process(resolve_device(cfg.device), world=world)
    if world > 1:
        if not dist.is_initialized():
            dist.init_process_group("nccl" if proc.device.type == "cuda" else "gloo")
            proc.own_group = True
        proc.rank = dist.get_rank()
        if proc.device.type == "cuda":
            proc.device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", proc.rank)))
            torch.cuda.set_device(proc.device)
    if cfg.batch_size % world:
        raise LedDepthError(f"batch size {cfg.batch_size} is not divisible by {world} processes")
    return proc


def make_output_folder(out: Path, what: str = "run folder") -> None:
    """``out`` as a folder (made with its parents), or one line saying why it cannot be one."""
    if out.exists() and not out.is_dir():
        raise LedDepthError(f"is a file, not a {what}; use another --out", source=str(out))
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LedDepthError(f"cannot create the {what} ({exc.strerror or exc})", source=str(out)) from None


@dataclass
class _Progress:
    """What a resume restores besides the weights: the next epoch, the best so far, the log."""
    start: int = 1
    best: dict = field(default_factory=lambda: {"epoch": 0, "rmse": float("inf")})
    history: list = field(default_factory=list)


def _resume(cfg: TrainConfig, last_path: Path, model, opt, device) -> _Progress:
    """Model, optimizer and RNG states from ``last_path`` when resuming (a fresh start otherwise)."""
    if not (cfg.resume and last_path.is_file()):
        return _Progress()
    ck = load_checkpoint(last_path, map_location=device)
    changed = protocol_changes(ck["config"], cfg)
    if changed:
        raise LedDepthError(f"cannot resume: this run changes {changed}; resume with the same options "
                            f"or use another --out", source=str(last_path))
    model.load_state_dict(ck["model"])
    opt.load_state_dict(ck["optimizer"])
    set_rng_state(ck["rng"])
    return _Progress(ck["epoch"] + 1, ck["best"], ck["history"])


def _distributed(model, proc: _Process):
    if proc.world == 1:
        return model
    from torch.nn.parallel import DistributedDataParallel as DDP

    return DDP(model, device_ids=[proc.device.index] if proc.device.type == "cuda" else None)


def _loaders(cfg: TrainConfig, train_ds: Dataset, val_ds: Dataset, proc: _Process):
    """(epoch sampler, training loader, validation loader); each rank validates every world-th frame."""
    sampler = EpochSampler(len(train_ds), cfg.seed, True, proc.rank, proc.world)
    pin = proc.device.type == "cuda"
    batch = cfg.batch_size // proc.world
    loader = DataLoader(train_ds, batch_size=batch, sampler=sampler, num_workers=cfg.workers,
                        pin_memory=pin, drop_last=False, persistent_workers=cfg.workers > 0)
    val_sub = Subset(val_ds, list(range(proc.rank, len(val_ds), proc.world))) if proc.world > 1 else val_ds
    val_loader = DataLoader(val_sub, batch_size=batch, shuffle=False, num_workers=cfg.workers, pin_memory=pin)
    return sampler, loader, val_loader


def _summary_writer(cfg: TrainConfig, out: Path, rank: int):
    if not (cfg.tensorboard and rank == 0):
        return None
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        raise LedDepthError("--tensorboard needs the optional package 'tensorboard' (pip install tensorboard)") from None
    return SummaryWriter(str(out / "tensorboard"))


def _from_run(root, out) -> str:
    """The data root relative to the run folder: unchanged when both move together (a study folder
    of led-depth reproduce, OUT/data beside OUT/runs/<run>, moved to another path)."""
    return os.path.relpath(os.path.abspath(str(root)), os.path.abspath(str(out)))


def _config_record(cfg: TrainConfig) -> dict:
    cfg_dict = dataclasses.asdict(cfg)
    cfg_dict["root"] = os.path.abspath(cfg.root) if cfg.root else cfg.root   # a resume from another cwd
    cfg_dict["out"] = os.path.abspath(cfg.out) if cfg.out else cfg.out     # where the root was, relative to it
    return cfg_dict


def _train_epoch(model, loader, sampler: EpochSampler, opt, criterion, cfg: TrainConfig, proc: _Process,
                 epoch: int) -> tuple[dict, int, float]:
    """One pass over the training set: (image-weighted loss sums, images seen, seconds)."""
    from tqdm.auto import tqdm

    model.train()
    sampler.set_epoch(epoch)
    sums, n_img, t0 = {"loss": 0.0, "depth": 0.0, "grad": 0.0, "normal": 0.0}, 0, time.perf_counter()
    steps = len(loader) if cfg.max_steps is None else min(len(loader), cfg.max_steps)
    bar = tqdm(total=steps, desc=f"epoch {epoch}/{cfg.epochs}", leave=False,
               disable=not cfg.progress or proc.rank != 0, dynamic_ncols=True)
    for step, batch in enumerate(loader):
        if step >= steps:
            break
        img = batch["image"].to(proc.device, non_blocking=True)
        gt = batch["depth"].to(proc.device, non_blocking=True)
        mask = loss_mask({k: batch[k].to(proc.device) for k in ("depth", "valid", "lit")},
                         cfg.train_mask, cfg.sky_mask, cfg.roi_box)
        terms = train_step(model, opt, criterion, img, gt, mask, cfg.precision, cfg.channels_last)
        b = img.shape[0]
        n_img += b
        for k in sums:
            sums[k] += float(terms[k].detach()) * b
        bar.update(1)
        bar.set_postfix(loss=f"{sums['loss'] / n_img:.4f}")
    bar.close()
    return sums, n_img, time.perf_counter() - t0


def _epoch_row(epoch: int, sums: dict, n_img: int, seconds: float, val: dict, opt, world: int,
               curve_masks=()) -> dict:
    """One line of log.csv."""
    return {"epoch": epoch, "loss": sums["loss"] / n_img, "loss_depth": sums["depth"] / n_img,
            "loss_grad": sums["grad"] / n_img, "loss_normal": sums["normal"] / n_img,
            **{f"val_{k}": val[k] for k in KEYS}, **{f"val_{m}_rmse": val[f"{m}_rmse"] for m in curve_masks},
            "lr": opt.param_groups[0]["lr"],
            "seconds": seconds, "train_images_per_s": n_img * world / seconds}


def _save(out: Path, cfg_dict: dict, model, opt, epoch: int, progress: _Progress, val: dict, improved: bool) -> None:
    """best.pt when the epoch improved, last.pt (with optimizer and RNG states) always, and log.csv."""
    state = {"config": cfg_dict, "model": _unwrap(model).state_dict(), "epoch": epoch, "best": progress.best,
             "history": progress.history, "val": val}
    if improved:
        save_checkpoint(out / "best.pt", **state)
    save_checkpoint(out / "last.pt", **state, optimizer=opt.state_dict(), rng=rng_state())
    _write_log(out / "log.csv", progress.history)


def snapshot_path(out: Path, epoch: int) -> Path:
    """The best checkpoint of the first ``epoch`` epochs (``snapshot_epochs``): the same run cut short."""
    return Path(out) / f"best_e{epoch:03d}.pt"


def _report(writer, cfg: TrainConfig, row: dict, improved: bool) -> None:
    """The epoch's row to tensorboard and, with progress on, one line to the terminal."""
    from tqdm.auto import tqdm

    if writer:
        for k, v in row.items():
            if k != "epoch":
                writer.add_scalar(k, v, row["epoch"])
    if cfg.progress:
        tqdm.write(f"epoch {row['epoch']}: loss {row['loss']:.4f}  val RMSE {row['val_rmse']:.3f}"
                   f"{'  (best)' if improved else ''}")


def train(cfg: TrainConfig, datasets: tuple[Dataset, Dataset] | None = None) -> dict:
    """Train; returns {'best_epoch', 'best_rmse', 'history', 'best', 'last', 'parameters'}."""
    cfg.check()
    proc = _setup_process(cfg)
    cfg = dataclasses.replace(cfg, precision=resolve_precision(cfg.precision, proc.device))  # recorded as used
    out = Path(cfg.out)
    if proc.rank == 0:
        make_output_folder(out)
    train_ds, val_ds = datasets or make_datasets(cfg)
    if len(train_ds) == 0 or len(val_ds) == 0:
        raise LedDepthError("empty training or validation set")
    reference = cfg.reference()   # rendered before the seed: the weights' draws stay those of a plain model
    seed_everything(cfg.seed)
    model = cfg.model_of(reference).to(proc.device)
    if cfg.channels_last:
        model = model.to(memory_format=torch.channels_last)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    criterion = DepthLoss(**cfg.loss)
    progress = _resume(cfg, out / "last.pt", model, opt, proc.device)
    ddp_model = _distributed(model, proc)
    sampler, loader, val_loader = _loaders(cfg, train_ds, val_ds, proc)
    writer = _summary_writer(cfg, out, proc.rank)
    cfg_dict = _config_record(cfg)
    if proc.rank == 0:   # + whether the data came pre-windowed (no second crop); not a TrainConfig field
        run_info = {**cfg_dict, **window_info(getattr(train_ds, "frames", None), cfg.protocol())}
        atomic_write_text(out / "config.json", json.dumps(run_info, indent=2, default=str))
    for epoch in range(progress.start, cfg.epochs + 1):
        sums, n_img, seconds = _train_epoch(ddp_model, loader, sampler, opt, criterion, cfg, proc, epoch)
        val = validate(model, val_loader, proc.device, cfg, proc.world)
        row = _epoch_row(epoch, sums, n_img, seconds, val, opt, proc.world, cfg.curve_masks)
        progress.history.append(row)
        improved = val["rmse"] < progress.best["rmse"]
        if improved:
            progress.best = {"epoch": epoch, "rmse": val["rmse"]}
        if proc.rank == 0:
            _save(out, cfg_dict, model, opt, epoch, progress, val, improved)
            if epoch in cfg.snapshot_epochs:
                snapshot_path(out, epoch).write_bytes((out / "best.pt").read_bytes())
            _report(writer, cfg, row, improved)
    if writer:
        writer.close()
    if proc.own_group:
        dist.barrier()
        dist.destroy_process_group()
    return {"best_epoch": progress.best["epoch"], "best_rmse": progress.best["rmse"], "history": progress.history,
            "rank": proc.rank, "world": proc.world, "best": str(out / "best.pt"), "last": str(out / "last.pt"),
            "parameters": n_parameters(model)}
