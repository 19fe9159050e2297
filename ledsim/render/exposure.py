"""The exposure of a single render's 8-bit images: which luminance (cd/m^2) maps to white.

``--exposure 5`` fixes the white point for every image; ``--exposure auto`` (``ledsim render``'s
default) meters each illumination's image on its own: the AUTO_PERCENTILE-th percentile of the
luminance of the pixels in the HD module's field (ground truth ``headlight_visible``) maps to white.
Per image because one shared white is set by the brightest image (the high beam on a car ahead)
and leaves the pattern's cells on the road black; the 90th, not the 99th, for the same reason
within an image: a car in the field is its brightest tenth and may clip, the road's cells show. A dataset keeps the rig's fixed white (the pairs
of every frame must share it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import LedsimError
from ..spectra import luminance

AUTO = "auto"
AUTO_PERCENTILE = 90.0


@dataclass(frozen=True)
class Exposure:
    """``white_cd_m2`` for a fixed exposure, None for ``auto`` (metered from the images)."""
    white_cd_m2: float | None = None

    @property
    def auto(self) -> bool:
        return self.white_cd_m2 is None


def parse_exposure(text: str) -> Exposure:
    """``auto`` or a positive, finite white point in cd/m^2."""
    if text.strip().lower() == AUTO:
        return Exposure()
    try:
        white = float(text)
    except ValueError:
        raise LedsimError(f"--exposure must be 'auto' or a white point in cd/m^2, got {text!r}") from None
    if not (math.isfinite(white) and white > 0):
        raise LedsimError(f"--exposure must be a positive, finite luminance in cd/m^2, got {text!r}")
    return Exposure(white)


def metered_white(image: np.ndarray, lit: np.ndarray, fallback_cd_m2: float) -> tuple[float, str]:
    """(white point, which pixels metered it): the percentile over the ``lit`` pixels of the
    (H, W, 3) image; every pixel where nothing is lit; ``fallback_cd_m2`` for a black image."""
    lum = luminance(np.nan_to_num(image, nan=0.0, posinf=0.0, neginf=0.0))
    region = "hd_module_field" if lit.any() else "all_pixels"
    pooled = lum[lit] if lit.any() else lum.ravel()
    white = float(np.percentile(pooled, AUTO_PERCENTILE)) if pooled.size else 0.0
    if not white > 0:
        return float(fallback_cd_m2), "fallback_black_image"
    return float(f"{white:.6g}"), region   # the white point used is the one camera_params.json states


def describe(whites: dict[str, float], regions: dict[str, str]) -> dict:
    """camera_params.json's ``exposure`` of an auto exposure: each illumination's white point."""
    return {"mode": AUTO, "percentile": AUTO_PERCENTILE, "white_cd_m2": dict(whites), "metered": dict(regions)}
