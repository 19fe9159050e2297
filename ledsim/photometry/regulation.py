"""UN R112 (class B) photometric requirements for headlamps, right-hand traffic.

Values in candela at the lamp's type A angles (H > 0 right, V > 0 up).  Source of the
passing-beam point table (every point, incl. BR, 75L and 50L): UN R112 01 series (intensity
version), paragraph 6.2, Table "Headlamps for RH traffic" as published in the EU Official Journal
(read at https://lexaris.de/book/version/documentflat/head/2047617).  That text breaks off after
the zone III limit: the zone corners, the zone I / IV limits and the overhead-sign points 1-8 of
the second table of paragraph 6.2.4 are taken from two public transcriptions of the regulation
(docs/photometry.md names them), not from the regulation's own text; they are marked
``verified=False`` and printed with ``*``.

How the check works, as the regulation does it:

1. Aim.  The cut-off is located on the vertical scan through its horizontal part at 2.5L: its
   position beta is the inflection of log I(V), i.e. the V where -d log I / dV is largest
   (scan -3..+2 deg, 0.005 deg steps, parabolic refinement).  The lamp is then re-aimed
   vertically so that beta sits at 0.57D, and every point and zone is evaluated on the re-aimed
   distribution.  (Horizontal aim: the file's own, elbow on V-V.)
2. Sharpness G = log10 I(beta) - log10 I(beta + 0.1 deg) at that inflection (at a fixed
   distance illuminance is proportional to intensity, so E is replaced by I).
3. Points: the interpolated intensity at the exact coordinates.
4. Zones: the exact maximum (minimum) of the file's interpolant over the polygon - for a type A
   file the bilinear interpolant's extremes over a polygon lie at polygon corners, where edges
   cross grid lines, at grid nodes inside, or at the stationary point of the quadratic along an
   edge inside a cell, and all of these are evaluated.  (Type B/C files: those candidates plus a
   0.01 deg sampling of every edge and a 0.05 deg interior grid.)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import LedsimError

# (name, H, V, kind, limit): kind "min" -> measured >= limit, "max" -> measured <= limit
PASSING_POINTS = [
    ("B50L", -3.43, 0.57, "max", 350.0),
    ("BR", 2.5, 1.0, "max", 1_750.0),
    ("75R", 1.15, -0.57, "min", 10_100.0),
    ("75L", -3.43, -0.57, "max", 10_600.0),
    ("50L", -3.43, -0.86, "max", 13_200.0),
    ("50R", 1.72, -0.86, "min", 10_100.0),
    ("50V", 0.0, -0.86, "min", 5_100.0),
    ("25L", -9.0, -1.72, "min", 1_700.0),
    ("25R", 9.0, -1.72, "min", 1_700.0),
]


@dataclass(frozen=True)
class Zone:
    name: str
    polygon: tuple          # (H, V) corners in degrees
    kind: str               # "max" or "min"
    limit: float | None     # cd, or None when relative
    rel_point: str | None = None   # limit = rel_factor x the measured intensity at this point
    rel_factor: float = 1.0
    verified: bool = False  # geometry and limit read in the regulation text


PASSING_ZONES = [
    # Zone III (glare region above the cut-off), <= 625 cd (limit read in the table).  Corners as
    # transcribed (8L 1U, 8L 4U, 8R 4U, 8R 2U, 6R 1.5U, 1.5R 1.5U, V-V H-H, 4L H-H): the lower
    # left edge runs along H-H from V-V to 4L and then up to 8L 1U (earlier, from memory: 4L 1U).
    Zone("Zone III", ((-8.0, 1.0), (-8.0, 4.0), (8.0, 4.0), (8.0, 2.0), (6.0, 1.5), (1.5, 1.5), (0.0, 0.0),
                      (-4.0, 0.0)), "max", 625.0),
    # Zone IV (road ahead): 0.86D-1.72D between 5.15L and 5.15R, class B >= 2,500 cd (4 lx at 25 m).
    Zone("Zone IV", ((-5.15, -1.72), (5.15, -1.72), (5.15, -0.86), (-5.15, -0.86)), "min", 2_500.0),
    # Zone I (foreground): 1.72D-4D between 9L and 9R, class B at most twice the intensity
    # actually measured at 50R (earlier: a lower edge of 10D, our own choice).
    Zone("Zone I", ((-9.0, -4.0), (9.0, -4.0), (9.0, -1.72), (-9.0, -1.72)), "max", None, "50R", 2.0),
]
# the two limits a glaring lamp is judged by at another road user (ledsim/road_glare.py) and on the road
# projection of a pattern (headlight/projection_rules.py)
B50L_CD = next(p[4] for p in PASSING_POINTS if p[0] == "B50L")
ZONE_III = next(z for z in PASSING_ZONES if z.name == "Zone III")
# Overhead-sign light above the cut-off (second table of paragraph 6.2.4, as transcribed, not
# verified): (name, ((H, V), ...), minimum of the summed intensities in cd).  Each minimum is the
# lux-version value x 625 (1 lx at 25 m): 0.3 lx -> 190, 0.6 lx -> 375, 0.1 lx -> 65, 0.2 lx -> 125.
PASSING_SIGN_POINTS = [
    ("P1+P2+P3", ((-8.0, 4.0), (0.0, 4.0), (8.0, 4.0)), 190.0),
    ("P4+P5+P6", ((-4.0, 2.0), (0.0, 2.0), (4.0, 2.0)), 375.0),
    ("P7", ((-8.0, 0.0),), 65.0),
    ("P8", ((-4.0, 0.0),), 125.0),
]
AIM_CUTOFF_V = -0.57        # the horizontal part of the cut-off is aimed at 0.57D ...
G_SCAN_H = -2.5             # ... measured on the vertical scan at 2.5L
G_RANGE = (0.13, 0.40)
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


class Aimed:
    """``p`` re-aimed vertically by ``dv_deg`` (the distribution moves up by dv): I'(H, V) = I(H, V - dv)."""

    def __init__(self, p, dv_deg: float):
        self.p, self.dv = p, float(dv_deg)

    def intensity_hv(self, h, v):
        return self.p.intensity_hv(h, np.asarray(v, dtype=float) - self.dv)

    def nodes(self):
        """Grid lines (H, V) of the re-aimed interpolant where it is bilinear in (H, V), else None."""
        if self.p.photometric_type != "A":
            return None
        g = self.p._grid
        return np.asarray(g.h, float), np.asarray(g.v, float) + self.dv


