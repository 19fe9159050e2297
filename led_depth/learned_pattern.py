"""A learned control matrix P as a pattern ledsim projects, and the physical limits it must keep.

- :func:`write_pattern`: P as a one-channel float32 OpenEXR (channel ``Y``); ``ledsim render -p
  image:FILE`` then projects exactly P (the image pattern reads ``Y`` of an EXR, clips it to
  [0, 1] and box-resamples it onto the matrix, which at the module's own size is the identity).
- :func:`pixel_max_cd`: the most each pixel sends, the module's full-on photometry (P = 1); a
  pattern parametrised in [0, 1] keeps it by construction.
- :func:`energy` (mean of P, the budget: the checker's) and :func:`flux_lm` (lumen into the field).
- :func:`projection_values`: zone III, B50L and road area of P through ``ledsim headlight check``'s
  own code (``check_projection``).
- :func:`glare_rule_pixels`: the pixels whose light can reach a zone III direction or B50L; held
  at 0, a pattern sends there only what P = 0 sends (the contrast floor), the least any P can.
"""
from __future__ import annotations

import numpy as np

from .errors import LedDepthError


def check_control(control, shape: tuple) -> np.ndarray:
    """P as float32 (rows, cols), every value finite in [0, 1]; else one LedDepthError naming it."""
    p = np.asarray(control, np.float32)
    if p.shape != tuple(shape):
        raise LedDepthError(f"pattern: a {p.shape} control matrix, the module is {tuple(shape)}")
    if not np.isfinite(p).all():
        raise LedDepthError(f"pattern: {int((~np.isfinite(p)).sum())} control values are not finite")
    if p.min() < 0.0 or p.max() > 1.0:
        raise LedDepthError(f"pattern: control values must be within [0, 1] (found {p.min():g} .. {p.max():g})")
    return p


def write_pattern(path, control, module) -> str:
    """Write P (rows x cols of ``module``) as an EXR pattern file; returns its ``image:`` spec."""
    from ledsim.io import write_exr

    write_exr(path, check_control(control, module.shape))
    return f"image:{path}"


def emission_of(control, lamps):
    """The rig's HD module (``RigLamps``) emitting control matrix P, through its lens."""
    from ledsim.headlight import HeadlightEmission
    from ledsim.rig import HD_MODULE

    p = check_control(control, lamps.module.shape)
    return HeadlightEmission(lamps.module, p, lamps.photometry[HD_MODULE], lamps.hd_rgb)


def pixel_max_cd(lamps) -> np.ndarray:
    """Per module pixel (rows, cols), the luminous intensity (cd) toward its centre direction
    (through the lens, as ``headlight check`` images it) with every pixel on: the module's own
    photometry, the most a pixel sends; P scales it down (up to the blur's sharing)."""
    from ledsim.headlight.projection_rules import pixel_output_directions
    from ledsim.spectra import luminance

    h, v = pixel_output_directions(lamps.module)
    return luminance(emission_of(np.ones(lamps.module.shape), lamps).intensity(h, v))


def pixel_solid_angle_sr(module) -> np.ndarray:
    """Solid angle of each pixel's type-A cell (rows, cols): dH x (sin V_top - sin V_bottom)."""
    _h, v = module.pixel_centres()
    half = np.radians(module.pitch_v_deg) / 2
    vr = np.radians(v)
    return np.radians(module.pitch_h_deg) * (np.sin(vr + half) - np.sin(vr - half))


def energy(control) -> float:
    """The budget a learned pattern is held to: the mean of P (the checker's is 0.5)."""
    return float(np.mean(np.asarray(control, np.float64)))


def flux_lm(control, lamps) -> float:
    """Luminous flux the pattern sends into the module's field (lm): sum of P x the pixel's
    full-on intensity x its solid angle, the blur's spill across the field edge left out."""
    p = check_control(control, lamps.module.shape)
    return float((p * pixel_max_cd(lamps) * pixel_solid_angle_sr(lamps.module)).sum())


def projection_values(control, lamps, rig) -> dict:
    """The glare rules of ``ledsim headlight check`` for P, from its own code
    (``check_projection``): zone III (pixels over 625 cd, the worst of them), B50L (cd toward the
    oncoming driver 50 m ahead, limit 350 cd) and whether every rule (road area included: a
    pixel is on when P > 0) passed."""
    from ledsim.headlight.projection_rules import check_projection

    report = check_projection(emission_of(control, lamps), rig)
    zone, b50l = report["rules"]["zone_III"], report["rules"]["B50L"]
    return {"zone_III_pixels_over": zone["pixels"],
            "zone_III_worst_cd": zone["worst"]["intensity_cd"] if zone["worst"] else None,
            "B50L_cd": b50l["intensity_cd"], "B50L_pass": b50l["pixels"] == 0,
            "road_area_pixels_over": report["rules"]["road_area"]["pixels"], "passed": report["passed"]}


def glare_rule_pixels(lamps, rig) -> np.ndarray:
    """Module pixels (bool, rows x cols) whose light reaches a zone III pixel's direction or the
    B50L direction: the zone III pixels and the B50L pixel of ``check_projection``, grown by the
    lens blur's reach (4 sigma of its widest level: scipy's truncation in the blur, so a pixel
    further away adds exactly nothing there). The intensity there grows with every P pixel, so
    with these at 0 zone III and B50L are as low as the contrast floor lets any P make them."""
    from scipy.ndimage import binary_dilation

    from ledsim.headlight.emission import FineGrid
    from ledsim.headlight.projection_rules import check_projection, zone_iii_pixels

    m = lamps.module
    seeds = zone_iii_pixels(m, rig)
    row, col = check_projection(emission_of(np.zeros(m.shape), lamps), rig)["rules"]["B50L"]["pixel"]
    seeds[row, col] = True
    reach = int(np.ceil(4.0 * float(np.max(FineGrid.of(m).sigmas)) / min(m.pitch_h_deg, m.pitch_v_deg)))
    return binary_dilation(seeds, np.ones((3, 3), bool), iterations=reach) if reach else seeds
