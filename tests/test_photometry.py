"""Photometry subsystem: readers, frames, flux, symmetries, regulation, samples, CLI errors.

Expected values come from physics (flux of isotropic / Lambertian sources) or from the
direction formulas in docs/photometry.md, computed by hand here, never from the code under test.
"""
from __future__ import annotations

import hashlib
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ledsim.errors import LedsimError
from ledsim.photometry import Photometry, load_photometry, write_ies, write_ldt
from ledsim.photometry.model import dir_to_hv, hv_to_dir
from ledsim.photometry.regulation import check_beam, check_driving_beam, check_passing_beam, classify_beam

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "photometry"


def _ies(tmp_path, body: str, name="t.ies", *, encoding="utf-8", bom=False, crlf=False) -> Path:
    text = body.strip("\n") + "\n"
    if crlf:
        text = text.replace("\n", "\r\n")
    data = text.encode(encoding)
    if bom:
        data = b"\xef\xbb\xbf" + data
    p = tmp_path / name
    p.write_bytes(data)
    return p


# A 3 x 2 type C table: V 0, 45, 90; H 0, 180 (bilateral) with multiplier 2, ballast 0.5
# and version field 0.25 (must NOT be applied): cd = raw * 2 * 0.5 = raw.
SIMPLE = """IESNA:LM-63-2002
[TEST] T1
[MANUFAC] Caf\u00e9 Lumi\u00e8re
[MORE] second line
TILT=NONE
1 1000 2 3 2 1 2 0 0 0
0.5 0.25 100
0 45 90
0 180
100 80 10
60 40 5
"""


def test_ies_basic_values_multiplier_ballast_not_version_field(tmp_path):
    p = load_photometry(_ies(tmp_path, SIMPLE))
    assert p.photometric_type == "C" and not p.absolute
    np.testing.assert_allclose(p.intensity_native([0, 0, 0, 180], [0, 45, 90, 45]), [100, 80, 10, 40])
    assert p.keywords["MANUFAC"] == "Caf\u00e9 Lumi\u00e8re\nsecond line"
    assert p.meta["version"] == "LM-63-2002"
    assert p.sha256 == hashlib.sha256((tmp_path / "t.ies").read_bytes()).hexdigest()


@pytest.mark.parametrize("bom", [False, True])
@pytest.mark.parametrize("crlf", [False, True])
@pytest.mark.parametrize("encoding", ["utf-8", "latin-1"])
def test_ies_bom_crlf_latin1_commas_wrapping(tmp_path, bom, crlf, encoding):
    wrapped = SIMPLE.replace("0 45 90\n0 180\n100 80 10\n60 40 5\n", "0,45\n90 0\n\n180,100\n80 , 10 60\n40\n5\n")
    p = load_photometry(_ies(tmp_path, wrapped, encoding=encoding, bom=bom, crlf=crlf))
    np.testing.assert_allclose(p.candela, [[100, 80, 10], [60, 40, 5]])
    assert p.keywords["MANUFAC"].startswith("Caf\u00e9")
    assert p.keywords["TEST"] == "T1"


@pytest.mark.parametrize("header,version", [
    ("Some free text of a 1986 file\nmore text", "LM-63-1986"),
    ("IESNA91\n[TEST] x", "LM-63-1991"),
    ("IESNA:LM-63-1995\n[TEST] x", "LM-63-1995"),
    ("IESNA:LM-63-2002\n[TEST] x", "LM-63-2002"),
    ("IES:LM-63-2019\n[TEST] x", "LM-63-2019"),
])
def test_ies_versions(tmp_path, header, version):
    body = header + "\n" + SIMPLE.split("\n", 4)[4]
    p = load_photometry(_ies(tmp_path, body))
    assert p.meta["version"] == version
    np.testing.assert_allclose(p.candela, [[100, 80, 10], [60, 40, 5]])


def test_tilt_include_and_tilt_file(tmp_path):
    tilt_block = "1\n3\n0 45\n90\n1 0.9 0.5\n"
    inc = SIMPLE.replace("TILT=NONE\n", "TILT=INCLUDE\n" + tilt_block)
    p = load_photometry(_ies(tmp_path, inc))
    assert p.meta["tilt"]["geometry"] == 1
    assert p.meta["tilt"]["angles"] == [0, 45, 90] and p.meta["tilt"]["factors"] == [1, 0.9, 0.5]
    np.testing.assert_allclose(p.candela, [[100, 80, 10], [60, 40, 5]])
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "lamp.tlt").write_text(tilt_block)
    p2 = load_photometry(_ies(tmp_path, SIMPLE.replace("TILT=NONE", "TILT=lamp.tlt"), name="sub/t2.ies"))
    assert p2.meta["tilt"]["factors"] == [1, 0.9, 0.5]
    np.testing.assert_allclose(p2.candela, p.candela)
    with pytest.raises(LedsimError, match="missing.tlt"):
        load_photometry(_ies(tmp_path, SIMPLE.replace("TILT=NONE", "TILT=missing.tlt"), name="t3.ies"))


def test_absolute_photometry_flag(tmp_path):
    p = load_photometry(_ies(tmp_path, SIMPLE.replace("1 1000 2 3", "1 -1 2 3")))
    assert p.absolute
    np.testing.assert_allclose(p.candela[0], [100, 80, 10])


