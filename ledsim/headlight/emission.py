"""The light an HD module sends in every direction, in candela (RGB, luminance = cd).

    I(H, V) = base(H, V) * vignetting(theta) * M(H, V) * lamp_rgb

``base`` is the module's full-on source distribution (a photometry file); ``M`` is the control
matrix imaged through the lens: contrast floor, pixel footprints (boxes in angle), Gaussian
blur growing with field angle, radial distortion and lateral colour (each RGB channel sampled at
its own field angle). Everything is precomputed once per (module, pattern) on a fine angular
grid, so evaluating any set of directions is a few interpolations.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter, map_coordinates

from .lens import CHANNEL_WAVELENGTHS_NM
from .module import HDModule

N_BLUR_LEVELS = 4


def field_angle_deg(h_deg, v_deg):
    """Angle from the optical axis of the type-A direction (H, V)."""
    cos_t = np.cos(np.radians(v_deg)) * np.cos(np.radians(h_deg))
    return np.degrees(np.arccos(np.clip(cos_t, -1.0, 1.0)))


@dataclass
class HeadlightEmission:
    module: HDModule
    control: np.ndarray           # (rows, cols) in [0, 1], before the contrast floor
    base: object                  # a Photometry: base.intensity_hv(h, v) -> cd
    rgb: tuple[float, float, float]
    _levels: np.ndarray = None    # (K, fine_rows, fine_cols) blurred images of the matrix
    _sigmas: np.ndarray = None    # (K,) blur sigma of each level, degrees
    _fine: tuple = None           # (supersampling, pad, step_h, step_v)

    def __post_init__(self):
        m, lens = self.module, self.module.lens
        mat = lens.contrast_floor + (1.0 - lens.contrast_floor) * np.asarray(self.control, np.float64)
        corner = float(field_angle_deg(m.fov_h_deg / 2, m.fov_v_deg / 2))
        s_min, s_max = float(lens.sigma_deg(0.0)), float(lens.sigma_deg(corner + 1.0))
        # Supersample each pixel so the smallest blur is resolved (3 samples per sigma).
        finest = max(s_min, 1e-3)
        ss = int(np.clip(np.ceil(max(m.pitch_h_deg, m.pitch_v_deg) / (finest / 3.0)), 1, 16))
        step_h, step_v = m.pitch_h_deg / ss, m.pitch_v_deg / ss
        pad = int(np.ceil(4 * s_max / min(step_h, step_v))) + 2
        fine = np.kron(mat, np.ones((ss, ss)))
        fine = np.pad(fine, pad)  # outside the matrix nothing is emitted
        self._sigmas = np.linspace(s_min, s_max, N_BLUR_LEVELS) if s_max > s_min else np.array([s_min])
        self._levels = np.stack([
            gaussian_filter(fine, (s / step_v, s / step_h), mode="constant", truncate=4.0) if s > 0 else fine
            for s in self._sigmas]).astype(np.float32)
        self._fine = (ss, pad, step_h, step_v)

    def modulation(self, h_deg, v_deg) -> np.ndarray:
        """Lens-imaged control matrix M per RGB channel at output directions: shape (..., 3)."""
        m, lens = self.module, self.module.lens
        h = np.asarray(h_deg, np.float64)
        v = np.asarray(v_deg, np.float64)
        theta = field_angle_deg(h, v)
        ss, pad, step_h, step_v = self._fine
        out = np.empty(h.shape + (3,), np.float32)
        for c, wavelength in enumerate(CHANNEL_WAVELENGTHS_NM):
            theta_src = lens.source_field_angle(theta, wavelength)
            # scale the (H, V) position radially so its field angle becomes the source one
            with np.errstate(invalid="ignore", divide="ignore"):
                scale = np.where(theta > 1e-9, theta_src / np.where(theta > 1e-9, theta, 1.0), 1.0)
            hs, vs = h * scale, v * scale
            col = (hs + m.fov_h_deg / 2) / step_h - 0.5 + pad
            row = (m.fov_v_deg / 2 - vs) / step_v - 0.5 + pad
            out[..., c] = self._sample_blurred(row, col, lens.sigma_deg(theta_src))
        return out

    def _sample_blurred(self, row, col, sigma):
        """Bilinear lookup in the blur stack, linear between the two nearest sigma levels."""
        flat_r, flat_c, flat_s = row.ravel(), col.ravel(), np.asarray(sigma).ravel()
        result = np.zeros(flat_r.shape, np.float32)
        if len(self._sigmas) == 1:
            weights = [np.ones_like(flat_s)]
        else:
            pos = np.clip((flat_s - self._sigmas[0]) / (self._sigmas[1] - self._sigmas[0]), 0, len(self._sigmas) - 1)
            weights = [np.clip(1.0 - np.abs(pos - k), 0.0, 1.0) for k in range(len(self._sigmas))]
        for level, w in zip(self._levels, weights):
            sel = w > 0
            if sel.any():
                vals = map_coordinates(level, (flat_r[sel], flat_c[sel]), order=1, mode="constant", cval=0.0)
                result[sel] += w[sel] * vals
        return result.reshape(row.shape)

    def intensity(self, h_deg, v_deg) -> np.ndarray:
        """Emitted RGB intensity in candela at type-A directions (H, V) in degrees: shape (..., 3)."""
        h = np.asarray(h_deg, np.float64)
        v = np.asarray(v_deg, np.float64)
        envelope = self.base.intensity_hv(h, v) * self.module.lens.vignetting(field_angle_deg(h, v))
        return self.modulation(h, v) * (envelope[..., None] * np.asarray(self.rgb, np.float32)).astype(np.float32)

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
