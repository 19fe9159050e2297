"""The physical limits of a learned pattern (led_depth/learned_pattern.py), against hand values."""
from __future__ import annotations

import numpy as np
import pytest

from ledsim_testing import write_rig
from ledsim.headlight import pattern_matrix
from ledsim.render import RigLamps
from ledsim.rig import Rig
from led_depth.errors import LedDepthError
from led_depth.learned_pattern import (energy, flux_lm, glare_rule_pixels, pixel_max_cd, pixel_solid_angle_sr,
                                      projection_values)


@pytest.fixture(scope="module")
def default_rig():
    rig = Rig.load(None)
    return rig, RigLamps(rig)


def test_energy_budget_is_the_checkers_mean(default_rig):
    """checker1.0 on nsdd: 4 x 4 px cells from the axis; rows 14 above / 14 below split 14 on, 14
    off per column parity, columns 66 / 66 -> exactly half the pixels on."""
    _rig, lamps = default_rig
    assert energy(pattern_matrix("checker1.0", lamps.module)) == 0.5
    assert energy(np.zeros(lamps.module.shape)) == 0.0


def test_uniform_module_pixel_max_and_flux(tmp_path, uniform_ies):
    """A 10 kcd uniform module: every pixel's maximum is 10 kcd (pattern full gives the file in
    luminance), and the full-on flux into the 35 x 7 deg field is 10000 x dH x (sin 3.5 - sin -3.5)
    = 10000 x 0.610865 x 0.122097 = 745.85 lm; a pattern at half the energy sends half of it when
    its rows are symmetric about the axis (the checker)."""
    rig = Rig.load(write_rig(tmp_path / "rig.toml", hd_photometry=str(uniform_ies)))
    lamps = RigLamps(rig)
    assert np.allclose(pixel_max_cd(lamps), 10000.0, rtol=1e-5)
    omega = np.radians(35.0) * 2 * np.sin(np.radians(3.5))
    assert pixel_solid_angle_sr(lamps.module).sum() == pytest.approx(omega, rel=1e-12)
    full = flux_lm(np.ones(lamps.module.shape), lamps)
    assert full == pytest.approx(10000.0 * omega, rel=1e-5) and full == pytest.approx(745.85, abs=0.01)
    assert flux_lm(pattern_matrix("checker1.0", lamps.module), lamps) == pytest.approx(full / 2, rel=1e-6)


def test_projection_values_follow_the_contrast_floor(default_rig):
    """B50L lies 2.9 deg inside the field's top edge, far beyond the blur: a constant P = c sends
    (floor + (1 - floor) c) of the full-on intensity there, floor 0.04; zone III's worst pixel the
    same. P = 0 still sends the floor (25:1 contrast), so zone III counts the same pixels."""
    rig, lamps = default_rig
    shape = lamps.module.shape
    on, half, off = (projection_values(np.full(shape, c), lamps, rig) for c in (1.0, 0.5, 0.0))
    assert on["B50L_cd"] > 350 and not on["B50L_pass"]
    assert half["B50L_cd"] == pytest.approx(0.52 * on["B50L_cd"], abs=0.1)
    assert off["B50L_cd"] == pytest.approx(0.04 * on["B50L_cd"], abs=0.1)
    assert off["zone_III_worst_cd"] == pytest.approx(0.04 * on["zone_III_worst_cd"], abs=0.1)
    assert off["road_area_pixels_over"] == 0 and on["road_area_pixels_over"] > 0   # on means P > 0
    with pytest.raises(LedDepthError, match="within"):
        projection_values(np.full(shape, 1.5), lamps, rig)


def test_glare_rule_pixels_hold_zone_iii_and_b50l_at_what_p0_sends(default_rig):
    """Every other pixel on: zone III's worst pixel and B50L get exactly P = 0's intensity (the
    contrast floor); with the ideal lens (no floor, no blur) that passes zone III, which every
    pixel on fails."""
    from ledsim.headlight import LensModel, module_preset

    rig, lamps = default_rig
    off = glare_rule_pixels(lamps, rig)
    rest, floor = (projection_values(p, lamps, rig) for p in ((~off).astype(float), np.zeros(off.shape)))
    assert 39 < off.sum() < 0.1 * off.size
    assert rest["zone_III_worst_cd"] == floor["zone_III_worst_cd"] and rest["B50L_cd"] == floor["B50L_cd"]
    ideal = RigLamps(rig, module=module_preset("nsdd").with_(lens=LensModel.preset("ideal")))
    off = glare_rule_pixels(ideal, rig)
    assert projection_values((~off).astype(float), ideal, rig)["zone_III_pixels_over"] == 0
    assert projection_values(np.ones(off.shape), ideal, rig)["zone_III_pixels_over"] > 0