def cutoff_position(p, h_deg: float = G_SCAN_H, step: float = 0.005) -> float:
    """beta: V (deg) of the inflection of log I along the vertical scan at ``h_deg``."""
    v = np.arange(-3.0, 2.0 + step / 2, step)
    log_i = np.log10(np.maximum(p.intensity_hv(np.full_like(v, h_deg), v), 1e-3))
    slope = -np.gradient(log_i, step)               # > 0 where light falls going up
    k = int(np.clip(np.argmax(slope), 1, len(v) - 2))
    a, b, c = slope[k - 1], slope[k], slope[k + 1]
    denom = a - 2 * b + c
    shift = 0.5 * (a - c) / denom if denom < 0 else 0.0
    return float(v[k] + np.clip(shift, -1.0, 1.0) * step)


def cutoff_sharpness(p, h_deg: float = G_SCAN_H):
    """(G, beta): G = log10 I(beta) - log10 I(beta + 0.1 deg) at the cut-off's inflection beta."""
    beta = cutoff_position(p, h_deg)
    lo, hi = (float(p.intensity_hv(h_deg, x)) for x in (beta, beta + 0.1))
    return float(np.log10(max(lo, 1e-3)) - np.log10(max(hi, 1e-3))), beta


def inside_polygon(poly, h, v, tol=1e-9):
    """Points inside or on the boundary of a polygon (even-odd rule plus an edge-distance test)."""
    h, v = np.asarray(h, float), np.asarray(v, float)
    inside = np.zeros(np.shape(h), dtype=bool)
    on_edge = np.zeros(np.shape(h), dtype=bool)
    n = len(poly)
    for k in range(n):
        x1, y1 = poly[k]
        x2, y2 = poly[(k + 1) % n]
        cross = (y1 > v) != (y2 > v)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = x1 + (v - y1) * (x2 - x1) / (y2 - y1)
        inside ^= cross & (h < xint)
        dx, dy = x2 - x1, y2 - y1
        t = np.clip(((h - x1) * dx + (v - y1) * dy) / (dx * dx + dy * dy), 0.0, 1.0)
        on_edge |= np.hypot(h - (x1 + t * dx), v - (y1 + t * dy)) <= tol
    return inside | on_edge


