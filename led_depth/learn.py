"""``led-depth learn-pattern``: the HD module's control matrix P learned jointly with the depth network.

Each training frame's input is ``camera(k_scene * S + k_ego * image(P))``: S the frame's
scene-lights HDR image (the dataset's ``scene-lights`` folder), image(P) the module's image under P
from the frame's relight capture (led_depth/pattern_image.py), the camera the dataset's own
encoding (led_depth/inputs.py: ``FrameCamera.encode``). The network, its loss and AdamW are
led_depth/train.py's; P's logits are a second parameter group of the same optimizer.

- The camera is a straight-through estimator: the forward pass is the exact 8-bit image the
  dataset writer would make of that HDR image (glare and sensor included when the rig has them);
  the backward pass is the slope of the float exposure and sRGB curve at the encoded value
  (quantisation, glare and sensor noise passed straight through).
- P = free * sigmoid(logit + shift): in [0, 1], each pixel at most the module's own photometry (its
  full-on intensity); ``free`` is 0 on the pixels whose light reaches zone III or B50L
  (learned_pattern.glare_rule_pixels, ``glare_rules = true``); the shift is found by bisection at
  every step so the mean of P is the budget exactly (a projection, not a penalty).
- Captures are made once per frame (one trace of the module's light at the frame's ego seed and
  spp: the samples its true render of a pattern draws) and kept in OUT/captures; the run keeps
  OUT/last.pt after every epoch. Both are written atomically: after SIGTERM or SIGKILL the same
  command resumes.

Writes OUT/pattern.exr (``ledsim render -p image:OUT/pattern.exr``), OUT/pattern.png and
OUT/result.json (energy, zone III, B50L, flux, validation RMSE per epoch, cost in seconds).
"""
from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ledsim.io import atomic_write_text, read_exr
from ledsim.spectra import SRGB_ENCODED_KNEE, SRGB_GAMMA, SRGB_LINEAR_KNEE, SRGB_OFFSET, SRGB_TOE_SLOPE

from .errors import LedDepthError
from .inputs import FrameCamera, read_hdr
from .learn_config import LearnConfig
from .pattern_image import LensOperator, PatternCapture, PatternImage

LEARNED_FOLDER = "Learned"   # the folder name the camera's noise seed takes (a dataset folder of the learned P)
INIT_RANGE = (0.1, 0.9)      # the initial pattern clipped into it: the sigmoid is not saturated at the start
CAPTURE_DIR = "captures"


# -- the control matrix and the camera -------------------------------------------------------------
class ControlMatrix(torch.nn.Module):
    """``P = free * sigmoid(logit + shift)``, its mean held at ``budget`` by the shift."""

    def __init__(self, init: np.ndarray, free: np.ndarray, budget: float):
        super().__init__()
        p0 = np.clip(np.asarray(init, np.float64), *INIT_RANGE)
        self.logit = torch.nn.Parameter(torch.logit(torch.as_tensor(p0, dtype=torch.float32)))
        self.register_buffer("free", torch.as_tensor(free, dtype=torch.float32))
        self.budget = float(budget)

    def shift(self) -> float:
        """The logit shift whose P has mean ``budget`` (the mean grows with the shift: bisection)."""
        logit, free = self.logit.detach().double(), self.free.double()
        lo, hi = -60.0, 60.0
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            if float((free * torch.sigmoid(logit + mid)).mean()) < self.budget:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def forward(self) -> torch.Tensor:
        return self.free * torch.sigmoid(self.logit + self.shift())


def srgb_slope(encoded: torch.Tensor) -> torch.Tensor:
    """d(sRGB value)/d(linear value) at an encoded value in [0, 1] (its linear value decoded);
    0 at full scale, where the exposure clips."""
    linear = torch.where(encoded <= SRGB_ENCODED_KNEE, encoded / SRGB_TOE_SLOPE,
                         ((encoded + SRGB_OFFSET) / (1 + SRGB_OFFSET)) ** SRGB_GAMMA)
    slope = torch.where(linear <= SRGB_LINEAR_KNEE, torch.full_like(linear, SRGB_TOE_SLOPE),
                        ((1 + SRGB_OFFSET) / SRGB_GAMMA) * linear.clamp(min=SRGB_LINEAR_KNEE) ** (1 / SRGB_GAMMA - 1))
    return torch.where(encoded >= 1.0, torch.zeros_like(slope), slope)


