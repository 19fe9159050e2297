"""Photon transfer: scene luminance (cd/m^2) -> photo-electrons -> noisy raw digital numbers.

Optics (on-axis image-plane illuminance of a Lambertian scene through a lens of f-number N and
transmission T, the camera equation; with ``cos4`` also natural vignetting off axis):

    E_sensor = pi * L * T / (4 N^2) * cos^4(theta)          [lux]

Photons: one lumen of the reference white (default CIE LED-B5, the ego lamps) carries
``photons_per_lumen`` = int S(l) l / (h c) dl / (683 lm/W * int S(l) V(l) dl) photons per second
(4.09e15 for a 555 nm line, 8.9e15 for LED-B5, counted over 380-780 nm); a pixel of pitch p collects over an exposure t

    electrons = E_sensor * p^2 * photons_per_lumen * t * QE_channel

(every linear-sRGB channel is treated as luminance-equivalent light of the reference spectrum with
its own effective QE: no spectral sensitivities are modelled). Then, as in EMVA 1288: dark signal
(dark current * t) and shot noise (Poisson on signal + dark), PRNU (gain, fixed pattern) and DSNU
(offset, fixed pattern, seeded by ``fpn_seed``: the same camera in every frame), read noise
(Gaussian), full well, conversion gain (e-/DN), black level, rounding to ``bit_depth`` bits.
"""
from __future__ import annotations

import functools
import zlib
from dataclasses import dataclass

import numpy as np

from ..spectra import spectral_distribution
from .config import SensorConfig

K_M = 683.0                     # lm/W at 555 nm (540 THz), the SI definition of the candela
PLANCK, LIGHT_SPEED = 6.62607015e-34, 299792458.0
VISIBLE_NM = (380.0, 780.0)     # photons counted: the CIE visible range (an IR-cut filter beyond)


def photons_per_lumen_of(wavelength_nm, power) -> float:
    """Photons per second per lumen of a spectral power distribution (any scale), counted over
    the visible range, with the CIE 1924 photopic V(l)."""
    import colour

    lam = np.asarray(wavelength_nm, float)
    keep = (lam >= VISIBLE_NM[0]) & (lam <= VISIBLE_NM[1])      # behind the IR-cut filter
    lam, power = lam[keep], np.asarray(power, float)[keep]
    v = colour.colorimetry.SDS_LEFS_PHOTOPIC["CIE 1924 Photopic Standard Observer"]
    vl = np.interp(lam, np.asarray(v.wavelengths, float), np.asarray(v.values, float), left=0.0, right=0.0)
    photons = np.trapezoid(power * lam * 1e-9 / (PLANCK * LIGHT_SPEED), lam)
    lumens = K_M * np.trapezoid(power * vl, lam)
    return float(photons / lumens)


@functools.lru_cache(maxsize=None)
def photons_per_lumen(spectrum: str) -> float:
    """Photons per second carried by one lumen of a named spectrum (see ledsim.spectra)."""
    sd = spectral_distribution(spectrum)
    return photons_per_lumen_of(sd.wavelengths, sd.values)


def sensor_illuminance(luminance, cfg: SensorConfig):
    """On-axis image-plane illuminance (lux) of a scene luminance (cd/m^2)."""
    return np.pi * np.asarray(luminance) * cfg.lens_transmission / (4.0 * cfg.f_number**2)


def electrons_per_cd_m2(cfg: SensorConfig) -> np.ndarray:
    """Mean photo-electrons per (cd/m^2) of each channel (R, G, B) on the optical axis."""
    area = (cfg.pixel_pitch_um * 1e-6) ** 2
    per = float(sensor_illuminance(1.0, cfg)) * area * photons_per_lumen(cfg.spectrum) * cfg.exposure_ms * 1e-3
    return per * np.array([cfg.qe_red, cfg.qe_green, cfg.qe_blue])


def conversion_gain(cfg: SensorConfig, white_cd_m2: float) -> float:
    """e-/DN: as configured, or (0) such that the exposure white on green fills the ADC."""
    if cfg.gain_e_per_dn > 0:
        return cfg.gain_e_per_dn
    e_white = white_cd_m2 * electrons_per_cd_m2(cfg)[1] + cfg.dark_current_e_s * cfg.exposure_ms * 1e-3
    return float(e_white / (2**cfg.bit_depth - 1 - cfg.black_level_dn))


