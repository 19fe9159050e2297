"""Lamp colours: a spectrum (or colour temperature) -> linear sRGB with luminance Y = 1.

Rendering is in linear sRGB where Y (the luminance) carries the photometric quantity, so a
lamp of I candela contributes I * rgb. colour-science does the colorimetry: CIE 1931 2-degree
observer, spectrum -> XYZ -> sRGB (D65 white).
"""
from __future__ import annotations

import functools
import re

import numpy as np

from .errors import LedsimError

# White LED headlamps are ~5,500-6,500 K: CIE LED-B5 is a phosphor-converted blue LED at 6,598 K.
DEFAULT_HEADLAMP_SPECTRUM = "LED-B5"
LUMINANCE_WEIGHTS = np.array([0.2126, 0.7152, 0.0722])  # sRGB / Rec. 709 Y row
# the IEC 61966-2-1 sRGB transfer function: linear below the knee, a 1 / 2.4 power with offset above
SRGB_LINEAR_KNEE = 0.0031308     # the knee as a linear value ...
SRGB_ENCODED_KNEE = 0.04045      # ... and encoded
SRGB_TOE_SLOPE = 12.92
SRGB_GAMMA = 2.4
SRGB_OFFSET = 0.055


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] -> linear, in the input's float type."""
    return np.where(encoded <= SRGB_ENCODED_KNEE, encoded / SRGB_TOE_SLOPE,
                    ((encoded + SRGB_OFFSET) / (1 + SRGB_OFFSET)) ** SRGB_GAMMA)


@functools.lru_cache(maxsize=None)
def spectral_distribution(name: str):
    """A lamp spectrum by name: a CIE illuminant (LED-B5), a colour-science light source, or "6000K"."""
    import colour

    m = re.fullmatch(r"(\d+(?:\.\d+)?)\s*K", name.strip(), flags=re.IGNORECASE)
    if m:
        return colour.sd_blackbody(float(m.group(1)))
    for table in (colour.SDS_ILLUMINANTS, colour.SDS_LIGHT_SOURCES):
        if name in table:
            return table[name]
    raise LedsimError(f"unknown lamp spectrum {name!r} (use a CIE illuminant such as LED-B5, "
                      f"a light source name from colour-science, or a temperature like 6000K)")


@functools.lru_cache(maxsize=None)
def lamp_rgb(spectrum: str = DEFAULT_HEADLAMP_SPECTRUM) -> tuple[float, float, float]:
    """Linear sRGB of the lamp's light, scaled so its luminance is exactly 1."""
    import colour

    xyz = colour.sd_to_XYZ(spectral_distribution(spectrum), k=1)  # absolute scale is irrelevant: normalised below
    rgb = colour.XYZ_to_RGB(xyz / xyz[1], colour.RGB_COLOURSPACES["sRGB"])
    rgb = np.clip(rgb, 0.0, None)
    rgb = rgb / float(LUMINANCE_WEIGHTS @ rgb)
    return tuple(float(c) for c in rgb)


@functools.lru_cache(maxsize=None)
def luminous_efficacy(spectrum: str = DEFAULT_HEADLAMP_SPECTRUM) -> float:
    """Luminous efficacy of radiation in lm/W (photometric <-> radiometric units)."""
    import colour

    return float(colour.luminous_efficacy(spectral_distribution(spectrum)))


def luminance(rgb: np.ndarray, dtype=None) -> np.ndarray:
    """Y of linear sRGB (the first three channels; cd/m^2 for an hdr_color image, cd for lamp
    intensities). The weights are cast to ``dtype``, by default the input's float type: a float32
    image gives a float32 map, whose mean and p99 are what the dataset manifest records."""
    rgb = np.asarray(rgb)
    if dtype is None:
        dtype = rgb.dtype if rgb.dtype.kind == "f" else np.float64
    return rgb[..., :3] @ LUMINANCE_WEIGHTS.astype(dtype)
