"""The light an HD module sends in every direction, in candela (RGB, luminance = cd).

    I_c(H, V) = base(H, V) * lamp_rgb_c * M_c(H, V) / M_full(H, V)

``base`` is the module's photometry file: its **full-on output through the lens**, as a lab
measures it (the source's envelope, the lens's vignetting and the blurred field edge are all in
it). ``M_c`` is the control matrix imaged through the lens in channel c: contrast floor, pixel
footprints (boxes in angle), Gaussian blur growing with field angle, radial distortion and
lateral colour (each RGB channel sampled at its own field angle). ``M_full`` is the luminance of
the same imaging applied to the all-on matrix, so the lens model only says how a pattern differs
from full-on: blur moves light between pixels, but pattern ``full`` gives the file exactly (in
luminance; its colour still shows the lateral-colour fringes at the field edge), and no edge loss
or vignetting is applied on top of a file that already contains it.

The work splits in two. What depends on the pattern - the matrix blurred at a few PSF widths on
a fine angular grid - is built per pattern (:class:`HeadlightEmission`). What depends only on
the module and the directions asked for - where each direction's light comes from on that grid,
per channel, the full-on normaliser, and the envelope - is a :class:`LensSampler`, built once and reused for every
pattern (the renderer keeps one for its projector texture).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter

from ..spectra import LUMINANCE_WEIGHTS
from .lens import CHANNEL_WAVELENGTHS_NM
from .module import HDModule

N_BLUR_LEVELS = 4
# Below this full-on modulation (relative to the field centre's 1) a direction is beyond the lens's
# reach: the Gaussian tails are truncated at 4 sigma, both M and M_full are 0 there.
FULL_ON_FLOOR = 1e-6


def field_angle_deg(h_deg, v_deg):
    """Angle from the optical axis of the type-A direction (H, V)."""
    cos_t = np.cos(np.radians(v_deg)) * np.cos(np.radians(h_deg))
    return np.degrees(np.arccos(np.clip(cos_t, -1.0, 1.0)))


@dataclass(frozen=True)
class FineGrid:
    """The angular grid the matrix is blurred on: each pixel split into ss x ss, zero padding."""
    ss: int
    pad: int
    step_h: float
    step_v: float
    sigmas: np.ndarray   # blur sigma (deg) of each precomputed level

    @staticmethod
    def of(module: HDModule) -> "FineGrid":
        lens = module.lens
        corner = float(field_angle_deg(module.fov_h_deg / 2, module.fov_v_deg / 2))
        s_min, s_max = float(lens.sigma_deg(0.0)), float(lens.sigma_deg(corner + 1.0))
        # 2 samples per sigma: bilinear lookups in the blurred image are then accurate to ~1 %
        ss = int(np.clip(np.ceil(max(module.pitch_h_deg, module.pitch_v_deg) / (max(s_min, 1e-3) / 2.0)), 1, 16))
        step_h, step_v = module.pitch_h_deg / ss, module.pitch_v_deg / ss
        pad = int(np.ceil(4 * s_max / min(step_h, step_v))) + 2
        sigmas = np.linspace(s_min, s_max, N_BLUR_LEVELS) if s_max > s_min else np.array([s_min])
        return FineGrid(ss, pad, step_h, step_v, sigmas)


def blurred_levels(module: HDModule, control) -> np.ndarray:
    """The control matrix (after the contrast floor) on the fine grid, blurred at each level's sigma."""
    lens, grid = module.lens, FineGrid.of(module)
    mat = lens.contrast_floor + (1.0 - lens.contrast_floor) * np.asarray(control, np.float64)
    fine = np.pad(np.kron(mat, np.ones((grid.ss, grid.ss))), grid.pad).astype(np.float32)  # dark outside
    return np.stack([
        gaussian_filter(fine, (s / grid.step_v, s / grid.step_h), mode="constant", truncate=4.0) if s > 0 else fine
        for s in grid.sigmas])


@functools.lru_cache(maxsize=8)
def full_on_levels(module: HDModule) -> np.ndarray:
    """:func:`blurred_levels` of the all-on matrix, read-only: every :class:`LensSampler` of a
    module normalises by it (one per frame for the road users' eyes), so it is blurred once."""
    levels = blurred_levels(module, np.ones(module.shape))
    levels.setflags(write=False)
    return levels