# ---------------------------------------------------------------- frames and types


def test_hv_direction_formula():
    h, v = 20.0, 5.0
    d = hv_to_dir(h, v)
    ch, sh, cv, sv = math.cos(math.radians(h)), math.sin(math.radians(h)), math.cos(math.radians(v)), \
        math.sin(math.radians(v))
    np.testing.assert_allclose(d, [cv * ch, -cv * sh, sv])
    assert d[1] < 0  # H > 0 is to the right = -y
    hh, vv = dir_to_hv(d)
    assert abs(hh - h) < 1e-12 and abs(vv - v) < 1e-12


def _linear_file(ptype):
    """A table linear in the file's own angles: I = 5000 + 10 a + 30 b (exact under bilinear)."""
    if ptype == "C":
        a = np.arange(0.0, 360.1, 10.0)
        b = np.arange(0.0, 180.1, 5.0)
    else:
        a = np.arange(-90.0, 90.1, 5.0)
        b = np.arange(-90.0, 90.1, 5.0)
    aa, bb = np.meshgrid(a, b, indexing="ij")
    return Photometry(ptype, a, b, 5000 + 10 * aa + 30 * bb)


def test_type_a_b_c_give_different_answers_at_20_5():
    h, v = math.radians(20), math.radians(5)
    # hand-computed native angles of the type-A direction (20, 5) from the notes' formulas
    d = (math.cos(v) * math.cos(h), -math.cos(v) * math.sin(h), math.sin(v))
    hb = math.degrees(math.asin(-d[1]))                     # type B: d = (cosH cosV, -sinH, cosH sinV)
    vb = math.degrees(math.atan2(d[2], d[0]))
    gamma = math.degrees(math.acos(-d[2]))                  # type C: d = (sin g cos C, sin g sin C, -cos g)
    c = math.degrees(math.atan2(d[1], d[0])) % 360
    assert abs(hb - 19.92) < 0.01 and abs(vb - 5.32) < 0.01 and abs(gamma - 95) < 1e-9 and abs(c - 340) < 1e-9
    ia = float(_linear_file("A").intensity_hv(20, 5))
    ib = float(_linear_file("B").intensity_hv(20, 5))
    ic = float(_linear_file("C").intensity_hv(20, 5))
    assert ia == pytest.approx(5000 + 200 + 150, rel=1e-12)
    assert ib == pytest.approx(5000 + 10 * hb + 30 * vb, rel=1e-9)
    assert ic == pytest.approx(5000 + 10 * c + 30 * gamma, rel=1e-9)
    assert abs(ia - ib) > 5  # the 0.3 deg A/B difference is visible


def test_type_c_frame_nadir_c0_c90():
    c = np.array([0.0, 90.0, 180.0, 270.0, 360.0])
    g = np.array([0.0, 90.0, 180.0])
    table = np.array([[1, 10, 100], [1, 20, 100], [1, 30, 100], [1, 40, 100], [1, 10, 100]], float)
    p = Photometry("C", c, g, table)
    d = np.array([[0, 0, -1], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, 1]], float)
    np.testing.assert_allclose(p.intensity_dir(d), [1, 10, 20, 30, 40, 100])
    # C90 is +y = left = H -90 in automotive angles
    assert float(p.intensity_hv(-90, 0)) == pytest.approx(20)
    assert float(p.intensity_hv(90, 0)) == pytest.approx(40)


def test_peak_hv_of_type_c_and_coverage_zero_outside():
    c = np.array([0.0, 90.0, 180.0])
    g = np.arange(0.0, 91.0, 10.0)
    table = np.ones((3, len(g)))
    table[0, 6] = 50.0  # C0, gamma 60 -> direction (sin60, 0, -cos60): H 0, V -30
    p = Photometry("C", c, g, table)
    assert p.peak_cd == 50.0
    assert p.peak_hv == pytest.approx((0.0, -30.0), abs=1e-9)
    assert float(p.intensity_hv(0, 10)) == 0.0       # above the horizon: gamma > 90 not covered
    a = Photometry("A", [-10, 10], [-5, 5], np.full((2, 2), 7.0))
    np.testing.assert_allclose(a.intensity_hv([0, 15, 0, -10.5], [0, 0, 6, 0]), [7, 0, 0, 0])


def test_type_a_lateral_symmetry_and_broadcasting():
    h = np.array([0.0, 5.0, 10.0])
    v = np.array([-5.0, 0.0, 5.0])
    table = np.arange(9.0).reshape(3, 3) + 1
    p = Photometry("A", h, v, table)
    assert float(p.intensity_hv(-5, 0)) == float(p.intensity_hv(5, 0)) == 5.0
    out = p.intensity_hv(np.array([-10, 0, 10])[:, None], np.array([-5, 5])[None, :])
    assert out.shape == (3, 2)
    np.testing.assert_allclose(out, [[7, 9], [1, 3], [7, 9]])


