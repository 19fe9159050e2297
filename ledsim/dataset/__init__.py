"""Batch synthesis of pattern / high-beam pairs in the NSDD layout: resumable, parallel, Ray.

    from ledsim.dataset import load_config, generate, verify
    cfg = load_config("configs/default.toml")
    summary = generate(cfg, "out/ds", workers=2)
    problems, n_frames = verify("out/ds")

See docs/dataset.md.
"""
from .config import DatasetConfig, MapConfig, frame_seed, load_config
from .frame import FrameJob, FrameWorker, plan
from .generate import Summary, generate
from .verify import verify

__all__ = ["DatasetConfig", "MapConfig", "frame_seed", "load_config", "FrameJob", "FrameWorker", "plan",
           "Summary", "generate", "verify"]