class LensSampler:
    """Lens geometry for fixed directions: bilinear taps into the fine grid per channel and level,
    and the full-on modulation per channel (``full``, (..., 3)) that patterns are relative to."""

    def __init__(self, module: HDModule, h_deg, v_deg):
        lens, grid = module.lens, FineGrid.of(module)
        self.module, self.grid = module, grid
        h = np.asarray(h_deg, np.float64)
        v = np.asarray(v_deg, np.float64)
        self.shape = h.shape
        theta = field_angle_deg(h, v).ravel()
        h, v = h.ravel(), v.ravel()
        rows = module.rows * grid.ss + 2 * grid.pad
        cols = module.cols * grid.ss + 2 * grid.pad
        plane = rows * cols
        self.taps = []  # per channel: flat indices into the level stack (8, N) and their weights (8, N)
        for wavelength in CHANNEL_WAVELENGTHS_NM:
            theta_src = lens.source_field_angle(theta, wavelength)
            # scale (H, V) radially so the field angle becomes the source one
            scale = np.where(theta > 1e-9, theta_src / np.maximum(theta, 1e-9), 1.0)
            col = (h * scale + module.fov_h_deg / 2) / grid.step_h - 0.5 + grid.pad
            row = (module.fov_v_deg / 2 - v * scale) / grid.step_v - 0.5 + grid.pad
            # the two blur levels that bracket this direction's sigma, linearly weighted
            if len(grid.sigmas) == 1:
                k0, fk = np.zeros(len(theta), np.intp), np.zeros(len(theta))
            else:
                pos = np.clip((lens.sigma_deg(theta_src) - grid.sigmas[0]) / (grid.sigmas[1] - grid.sigmas[0]),
                              0, len(grid.sigmas) - 1 - 1e-9)
                k0 = np.floor(pos).astype(np.intp)
                fk = pos - k0
            r0, c0 = np.floor(row), np.floor(col)
            fr, fc = row - r0, col - c0
            idx, wts = [], []
            for dk, wk in ((0, 1 - fk), (1, fk)):
                kk = np.minimum(k0 + dk, len(grid.sigmas) - 1)
                for dr, dc, w in ((0, 0, (1 - fr) * (1 - fc)), (0, 1, (1 - fr) * fc), (1, 0, fr * (1 - fc)), (1, 1, fr * fc)):
                    rr, cc = r0 + dr, c0 + dc
                    inside = (rr >= 0) & (rr < rows) & (cc >= 0) & (cc < cols)  # beyond the padded grid: dark
                    idx.append(np.where(inside, kk * plane + rr * cols + cc, 0).astype(np.intp))
                    wts.append(np.where(inside, w * wk, 0.0).astype(np.float32))
            self.taps.append((np.stack(idx), np.stack(wts)))
        self.full = self.sample(full_on_levels(module))

    def sample(self, levels: np.ndarray) -> np.ndarray:
        """M per channel, (..., 3), from a stack of blurred fine-grid images (K, rows, cols)."""
        flat = levels.reshape(-1)
        out = np.empty((self.taps[0][0].shape[1], 3), np.float32)
        for c, (idx, wts) in enumerate(self.taps):
            out[:, c] = np.einsum("tn,tn->n", flat[idx], wts)
        return out.reshape(self.shape + (3,))

    def relative(self, levels: np.ndarray, rgb) -> np.ndarray:
        """M_c / M_full per channel, (..., 3): the pattern relative to full-on, where M_full is the
        luminance of the full-on modulation for light of colour ``rgb`` (luminance 1)."""
        norm = self.full @ (LUMINANCE_WEIGHTS * np.asarray(rgb, np.float64)).astype(np.float32)
        m = self.sample(levels)
        ok = norm > FULL_ON_FLOOR
        return np.where(ok[..., None], m / np.where(ok, norm, 1.0)[..., None], 0.0).astype(np.float32)


def envelope(module: HDModule, base, rgb, h_deg, v_deg) -> np.ndarray:
    """Full-on intensity: the module's photometry file x lamp colour, (..., 3) cd.

    ``module`` is kept in the signature for callers that cache one envelope per module: the file
    already holds the lens's vignetting and field edge, so nothing of the lens is applied here."""
    del module
    h = np.asarray(h_deg, np.float64)
    v = np.asarray(v_deg, np.float64)
    return (base.intensity_hv(h, v)[..., None] * np.asarray(rgb, np.float64)).astype(np.float32)


@dataclass
class HeadlightEmission:
    module: HDModule
    control: np.ndarray           # (rows, cols) in [0, 1], before the contrast floor
    base: object                  # a Photometry: base.intensity_hv(h, v) -> cd
    rgb: tuple[float, float, float]

    def __post_init__(self):
        self.levels = blurred_levels(self.module, self.control)

    def modulation(self, h_deg, v_deg, sampler: LensSampler | None = None) -> np.ndarray:
        """Lens-imaged control matrix relative to full-on, M_c / M_full, per RGB channel: (..., 3).

        1 inside the field for pattern ``full``; a checker's cells swing around it."""
        return (sampler or LensSampler(self.module, h_deg, v_deg)).relative(self.levels, self.rgb)

    def envelope(self, h_deg, v_deg) -> np.ndarray:
        return envelope(self.module, self.base, self.rgb, h_deg, v_deg)

    def intensity(self, h_deg, v_deg, sampler: LensSampler | None = None, envelope: np.ndarray | None = None):
        """Emitted RGB intensity in candela at type-A directions (H, V) in degrees: shape (..., 3).

        ``sampler`` and ``envelope`` (for these same directions) may be passed in to reuse them.
        """
        env = self.envelope(h_deg, v_deg) if envelope is None else envelope
        return self.modulation(h_deg, v_deg, sampler) * env

    def angular_image(self, step_deg: float | None = None, margin_deg: float = 1.0):
        """(H grid, V grid, RGB cd) on a uniform angle grid covering the field plus a margin."""
        m = self.module
        step = step_deg or min(m.pitch_h_deg, m.pitch_v_deg, max(m.lens.blur_sigma0_deg, 1e-3)) / 3
        hs = np.arange(-m.fov_h_deg / 2 - margin_deg, m.fov_h_deg / 2 + margin_deg + step / 2, step)
        vs = np.arange(m.fov_v_deg / 2 + margin_deg, -m.fov_v_deg / 2 - margin_deg - step / 2, -step)
        hh, vv = np.meshgrid(hs, vs)
        return hs, vs, self.intensity(hh, vv)


def emitted_intensity(module: HDModule, control: np.ndarray, base, rgb=(1.0, 1.0, 1.0)) -> HeadlightEmission:
    return HeadlightEmission(module, np.asarray(control, np.float32), base, tuple(rgb))
