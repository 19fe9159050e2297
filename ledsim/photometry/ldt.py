"""EULUMDAT (.ldt) reader and a small writer.

Layout: 26 fixed header lines, 6 lines per lamp set, 10 direct ratios, then Mc C-angles,
Ng gamma angles and the stored planes' intensities in cd/klm (one value per line in the
standard; we read the numeric tail as a whitespace-separated stream).

Stored planes by symmetry indicator Isym:
0 all Mc planes; 1 one plane (rotational); 2 Mc/2+1 planes C0..C180 (symmetric to the
C0-C180 plane); 3 Mc/2+1 planes C270..C360/C0..C90 (symmetric to the C90-C270 plane: the
EULUMDAT description's Mc1 = 3 Mc/4 + 1, Mc2 = Mc1 + Mc/2, the half through C0); 4 Mc/4+1
planes C0..C90.

Intensity: I [cd] = value [cd/klm] * Phi / 1000 * conversion factor, Phi = total lamp flux of
the first lamp set.  Absolute photometry (negative number of lamps): the flux field holds the
luminaire's own flux and the same formula applies; if that field is 0 the values are taken
as candela (times the conversion factor).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ._text import Numbers, decode, read_bytes, to_float
from .model import Photometry
from ..errors import LedsimError

_TEXT_FIELDS = ["COMPANY", None, None, None, None, None, None, "REPORT", "LUMINAIRE", "LUMCAT",
                "FILENAME", "DATE"]


def _stored_planes(isym: int, mc: int) -> int:
    return {0: mc, 1: 1, 2: mc // 2 + 1, 3: mc // 2 + 1, 4: mc // 4 + 1}[isym]


def read_ldt(path, data: bytes | None = None, sha256: str | None = None) -> Photometry:
    """Read an EULUMDAT file into a type C :class:`Photometry` (LedsimError on bad input)."""
    src = str(path)
    if data is None:
        data, sha256 = read_bytes(path)
    lines = decode(data).splitlines()   # blank text lines are kept: the layout is line-based

    def line(k: int, what: str) -> str:
        if k >= len(lines):
            raise LedsimError(f"file ends early at line {k + 1}: expected {what}", source=src)
        return lines[k].strip()

    def num(k: int, what: str) -> float:
        return to_float(line(k, what), f"{what} (line {k + 1})", src, decimal_comma=True)

    def integer(k: int, what: str) -> int:
        x = num(k, what)
        if x != int(x):
            raise LedsimError(f"{what} (line {k + 1}) must be a whole number, got {line(k, what)!r}", source=src)
        return int(x)

    ityp = integer(1, "type indicator Ityp")
    isym = integer(2, "symmetry indicator Isym")
    if isym not in (0, 1, 2, 3, 4):
        raise LedsimError(f"unknown symmetry indicator Isym {isym} (line 3; expected 0-4)", source=src)
    mc = integer(3, "number of C-planes Mc")
    dc = num(4, "C-plane distance Dc")
    ng = integer(5, "number of gamma angles Ng")
    dg = num(6, "gamma distance Dg")
    if mc < 1 or ng < 2:
        raise LedsimError(f"bad counts Mc = {mc}, Ng = {ng} (need Mc >= 1, Ng >= 2)", source=src)
    if isym in (2, 3) and mc % 2 or isym == 4 and mc % 4:
        raise LedsimError(f"Mc = {mc} does not fit symmetry Isym {isym}", source=src)
    keywords = {}
    for k, key in enumerate(_TEXT_FIELDS):
        if key:
            keywords[key] = line(k, key.lower())
    dims = [num(k, name) for k, name in zip(range(12, 21), [
        "luminaire length/diameter", "luminaire width", "luminaire height", "luminous area length",
        "luminous area width", "luminous area height C0", "luminous area height C90",
        "luminous area height C180", "luminous area height C270"])]
    dff = num(21, "downward flux fraction DFF")
    lorl = num(22, "light output ratio LORL")
    conv = num(23, "conversion factor")
    tilt = num(24, "measurement tilt")
    nsets = integer(25, "number of lamp sets")
    if nsets < 1 or nsets > 50:
        raise LedsimError(f"number of lamp sets must be 1..50, got {nsets} (line 26)", source=src)
    lamp_sets = []
    for s in range(nsets):
        k = 26 + 6 * s
        lamp_sets.append({
            "lamps": integer(k, "number of lamps"), "type": line(k + 1, "lamp type"),
            "flux_lm": num(k + 2, "total lamp flux"), "colour": line(k + 3, "colour temperature"),
            "cri": line(k + 4, "colour rendering"), "watts": num(k + 5, "wattage"),
        })
    k = 26 + 6 * nsets
    ratios = [num(k + i, "direct ratio") for i in range(10)]
    k += 10
    nums = Numbers([t for ln in lines[k:] for t in ln.split()], src, decimal_comma=True)
    c_all = nums.floats(mc, "C angles")
    gamma = nums.floats(ng, "gamma angles")
    n_store = _stored_planes(isym, mc)
    values = nums.floats(n_store * ng, f"intensities ({n_store} planes of {ng})")
    if nums.left():
        raise LedsimError(f"{nums.left()} values after the intensity table: Mc = {mc}, Ng = {ng}, "
                          f"Isym = {isym} ({n_store} stored planes) do not match the data", source=src)
    c_all = np.asarray(c_all)
    if isym == 0:
        c = c_all
    elif isym == 1:
        c = np.array([0.0])
    elif isym == 3:
        c = np.concatenate([c_all[c_all >= 270 - 1e-9], c_all[c_all <= 90 + 1e-9]])
        if len(c) != n_store:
            raise LedsimError(f"Isym 3 stores planes C270..C90, but the C-angle list has "
                              f"{len(c)} angles there, not {n_store}", source=src)
    else:
        lo, hi = {2: (0, 180), 4: (0, 90)}[isym]
        c = c_all[(c_all >= lo - 1e-9) & (c_all <= hi + 1e-9)]
        if len(c) != n_store:
            raise LedsimError(f"Isym {isym} stores planes C{lo}..C{hi}, but the C-angle list has "
                              f"{len(c)} angles there, not {n_store}", source=src)
    table = np.asarray(values, dtype=float).reshape(n_store, ng)
    if isym == 3:
        # mirror the stored half (through C0) onto C90..C270: I(C) = I(180 - C), ascending C
        c, table = np.mod(180.0 - c, 360.0)[::-1], table[::-1]
    lamps = lamp_sets[0]["lamps"]
    flux = lamp_sets[0]["flux_lm"]
    absolute = lamps < 0
    if absolute and flux <= 0:
        scale = conv
    else:
        if flux <= 0:
            raise LedsimError(f"total lamp flux must be positive for relative photometry, got {flux:g}",
                              source=src)
        scale = flux / 1000.0 * conv
    meta = {"ityp": ityp, "isym": isym, "mc": mc, "dc": dc, "ng": ng, "dg": dg, "dimensions_mm": dims,
            "dff": dff, "lorl": lorl, "conversion_factor": conv, "tilt": tilt, "lamp_sets": lamp_sets,
            "direct_ratios": ratios}
    return Photometry("C", c, gamma, table * scale, path=src, sha256=sha256 or "", keywords=keywords,
                      absolute=absolute, format="EULUMDAT", meta=meta)


def _fmt(x: float, decimals: int, comma: bool) -> str:
    s = f"{x:.{decimals}f}"
    if "." in s:
        s = s.rstrip("0").rstrip(".")
    if s in ("-0", ""):
        s = "0"
    return s.replace(".", ",") if comma else s


def write_ldt(path, gamma_deg, candela_planes, *, isym: int, mc: int, lamp_flux_lm: float = 1000.0,
              n_lamps: int = 1, conversion_factor: float = 1.0, lorl: float = 100.0, dff: float = 100.0,
              company: str = "ledsim", luminaire: str = "", lumcat: str = "", report: str = "",
              date: str = "2026-01-01", lamp_type: str = "LED", colour: str = "4000 K", cri: str = "70",
              watts: float = 0.0, dimensions_mm=(0, 0, 0, 0, 0, 0, 0, 0, 0), decimals: int = 3,
              decimal_comma: bool = False, newline: str = "\r\n", encoding: str = "latin-1") -> Path:
    """Write an EULUMDAT file.  ``candela_planes`` (planes x Ng) holds candela for the planes
    that symmetry ``isym`` stores (see module doc; C-plane step 360/mc); they are written as
    cd/klm of ``lamp_flux_lm`` (negative ``n_lamps`` = absolute photometry, flux = luminaire flux)."""
    gamma = np.asarray(gamma_deg, dtype=float)
    planes = np.atleast_2d(np.asarray(candela_planes, dtype=float))
    n_store = _stored_planes(isym, mc)
    if planes.shape != (n_store, len(gamma)):
        raise LedsimError(f"Isym {isym} with Mc {mc} stores {n_store} planes of {len(gamma)}, "
                          f"got {planes.shape}", source=str(path))
    dc = 360.0 / mc
    dg = float(gamma[1] - gamma[0]) if np.allclose(np.diff(gamma), gamma[1] - gamma[0]) else 0.0
    f = lambda x, d=4: _fmt(float(x), d, decimal_comma)  # noqa: E731
    out = [company, "3" if isym != 1 else "1", str(isym), str(mc), f(dc), str(len(gamma)), f(dg), report,
           luminaire, lumcat, Path(path).name, date]
    out += [f(x, 1) for x in dimensions_mm]
    out += [f(dff, 2), f(lorl, 2), f(conversion_factor), "0", "1"]
    out += [str(n_lamps), lamp_type, f(lamp_flux_lm, 1), colour, cri, f(watts, 1)]
    out += ["0"] * 10
    out += [f(i * dc) for i in range(mc)]
    out += [f(g) for g in gamma]
    scale = 1000.0 / lamp_flux_lm / conversion_factor
    out += [_fmt(x * scale, decimals, decimal_comma) for x in planes.ravel()]
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes((newline.join(out) + newline).encode(encoding))
    return p


__all__ = ["read_ldt", "write_ldt"]