def test_bilinear_matches_scipy_on_nonuniform_grid():
    from scipy.interpolate import RegularGridInterpolator
    rng = np.random.default_rng(1)
    h = np.unique(np.concatenate([np.linspace(-30, -5, 6), np.linspace(-5, 5, 41), [12.5, 30]]))
    v = np.unique(np.concatenate([np.linspace(-10, -1, 4), np.linspace(-1, 2, 31), [6, 10]]))
    table = rng.uniform(0, 1000, (len(h), len(v)))
    p = Photometry("A", h, v, table)
    q = rng.uniform([-30, -10], [30, 10], (5000, 2))
    ref = RegularGridInterpolator((h, v), table)(q)
    np.testing.assert_allclose(p.intensity_hv(q[:, 0], q[:, 1]), ref, rtol=1e-12, atol=1e-9)


def test_million_lookups_are_vectorised():
    p = load_photometry(SAMPLES / "low_beam_r112.ies")
    rng = np.random.default_rng(0)
    h, v = rng.uniform(-30, 30, 1_000_000), rng.uniform(-10, 5, 1_000_000)
    t0 = time.perf_counter()
    p.intensity_hv(h, v)
    assert time.perf_counter() - t0 < 2.0  # ~0.1 s on an idle core; generous for shared CI machines


# ---------------------------------------------------------------- flux against physics


def test_flux_isotropic_type_c_from_file(tmp_path):
    body = "IESNA:LM-63-2002\n[TEST] iso\nTILT=NONE\n1 -1 1 3 1 1 2 0 0 0\n1 1 0\n0 90 180\n0\n100 100 100\n"
    p = load_photometry(_ies(tmp_path, body))
    assert p.flux_lm == pytest.approx(4 * math.pi * 100, rel=1e-9)


def test_flux_lambertian_type_c():
    g = np.arange(0.0, 90.1, 5.0)
    p = Photometry("C", [0.0], g, (1000 * np.cos(np.radians(g)))[None])
    assert p.flux_lm == pytest.approx(math.pi * 1000, rel=0.01)
    assert abs(p.flux_lm / (math.pi * 1000) - 1) < 0.002


def test_flux_type_a_lambertian_forward_and_isotropic():
    h = np.arange(-90.0, 90.1, 5.0)
    v = np.arange(-90.0, 90.1, 5.0)
    hh, vv = np.meshgrid(np.radians(h), np.radians(v), indexing="ij")
    lam = Photometry("A", h, v, 500 * np.cos(hh) * np.cos(vv))   # I0 cos(angle to +x)
    assert abs(lam.flux_lm / (math.pi * 500) - 1) < 0.005
    full = Photometry("A", np.arange(-180.0, 180.1, 10.0), v, np.full((37, len(v)), 20.0))
    assert full.flux_lm == pytest.approx(4 * math.pi * 20, rel=1e-9)
    hb = np.arange(-90.0, 90.1, 10.0)
    vb = np.arange(-90.0, 90.1, 10.0)   # type B over V -90..90: the forward hemisphere
    half = Photometry("B", hb, vb, np.full((len(hb), len(vb)), 20.0))
    assert half.flux_lm == pytest.approx(2 * math.pi * 20, rel=1e-9)


# ---------------------------------------------------------------- LM-63 type C symmetries


@pytest.mark.parametrize("planes", [[0], [0, 30, 60, 90], [0, 45, 90, 135, 180], [90, 135, 180, 225, 270],
                                    list(range(0, 361, 45)), list(range(0, 360, 30))])
def test_ies_type_c_symmetries_rotational(planes):
    g = np.arange(0.0, 180.1, 10.0)
    f = 100 + 50 * np.cos(np.radians(g))
    p = Photometry("C", planes, g, np.tile(f, (len(planes), 1)))
    cq, gq = np.meshgrid(np.arange(0, 360, 7.0), np.arange(0, 180, 3.0), indexing="ij")
    ref = np.interp(gq, g, f)
    np.testing.assert_allclose(p.intensity_native(cq, gq), ref, rtol=1e-12)


def test_ies_type_c_90_270_mirror():
    # f(C) = 10 + sin C is symmetric about the C90-C270 plane: f(C) = f(180 - C)
    c = np.arange(90.0, 270.1, 15.0)
    g = np.array([0.0, 90.0])
    p = Photometry("C", c, g, np.tile((10 + np.sin(np.radians(c)))[:, None], (1, 2)))
    for cq in (0.0, 30.0, 300.0, 345.0):
        want = 10 + math.sin(math.radians(cq))
        assert float(p.intensity_native(cq, 45.0)) == pytest.approx(want, abs=0.02)  # bilinear between nodes
    assert float(p.intensity_native(30.0, 45.0)) == pytest.approx(10 + math.sin(math.radians(150)), abs=1e-12)


# ---------------------------------------------------------------- EULUMDAT


def _ldt_lines(isym, mc, ng, dg, c_angles, gammas, values, *, lamps=1, flux=1000, conv=1.0, comma=False):
    f = (lambda x: str(x).replace(".", ",")) if comma else str
    head = ["Test company \u00e9", "1", str(isym), str(mc), f(360 / mc if mc else 0), str(ng), f(dg),
            "", "Lamp\u00e9", "NR1", "t.ldt", "2026"]          # blank report line kept
    head += ["100", "100", "10", "90", "90", "0", "0", "0", "0", "100", f(80.0), f(conv), "0", "1"]
    head += [str(lamps), "LED", f(flux), "4000", "80", "10"]
    head += ["0.5"] * 10
    head += [f(c) for c in c_angles] + [f(g) for g in gammas] + [f(v) for v in values]
    return head