class StraightThroughCamera(torch.autograd.Function):
    """HxWx3 cd/m^2 -> HxWx3 in [0, 1]: forward the exact 8-bit encoding, backward the slope of
    exposure and sRGB at the encoded value (see the module's docstring)."""

    @staticmethod
    def forward(ctx, hdr, encode, white_cd_m2):
        out = torch.from_numpy(encode(hdr.detach().cpu().numpy()).astype(np.float32) / np.float32(255.0))
        ctx.save_for_backward(out)
        ctx.white = float(white_cd_m2)
        return out.to(hdr.device)

    @staticmethod
    def backward(ctx, grad):
        (out,) = ctx.saved_tensors
        return grad * srgb_slope(out).to(grad.device) / ctx.white, None, None


# -- frames and their captures ---------------------------------------------------------------------
@dataclass
class LearnFrame:
    """One frame as learn-pattern uses it: S, the module's image under any P, camera, depth."""
    scene: torch.Tensor          # S, (H, W, 3) cd/m^2
    image: PatternImage
    camera: FrameCamera
    depth: torch.Tensor          # (1, h, w) m, capped (the protocol's)
    valid: torch.Tensor          # (1, h, w) bool

    def input(self, texels: torch.Tensor, spec) -> torch.Tensor:
        """The network's input (3, H, W) for the module's texels of P (LensOperator.texels)."""
        module = self.image.matrix(texels.reshape(-1, 1)).reshape(self.scene.shape)
        hdr = spec.k_scene * self.scene + spec.k_ego * module

        def encode(x):
            return self.camera.encode(x, spec.camera, LEARNED_FOLDER)
        return StraightThroughCamera.apply(hdr, encode, self.camera.white_cd_m2).permute(2, 0, 1)


def dataset_source(cfg: LearnConfig):
    """(dataset config, its scene-lights folder), checked against the dataset folder's fingerprint."""
    from ledsim.dataset import load_config
    from ledsim.dataset.generate import read_header, resolve_variant
    from ledsim.headlight.patterns import SCENE_LIGHTS

    data = resolve_variant(load_config(cfg.data))
    if read_header(cfg.root).get("fingerprint") != data.fingerprint():
        raise LedDepthError(f"was not made with {cfg.data.name} (its dataset.json fingerprint differs)",
                            source=str(cfg.root))
    folder = next((k for k, v in data.illuminations.items() if v == SCENE_LIGHTS), None)
    if folder is None:
        raise LedDepthError(f"learn-pattern needs the scene-lights image S: add Scene = \"{SCENE_LIGHTS}\" to "
                            f"[illuminations] and generate again", source=str(cfg.data))
    return data, folder


class CaptureMaker:
    """Makes the frames' captures (a ledsim FrameWorker, Mitsuba loaded on first use)."""

    def __init__(self, data, out: Path):
        from ledsim.dataset import plan

        self.data, self.out, self.worker = data, out, None
        self.jobs = {(j.split, j.map_name, str(j.index)): j for j in plan(data)}

    def make(self, key: tuple, path: Path) -> PatternCapture:
        from ledsim.dataset import FrameWorker
        from ledsim.dataset.frame_scene import frame_scene
        from ledsim.render.relight import capture_hd

        t0 = time.perf_counter()
        job = self.jobs.get(key)
        if job is None:
            raise LedDepthError(f"frame {'/'.join(key)} is not in the dataset config's plan")
        if self.worker is None:
            self.worker = FrameWorker(self.data, "/nonexistent", overlap_io=False)
        w, d = self.worker, self.data
        m = next(m for m in d.maps if (m.split, m.name) == (job.split, job.map_name))
        scene = frame_scene(m, job.index, job.seed, dataset_seed=d.seed, cull=(w.rig, d.window) if d.cull else None)
        capture = PatternCapture.from_hd_capture(capture_hd(w.make_renderer(scene, d.frame_settings(job.seed, w.variant))))
        capture.save(path)
        capture_seconds(self.out, time.perf_counter() - t0)
        return capture


