"""The visible night sky: a per-frame luminance that rises toward the horizon (skyglow).

A real night sky is dark: a moonless rural zenith measures SQM ~21 mag/arcsec^2 (~0.0007 cd/m^2),
a suburb ~19 (~0.004), a city centre 16-17 (0.02-0.05); L = 10.8e4 * 10^(-0.4 m) cd/m^2
(Falchi et al. 2016, "The new world atlas of artificial night sky brightness"). Skyglow scatters
in the lowest few km of air, so the sky brightens toward the horizon, 2-4x the zenith value in
all-sky surveys (Duriscoe 2013; Kocifaj 2007). The model here, with elevation h:

    L(h) = L_zenith * (1 + (H - 1) * (exp(-h / h0) - exp(-90 / h0)) / (1 - exp(-90 / h0))),  h0 = 15 deg

is exactly L_zenith at the zenith and H * L_zenith at (and below) the horizon. Such a sky gives a
horizontal plane at most ~0.3 lux (pi * L); the paper's 0-10 lux of ambient illuminance therefore
comes from a hidden fill (:mod:`ledsim.camera.fill`) that the camera never sees directly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fill import PLUGIN, register

FALLOFF_DEG = 15.0
# zenith luminance ranges (cd/m^2, sampled log-uniformly) per map style: SQM ~21.0-18.5 rural
# to ~18.5-15.9 city centre, inside the documented 0.0005 (moonless rural) - 0.05 (urban) range
ZENITH_RANGE = {"rural": (0.0005, 0.003), "highway": (0.0008, 0.005), "suburban": (0.002, 0.015),
                "urban": (0.005, 0.05), "old_town": (0.004, 0.04)}
HORIZON_RATIO_RANGE = (2.0, 4.0)
SKY_ROWS, SKY_COLS = 256, 8          # lat-long texture: the sky depends on elevation only
SKY_SAMPLING_WEIGHT = 0.02           # <= 0.3 lux of a frame's light: few next-event samples
# Mitsuba's envmap is y-up; ledsim's world is z-up: local y -> world z, local z -> world -y
ENVMAP_TO_WORLD = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])


@dataclass(frozen=True)
class NightSky:
    zenith_cd_m2: float
    horizon_ratio: float = 3.0

    def luminance(self, elevation_deg) -> np.ndarray:
        """Sky luminance (cd/m^2) at an elevation; below the horizon it stays at the horizon value."""
        h = np.clip(np.asarray(elevation_deg, float), 0.0, 90.0)
        e90 = np.exp(-90.0 / FALLOFF_DEG)
        shape = (np.exp(-h / FALLOFF_DEG) - e90) / (1.0 - e90)
        return self.zenith_cd_m2 * (1.0 + (self.horizon_ratio - 1.0) * shape)

    @property
    def horizon_cd_m2(self) -> float:
        return float(self.zenith_cd_m2 * self.horizon_ratio)

    def horizontal_illuminance(self) -> float:
        """E (lux) on an unoccluded horizontal plane: 2 pi * int L(h) sin h cos h dh over the upper
        hemisphere, integrated over the texture's own rows (what the renderer sees)."""
        theta = (np.arange(SKY_ROWS) + 0.5) / SKY_ROWS * np.pi        # zenith angle of each row
        up = theta < np.pi / 2
        lum = self.luminance(90.0 - np.degrees(theta[up]))
        dtheta = np.pi / SKY_ROWS
        return float(2 * np.pi * np.sum(lum * np.cos(theta[up]) * np.sin(theta[up])) * dtheta)

    def texture(self) -> np.ndarray:
        """(SKY_ROWS, SKY_COLS, 3) float32 lat-long radiance for Mitsuba's envmap (row 0 = zenith),
        neutral grey (R = G = B = luminance)."""
        theta = (np.arange(SKY_ROWS) + 0.5) / SKY_ROWS * 180.0
        lum = self.luminance(90.0 - theta).astype(np.float32)
        return np.ascontiguousarray(np.broadcast_to(lum[:, None, None], (SKY_ROWS, SKY_COLS, 3)))

    def describe(self) -> dict:
        return {"model": "night", "zenith_cd_m2": round(self.zenith_cd_m2, 7),
                "horizon_cd_m2": round(self.horizon_cd_m2, 7), "horizon_ratio": round(self.horizon_ratio, 5),
                "sky_lux": round(self.horizontal_illuminance(), 6)}


def sample_night_sky(rng: np.random.Generator, style: str) -> NightSky:
    lo, hi = ZENITH_RANGE[style]
    zenith = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    return NightSky(round(zenith, 7), round(float(rng.uniform(*HORIZON_RATIO_RANGE)), 5))


def split_ambient(ambient_lux: float, sky: NightSky | None) -> tuple[float, float]:
    """(ambient, fill) lux. The sky alone lights a horizontal plane with ``sky_lux``; the hidden
    fill adds the rest of the frame's ambient. An ambient below the sky's own share is raised to
    it (the sky cannot be darker than itself)."""
    if sky is None:
        return float(ambient_lux), 0.0
    e_sky = sky.horizontal_illuminance()
    total = max(float(ambient_lux), e_sky)
    return total, total - e_sky


def ambient_emitter_dicts(ambient_lux: float, sky: NightSky | None, prefix: str = "ledsim_") -> dict:
    """``mi.load_dict`` entries giving a horizontal unoccluded plane ``ambient_lux``: the uniform
    sky (constant radiance E / pi, seen by the camera) when ``sky`` is None, else the night sky
    (seen) + the hidden fill (not seen)."""
    if sky is None:
        return {prefix + "ambient": {"type": "constant", "radiance": {"type": "rgb", "value": ambient_lux / np.pi}}}
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    register()
    fill = split_ambient(ambient_lux, sky)[1]
    return {prefix + "sky": {"type": "envmap", "bitmap": mi.Bitmap(sky.texture()),
                             "to_world": mi.ScalarTransform4f(ENVMAP_TO_WORLD.tolist()),
                             "sampling_weight": SKY_SAMPLING_WEIGHT},
            prefix + "ambient": {"type": PLUGIN, "illuminance": fill}}
