"""The image signal processor: raw digital numbers -> a linear image in cd/m^2 -> 8-bit sRGB.

Black level and mean dark signal subtracted, digital numbers -> electrons (conversion gain) ->
luminance per channel (dividing by each channel's electrons per cd/m^2 is the white balance: with
no spectral sensitivities modelled, the colour matrix is the identity), lens-shading correction
(the inverse of the cos^4 vignetting when the sensor models it), bilinear demosaicing of an RGGB
mosaic. The tone step is the renderer's fixed exposure (``camera.exposure_white_cd_m2`` -> full
scale, clip, IEC 61966-2-1 sRGB, 8 bits): an ideal sensor gives exactly today's LDR image.
"""
from __future__ import annotations

import numpy as np

from .config import SensorConfig
from .lens_glare import apply_glare
from .sensor import RawFrame, electrons_per_cd_m2, expose, relative_illumination

# bilinear demosaicing kernels (each channel's known samples are zero elsewhere)
_K_GREEN = np.array([[0, 1, 0], [1, 4, 1], [0, 1, 0]], np.float32) / 4
_K_RED_BLUE = np.array([[1, 2, 1], [2, 4, 2], [1, 2, 1]], np.float32) / 4


def develop(raw: RawFrame, cfg: SensorConfig, fov_h_deg: float = 120.0) -> np.ndarray:
    """Linear-sRGB estimate of the scene (cd/m^2, float32, (H, W, 3)) from a raw frame."""
    electrons = (raw.dn.astype(np.float32) - np.float32(cfg.black_level_dn)) * np.float32(raw.gain_e_per_dn)
    electrons -= np.float32(cfg.dark_current_e_s * cfg.exposure_ms * 1e-3)
    k = electrons_per_cd_m2(cfg).astype(np.float32)
    h, w = raw.dn.shape[:2]
    if raw.channels is None:
        lum = electrons / k
    else:
        lum = _demosaic(electrons / k[raw.channels], raw.channels)
    vig = relative_illumination(cfg, h, w, fov_h_deg)
    if vig is not None:
        lum /= vig[..., None]
    return lum


def _demosaic(mosaic: np.ndarray, channels: np.ndarray) -> np.ndarray:
    from scipy.ndimage import convolve

    out = np.empty(mosaic.shape + (3,), np.float32)
    for c, kernel in ((0, _K_RED_BLUE), (1, _K_GREEN), (2, _K_RED_BLUE)):
        plane = np.where(channels == c, mosaic, np.float32(0.0))
        # 'mirror' reflects about the edge pixel: the RGGB parity is the same across the border
        out[..., c] = convolve(plane, kernel, mode="mirror")
    return out


def camera_image(hdr_rgb: np.ndarray, cfg: SensorConfig | None, white_cd_m2: float, seed,
                 fov_h_deg: float = 120.0, glare=None) -> tuple[np.ndarray, RawFrame | None]:
    """(what the camera's ISP hands to the sRGB encoder, the raw frame or None): lens glare
    (``glare``, a GlareConfig) then the sensor. Without both: the render itself (an ideal camera)."""
    if glare is not None:
        hdr_rgb = apply_glare(hdr_rgb, glare, fov_h_deg)
    if cfg is None or not cfg.enabled or not cfg.noise:
        return hdr_rgb, None
    raw = expose(hdr_rgb, cfg, white_cd_m2, seed, fov_h_deg)
    return develop(raw, cfg, fov_h_deg), raw