def relative_illumination(cfg: SensorConfig, height: int, width: int, fov_h_deg: float) -> np.ndarray | None:
    """cos^4 of each pixel's angle to the optical axis (pinhole), or None when ``cos4`` is off."""
    if not cfg.cos4:
        return None
    f = (width / 2) / np.tan(np.radians(fov_h_deg) / 2)
    x = np.arange(width) + 0.5 - width / 2
    y = np.arange(height) + 0.5 - height / 2
    cos2 = f**2 / (f**2 + x[None, :] ** 2 + y[:, None] ** 2)
    return (cos2**2).astype(np.float32)


def channel_map(cfg: SensorConfig, height: int, width: int) -> np.ndarray | None:
    """(H, W) channel index (0 R, 1 G, 2 B) of each photosite for a CFA, None without one."""
    if cfg.cfa == "none":
        return None
    c = np.empty((height, width), np.int8)
    c[0::2, 0::2], c[0::2, 1::2], c[1::2, 0::2], c[1::2, 1::2] = 0, 1, 1, 2      # RGGB
    return c


@dataclass
class RawFrame:
    dn: np.ndarray                 # (H, W) with a CFA, (H, W, 3) without: uint16 digital numbers
    gain_e_per_dn: float
    channels: np.ndarray | None    # the CFA's channel map


def expose(hdr_rgb: np.ndarray, cfg: SensorConfig, white_cd_m2: float, seed, fov_h_deg: float = 120.0) -> RawFrame:
    """The raw frame a real sensor records of the radiometric render (cd/m^2, linear sRGB).
    ``seed``: the temporal noise (per image); the fixed pattern comes from ``cfg.fpn_seed``."""
    hdr = np.nan_to_num(np.asarray(hdr_rgb, np.float64)[..., :3], nan=0.0, posinf=1e12).clip(0.0, None)
    h, w = hdr.shape[:2]
    k = electrons_per_cd_m2(cfg)
    chans = channel_map(cfg, h, w)
    if chans is None:
        signal = hdr * k
    else:
        signal = np.take_along_axis(hdr, chans[..., None].astype(np.intp), axis=2)[..., 0] * k[chans]
    vig = relative_illumination(cfg, h, w, fov_h_deg)
    if vig is not None:
        signal *= vig if signal.ndim == 2 else vig[..., None]
    t = cfg.exposure_ms * 1e-3
    prnu, dsnu = fixed_pattern(cfg, signal.shape)
    mean = np.clip(signal * prnu + (cfg.dark_current_e_s * t + dsnu), 0.0, 4 * cfg.full_well_e)
    rng = np.random.default_rng(np.random.SeedSequence(_seed_words(seed)))
    electrons = rng.poisson(mean).astype(np.float32)
    if cfg.read_noise_e > 0:
        electrons += np.float32(cfg.read_noise_e) * rng.standard_normal(electrons.shape, dtype=np.float32)
    electrons = np.minimum(electrons, cfg.full_well_e)
    g = conversion_gain(cfg, white_cd_m2)
    full = 2**cfg.bit_depth - 1
    dn = np.clip(np.round(electrons / g + cfg.black_level_dn), 0, full).astype(np.uint16)
    return RawFrame(dn, g, chans)


@functools.lru_cache(maxsize=2)
def fixed_pattern(cfg: SensorConfig, shape: tuple) -> tuple:
    """(PRNU gain, DSNU offset in e-) of this camera: a function of ``fpn_seed`` only (memoised:
    every frame of a run has the same camera)."""
    fpn = np.random.default_rng(np.random.SeedSequence([int(cfg.fpn_seed), 0xF9]))
    prnu = (1.0 + cfg.prnu * fpn.standard_normal(shape, dtype=np.float32)) if cfg.prnu > 0 else np.float32(1.0)
    dsnu = (cfg.dsnu_e * fpn.standard_normal(shape, dtype=np.float32)) if cfg.dsnu_e > 0 else np.float32(0.0)
    return prnu, dsnu


def _seed_words(seed) -> list[int]:
    """A noise seed from an int or a tuple of ints / strings (stable across processes)."""
    items = seed if isinstance(seed, (tuple, list)) else (seed,)
    return [zlib.crc32(s.encode()) if isinstance(s, str) else int(s) & 0xFFFFFFFF for s in items]
