"""Lens glare: bloom and veiling glare of bright sources, as one point-spread function applied to
the radiometric render (cd/m^2) before the sensor.

    PSF = (1 - f) * core + f * tail,   tail(theta) ~ (1 + (theta / theta_k)^2)^(-3/2)

``core`` is a Gaussian of ``core_sigma_px`` (a delta when 0): the lens's own blur. ``tail`` is the
veiling-glare spread of scattering at lens surfaces, coatings and the barrel: flat inside the knee
theta_k, falling as theta^-3 beyond (the shape measured for camera lenses by Talvala et al. 2007,
"Veiling glare in high dynamic range imaging", and for the ISO 9358 veiling glare index, where f
is 1-5 % for photographic lenses). Its encircled energy within theta is analytic,
1 - (1 + (theta / theta_k)^2)^(-1/2), so the tail is cut at ``tail_extent_deg`` and renormalised:
the discrete PSF sums to 1 (light is moved, never made). Each kernel pixel is integrated over its
area (4 x 4 sub-samples) so the sub-pixel knee is not under-sampled. Convolution by FFT
(scipy.signal.fftconvolve), the kernel built once per (config, image size).
"""
from __future__ import annotations

import functools

import numpy as np

from ..errors import LedsimError
from .config import GlareConfig

SUPERSAMPLE = 4


def tail_encircled_energy(theta_deg, knee_deg: float) -> np.ndarray:
    """Share of the (uncut) tail's energy within ``theta``: 1 - (1 + (theta/knee)^2)^-1/2."""
    return 1.0 - 1.0 / np.sqrt(1.0 + (np.asarray(theta_deg, float) / knee_deg) ** 2)


def kernel_radius_px(cfg: GlareConfig, deg_per_px: float) -> int:
    """Half-width (px) of the PSF's square: the tail's cut or four core sigmas, whichever is wider."""
    return max(int(np.ceil(cfg.tail_extent_deg / deg_per_px)), int(np.ceil(4 * cfg.core_sigma_px)), 1)


def check_fits(cfg: GlareConfig, width: int, height: int, fov_h_deg: float) -> None:
    """Refuse a PSF wider than the frame's diagonal (it would only cost memory: no pixel of the
    frame is farther from another), before anything is rendered."""
    if not cfg.enabled:
        return
    radius, diagonal = kernel_radius_px(cfg, fov_h_deg / width), int(np.ceil(np.hypot(width, height)))
    if radius > diagonal:
        raise LedsimError(f"[glare] tail_extent_deg {cfg.tail_extent_deg:g} / core_sigma_px {cfg.core_sigma_px:g} "
                          f"give a {radius} px PSF radius, wider than the {width}x{height} frame's {diagonal} px "
                          f"diagonal; use a smaller tail_extent_deg or core_sigma_px")


@functools.lru_cache(maxsize=4)
def psf(cfg: GlareConfig, deg_per_px: float) -> np.ndarray:
    """The discrete PSF (float64, odd square, sums to 1), for pixels of ``deg_per_px``."""
    radius = kernel_radius_px(cfg, deg_per_px)
    n = 2 * radius + 1
    sub = (np.arange(n * SUPERSAMPLE) + 0.5) / SUPERSAMPLE - radius - 0.5        # sub-sample centres, px
    tail, core = np.empty((n, n)), np.empty((n, n))
    for row in range(n):      # one kernel row of sub-samples at a time: memory n^2, not (4n)^2
        r2 = sub[row * SUPERSAMPLE:(row + 1) * SUPERSAMPLE, None] ** 2 + sub[None, :] ** 2
        t = (1.0 + r2 * (deg_per_px / cfg.tail_knee_deg) ** 2) ** -1.5
        t[r2 > (cfg.tail_extent_deg / deg_per_px) ** 2] = 0.0
        tail[row] = t.reshape(SUPERSAMPLE, n, SUPERSAMPLE).sum(axis=(0, 2))
        if cfg.core_sigma_px > 0:
            core[row] = np.exp(-0.5 * r2 / cfg.core_sigma_px**2).reshape(SUPERSAMPLE, n, SUPERSAMPLE).sum(axis=(0, 2))
    tail /= tail.sum()
    if cfg.core_sigma_px > 0:
        core /= core.sum()
    else:
        core[:] = 0.0
        core[radius, radius] = 1.0
    kernel = (1.0 - cfg.tail_fraction) * core + cfg.tail_fraction * tail
    kernel.setflags(write=False)
    return kernel


def apply_glare(hdr_rgb: np.ndarray, cfg: GlareConfig, fov_h_deg: float) -> np.ndarray:
    """The render as the lens delivers it to the sensor (cd/m^2-equivalent, float32)."""
    from scipy.signal import fftconvolve

    if not cfg.enabled:
        return hdr_rgb
    img = np.nan_to_num(np.asarray(hdr_rgb, np.float32)[..., :3], nan=0.0, posinf=0.0).clip(0.0, None)
    deg_per_px = fov_h_deg / img.shape[1]
    kernel = psf(cfg, deg_per_px).astype(np.float32)
    out = fftconvolve(img, kernel[..., None], mode="same", axes=(0, 1))
    return np.maximum(out, 0.0).astype(np.float32)    # FFT round-off can dip a hair below zero
