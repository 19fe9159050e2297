"""A learned control matrix P as a pattern ledsim projects, and the physical limits it must keep.

- :func:`write_pattern`: P as a one-channel float32 OpenEXR (channel ``Y``); ``ledsim render -p
  image:FILE`` then projects exactly P (the image pattern reads ``Y`` of an EXR, clips it to
  [0, 1] and box-resamples it onto the matrix, which at the module's own size is the identity).
"""
from __future__ import annotations

import numpy as np

from .errors import LedDepthError


def check_control(control, shape: tuple) -> np.ndarray:
    """P as float32 (rows, cols), every value finite in [0, 1]; else one LedDepthError naming it."""
    p = np.asarray(control, np.float32)
    if p.shape != tuple(shape):
        raise LedDepthError(f"pattern: a {p.shape} control matrix, the module is {tuple(shape)}")
    if not np.isfinite(p).all() or p.min() < 0.0 or p.max() > 1.0:
        raise LedDepthError("pattern: control values must be finite and within [0, 1] "
                            f"(found {np.nanmin(p):g} .. {np.nanmax(p):g})")
    return p


def write_pattern(path, control, module) -> str:
    """Write P (rows x cols of ``module``) as an EXR pattern file; returns its ``image:`` spec."""
    from ledsim.io import write_exr

    write_exr(path, check_control(control, module.shape))
    return f"image:{path}"
