"""Denoising the scene's own lights, never the ego lamps: a clean night without touching the pattern.

The scene-lights image of a frame (render/groups.py: ambient fill, street lights, lit windows, other
vehicles) is the noisiest part of a ledsim frame: next-event estimation picks one of ~100 scene
emitters per sample, so at 16 spp a wall lit by one street light gets its light in about one
sample in twenty - the salt noise on the walls of a raw render, which no real camera shows. It is also the part that carries
no pattern: the HD module and the beams are the ego-lamp images, added afterwards and left raw, so
the checker's edges are exactly the renderer's (denoising them fails the contrast test,
docs/render.md).

Three steps, no extra render:
1. Intel Open Image Denoise (its RT filter, HDR mode) on the raw scene-lights image. No feature
   buffers: an albedo AOV is a second kernel to compile per frame, for a small gain in OIDN's
   error (docs/render.md, Denoising: benchmarks/bench_denoise.py).
2. The local energy put back: OIDN treats rare bright samples as outliers and drops their light
   (a few percent of the mean: docs/render.md). The result is rescaled by the ratio
   of raw to denoised luminance, both low-passed over ENERGY_SCALE of the image width: the raw
   image's unbiased mean at that scale, the denoiser's detail below it.
3. Pixels whose centre sees an emitter (sky, lamp heads, lit windows: the ground truth's
   ``emitter`` mask) keep their raw value: directly seen emission is nearly noise-free, and a
   denoiser would smear small bright sources.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter

from ..errors import LedsimError
from ..spectra import luminance

MODES = ("none", "scene-lights")
ENERGY_SCALE = 0.05   # low-pass of the energy correction, in image widths (8 px at 160)
ENERGY_EPS = 1e-6     # cd/m^2: keeps the ratio finite in black regions


def check_mode(mode: str | None) -> str:
    """The denoise mode, checked (and pyoidn importable when one is asked for)."""
    mode = mode or "none"
    if mode not in MODES:
        raise LedsimError(f"denoise must be one of {', '.join(MODES)}, got {mode!r}")
    if mode != "none":
        try:
            import pyoidn  # noqa: F401  (optional: the denoise extra)
        except ImportError:
            raise LedsimError("denoise = 'scene-lights' needs pyoidn (pip install pyoidn)") from None
    return mode


def denoise_scene_lights(raw: np.ndarray, emitter: np.ndarray) -> np.ndarray:
    """The scene-lights image (H, W, 3, cd/m^2) denoised; ``emitter``: (H, W) pixels kept raw."""
    import pyoidn   # optional: the denoise extra

    raw = np.ascontiguousarray(np.maximum(raw, 0.0), np.float32)
    clean = np.maximum(np.asarray(pyoidn.denoise(raw, hdr=True), np.float32), 0.0)
    sigma = max(2.0, ENERGY_SCALE * raw.shape[1])

    def low(img):
        return gaussian_filter(luminance(img).astype(np.float64), sigma, mode="nearest")

    ratio = ((low(raw) + ENERGY_EPS) / (low(clean) + ENERGY_EPS)).astype(np.float32)
    return np.where(np.asarray(emitter, bool)[..., None], raw, clean * ratio[..., None]).astype(np.float32)