def _write_lines(tmp_path, lines, name="t.ldt", bom=True, crlf=True):
    nl = "\r\n" if crlf else "\n"
    data = (nl.join(lines) + nl).encode("latin-1")
    p = tmp_path / name
    p.write_bytes((b"\xef\xbb\xbf" if bom else b"") + data)
    return p


def test_ldt_handwritten_commas_latin1_bom_crlf(tmp_path):
    # Isym 1, 3 gammas; values in cd/klm; lamp flux 2000 lm, conversion factor 1.5 -> x 3
    lines = _ldt_lines(1, 1, 3, 45, [0], [0, 45, 90], [100.5, 50, 10], flux=2000, conv=1.5, comma=True)
    p = load_photometry(_write_lines(tmp_path, lines))
    assert p.photometric_type == "C" and not p.absolute
    np.testing.assert_allclose(p.intensity_native([0, 123, 0], [0, 45, 90]), [301.5, 150, 30])
    assert p.keywords["COMPANY"] == "Test company \u00e9" and p.keywords["REPORT"] == ""
    assert p.keywords["LUMINAIRE"] == "Lamp\u00e9"


def test_ldt_absolute_photometry(tmp_path):
    # absolute: negative lamp count, flux field = luminaire flux; an isotropic table of
    # 1000 / (4 pi) cd/klm must integrate to that flux
    val = 1000 / (4 * math.pi)
    lines = _ldt_lines(1, 1, 3, 90, [0], [0, 90, 180], [val] * 3, lamps=-1, flux=5000)
    p = load_photometry(_write_lines(tmp_path, lines))
    assert p.absolute
    assert p.flux_lm == pytest.approx(5000, rel=1e-4)
    lines = _ldt_lines(1, 1, 3, 90, [0], [0, 90, 180], [7, 7, 7], lamps=-1, flux=0)
    q = load_photometry(_write_lines(tmp_path, lines, name="abs0.ldt"))
    assert float(q.intensity_hv(0, 0)) == pytest.approx(7)   # no flux given: values are cd


def _sym_fn(kind):
    return {
        "rot": lambda c, g: 100 + 80 * np.cos(np.radians(g)),
        "quad": lambda c, g: 100 + 40 * np.cos(np.radians(2 * c)) * np.sin(np.radians(g)),
        "c0c180": lambda c, g: 100 + 40 * np.cos(np.radians(c)) * np.sin(np.radians(g)),
        "c90c270": lambda c, g: 100 + 40 * np.sin(np.radians(c)) * np.sin(np.radians(g)),
    }[kind]


_STORED = {0: (0, 345), 1: (0, 0), 2: (0, 180), 3: (270, 90), 4: (0, 90)}  # Isym 3: C270..C360/C0..C90


@pytest.mark.parametrize("kind,isyms", [("rot", [0, 1, 2, 3, 4]), ("quad", [0, 2, 3, 4]),
                                        ("c0c180", [0, 2]), ("c90c270", [0, 3])])
def test_ldt_symmetries_expand_to_same_distribution(tmp_path, kind, isyms):
    f = _sym_fn(kind)
    mc, g = 24, np.arange(0.0, 180.1, 7.5)
    cq, gq = np.meshgrid(np.arange(0, 360, 15.0), g, indexing="ij")   # the nodes: exact comparison
    results = []
    for isym in isyms:
        lo, hi = _STORED[isym]
        c = np.r_[np.arange(lo, 360, 15.0), np.arange(0, hi + 0.1, 15.0)] if lo > hi else np.arange(lo, hi + 0.1, 15.0)
        planes = np.broadcast_to(f(c[:, None], g[None, :]), (len(c), len(g)))
        path = write_ldt(tmp_path / f"{kind}{isym}.ldt", g, planes, isym=isym, mc=mc, lamp_flux_lm=2500,
                          decimals=7)
        p = load_photometry(path)
        results.append(p.intensity_native(cq, gq))
        np.testing.assert_allclose(results[-1], f(cq, gq), rtol=1e-5)
    for r in results[1:]:
        np.testing.assert_allclose(r, results[0], rtol=1e-6)


