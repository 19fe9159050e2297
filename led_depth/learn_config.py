"""The config of ``led-depth learn-pattern`` (TOML), every key typed and checked before any work.

    data = "study_cpu_data.toml"   # the ledsim dataset config the frames were made with (required)
    root = "../out/study/data"     # the dataset it made, with a scene-lights folder (required)
    seed = 0                       # network init, frame order
    frames = 64                    # optional: at most this many frames per split, evenly spaced (memory: docs)

    [pattern]
    init = "checker1.0"            # P at the start: this pattern, clipped to [0.1, 0.9]
    budget = "checker1.0"          # the energy budget: the mean of this pattern's P
    lr = 0.05                      # AdamW learning rate of P's logits (no weight decay)
    glare_rules = true             # hold the pixels that reach zone III / B50L at 0

    [input]                        # what the network sees: camera(k_scene * S + k_ego * image(P))
    k_scene = 1.0
    k_ego = 1.0
    camera = "rig"                 # rig | sensor (led_depth/inputs.py)

    [train]                        # TrainConfig fields, typed like led-depth reproduce's [train]
    preset = "cpu"
    epochs = 10

Paths are relative to the config file.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from ledsim.io.fields import Table

from .errors import LedDepthError
from .inputs import InputSpec

TOP_KEYS = {"data", "root", "seed", "frames", "pattern", "input", "train"}
PATTERN_KEYS = {"init", "budget", "lr", "glare_rules"}
# what learn-pattern decides itself, or cannot do: the lit masks need each frame's headlight_uv under P
MANAGED_TRAIN_KEYS = {"input", "cache", "tensorboard", "progress", "workers", "curve_masks", "snapshot_epochs"}
TRAIN_MASK_CHOICES = ("full", "roi")


@dataclass(frozen=True)
class LearnConfig:
    data: Path                     # the dataset config (absolute)
    root: Path                     # the dataset folder (absolute)
    seed: int
    frames: int | None             # per split; None: all
    init: str
    budget: str
    lr_pattern: float
    glare_rules: bool
    input: InputSpec
    train: object                  # a led_depth.train.TrainConfig
    source: str = ""

    def record(self) -> dict:
        """What the run learns from, as JSON reads it back: a resume must find the same (run
        options aside: train.py's RUN_ONLY)."""
        import json

        from .train import RUN_ONLY

        train = {k: v for k, v in dataclasses.asdict(self.train).items() if k not in RUN_ONLY | {"root"}}
        return json.loads(json.dumps({
            "data": str(self.data), "root": str(self.root), "seed": self.seed, "frames": self.frames,
            "init": self.init, "budget": self.budget, "lr_pattern": self.lr_pattern, "glare_rules": self.glare_rules,
            "input": dataclasses.asdict(self.input), "train": train}))


def load_learn_config(path) -> LearnConfig:
    """Read and check a learn-pattern config; LedDepthError naming the file and the bad key."""
    from ledsim.errors import LedsimError
    from ledsim.io.toml import read_toml

    path = Path(path)
    data = read_toml(path, "learn-pattern config")
    try:
        return parse_learn_config(data, path.resolve().parent, str(path))
    except LedsimError as exc:
        raise LedDepthError(str(exc), source=str(path)) from None


def parse_learn_config(data: dict, base: Path, source: str = "") -> LearnConfig:
    top = Table(data, "", TOP_KEYS)
    paths = {}
    for key in ("data", "root"):
        value = top.string(key, what="a path")
        if not value:
            raise LedDepthError(f"'{key}' is required: " + ("the ledsim dataset config of the frames" if key == "data"
                                                             else "the dataset folder it made"))
        paths[key] = (base / value).resolve()
    seed = top.integer("seed", 0, 0)
    frames = top.integer("frames", None, 1) if "frames" in data else None
    pattern = Table(top.get("pattern", {}), "pattern", PATTERN_KEYS)
    init, budget = (pattern.string(k, "checker1.0", what="a pattern spec") for k in ("init", "budget"))
    lr = pattern.number("lr", 0.05, positive=True, maximum=100.0)
    spec = InputSpec.parse(top.get("input", {}))
    if spec.camera == "log":
        raise LedDepthError("input.camera must be rig or sensor: the log encoding has no straight-through "
                            "gradient in learn-pattern")
    train = train_config(top.get("train", {}), paths["root"], seed, source)
    return LearnConfig(paths["data"], paths["root"], seed, frames, init, budget, lr,
                       pattern.boolean("glare_rules", True), spec, train, source)


def train_config(table, root: Path, seed: int, source: str):
    """The [train] table as a TrainConfig, checked as led-depth reproduce checks its own."""
    from .reproduce_config import ReproduceConfig, base_config, check_model

    if not isinstance(table, dict):
        raise LedDepthError(f"[train] must be a table, got {table!r}")
    managed = sorted(set(table) & MANAGED_TRAIN_KEYS)
    if managed:
        raise LedDepthError(f"[train] key(s) {', '.join(managed)} are learn-pattern's own (input: the [input] table)")
    cfg = base_config(ReproduceConfig(name="learn-pattern", dataset=root, train=dict(table), source=source), root)
    for name in ("train_mask", "val_mask"):
        if getattr(cfg, name) not in TRAIN_MASK_CHOICES:
            raise LedDepthError(f"[train].{name} must be one of {', '.join(TRAIN_MASK_CHOICES)} in learn-pattern "
                                f"(the lit masks would need the learned pattern's own headlight_uv)")
    if cfg.epochs < 1 or cfg.batch_size < 1 or cfg.lr <= 0:
        raise LedDepthError("[train] epochs and batch_size must be at least 1 and lr positive")
    if "reference" in cfg.extra_channels:
        raise LedDepthError("[train].extra_channels 'reference' is a fixed pattern's image: learn-pattern "
                            "changes the pattern (xy is allowed)")
    check_model(cfg, source)
    return dataclasses.replace(cfg, seed=seed, resume=False, progress=False, curve_masks=())