def spread(frames: list, n: int | None) -> list:
    """At most ``n`` of the frames, evenly spaced in their (map, frame) order: every map contributes."""
    if n is None or n >= len(frames):
        return list(frames)
    return [frames[i] for i in np.linspace(0, len(frames) - 1, n).round().astype(int)]


def load_frames(cfg: LearnConfig, split: str, lens: LensOperator, maker: CaptureMaker, folder: str,
                out: Path) -> list[LearnFrame]:
    """The split's frames (at most ``cfg.frames``, :func:`spread`), their captures made where OUT has none."""
    from .data import CAMERA_DIR, check_depth, frame_window, index_frames
    from .inputs import HDR_DIR

    proto, result = cfg.train.protocol(), []
    for f in spread(index_frames(cfg.root, folder, split), cfg.frames):
        map_dir = f.image.parent.parent
        scene = read_hdr(map_dir / HDR_DIR / f"{f.stem}.exr")
        p = proto.for_frame(*scene.shape[:2], frame_window(f))
        if p.out_size(*scene.shape[:2]) != scene.shape[:2]:
            raise LedDepthError(f"learn-pattern trains at the frames' own size: set [train] size = "
                                f"[{scene.shape[0]}, {scene.shape[1]}] and crop = \"none\" (or a dataset [window])")
        depth = read_exr(f.depth).get("Y")
        if depth is None or depth.shape != scene.shape[:2]:
            raise LedDepthError(f"{f}: the depth needs one channel Y of the image's size", source=str(f.depth))
        check_depth(depth, f)
        path = out / CAPTURE_DIR / f.split / f.map / f"{f.stem}.npz"
        capture = PatternCapture.load(path) if path.is_file() else maker.make(f.key, path)
        if (capture.height, capture.width) != scene.shape[:2]:
            raise LedDepthError(f"{f}: the capture is {capture.width}x{capture.height}, the frame "
                                f"{scene.shape[1]}x{scene.shape[0]} (remove {path} to make it again)")
        result.append(LearnFrame(torch.from_numpy(scene), PatternImage(capture, lens),
                                 FrameCamera.read(map_dir / CAMERA_DIR / f"{f.stem}.json"), *p.depth(depth)))
    return result


# -- the loop --------------------------------------------------------------------------------------
@dataclass
class Learner:
    """The network, P and their optimizer; the run's progress (what last.pt holds)."""
    model: torch.nn.Module
    control: ControlMatrix
    opt: torch.optim.Optimizer
    lens: LensOperator
    epoch: int = 0
    history: list = dataclasses.field(default_factory=list)
    seconds: float = 0.0         # training and validation, over every session of the run

    def inputs(self, frames: list[LearnFrame], spec) -> torch.Tensor:
        texels = self.lens.texels(self.control())   # once per batch: one P serves every frame
        return torch.stack([f.input(texels, spec) for f in frames])


def make_learner(cfg: LearnConfig, lens: LensOperator, init: np.ndarray, free: np.ndarray,
                 budget: float, device) -> Learner:
    """The train.py model and loss, AdamW over the network (weight decay) and P's logits (none)."""
    from .train import seed_everything

    t = cfg.train
    seed_everything(cfg.seed)
    model = t.model_of().to(device)
    if t.channels_last:
        model = model.to(memory_format=torch.channels_last)
    control = ControlMatrix(init, free, budget).to(device)
    opt = torch.optim.AdamW([{"params": model.parameters()},
                             {"params": [control.logit], "lr": cfg.lr_pattern, "weight_decay": 0.0}],
                            lr=t.lr, weight_decay=t.weight_decay)
    return Learner(model, control, opt, lens)