def zone_extreme(p, poly, kind: str):
    """(value, H, V): the exact max (kind 'max') or min ('min') of p's intensity over a polygon."""
    nodes = p.nodes() if hasattr(p, "nodes") else None
    fixed, edges = [np.array(poly, float)], []
    for k in range(len(poly)):
        (x1, y1), (x2, y2) = poly[k], poly[(k + 1) % len(poly)]
        ts = [0.0, 1.0]
        if nodes is None:
            ts += list(np.linspace(0.0, 1.0, max(2, int(np.ceil(np.hypot(x2 - x1, y2 - y1) / 0.01))) + 1))
        else:
            for axis_nodes, a, b in ((nodes[0], x1, x2), (nodes[1], y1, y2)):
                if b != a:
                    t = (axis_nodes - a) / (b - a)
                    ts += list(t[(t > 0) & (t < 1)])
        edges.append((x1, y1, x2, y2, np.unique(ts)))
    for x1, y1, x2, y2, ts in edges:
        # inside one cell the interpolant along the edge is a quadratic q(t): its vertex from
        # three samples, kept when it falls inside the piece
        t0, t1 = ts[:-1], ts[1:]
        tm = 0.5 * (t0 + t1)
        at = lambda t: (x1 + t * (x2 - x1), y1 + t * (y2 - y1))  # noqa: E731
        q0, qm, q1 = (np.asarray(p.intensity_hv(*at(t)), float) for t in (t0, tm, t1))
        a = 2.0 * (q0 - 2.0 * qm + q1)                            # q(u) = q0 + b u + a u^2, u in [0, 1]
        b = q1 - q0 - a
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(np.abs(a) > 1e-12, -b / (2.0 * a), -1.0)
        ok = (u > 0) & (u < 1)
        tv = t0[ok] + u[ok] * (t1[ok] - t0[ok])
        fixed.append(np.stack(at(np.concatenate([t0, t1, tv])), -1))
    hs, vs = np.array(poly, float).T
    if nodes is None:
        gh = np.arange(hs.min(), hs.max() + 1e-9, 0.05)
        gv = np.arange(vs.min(), vs.max() + 1e-9, 0.05)
    else:
        gh = nodes[0][(nodes[0] >= hs.min()) & (nodes[0] <= hs.max())]
        gv = nodes[1][(nodes[1] >= vs.min()) & (nodes[1] <= vs.max())]
    gg = np.stack(np.meshgrid(gh, gv, indexing="ij"), -1).reshape(-1, 2)
    fixed.append(gg[inside_polygon(poly, gg[:, 0], gg[:, 1])])
    pts = np.concatenate(fixed)
    vals = np.asarray(p.intensity_hv(pts[:, 0], pts[:, 1]), float)
    k = int(np.argmax(vals) if kind == "max" else np.argmin(vals))
    return float(vals[k]), float(pts[k, 0]), float(pts[k, 1])


def _row(name, h, v, measured, kind, limit, note=""):
    if kind == "min":
        return Row(name, h, v, measured, f">= {limit:,.0f}{note}", measured >= limit)
    return Row(name, h, v, measured, f"<= {limit:,.0f}{note}", measured <= limit)


def check_passing_beam(p) -> list[Row]:
    """UN R112 class B passing beam (right-hand traffic) rows for Photometry ``p``, after aiming
    the measured cut-off at 0.57D (see the module doc)."""
    beta = cutoff_position(p)
    aimed = Aimed(p, AIM_CUTOFF_V - beta)
    g, _ = cutoff_sharpness(p)
    rows = [Row("cut-off", G_SCAN_H, beta, AIM_CUTOFF_V - beta, "found at V; re-aimed to 0.57D", True, unit="deg"),
            Row("G (2.5L)", G_SCAN_H, AIM_CUTOFF_V, g, f"{G_RANGE[0]:.2f}..{G_RANGE[1]:.2f}",
                G_RANGE[0] <= g <= G_RANGE[1], unit="")]
    measured = {}
    for name, h, v, kind, limit in PASSING_POINTS:
        measured[name] = float(aimed.intensity_hv(h, v))
        rows.append(_row(name, h, v, measured[name], kind, limit))
    for name, pts, limit in PASSING_SIGN_POINTS:
        total = sum(float(aimed.intensity_hv(h, v)) for h, v in pts)
        rows.append(_row(name, pts[0][0] if len(pts) == 1 else None, pts[0][1], total, "min", limit, " *"))
    for z in PASSING_ZONES:
        value, zh, zv = zone_extreme(aimed, z.polygon, z.kind)
        limit = z.limit if z.rel_point is None else z.rel_factor * measured[z.rel_point]
        note = "" if z.rel_point is None else f" ({z.rel_factor:g} x {z.rel_point})"
        note += "" if z.verified else " *"
        rows.append(_row(f"{z.name} {z.kind}", zh, zv, value, z.kind, limit, note))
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