def test_ldt_isym3_throw_side_and_alternative_lamp_sets(tmp_path):
    """The structure of the real files checked in docs/photometry.md: an Isym 3 luminaire like the
    TRILUX one (Mc 144, Ng 73, relative photometry) whose stored half C270..C0..C90 ends in the
    throw at C90 (the street side), and a file with two alternative lamp sets (the Tulux one):
    the cd/klm values scale with the first set's flux only."""
    mc, g = 144, np.arange(0.0, 180.1, 2.5)
    c = np.r_[np.arange(270.0, 360.0, 2.5), np.arange(0.0, 90.1, 2.5)]        # stored order
    cc, gg = np.meshgrid(c, g, indexing="ij")
    planes = 200.0 + 700.0 * np.maximum(np.sin(np.radians(cc)), 0.0) * np.exp(-0.5 * ((gg - 45) / 12) ** 2)
    planes *= gg <= 90
    p = load_photometry(write_ldt(tmp_path / "isym3.ldt", g, planes, isym=3, mc=mc, lamp_flux_lm=1800,
                                  lorl=99.95, decimals=6))
    assert p.intensity_native(90, 45) == pytest.approx(900.0, rel=1e-6)     # last stored plane
    assert p.intensity_native(270, 45) == pytest.approx(200.0, rel=1e-6)    # first stored plane
    for cq in (30.0, 60.0, 85.0):                                           # mirrored: I(C) = I(180 - C)
        assert p.intensity_native(180 - cq, 45) == pytest.approx(p.intensity_native(cq, 45), rel=1e-9)
    # hand integral: 200 cd over the lower hemisphere plus the linear ramp to 0 over 90..92.5 deg
    # (half a 2.5 deg strip at the horizon), and 700 * (int sin+ dC = 2) * int exp() sin g dg
    gq = np.linspace(0, 90, 9001)
    lobe = np.trapezoid(np.exp(-0.5 * ((gq - 45) / 12) ** 2) * np.sin(np.radians(gq)), np.radians(gq))
    expected = 200 * 2 * np.pi * (1 + np.radians(2.5) / 2) + 700 * 2 * lobe
    assert p.flux_lm == pytest.approx(expected, rel=2e-3)
    # two lamp sets (1983 lm and 2643 lm alternatives): the values are per klm of the first
    lines = _ldt_lines(1, 1, 3, 45, [0], [0, 45, 90], [100.0, 50.0, 10.0], flux=1983)
    lines[25] = "2"                                             # number of lamp sets (line 26)
    lines[32:32] = ["1", "LED", "2643", "4000", "80", "25"]     # after the first set (lines 27-32)
    two = load_photometry(_write_lines(tmp_path, lines, name="two.ldt"))
    assert len(two.meta["lamp_sets"]) == 2
    np.testing.assert_allclose(two.intensity_native([0, 0, 0], [0, 45, 90]), [198.3, 99.15, 19.83])


# ---------------------------------------------------------------- the shipped samples


def test_samples_regenerate_byte_identical(tmp_path):
    sys.path.insert(0, str(SAMPLES))
    try:
        import make_samples
    finally:
        sys.path.remove(str(SAMPLES))
    for f in make_samples.make(tmp_path):
        assert f.read_bytes() == (SAMPLES / f.name).read_bytes(), f.name
        assert b"SYNTHETIC" in f.read_bytes()


def test_low_beam_sample_passes_r112_and_has_a_cutoff():
    p = load_photometry(SAMPLES / "low_beam_r112.ies")
    rows = check_passing_beam(p)
    assert [r.point for r in rows if not r.passed] == []
    assert {r.point for r in rows} >= {"B50L", "75R", "50R", "50V", "25L", "25R", "Zone III max", "G (2.5L)"}
    assert classify_beam(p) == "low"
    # flat cut-off on the left, 15 deg rise on the right
    assert float(p.intensity_hv(-5, -1.2)) > 20 * float(p.intensity_hv(-5, 0.0))
    assert float(p.intensity_hv(3, 0.0)) > 20 * float(p.intensity_hv(-3, 0.0))
    row_g = [r for r in rows if r.point.startswith("G")][0]
    assert 0.13 <= row_g.measured <= 0.40


def test_passing_beam_table_is_complete():
    """Every point and zone of the R112 class B table is checked (50L, 75L and BR were missing)."""
    from ledsim.photometry.regulation import PASSING_POINTS

    assert {name for name, *_ in PASSING_POINTS} == {"B50L", "BR", "75R", "75L", "50L", "50R", "50V", "25L", "25R"}
    rows = {r.point: r for r in check_passing_beam(load_photometry(SAMPLES / "low_beam_r112.ies"))}
    assert {"Zone III max", "Zone IV min", "Zone I max", "cut-off", "G (2.5L)"} <= set(rows)
    assert {"P1+P2+P3", "P4+P5+P6", "P7", "P8"} <= set(rows)
    assert dict((n, lim) for n, _h, _v, _k, lim in PASSING_POINTS)["50L"] == 13_200.0


def _ramp_beam(vc, bright_50l=1.0):
    """Type A beam on a 0.02 deg V grid: log I falls 2.3 decades across V = vc (inflection there)."""
    from scipy.special import ndtr

    h = np.arange(-12.0, 12.01, 0.1)
    v = np.arange(-4.0, 4.001, 0.02)
    hh, vv = np.meshgrid(h, v, indexing="ij")
    below = 30_000 * np.exp(-0.5 * (((hh - 1.0) / 4.0) ** 2 + ((vv + 1.0) / 1.2) ** 2))
    below *= np.where(hh < 0, bright_50l, 1.0)
    return Photometry("A", h, v, below * 10.0 ** (-2.3 * ndtr((vv - vc) / 0.3)))


