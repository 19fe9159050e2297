"""When a worker process is replaced by a fresh one: after a number of frames or past a memory budget.

A worker keeps a little memory per distinct render-kernel structure it has compiled (drjit's
in-memory kernel cache is never flushed while a scene may use it), so its resident memory grows
with the structures it meets (docs/dataset.md has the measurements). Workers are recycled every
RECYCLE_FRAMES frames, or as soon as a frame leaves one above RSS_BUDGET_MB (the frame's ``rss_mb``
in its manifest stats): a Ray actor alone, the local process pool whole (it cannot replace one
chosen worker), between frames. One worker rendering in the command's own process (``--workers 1``,
up to RECYCLE_FRAMES frames) is not recycled.
"""
from __future__ import annotations

RECYCLE_FRAMES = 200
# well above what a window worker settles at (docs/dataset.md); 1080p frames need more
# (render/limits.py refuses sizes whose images would not fit): the budget is the worker's, above its images
RSS_BUDGET_MB = 3000.0


def rss_mb() -> float | None:
    """This process's resident memory in MB (Linux ``VmRSS``), None where unknown."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return round(int(line.split()[1]) / 1024, 1)
    except (OSError, ValueError):
        pass
    return None


def worker_spent(frames: int, rss: float | None, *, max_frames: int = RECYCLE_FRAMES,
                 budget_mb: float = RSS_BUDGET_MB) -> bool:
    """Whether a worker that made ``frames`` frames and holds ``rss`` MB is replaced before its next frame."""
    return frames >= max_frames or (rss is not None and rss > budget_mb)
