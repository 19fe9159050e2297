"""The rig's ``[sky]``, ``[sensor]`` and ``[glare]`` tables: dataclasses of documented defaults + parsers.

Every key is optional (a missing key keeps its default); unknown keys, wrong types and values
out of range are one-line errors naming the key (ledsim.io.fields.read_dataclass).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..errors import LedsimError
from ..io.fields import read_dataclass

SKY_MODELS = ("night", "uniform")


@dataclass(frozen=True)
class SkyConfig:
    """The sky ``ledsim render`` adds to a scene without an environment (``--ambient-lux`` > 0).
    Procedural frames sample their own night sky per frame (ledsim.camera.sky)."""
    model: str = "night"            # "night": dark sky + hidden fill; "uniform": constant E/pi (seen)
    zenith_cd_m2: float = 0.005     # suburban skyglow (SQM ~19.4)
    horizon_ratio: float = 3.0      # horizon / zenith luminance

    def night_sky(self):
        from .sky import NightSky

        return NightSky(self.zenith_cd_m2, self.horizon_ratio) if self.model == "night" else None


def parse_sky(table) -> SkyConfig:
    return read_dataclass(SkyConfig, table, "[sky]", choices={"model": SKY_MODELS},
                          minimum={"zenith_cd_m2": 0.0, "horizon_ratio": 1.0})


CFA_PATTERNS = ("rggb", "none")


@dataclass(frozen=True)
class SensorConfig:
    """A typical automotive HDR camera at night (docs/camera.md lists the sources): a 3.0 um
    back-side illuminated pixel (Sony IMX390 / onsemi AR0233 class) behind an f/1.8 lens, a fixed
    11 ms exposure (covers one period of >= 90 Hz LED PWM: no flicker), 12-bit ADC. Disabled by
    default in rig_nsdd (the paper's clean CARLA-like renders), enabled in rig_prototype."""
    enabled: bool = False
    noise: bool = True               # false: an ideal sensor (no noise, no quantisation)
    pixel_pitch_um: float = 3.0
    f_number: float = 1.8
    lens_transmission: float = 0.9
    cos4: bool = False               # natural vignetting; wide-angle automotive lenses stay far above it
    exposure_ms: float = 11.0        # fixed: pattern / high-beam images of a frame share it
    qe_red: float = 0.50             # effective quantum efficiency per colour channel (BSI + CFA)
    qe_green: float = 0.60
    qe_blue: float = 0.45
    full_well_e: float = 10000.0
    read_noise_e: float = 2.0        # temporal, rms electrons
    dark_current_e_s: float = 50.0   # at ~60 C die temperature (doubles every ~7 C)
    prnu: float = 0.01               # photo-response non-uniformity, rms fraction (fixed pattern)
    dsnu_e: float = 0.5              # dark-signal non-uniformity, rms electrons (fixed pattern)
    bit_depth: int = 12
    black_level_dn: int = 168
    gain_e_per_dn: float = 0.0       # 0: derived, the exposure white (camera.exposure_white_cd_m2) fills the ADC
    cfa: str = "rggb"                # colour filter array: "rggb" (bilinear demosaic) or "none"
    spectrum: str = "LED-B5"         # reference white for the photons-per-lumen conversion
    fpn_seed: int = 0                # the camera's own fixed-pattern noise: the same in every frame
    write_raw: bool = False          # also write raw.png (16-bit DN)

    def describe(self) -> dict:
        return dataclasses.asdict(self)


def parse_sensor(table) -> SensorConfig:
    positive = {k: 1e-12 for k in ("pixel_pitch_um", "f_number", "lens_transmission", "exposure_ms", "qe_red",
                                   "qe_green", "qe_blue", "full_well_e")}
    zero = {k: 0.0 for k in ("read_noise_e", "dark_current_e_s", "prnu", "dsnu_e", "gain_e_per_dn")}
    cfg = read_dataclass(SensorConfig, table, "[sensor]", choices={"cfa": CFA_PATTERNS},
                         minimum={**positive, **zero, "bit_depth": 1, "black_level_dn": 0, "fpn_seed": 0})
    if cfg.bit_depth > 16:
        raise LedsimError(f"[sensor].bit_depth must be <= 16, got {cfg.bit_depth}")
    if cfg.black_level_dn >= 2 ** cfg.bit_depth - 1:
        raise LedsimError(f"[sensor].black_level_dn must be below the ADC's full scale {2 ** cfg.bit_depth - 1}")
    if cfg.lens_transmission > 1 or max(cfg.qe_red, cfg.qe_green, cfg.qe_blue) > 1:
        raise LedsimError("[sensor] lens_transmission and qe_* must be at most 1")
    return cfg


@dataclass(frozen=True)
class GlareConfig:
    """Lens glare (ledsim.camera.glare): a fraction of every pixel's light spread into a wide
    veiling-glare tail around it, plus a narrow optical core. 0 / 0 = off (a clean render)."""
    tail_fraction: float = 0.0       # share of the energy in the veiling tail (camera lenses: 1-5 %)
    tail_knee_deg: float = 0.1       # angle where the tail turns from flat to ~ theta^-3
    tail_extent_deg: float = 20.0    # the tail is cut (and the PSF renormalised) beyond this angle
    core_sigma_px: float = 0.0       # Gaussian core (lens blur), pixels

    @property
    def enabled(self) -> bool:
        return self.tail_fraction > 0 or self.core_sigma_px > 0

    def describe(self) -> dict:
        return dataclasses.asdict(self)


def parse_glare(table) -> GlareConfig:
    cfg = read_dataclass(GlareConfig, table, "[glare]", minimum={"tail_fraction": 0.0, "tail_knee_deg": 1e-6,
                                                               "tail_extent_deg": 1e-6, "core_sigma_px": 0.0})
    if cfg.tail_fraction >= 1:
        raise LedsimError(f"[glare].tail_fraction must be below 1, got {cfg.tail_fraction}")
    return cfg