def test_cut_off_is_located_by_the_inflection_and_the_lamp_re_aimed():
    from ledsim.photometry.regulation import cutoff_position

    for vc in (-0.3, -0.57, -0.9):
        assert cutoff_position(_ramp_beam(vc)) == pytest.approx(vc, abs=0.03)
    # aimed 0.27 deg too high: the check moves it down to 0.57D before reading the points
    high = _ramp_beam(-0.3)
    rows_h = {r.point: r for r in check_passing_beam(high)}
    shift = rows_h["cut-off"].measured
    assert shift == pytest.approx(-0.27, abs=0.03)
    for name in ("25R", "50V", "B50L"):   # every point is read on the re-aimed beam: I(H, V - shift)
        r = rows_h[name]
        assert r.measured == pytest.approx(float(high.intensity_hv(r.h_deg, r.v_deg - shift)), rel=1e-9)
        assert r.measured != pytest.approx(float(high.intensity_hv(r.h_deg, r.v_deg)), rel=0.02)
    # a beam too bright on the left fails 50L (the shipped sample used to: 14,635 > 13,200 cd)
    rows = {r.point: r for r in check_passing_beam(_ramp_beam(-0.57, bright_50l=4.0))}
    assert not rows["50L"].passed and rows["50L"].measured > 13_200


def test_zone_extremes_are_exact_at_corners_and_edges():
    """The zone maximum of a coarse random table is the interpolant's true maximum over the
    polygon: never below a 0.002 deg brute-force sampling, and equal to it within 1e-4."""
    from ledsim.photometry.regulation import PASSING_ZONES, inside_polygon, zone_extreme, Aimed

    rng = np.random.default_rng(7)
    h, v = np.arange(-12.0, 12.01, 0.7), np.arange(-11.0, 6.01, 0.45)
    p = Aimed(Photometry("A", h, v, rng.uniform(0, 1000, (len(h), len(v)))), 0.13)
    for zone in PASSING_ZONES:
        poly = zone.polygon
        hs, vs = np.array(poly).T
        hh, vv = np.meshgrid(np.arange(hs.min(), hs.max() + 1e-9, 0.002 if zone.name != "Zone I" else 0.01),
                             np.arange(vs.min(), vs.max() + 1e-9, 0.002 if zone.name != "Zone I" else 0.01))
        inside = inside_polygon(poly, hh, vv)
        brute = p.intensity_hv(hh[inside], vv[inside])
        for kind, ref in (("max", brute.max()), ("min", brute.min())):
            exact, eh, ev = zone_extreme(p, poly, kind)
            assert inside_polygon(poly, np.array([eh]), np.array([ev]), tol=1e-6)[0]
            assert (exact >= ref - 1e-6) if kind == "max" else (exact <= ref + 1e-6)
            assert exact == pytest.approx(ref, rel=1e-3)
    # a bright spot just outside the zone III corner 8R 2U does not leak in, the corner value counts
    z3 = PASSING_ZONES[0].polygon
    spot = Photometry("A", h, v, np.where((np.abs(h[:, None] - 8.4) < 0.4) & (np.abs(v[None, :] - 2.25) < 0.3),
                                          5000.0, 10.0))
    value, zh, zv = zone_extreme(Aimed(spot, 0.0), z3, "max")
    assert value == pytest.approx(float(spot.intensity_hv(zh, zv))) and value > 10.0


def test_zone_corners_and_sign_points_by_hand():
    """Zone III reaches down to H-H at 4L (corner 4L H-H, not 4L 1U), zone I ends at 4D, and the
    overhead-sign points 1-8 are summed as in the table - each checked on hand-made tables."""
    from ledsim.photometry.regulation import PASSING_ZONES, zone_extreme, Aimed

    h, v = np.arange(-12.0, 12.01, 0.5), np.arange(-8.0, 6.01, 0.5)
    z3, z1 = PASSING_ZONES[0].polygon, PASSING_ZONES[2].polygon

    def spot(hc, vc, peak=5000.0):
        return Photometry("A", h, v, np.where((h[:, None] == hc) & (v[None, :] == vc), peak, 10.0))

    # a node of 5000 cd at the corner 4L H-H: the zone III maximum is exactly that corner
    value, zh, zv = zone_extreme(Aimed(spot(-4.0, 0.0), 0.0), z3, "max")
    assert (value, zh, zv) == (pytest.approx(5000.0), pytest.approx(-4.0), pytest.approx(0.0))
    # (with the old corner 4L 1U the nearest zone point, on the edge to H-V, sees only the 10 cd floor)
    old = ((-8.0, 1.0), (-8.0, 4.0), (8.0, 4.0), (8.0, 2.0), (6.0, 1.5), (1.5, 1.5), (0.0, 0.0), (-4.0, 1.0))
    assert zone_extreme(Aimed(spot(-4.0, 0.0), 0.0), old, "max")[0] == pytest.approx(10.0)
    # zone I: a node at 4D on V-V counts (lower edge), one at 5D does not (the old 10D edge took it)
    assert zone_extreme(Aimed(spot(0.0, -4.0), 0.0), z1, "max")[0] == pytest.approx(5000.0)
    assert zone_extreme(Aimed(spot(0.0, -5.0), 0.0), z1, "max")[0] == pytest.approx(10.0)
    # a uniform 64 cd beam: 1+2+3 = 192 >= 190 passes, 4+5+6 = 192 < 375, P7 64 < 65, P8 64 < 125 fail
    rows = {r.point: r for r in check_passing_beam(Photometry("A", h, v, np.full((len(h), len(v)), 64.0)))}
    assert rows["P1+P2+P3"].measured == pytest.approx(192.0) and rows["P1+P2+P3"].passed
    assert rows["P4+P5+P6"].measured == pytest.approx(192.0) and not rows["P4+P5+P6"].passed
    assert not rows["P7"].passed and not rows["P8"].passed


