"""Projector textures for the lamps other road users and street lights carry.

Textures come from ledsim.render.lamps (texels = candela * cos^3, scale 1/pi). Photometry:
``photometry/low_beam_r112.ies`` and ``photometry/street_light.ies`` (type C) when present and
``ledsim.photometry`` can read them; otherwise documented analytic stand-ins (same orders of
magnitude: low beam ~18 kcd peak, 0.3 kcd above the cut-off; tail light 8 cd; street light
~1.5 kcd, ~6 klm). Each texture is computed once per process.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..render.lamps import ProjectorTexture, photometry_texture, projector_texture

REPO = Path(__file__).resolve().parents[2]
PHOTOMETRY_DIR = REPO / "photometry"
TAIL_RGB = (1.0, 0.02, 0.01)


@dataclass
class LampTexture:
    kind: str
    texture: ProjectorTexture
    source: str          # photometry file or "analytic"


def _try_photometry(name: str):
    path = PHOTOMETRY_DIR / name
    if not path.is_file():
        return None
    try:
        from ..photometry import load_photometry
        return load_photometry(path)
    except Exception:  # the photometry package may be absent or still changing: fall back
        return None


def analytic_low_beam(h, v):
    """Right-hand-traffic passing beam: hot spot right-below the axis, 15 deg cut-off step."""
    h = np.asarray(h, float)
    v = np.asarray(v, float)
    cut = np.where(h < 0, -0.57, np.minimum(-0.57 + h * np.tan(np.radians(15)), 1.5))
    core = 17000 * np.exp(-((h - 2.0) / 7.0) ** 2 - ((v + 1.6) / 1.6) ** 2)
    spread = 3500 * np.exp(-(h / 22.0) ** 2 - ((v + 4.0) / 4.0) ** 2)
    below = core + spread + 300
    above = 300 * np.exp(-np.maximum(v - cut, 0) / 6.0) * np.exp(-(h / 30.0) ** 2)
    smooth = 1 / (1 + np.exp((v - cut) / 0.15))
    out = smooth * below + (1 - smooth) * above
    return out * np.exp(-np.maximum(np.abs(h) - 40, 0) / 5.0) * np.exp(-np.maximum(-v - 15, 0) / 3.0)


def analytic_street(d_lum):
    """Type-C street luminaire: cd toward directions in luminaire axes (x to the road, z up)."""
    d = np.asarray(d_lum, float)
    cos_g = np.clip(-d[..., 2], -1, 1)
    g = np.degrees(np.arccos(cos_g))
    sin_g = np.sqrt(np.maximum(1 - cos_g**2, 0))
    base = 1500.0 * (0.55 + 0.45 * np.sin(np.radians(np.minimum(g, 65) * 1.2)))
    asym = 1 + 0.35 * sin_g * d[..., 0] / np.maximum(sin_g, 1e-6) * (sin_g > 0)
    fall = 1 / (1 + np.exp((g - 72) / 2.5))
    return base * asym * fall


def analytic_tail(h, v):
    h = np.asarray(h, float)
    v = np.asarray(v, float)
    return 8.0 * np.exp(-(h / 35.0) ** 2 - (v / 25.0) ** 2)


@functools.lru_cache(maxsize=None)
def lamp_texture(kind: str) -> LampTexture:
    if kind == "low_beam":
        p = _try_photometry("low_beam_r112.ies")
        if p is not None:
            tex = photometry_texture(p, step_deg=0.4, extent_deg=(45.0, 25.0))
            return LampTexture(kind, tex, "photometry/low_beam_r112.ies")
        tex = projector_texture(lambda h, v: analytic_low_beam(h, v)[..., None] * np.ones(3, np.float32),
                                45.0, 25.0, 0.4)
        return LampTexture(kind, tex, "analytic")
    if kind == "tail":
        tex = projector_texture(lambda h, v: analytic_tail(h, v)[..., None] * np.asarray(TAIL_RGB, np.float32),
                                70.0, 50.0, 2.0)
        return LampTexture(kind, tex, "analytic")
    if kind == "street":
        p = _try_photometry("street_light.ies")
        src = "photometry/street_light.ies" if p is not None else "analytic"

        def intensity(h, v):
            # projector lamp axes (fwd = down, left, up = toward the road) -> luminaire axes
            hr, vr = np.radians(h), np.radians(v)
            fwd, left, up = np.cos(vr) * np.cos(hr), -np.cos(vr) * np.sin(hr), np.sin(vr)
            d_lum = np.stack([up, left, -fwd], axis=-1)
            cd = p.intensity_dir(d_lum) if p is not None else analytic_street(d_lum)
            return np.asarray(cd, np.float32)[..., None] * np.array([1.0, 0.93, 0.82], np.float32)

        tex = projector_texture(intensity, 76.0, 76.0, 2.0)
        return LampTexture(kind, tex, src)
    raise KeyError(kind)