def train_epoch(learner: Learner, frames: list[LearnFrame], cfg: LearnConfig, epoch: int, device) -> float:
    """One pass over the training frames in train.py's epoch order; the mean loss."""
    from .losses import DepthLoss
    from .train import EpochSampler, loss_mask, train_step

    t = cfg.train
    criterion, total, n = DepthLoss(**t.loss), 0.0, 0
    sampler = EpochSampler(len(frames), cfg.seed)
    sampler.set_epoch(epoch)
    order = list(sampler)
    starts = range(0, len(order), t.batch_size)
    learner.model.train()
    for step, start in enumerate(starts):
        if t.max_steps is not None and step >= t.max_steps:
            break
        batch = [frames[i] for i in order[start:start + t.batch_size]]
        img = learner.inputs(batch, cfg.input).to(device)
        gt = torch.stack([f.depth for f in batch]).to(device)
        valid = torch.stack([f.valid for f in batch]).to(device)
        mask = loss_mask({"depth": gt, "valid": valid}, t.train_mask, t.sky_mask, t.roi_box)
        terms = train_step(learner.model, learner.opt, criterion, img, gt, mask, t.precision, t.channels_last)
        total, n = total + float(terms["loss"].detach()) * len(batch), n + len(batch)
    return total / max(n, 1)


@torch.no_grad()
def validate(learner: Learner, frames: list[LearnFrame], cfg: LearnConfig, device) -> float:
    """Validation RMSE (m) on ``val_mask`` with the current P."""
    from .masks import region_mask
    from .metrics import MetricAccumulator
    from .train import predict

    t, acc = cfg.train, MetricAccumulator()
    learner.model.eval()
    for start in range(0, len(frames), t.batch_size):
        batch = frames[start:start + t.batch_size]
        pred = predict(learner.model, learner.inputs(batch, cfg.input).to(device), t.max_depth).cpu()
        gt = torch.stack([f.depth for f in batch])
        mask = region_mask(t.val_mask, gt.shape, box=t.roi_box)
        if t.sky_mask:
            mask = mask & torch.stack([f.valid for f in batch])
        acc.update(pred, gt, mask)
    return acc.compute()["rmse"]


def save_state(path: Path, learner: Learner, record: dict) -> None:
    from .train import rng_state, save_checkpoint

    save_checkpoint(path, config=record, model=learner.model.state_dict(), logit=learner.control.logit.detach(),
                    optimizer=learner.opt.state_dict(), epoch=learner.epoch, history=learner.history,
                    seconds=learner.seconds, rng=rng_state())


def refuse_another_config(saved, record: dict, out: Path) -> None:
    """One line naming the keys when OUT's run (its config.json or last.pt) is of another config."""
    if saved != record:
        old = saved if isinstance(saved, dict) else {}
        changed = sorted(k for k in set(old) | set(record) if old.get(k) != record.get(k))
        raise LedDepthError(f"holds a learn-pattern run of another config (changed: {', '.join(changed) or '?'}); "
                            f"use another --out or the same config", source=str(out))


def claim_folder(out: Path, record: dict) -> None:
    """OUT for this run: made, or one of the same config (OUT/config.json, written before any capture)."""
    from .train import make_output_folder

    path = out / "config.json"
    if path.is_file():
        try:
            saved = json.loads(path.read_text())
        except (OSError, ValueError):
            saved = None
        refuse_another_config(saved, record, out)
    make_output_folder(out, "learn-pattern folder")
    atomic_write_text(path, json.dumps(record, indent=2))


def resume_state(path: Path, learner: Learner, record: dict) -> None:
    """Continue from ``path`` (last.pt) when it exists; refuse one of another config."""
    from .train import load_checkpoint, set_rng_state

    if not path.is_file():
        return
    ck = load_checkpoint(path)
    refuse_another_config(ck.get("config"), record, path.parent)
    learner.model.load_state_dict(ck["model"])
    with torch.no_grad():
        learner.control.logit.copy_(ck["logit"])
    learner.opt.load_state_dict(ck["optimizer"])
    set_rng_state(ck["rng"])
    learner.epoch, learner.history, learner.seconds = ck["epoch"], ck["history"], ck["seconds"]


# -- the command -------------------------------------------------------------------------------------
def pattern_of(spec: str, key: str, module) -> np.ndarray:
    """A pattern spec's control matrix on ``module``, or one line naming the key."""
    from ledsim.errors import LedsimError
    from ledsim.headlight import pattern_matrix

    try:
        return pattern_matrix(spec, module)
    except LedsimError as exc:
        raise LedDepthError(f"pattern.{key}: {exc}") from None


