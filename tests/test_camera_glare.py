"""Lens glare: the PSF's shape and energy, and what it does to a bright source."""
from __future__ import annotations

import numpy as np
import pytest

from ledsim.camera.config import GlareConfig, parse_glare
from ledsim.camera.lens_glare import apply_glare, psf, tail_encircled_energy
from ledsim.errors import LedsimError

CFG = GlareConfig(tail_fraction=0.03, tail_knee_deg=0.1, tail_extent_deg=4.0, core_sigma_px=0.7)


def test_psf_sums_to_one_and_tail_follows_its_analytic_encircled_energy():
    deg_per_px = 0.0625                                   # 1920 px over 120 deg
    k = psf(CFG, deg_per_px)
    assert k.shape[0] % 2 == 1 and k.sum() == pytest.approx(1.0, abs=1e-3)
    tail = psf(GlareConfig(tail_fraction=0.999999, tail_knee_deg=0.1, tail_extent_deg=4.0), deg_per_px)
    c = tail.shape[0] // 2
    yy, xx = np.mgrid[: tail.shape[0], : tail.shape[1]]
    r_deg = np.hypot(yy - c, xx - c) * deg_per_px
    for theta in (0.5, 1.0, 2.0):
        expected = tail_encircled_energy(theta, 0.1) / tail_encircled_energy(4.0, 0.1)
        assert tail[r_deg <= theta].sum() == pytest.approx(expected, rel=0.01)


def test_convolution_moves_light_but_keeps_its_energy():
    img = np.zeros((300, 300, 3), np.float32)
    img[150, 150] = 1e5                                   # a headlamp lens: one very bright pixel
    img[100:110, 40:60] = 2.0
    out = apply_glare(img, CFG, fov_h_deg=300 * 0.0625)
    assert out.reshape(-1, 3).sum(0) == pytest.approx(img.reshape(-1, 3).sum(0), rel=1e-3)
    assert out[150, 150, 1] == pytest.approx(1e5 * (1 - CFG.tail_fraction) * psf(GlareConfig(core_sigma_px=0.7), 0.0625)
                                             .max(), rel=0.02)
    # veiling glare lifts the blacks 1 deg (16 px) away by the tail's density there
    lifted = out[150, 166, 1]
    assert lifted > 0 and lifted == pytest.approx(1e5 * CFG.tail_fraction * psf(
        GlareConfig(tail_fraction=0.999999, tail_knee_deg=0.1, tail_extent_deg=4.0), 0.0625)[64, 80], rel=0.02)


def test_glare_off_is_identity():
    img = np.random.default_rng(0).random((20, 30, 3)).astype(np.float32)
    assert apply_glare(img, GlareConfig(), 120.0) is img


def test_glare_table_rejects():
    assert parse_glare({"tail_fraction": 0.02}).enabled
    with pytest.raises(LedsimError, match="below 1"):
        parse_glare({"tail_fraction": 1.0})
    with pytest.raises(LedsimError, match="unknown key"):
        parse_glare({"strength": 1.0})