def test_high_beam_sample_passes_r112():
    p = load_photometry(SAMPLES / "high_beam_r112.ies")
    beam, rows = check_beam(p, "auto")
    assert beam == "high" and all(r.passed for r in rows)
    assert 80_000 <= p.peak_cd <= 100_000 and p.peak_hv == (0.0, 0.0)


def test_regulation_detects_failures():
    p = load_photometry(SAMPLES / "high_beam_r112.ies")
    rows = {r.point: r for r in check_passing_beam(p)}
    assert not rows["B50L"].passed and not rows["Zone III max"].passed   # glare above the cut-off
    dim = Photometry("A", p.h_angles, p.v_angles, p.candela * 0.3)       # Imax 27 kcd < 40.5 kcd
    assert not check_driving_beam(dim)[0].passed


@pytest.mark.parametrize("name,fov_h,fov_v", [("hd_module_base.ies", 35, 7), ("hd_module_dmd_base.ies", 14, 7)])
def test_hd_module_samples(name, fov_h, fov_v):
    p = load_photometry(SAMPLES / name)
    assert p.peak_cd == pytest.approx(50_000, rel=0.02)
    assert p.photometric_type == "A"
    h = p.h_angles
    assert h[0] <= -fov_h / 2 - 2 and h[-1] >= fov_h / 2 + 2 and np.max(np.diff(h)) <= 0.25
    assert p.v_angles[0] <= -6 and p.v_angles[-1] >= 6 and np.max(np.diff(p.v_angles)) <= 0.25
    # the lens-blurred field edge: ~0 at the file's edge, the 1 % contour just outside the field
    assert float(p.intensity_hv(h[-1], 0)) < 1e-3 * p.peak_cd
    assert float(p.intensity_hv(0, p.v_angles[0])) < 1e-3 * p.peak_cd
    h0, h1, v0, v1 = p.beam_extent(0.01)
    assert fov_h / 2 < h1 < fov_h / 2 + 1.5 and -fov_h / 2 - 1.5 < h0 < -fov_h / 2
    assert fov_v / 2 < v1 < fov_v / 2 + 1.5 and -fov_v / 2 - 1.5 < v0 < -fov_v / 2


def test_street_light_ies_and_ldt_agree():
    a = load_photometry(SAMPLES / "street_light.ies")
    b = load_photometry(SAMPLES / "street_light.ldt")
    assert a.photometric_type == b.photometric_type == "C"
    assert a.flux_lm == pytest.approx(10_000, rel=0.01) and b.flux_lm == pytest.approx(10_000, rel=0.01)
    rng = np.random.default_rng(3)
    d = rng.normal(size=(2000, 3))
    d[:, 2] = -np.abs(d[:, 2])
    np.testing.assert_allclose(a.intensity_dir(d), b.intensity_dir(d), rtol=1e-3, atol=0.05)
    # batwing: stronger at 60-70 deg along the road than straight down; nothing upward
    along = float(a.intensity_dir(np.array([math.sin(math.radians(65)), 0, -math.cos(math.radians(65))])))
    assert along > 1.5 * float(a.intensity_dir(np.array([0, 0, -1.0])))
    assert float(a.intensity_dir(np.array([0, 0, 1.0]))) == 0.0


# ---------------------------------------------------------------- errors


BAD_IES = {
    "truncated": (SIMPLE.rsplit("\n", 2)[0] + "\n", "ends early"),
    "extra_values": (SIMPLE + "7 8\n", "do not match"),
    "wrong_counts": (SIMPLE.replace("1 1000 2 3 2 1", "1 1000 2 4 2 1"), "ends early"),
    "non_number": (SIMPLE.replace("60 40 5", "60 forty 5"), "expected a number"),
    "unknown_type": (SIMPLE.replace("1 1000 2 3 2 1 2", "1 1000 2 3 2 4 2"), "unknown photometric type 4"),
    "no_tilt": ("IESNA:LM-63-2002\n[TEST] x\n1 2 3\n", "no TILT"),
    "decreasing_angles": (SIMPLE.replace("0 45 90", "0 90 45"), "must increase"),
    "empty": ("", "empty"),
}


@pytest.mark.parametrize("case", sorted(BAD_IES))
def test_bad_ies_raises_ledsim_error_naming_file(tmp_path, case):
    text, what = BAD_IES[case]
    path = tmp_path / f"bad_{case}.ies"
    path.write_text(text)
    with pytest.raises(LedsimError) as exc:
        load_photometry(path)
    msg = str(exc.value)
    assert f"bad_{case}.ies" in msg and what in msg and "\n" not in msg
    assert exc.value.source == str(path)


def test_bad_ldt_and_other_bad_inputs(tmp_path):
    good = _ldt_lines(1, 1, 3, 45, [0], [0, 45, 90], [100, 50, 10])
    cases = {
        "trunc.ldt": (good[:-1], "ends early"),
        "isym.ldt": (good[:2] + ["7"] + good[3:], "Isym 7"),
        "nan.ldt": (good[:-1] + ["ten"], "expected a number"),
        "short.ldt": (good[:10], "ends early"),
    }
    for name, (lines, what) in cases.items():
        with pytest.raises(LedsimError, match=what) as exc:
            load_photometry(_write_lines(tmp_path, lines, name=name))
        assert name in str(exc.value)
    with pytest.raises(LedsimError, match="no such file"):
        load_photometry(tmp_path / "missing.ies")
    (tmp_path / "x.txt").write_text("hello")
    with pytest.raises(LedsimError, match="unknown photometry format"):
        load_photometry(tmp_path / "x.txt")
    with pytest.raises(LedsimError, match="is a directory"):
        load_photometry(tmp_path)


