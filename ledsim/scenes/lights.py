"""Projector textures for the lamps other road users and street lights carry.

Textures come from ledsim.photometry.projector (texels = candela * cos^3, scale 1/pi). Photometry:
``photometry/low_beam_r112.ies`` (oncoming low beams) and ``photometry/street_light.ies``
(type C); tail lights, for which no file is shipped, are an analytic 8 cd red lamp (UN R7 asks
4-17 cd on the axis). Each texture is computed once per process.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..io.files import PHOTOMETRY_DIR
from ..photometry import load_photometry
from ..photometry.projector import ProjectorTexture, photometry_texture, sampled_texture, texel_directions
from ..spectra import lamp_rgb

TAIL_RGB = (1.0, 0.02, 0.01)


@dataclass
class LampTexture:
    kind: str
    texture: ProjectorTexture
    source: str          # photometry file or "analytic"


def _photometry(name: str):
    return load_photometry(PHOTOMETRY_DIR / name)


def analytic_tail(h, v):
    h = np.asarray(h, float)
    v = np.asarray(v, float)
    return 8.0 * np.exp(-(h / 35.0) ** 2 - (v / 25.0) ** 2)


@functools.lru_cache(maxsize=None)
def lamp_texture(kind: str) -> LampTexture:
    if kind == "low_beam":
        tex = photometry_texture(_photometry("low_beam_r112.ies"), lamp_rgb(), step_deg=0.4, extent_deg=(45.0, 25.0))
        return LampTexture(kind, tex, "photometry/low_beam_r112.ies")
    if kind == "tail":
        h, v, cos_theta, fov_x = texel_directions(70.0, 50.0, 2.0)
        tex = sampled_texture(analytic_tail(h, v)[..., None] * np.asarray(TAIL_RGB, np.float32), cos_theta, fov_x)
        return LampTexture(kind, tex, "analytic")
    if kind == "street":
        p = _photometry("street_light.ies")
        rgb = np.asarray(lamp_rgb("LED-B3"), np.float32)  # 4,100 K street LED

        def intensity(h, v):
            # projector lamp axes (fwd = down, left, up = toward the road) -> luminaire axes
            hr, vr = np.radians(h), np.radians(v)
            fwd, left, up = np.cos(vr) * np.cos(hr), -np.cos(vr) * np.sin(hr), np.sin(vr)
            d_lum = np.stack([up, left, -fwd], axis=-1)
            return np.asarray(p.intensity_dir(d_lum), np.float32)[..., None] * rgb

        h, v, cos_theta, fov_x = texel_directions(76.0, 76.0, 2.0)
        tex = sampled_texture(intensity(h, v), cos_theta, fov_x)
        return LampTexture(kind, tex, "photometry/street_light.ies")
    raise KeyError(kind)
