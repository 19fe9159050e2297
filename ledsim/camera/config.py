"""The rig's ``[sky]``, ``[sensor]`` and ``[glare]`` tables: dataclasses of documented defaults + parsers.

Every key is optional (a missing key keeps its default); unknown keys, wrong types and values
out of range are one-line errors naming the key (ledsim.io.fields.read_dataclass).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..errors import LedsimError
from ..io.fields import read_dataclass
from .sky import NightSky

SKY_MODELS = ("night", "uniform")


@dataclass(frozen=True)
class SkyConfig:
    """The sky ``ledsim render`` adds to a scene without an environment (``--ambient-lux`` > 0).
    Procedural frames sample their own night sky per frame (ledsim.camera.sky)."""
    model: str = "night"            # "night": dark sky + hidden fill; "uniform": constant E/pi (seen)
    zenith_cd_m2: float = 0.005     # suburban skyglow (SQM ~19.4)
    horizon_ratio: float = 3.0      # horizon / zenith luminance

    def night_sky(self):
        return NightSky(self.zenith_cd_m2, self.horizon_ratio) if self.model == "night" else None


# Ranges with their reasons. Skies: a night sky is < 0.1 cd/m^2 and a clear daylight sky is at
# most ~1e4, so 1e5 leaves room for anything a camera sees as sky; skyglow's horizon brightening
# is 2-4x (sky.py), 100x is beyond any survey.
SKY_RANGES = {"zenith_cd_m2": (0.0, 1e5), "horizon_ratio": (1.0, 100.0)}


def parse_sky(table) -> SkyConfig:
    return read_dataclass(SkyConfig, table, "[sky]", choices={"model": SKY_MODELS}, ranges=SKY_RANGES)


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


# Sensors: pixels of 0.1-100 um span phone sensors to scientific CCDs; f/0.5 is the limit of a
# lens in air; exposures of 1 ns to 10 s; electrons and DN counts far beyond any real sensor, but
# finite (their products must not overflow float64). Fractions (transmission, QE, PRNU) <= 1.
SENSOR_RANGES = {"pixel_pitch_um": (0.1, 100.0), "f_number": (0.5, 64.0), "lens_transmission": (1e-6, 1.0),
                 "exposure_ms": (1e-6, 1e4), "qe_red": (1e-6, 1.0), "qe_green": (1e-6, 1.0), "qe_blue": (1e-6, 1.0),
                 "full_well_e": (1.0, 1e9), "read_noise_e": (0.0, 1e6), "dark_current_e_s": (0.0, 1e9),
                 "prnu": (0.0, 1.0), "dsnu_e": (0.0, 1e6), "gain_e_per_dn": (0.0, 1e9), "bit_depth": (1, 16),
                 "black_level_dn": (0, None), "fpn_seed": (0, 2**32 - 1)}


def parse_sensor(table) -> SensorConfig:
    cfg = read_dataclass(SensorConfig, table, "[sensor]", choices={"cfa": CFA_PATTERNS}, ranges=SENSOR_RANGES)
    if cfg.black_level_dn >= 2 ** cfg.bit_depth - 1:
        raise LedsimError(f"[sensor].black_level_dn must be below the ADC's full scale {2 ** cfg.bit_depth - 1}")
    return cfg


@dataclass(frozen=True)
class GlareConfig:
    """Lens glare (ledsim.camera.lens_glare): a fraction of every pixel's light spread into a wide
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


# Glare: the PSF is a square of radius max(tail_extent / deg-per-px, 4 core_sigma) px built before
# the convolution, so both are bounded by what a frame can hold: a veiling tail reaching beyond 90
# deg off axis would light pixels outside any camera's field (fov_h < 179 deg), and a lens blur
# sigma of 100 px already smears a 1080p frame's features over a tenth of it.
GLARE_RANGES = {"tail_fraction": (0.0, 1.0), "tail_knee_deg": (1e-6, 90.0), "tail_extent_deg": (1e-6, 90.0),
                "core_sigma_px": (0.0, 100.0)}


def parse_glare(table) -> GlareConfig:
    cfg = read_dataclass(GlareConfig, table, "[glare]", ranges=GLARE_RANGES)
    if cfg.tail_fraction >= 1:
        raise LedsimError(f"[glare].tail_fraction must be below 1, got {cfg.tail_fraction}")
    return cfg