def test_cli_bad_file_exit_2_one_line(tmp_path, capsys):
    from ledsim.cli import main
    bad = tmp_path / "bad.ies"
    bad.write_text(BAD_IES["truncated"][0])
    assert main(["photometry", "info", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ledsim: error: ") and "bad.ies" in err and err.count("\n") == 1


def test_cli_subprocess_no_traceback(tmp_path):
    bad = tmp_path / "bad.ies"
    bad.write_text(BAD_IES["non_number"][0])
    r = subprocess.run([sys.executable, "-m", "ledsim", "photometry", "info", str(bad)], capture_output=True,
                       text=True, cwd=ROOT, timeout=60)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1 and "bad.ies" in r.stderr


def test_cli_info_and_check(capsys):
    from ledsim.cli import main
    assert main(["photometry", "info", str(SAMPLES / "high_beam_r112.ies"), "--check"]) == 0
    out = capsys.readouterr().out
    assert "90,000 cd" in out and "driving beam" in out and "FAIL" not in out and "sha256" in out
    assert main(["photometry", "info", str(SAMPLES / "street_light.ldt"), "--check", "--beam", "low"]) == 1
    assert "FAIL" in capsys.readouterr().out


@pytest.mark.parametrize("ptype", ["A", "B", "C"])
def test_hv_fast_paths_match_direction_path_and_nan_is_zero(ptype):
    p = _linear_file(ptype)
    rng = np.random.default_rng(7)
    h, v = rng.uniform(-80, 80, 3000), rng.uniform(-80, 80, 3000)
    np.testing.assert_allclose(p.intensity_hv(h, v), p.intensity_dir(hv_to_dir(h, v)), rtol=1e-9)
    # V beyond the pole is the same direction as (H + 180, 180 - V)
    assert float(p.intensity_hv(-10, 100)) == pytest.approx(float(p.intensity_hv(170, 80)), rel=1e-9)
    np.testing.assert_array_equal(p.intensity_hv([np.nan, 0.0], [0.0, np.nan]), [0.0, 0.0])
    assert float(p.intensity_dir(np.zeros(3))) == 0.0


def test_ies_1986_without_any_header_and_dos_eof(tmp_path):
    body = SIMPLE.split("\n", 4)[4]          # starts at the TILT line
    p = _ies(tmp_path, body)
    p.write_bytes(p.read_bytes() + b"\x1a")
    q = load_photometry(p)
    assert q.meta["version"] == "LM-63-1986"
    np.testing.assert_allclose(q.candela, [[100, 80, 10], [60, 40, 5]])


def test_very_uneven_axis_falls_back_to_binary_search():
    h = np.array([-20.0, 0.0, 1e-5, 20.0])
    v = np.array([-5.0, 5.0])
    table = np.array([[0.0, 0.0], [100.0, 100.0], [200.0, 200.0], [0.0, 0.0]])
    p = Photometry("A", h, v, table)
    np.testing.assert_allclose(p.intensity_hv([-10.0, 0.5e-5, 10.0, np.nan], 0.0), [50.0, 150.0, 100.0, 0.0],
                               rtol=1e-6)


def test_cli_json_summary(capsys):
    import json

    from ledsim.cli import main
    assert main(["photometry", "info", str(SAMPLES / "low_beam_r112.ies"), "--check", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["photometric_type"] == "A" and s["beam"] == "low" and all(r["passed"] for r in s["check"])
    assert s["sha256"] == hashlib.sha256((SAMPLES / "low_beam_r112.ies").read_bytes()).hexdigest()
    assert s["extent_10pct_deg"][3] < 1.0   # nothing bright above the cut-off


@pytest.mark.parametrize("ptype,h,v", [("A", [-10.0, 0.0, 12.5], [-5.0, 0.0, 2.5, 5.0]),
                                       ("C", [0.0, 90.0, 180.0], [0.0, 30.0, 60.0, 90.0])])
def test_write_ies_round_trip(tmp_path, ptype, h, v):
    cd = np.arange(12.0).reshape(3, 4) * 111.1 + 5
    path = write_ies(tmp_path / "w.ies", h, v, cd, photometric_type=ptype, multiplier=2.0, lumens_per_lamp=800,
                     keywords={"TEST": "rt", "OTHER": "line 1\nline 2"})
    text = path.read_bytes().decode()
    assert text.startswith("IES:LM-63-2019\r\n") and "[MORE] line 2" in text
    p = load_photometry(path)
    assert p.photometric_type == ptype and not p.absolute and p.meta["candela_multiplier"] == 2.0
    assert p.keywords["OTHER"] == "line 1\nline 2"
    np.testing.assert_allclose(p.candela, cd, atol=0.1)   # the file stores cd / multiplier to 0.1
