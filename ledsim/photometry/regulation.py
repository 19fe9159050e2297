"""UN R112 (class B) photometric test points for headlamps, right-hand traffic.

Values in candela at the lamp's type A angles (H > 0 right, V > 0 up).  The passing-beam
table follows UN R112 01 series (intensity version); see docs/photometry.md.

Approximations (documented there):
* Zone III is the polygon 8L 1U, 8L 4U, 8R 4U, 8R 2U, 6R 1.5U, 1.5R 1.5U, H-V, 4L 1U (corner
  points of the R112 right-hand-traffic zone as we read them); its maximum is taken over a
  0.05 deg grid inside the polygon.
* Cut-off sharpness G = log10 I(b) - log10 I(b + 0.1 deg) along the vertical scan at 2.5L,
  b being the position of the steepest log-gradient (scan V -3..+2 deg in 0.01 deg steps); at
  a fixed distance illuminance is proportional to intensity, so E is replaced by I.
* Driving beam: Imax is the file's peak; points as listed in DRIVING_POINTS.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import LedsimError

# (name, H, V, kind, limit): kind "min" -> measured >= limit, "max" -> measured <= limit
PASSING_POINTS = [
    ("B50L", -3.43, 0.57, "max", 350.0),
    ("75R", 1.15, -0.57, "min", 10_100.0),
    ("50R", 1.72, -0.86, "min", 10_100.0),
    ("50V", 0.0, -0.86, "min", 5_100.0),
    ("25L", -9.0, -1.72, "min", 1_700.0),
    ("25R", 9.0, -1.72, "min", 1_700.0),
]
ZONE_III = [(-8.0, 1.0), (-8.0, 4.0), (8.0, 4.0), (8.0, 2.0), (6.0, 1.5), (1.5, 1.5), (0.0, 0.0), (-4.0, 1.0)]
ZONE_III_MAX = 625.0
G_RANGE = (0.13, 0.40)
G_SCAN_H = -2.5
DRIVING_IMAX = (40_500.0, 215_000.0)
DRIVING_POINTS = [
    ("HV", 0.0, 0.0, "rel", 0.8),         # >= 0.8 Imax
    ("2.5L", -2.5, 0.0, "min", 20_300.0),
    ("2.5R", 2.5, 0.0, "min", 20_300.0),
]


@dataclass(frozen=True)
class Row:
    """One line of a regulation table."""
    point: str
    h_deg: float | None
    v_deg: float | None
    measured: float
    limit: str
    passed: bool
    unit: str = "cd"

    def as_tuple(self):
        return (self.point, self.h_deg, self.v_deg, self.measured, self.limit, self.passed)


def _inside(poly, h, v):
    """Even-odd point-in-polygon test, vectorised."""
    inside = np.zeros(np.shape(h), dtype=bool)
    n = len(poly)
    for k in range(n):
        x1, y1 = poly[k]
        x2, y2 = poly[(k + 1) % n]
        cross = (y1 > v) != (y2 > v)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = x1 + (v - y1) * (x2 - x1) / (y2 - y1)
        inside ^= cross & (h < xint)
    return inside


def zone_max(p, poly=ZONE_III, step=0.05):
    """(max cd, H, V) of ``p`` over a polygon in (H, V) degrees."""
    hs, vs = np.array(poly).T
    hh, vv = np.meshgrid(np.arange(hs.min(), hs.max() + 1e-9, step), np.arange(vs.min(), vs.max() + 1e-9, step),
                         indexing="ij")
    m = _inside(poly, hh, vv)
    vals = np.where(m, p.intensity_hv(hh, vv), -np.inf)
    k = int(np.argmax(vals))
    return float(vals.flat[k]), float(hh.flat[k]), float(vv.flat[k])


def cutoff_sharpness(p, h_deg: float = G_SCAN_H):
    """(G, b): G = log10 I(b) - log10 I(b + 0.1) at the steepest point b of a vertical scan."""
    b = np.round(np.arange(-3.0, 2.0 + 1e-9, 0.01), 2)
    lo = np.log10(np.maximum(p.intensity_hv(h_deg, b), 1e-3))
    hi = np.log10(np.maximum(p.intensity_hv(h_deg, b + 0.1), 1e-3))
    g = lo - hi
    k = int(np.argmax(g))
    return float(g[k]), float(b[k])


def _row(name, h, v, measured, kind, limit):
    if kind == "min":
        return Row(name, h, v, measured, f">= {limit:,.0f}", measured >= limit)
    return Row(name, h, v, measured, f"<= {limit:,.0f}", measured <= limit)


def check_passing_beam(p) -> list[Row]:
    """UN R112 class B passing beam (right-hand traffic) rows for Photometry ``p``."""
    rows = []
    for name, h, v, kind, limit in PASSING_POINTS:
        rows.append(_row(name, h, v, float(p.intensity_hv(h, v)), kind, limit))
    zmax, zh, zv = zone_max(p)
    rows.append(_row("Zone III max", zh, zv, zmax, "max", ZONE_III_MAX))
    g, b = cutoff_sharpness(p)
    rows.append(Row("G (2.5L)", G_SCAN_H, b, g, f"{G_RANGE[0]:.2f}..{G_RANGE[1]:.2f}",
                    G_RANGE[0] <= g <= G_RANGE[1], unit=""))
    return rows


def check_driving_beam(p) -> list[Row]:
    """UN R112 class B driving beam rows for Photometry ``p`` (Imax = the file's peak)."""
    imax = p.peak_cd
    lo, hi = DRIVING_IMAX
    rows = [Row("Imax", p.peak_hv[0], p.peak_hv[1], imax, f"{lo:,.0f}..{hi:,.0f}", lo <= imax <= hi)]
    for name, h, v, kind, limit in DRIVING_POINTS:
        measured = float(p.intensity_hv(h, v))
        if kind == "rel":
            rows.append(Row(name, h, v, measured, f">= {limit:g} Imax = {limit * imax:,.0f}",
                            measured >= limit * imax))
        else:
            rows.append(_row(name, h, v, measured, kind, limit))
    return rows


def classify_beam(p) -> str:
    """'low' when the region just above the horizon left of the axis is dark (a cut-off),
    else 'high'."""
    if p.peak_cd <= 0:
        return "high"
    h = np.linspace(-4.0, -1.0, 13)
    above = float(np.max(p.intensity_hv(h, 1.0)))
    return "low" if above < 0.05 * p.peak_cd else "high"


def check_beam(p, beam: str = "auto") -> tuple[str, list[Row]]:
    """(beam, rows) with beam 'low' (passing) or 'high' (driving); 'auto' decides by shape."""
    if beam == "auto":
        beam = classify_beam(p)
    if beam in ("low", "passing"):
        return "low", check_passing_beam(p)
    if beam in ("high", "driving"):
        return "high", check_driving_beam(p)
    raise LedsimError(f"unknown beam {beam!r} (expected high, low or auto)")
