"""The HD module's image of a frame under any control matrix P, in torch, with gradients to P.

Relighting (``ledsim/render/relight.py``) captures a frame's module light once: per camera sample
and path vertex an RGB weight and the module texture coordinate ``uv``. The module's image under
a pattern is ``sum weight * T_P(uv) / spp`` per pixel, ``T_P`` the projector texture of P (cd x
cos^3), and ``T_P`` is an affine function of P: contrast floor, pixel footprints on the fine
angular grid, Gaussian blur at a few PSF widths, the lens taps per channel (distortion, lateral
colour, blur level), the full-on normaliser and the envelope (photometry x colour x cos^3). So the
whole image is affine in P, and this module writes it as torch operations:

- :class:`LensOperator` is ``T_P``: the numpy lens model (``ledsim/headlight/emission.py``,
  ``render/renderer.HDTextureGrid``) step by step - per blur level a matrix product per axis
  (scipy's own Gaussian applied to the upsampling matrix), then the lens taps x envelope as one
  sparse matrix - so it equals ``HDTextureGrid.texture`` to float rounding
  (tests/led_depth/test_pattern_image.py).
- :class:`PatternCapture` is the relight capture as plain arrays (``.npz``): per lit pixel its id,
  per sample its RGB weight / spp and ``uv``; nothing is dropped.
- :class:`PatternImage` turns a capture into one sparse matrix from texels to pixels: each sample
  adds its weight to the four texels of Mitsuba's bilinear, clamped lookup (the projector's
  texture), and samples of a pixel that share a texel are summed. The image is then one sparse
  product, exact to float rounding: at the same seed it is the true render of P. Both sparse
  products keep their transpose for the gradient (docs/learned_patterns.md has the costs).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .errors import LedDepthError


def blur_operator(n: int, ss: int, pad: int, sigma_px: float) -> np.ndarray:
    """One axis of ``blurred_levels`` as a matrix (fine samples x module pixels): each pixel
    repeated ``ss`` times, ``pad`` dark samples each side, then scipy's Gaussian (``truncate=4``,
    zero outside) applied to that very matrix, so the weights are the numpy lens model's own.
    Both steps are linear, so a blurred level is ``A_v @ matrix @ A_h.T``."""
    from scipy.ndimage import gaussian_filter1d

    upsample = np.zeros((n * ss + 2 * pad, n))
    upsample[pad + np.arange(n * ss), np.arange(n * ss) // ss] = 1.0
    if sigma_px <= 0:
        return upsample
    return gaussian_filter1d(upsample, sigma_px, axis=0, mode="constant", truncate=4.0)


def csr_tensor(matrix, dtype, device) -> torch.Tensor:
    """A scipy sparse matrix as a torch CSR tensor (duplicates summed)."""
    import warnings

    m = matrix.tocsr()
    m.sum_duplicates()
    with warnings.catch_warnings():   # "CSR support is in beta": the product and its transpose are all we use
        warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta")
        return torch.sparse_csr_tensor(torch.as_tensor(m.indptr, dtype=torch.int32),
                                       torch.as_tensor(m.indices, dtype=torch.int32), torch.as_tensor(m.data),
                                       size=m.shape, dtype=dtype, device=device, check_invariants=True)


class _SparseProduct(torch.autograd.Function):
    """``a @ x`` for a constant CSR matrix ``a``, its gradient ``a.T @ grad`` by a CSR transpose
    kept beside it (torch's own sparse backward is many times slower on CPU)."""

    @staticmethod
    def forward(ctx, x, a, a_t):
        ctx.a_t = a_t
        return a @ x

    @staticmethod
    def backward(ctx, grad):
        return ctx.a_t @ grad, None, None


class SparseLinear:
    """A constant sparse matrix applied to column vectors, differentiable in the vector."""

    def __init__(self, matrix, dtype=torch.float32, device="cpu"):
        self.shape = matrix.shape
        self.nnz = int(matrix.tocsr().nnz)
        self.a = csr_tensor(matrix, dtype, device)
        self.a_t = csr_tensor(matrix.T, dtype, device)

    @property
    def nbytes(self) -> int:
        """Storage of the matrix and its transpose (CSR: row pointers, column indices, values)."""
        return sum(m.crow_indices().nbytes + m.col_indices().nbytes + m.values().nbytes for m in (self.a, self.a_t))

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return _SparseProduct.apply(x, self.a, self.a_t)


def tap_matrix(taps, scale: np.ndarray, n_levels: int):
    """The lens taps (``LensSampler.taps``: per channel 8 flat indices into the level stack and
    their weights, per texel) times each texel's ``scale`` (envelope / full-on), as one sparse
    matrix from the flattened levels to the texels (entry 3t + c)."""
    from scipy.sparse import coo_matrix

    rows, cols, vals = [], [], []
    for c, (idx, wts) in enumerate(taps):
        n = idx.shape[1]
        rows.append(np.broadcast_to(np.arange(n) * 3 + c, idx.shape).ravel())
        cols.append(idx.ravel())
        vals.append((wts.astype(np.float64) * scale[:, c][None, :]).ravel())
    rows, cols, vals = (np.concatenate(x) for x in (rows, cols, vals))
    keep = vals != 0.0
    return coo_matrix((vals[keep], (rows[keep], cols[keep])), shape=(3 * scale.shape[0], n_levels))


class LensOperator:
    """``T_P``: a control matrix P (rows x cols, in [0, 1]) -> the HD projector's texels
    (texture rows x cols x 3, cd x cos^3), differentiable. Built from a renderer's ``RigLamps``
    (its module, lens grid and envelope): what does not depend on P is computed here once."""

    def __init__(self, lamps, dtype=torch.float32, device="cpu"):
        from ledsim.headlight.emission import FULL_ON_FLOOR, FineGrid
        from ledsim.spectra import LUMINANCE_WEIGHTS

        grid_np = lamps.hd_grid
        module, sampler = lamps.module, grid_np.sampler
        self.module, self.grid = module, FineGrid.of(module)
        self.floor = float(module.lens.contrast_floor)
        self.texture_shape = tuple(grid_np.weight.shape[:2])
        opts = {"dtype": dtype, "device": device}
        self.dtype, self.device = dtype, device
        g = self.grid
        self.blur_v = torch.as_tensor(np.stack([blur_operator(module.rows, g.ss, g.pad, s / g.step_v)
                                                for s in g.sigmas]), **opts)
        self.blur_h = torch.as_tensor(np.stack([blur_operator(module.cols, g.ss, g.pad, s / g.step_h)
                                                for s in g.sigmas]), **opts)
        # texel = M_c / M_full x envelope, M_full the luminance of the full-on modulation
        norm = sampler.full.reshape(-1, 3) @ (LUMINANCE_WEIGHTS * np.asarray(lamps.hd_rgb, np.float64)).astype(np.float32)
        weight = grid_np.weight.reshape(-1, 3).astype(np.float64)
        ok = norm > FULL_ON_FLOOR
        scale = np.where(ok[:, None], weight / np.where(ok, norm, 1.0)[:, None], 0.0)
        self.taps = SparseLinear(tap_matrix(sampler.taps, scale, self.blur_v.shape[0] * self.blur_v.shape[1]
                                            * self.blur_h.shape[1]), dtype, device)

    def levels(self, control: torch.Tensor) -> torch.Tensor:
        """``blurred_levels``: the floor, then per blur level the fine grid blurred, (K, rows, cols)."""
        mat = self.floor + (1.0 - self.floor) * control
        return self.blur_v @ mat @ self.blur_h.transpose(1, 2)

    def texels(self, control: torch.Tensor) -> torch.Tensor:
        """The projector texture of ``control``: (texture rows, cols, 3)."""
        if tuple(control.shape) != self.module.shape:
            raise LedDepthError(f"pattern image: a {tuple(control.shape)} control matrix, the module "
                                f"'{self.module.name}' is {self.module.shape}")
        return self.taps(self.levels(control).reshape(-1, 1)).reshape(*self.texture_shape, 3)


@dataclass
class PatternCapture:
    """A frame's HD-module light, per camera sample of the pixels it reaches (all path vertices
    together): ``pixels`` (n_pixels,) flat pixel ids of consecutive blocks of ``spp`` samples,
    ``weight`` (n, 3) RGB weight / spp (cd/m^2 per unit texel), ``uv`` (n, 2) texture coordinate."""

    pixels: np.ndarray
    weight: np.ndarray
    uv: np.ndarray
    spp: int
    width: int
    height: int
    texture_shape: tuple
    seed: int

    @classmethod
    def from_hd_capture(cls, capture) -> "PatternCapture":
        """From a relight ``HDCapture`` (``ledsim.render.relight.capture_hd``)."""
        kept = [k for k in capture.vertices if k is not None]   # per vertex (pixel ids, weights, uvs)
        pixels = np.concatenate([np.zeros(0, np.int64)] + [np.asarray(p, np.int64) for p, _w, _uv in kept])
        weight = np.concatenate([np.zeros((0, 3), np.float32)]
                                + [np.asarray(w, np.float32).T / np.float32(capture.spp) for _p, w, _uv in kept])
        uv = np.concatenate([np.zeros((0, 2), np.float32)] + [np.asarray(uv, np.float32).T for _p, _w, uv in kept])
        return cls(pixels, weight, uv, capture.spp, capture.width, capture.height, tuple(capture.texture_shape),
                   capture.seed)

    @property
    def nbytes(self) -> int:
        """What the capture holds: 4 bytes per pixel id (uint32 in the file), 20 per sample."""
        return 4 * len(self.pixels) + self.weight.nbytes + self.uv.nbytes

    def save(self, path) -> None:
        from ledsim.io.atomic import atomic_path

        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            np.savez_compressed(f, pixels=self.pixels.astype(np.uint32), weight=self.weight, uv=self.uv,
                                meta=np.array([self.spp, self.width, self.height, *self.texture_shape, self.seed]))

    @classmethod
    def load(cls, path) -> "PatternCapture":
        try:
            with np.load(Path(path)) as z:
                spp, width, height, rows, cols, seed = (int(x) for x in z["meta"])
                return cls(z["pixels"].astype(np.int64), z["weight"], z["uv"], spp, width, height, (rows, cols), seed)
        except (OSError, KeyError, ValueError) as exc:
            raise LedDepthError(f"{path}: not a pattern capture ({exc})") from None


def bilinear_taps(uv: np.ndarray, shape: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Mitsuba's bilinear, clamped bitmap lookup (the projector's texture): for each uv the flat
    indices of its four texels (n, 4) and their weights (n, 4); u runs along columns, v along rows."""
    rows, cols = shape
    x = uv[:, 0].astype(np.float64) * cols - 0.5
    y = uv[:, 1].astype(np.float64) * rows - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    idx, wts = [], []
    for dy, dx, w in ((0, 0, (1 - fx) * (1 - fy)), (0, 1, fx * (1 - fy)), (1, 0, (1 - fx) * fy), (1, 1, fx * fy)):
        r = np.clip(y0 + dy, 0, rows - 1).astype(np.int64)
        c = np.clip(x0 + dx, 0, cols - 1).astype(np.int64)
        idx.append(r * cols + c)
        wts.append(w)
    return np.stack(idx, 1), np.stack(wts, 1)


def capture_matrix(capture: PatternCapture):
    """The capture as a sparse matrix from texels to pixels (entries 3p + c, 3t + c): each sample
    adds weight x bilinear weight at its four texels; samples sharing a texel are summed."""
    from scipy.sparse import coo_matrix

    idx, wts = bilinear_taps(capture.uv, capture.texture_shape)
    channel = np.arange(3)[None, None, :]
    rows = np.broadcast_to(np.repeat(capture.pixels, capture.spp)[:, None, None] * 3 + channel, idx.shape + (3,))
    cols = idx[:, :, None] * 3 + channel
    vals = wts[:, :, None] * capture.weight[:, None, :].astype(np.float64)
    keep = vals != 0.0
    n_tex = capture.texture_shape[0] * capture.texture_shape[1]
    return coo_matrix((vals[keep], (rows[keep], cols[keep])), shape=(capture.width * capture.height * 3, 3 * n_tex))


class PatternImage:
    """``image(P)``: the frame's HD-module image (H, W, 3) cd/m^2 under control matrix P, a torch
    function with gradients to P (the lens model included)."""

    def __init__(self, capture: PatternCapture, lens: LensOperator):
        if tuple(capture.texture_shape) != tuple(lens.texture_shape):
            raise LedDepthError(f"pattern image: the capture is of a {capture.texture_shape} texture, the lens "
                                f"of {lens.texture_shape} (another module or rig)")
        self.capture, self.lens = capture, lens
        self.matrix = SparseLinear(capture_matrix(capture), lens.dtype, lens.device)

    def __call__(self, control: torch.Tensor) -> torch.Tensor:
        texels = self.lens.texels(control).reshape(-1, 1)
        return self.matrix(texels).reshape(self.capture.height, self.capture.width, 3)