def write_results(out: Path, learner: Learner, lamps, rig, cfg: LearnConfig, capture_s: float) -> dict:
    """OUT/pattern.exr, OUT/pattern.png and OUT/result.json of the run's P."""
    from .learned_pattern import energy, flux_lm, projection_values, write_pattern
    from .plots import control_matrix_figure

    with torch.no_grad():
        p = learner.control().cpu().numpy().astype(np.float32)
    spec = write_pattern(out / "pattern.exr", p, lamps.module)
    free = learner.control.free.cpu().numpy() > 0
    result = {
        "pattern": spec, "energy": energy(p), "budget": learner.control.budget, "flux_lm": flux_lm(p, lamps),
        "glare": projection_values(p, lamps, rig),
        # what P = 0 (the contrast floor alone) sends: no pattern sends less toward zone III / B50L
        "glare_at_P0": projection_values(np.zeros_like(p), lamps, rig),
        "pixels_held_off": int((~free).sum()), "epochs": learner.epoch, "history": learner.history,
        "cost_s": {"captures": round(capture_s, 2), "training": round(learner.seconds, 2),
                   "total": round(capture_s + learner.seconds, 2), "torch_threads": torch.get_num_threads()},
        "config": cfg.record(),
    }
    control_matrix_figure(p, free, lamps.module, out / "pattern.png",
                          f"learned P: energy {result['energy']:.4f} (budget {result['budget']:.4f}), "
                          f"{learner.epoch} epochs")
    atomic_write_text(out / "result.json", json.dumps(result, indent=2))
    return result


def capture_seconds(out: Path, add: float = 0.0) -> float:
    """Seconds spent making OUT's captures over every session (OUT/captures/cost.json), ``add`` added."""
    path = out / CAPTURE_DIR / "cost.json"
    try:
        total = float(json.loads(path.read_text())["seconds"]) if path.is_file() else 0.0
    except (OSError, ValueError, KeyError, TypeError):
        total = 0.0
    if add:
        path.parent.mkdir(parents=True, exist_ok=True)
        total += add
        atomic_write_text(path, json.dumps({"seconds": total}))
    return total


def learn_pattern(cfg: LearnConfig, out, *, log=print) -> dict:
    """Train network and P (resuming from OUT/last.pt); write the pattern, figure and result."""
    from ledsim.dataset.config import build_rig
    from ledsim.render import RigLamps

    from .learned_pattern import energy, glare_rule_pixels
    from .train import resolve_device, resolve_precision

    out, t = Path(out), cfg.train
    data, folder = dataset_source(cfg)
    rig = build_rig(data)
    lamps = RigLamps(rig)
    init, budget = pattern_of(cfg.init, "init", lamps.module), energy(pattern_of(cfg.budget, "budget", lamps.module))
    free = ~glare_rule_pixels(lamps, rig) if cfg.glare_rules else np.ones(lamps.module.shape, bool)
    if not 0.0 < budget < free.mean():
        raise LedDepthError(f"pattern.budget: the mean {budget:g} of {cfg.budget} must lie in (0, {free.mean():.4f}), "
                            f"the share of pixels the glare rules leave free")
    device = resolve_device(t.device)
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(t, precision=resolve_precision(t.precision, device)))
    record = cfg.record()
    claim_folder(out, record)
    lens, maker = LensOperator(lamps), CaptureMaker(data, out)
    frames = {split: load_frames(cfg, split, lens, maker, folder, out) for split in (t.train_split, t.val_split)}
    learner = make_learner(cfg, lens, init, free, budget, device)
    resume_state(out / "last.pt", learner, record)
    for epoch in range(learner.epoch + 1, t.epochs + 1):
        t0 = time.perf_counter()
        loss = train_epoch(learner, frames[t.train_split], cfg, epoch, device)
        rmse = validate(learner, frames[t.val_split], cfg, device)
        seconds = time.perf_counter() - t0
        learner.epoch, learner.seconds = epoch, learner.seconds + seconds
        learner.history.append({"epoch": epoch, "loss": loss, "val_rmse": rmse, "seconds": round(seconds, 2)})
        save_state(out / "last.pt", learner, record)
        log(f"epoch {epoch}/{t.epochs}: loss {loss:.4f}  val RMSE {rmse:.3f} m  ({seconds:.1f} s)")
    return write_results(out, learner, lamps, rig, cfg, capture_seconds(out))
