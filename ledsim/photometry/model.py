"""The :class:`Photometry` object: a candela table on its own angular grid.

Frames (see ``docs/photometry.md``):

* lamp axes: x forward, y left, z up (ISO 8855, as the rig).
* type A (automotive, UN R112/R149, FMVSS 108): H > 0 to the right, V > 0 up,
  ``d = (cosV cosH, -cosV sinH, sinV)``; V is a latitude, H a longitude.
* type B: ``d = (cosH cosV, -sinH, cosH sinV)``; H is the latitude (angle out of the
  x-z plane, > 0 to the right), V the rotation about the lamp's lateral axis (> 0 up).
* type C: gamma 0 = nadir = -z, gamma 90 on the horizon, gamma 180 = zenith; C0 toward +x,
  C90 toward +y.  C grows counter-clockwise seen from above (from +z), as in LM-63 and
  EN 13032-1: ``d = (sin g cos C, sin g sin C, -cos g)``.

Everything is in degrees outside and radians only inside the math.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import LedsimError

TYPES = ("A", "B", "C")

# --------------------------------------------------------------------------- directions


def hv_to_dir(h_deg, v_deg) -> np.ndarray:
    """Unit direction(s) in lamp axes for automotive (type A) angles H, V in degrees."""
    h = np.radians(np.asarray(h_deg, dtype=float))
    v = np.radians(np.asarray(v_deg, dtype=float))
    h, v = np.broadcast_arrays(h, v)
    cv = np.cos(v)
    return np.stack([cv * np.cos(h), -cv * np.sin(h), np.sin(v)], axis=-1)


def dir_to_hv(d) -> tuple[np.ndarray, np.ndarray]:
    """Type A angles (H, V) in degrees of direction(s) ``d`` (..., 3); d need not be unit."""
    d = np.asarray(d, dtype=float)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    r = np.sqrt(x * x + y * y + z * z)
    with np.errstate(invalid="ignore", divide="ignore"):
        v = np.degrees(np.arcsin(np.clip(z / r, -1.0, 1.0)))
    h = np.degrees(np.arctan2(-y, x))
    return h, v


def native_to_dir(ptype: str, h_deg, v_deg) -> np.ndarray:
    """Unit direction(s) in lamp axes for the file's own angles (H/C, V/gamma) in degrees."""
    h = np.radians(np.asarray(h_deg, dtype=float))
    v = np.radians(np.asarray(v_deg, dtype=float))
    h, v = np.broadcast_arrays(h, v)
    if ptype == "A":
        cv = np.cos(v)
        return np.stack([cv * np.cos(h), -cv * np.sin(h), np.sin(v)], axis=-1)
    if ptype == "B":
        ch = np.cos(h)
        return np.stack([ch * np.cos(v), -np.sin(h), ch * np.sin(v)], axis=-1)
    sg = np.sin(v)
    return np.stack([sg * np.cos(h), sg * np.sin(h), -np.cos(v)], axis=-1)


def _xyz_to_native(ptype, x, y, z):
    r = np.sqrt(x * x + y * y + z * z)
    with np.errstate(invalid="ignore", divide="ignore"):  # a zero vector gives NaN -> 0 cd
        inv = 1.0 / r
        if ptype == "A":
            return np.degrees(np.arctan2(-y, x)), np.degrees(np.arcsin(np.clip(z * inv, -1.0, 1.0)))
        if ptype == "B":
            return np.degrees(np.arcsin(np.clip(-y * inv, -1.0, 1.0))), np.degrees(np.arctan2(z, x))
        c = np.degrees(np.arctan2(y, x))
        c = np.where(c < 0.0, c + 360.0, c)
        return c, np.degrees(np.arccos(np.clip(-z * inv, -1.0, 1.0)))


# --------------------------------------------------------------------------- interpolation


class _Axis:
    """Fast cell location on a monotonic (possibly non-uniform) axis without searchsorted."""

    def __init__(self, a: np.ndarray):
        self.a = a
        self.n = len(a)
        self.lo, self.hi = float(a[0]), float(a[-1])
        d = np.diff(a)
        self.uniform = bool(np.allclose(d, d[0], rtol=1e-9, atol=1e-12))
        # bins no wider than the smallest cell: at most one node inside a bin
        self.step = float(d[0]) if self.uniform else float(d.min())
        nb = int(math.ceil((self.hi - self.lo) / self.step)) + 2
        self.search = nb > 4_000_000            # absurdly fine spacing somewhere: binary search
        if self.search:
            self.uniform = False
            nb = 2
        edges = self.lo + np.arange(nb) * self.step
        self.lut = np.clip(np.searchsorted(a, edges, side="right") - 1, 0, self.n - 2).astype(np.intp)
        self.inv = 1.0 / self.step
        # per cell: the next node (+inf for the last cell, so the index never runs past it)
        self.next = np.append(a[1:-1], np.inf)
        self.inv_w = 1.0 / d

    def locate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u = x - self.lo
        u *= self.inv
        np.fmax(u, 0.0, out=u)                 # fmax/fmin also turn NaN into a valid index
        np.fmin(u, len(self.lut) - 1, out=u)
        k = u.astype(np.intp)
        if self.uniform:
            i = np.minimum(k, self.n - 2)
            f = u - i
        elif self.search:
            i = np.clip(np.searchsorted(self.a, x, side="right") - 1, 0, self.n - 2)
            f = x - self.a.take(i)
            f *= self.inv_w.take(i)
        else:
            i = self.lut.take(k)
            i += x >= self.next.take(i)
            f = x - self.a.take(i)
            f *= self.inv_w.take(i)
        np.clip(f, 0.0, 1.0, out=f)
        return i, f


def _hat_weights(nodes_deg: np.ndarray, weight) -> np.ndarray:
    """Integral (radians) of each node's piecewise-linear hat function times ``weight(x)``.

    Exact for the bilinear interpolant up to an 8-point Gauss-Legendre rule per cell,
    i.e. to ~1e-15 for sin/cos weights.
    """
    x = np.radians(nodes_deg)
    w = np.zeros(len(x))
    if len(x) < 2:
        return w
    gx, gw = np.polynomial.legendre.leggauss(8)
    a, b = x[:-1, None], x[1:, None]
    h = b - a
    t = 0.5 * (gx[None, :] + 1.0)           # 0..1 within the cell
    xs = a + h * t
    fw = weight(xs) * gw[None, :] * 0.5 * h  # quadrature weights times weight function
    w[:-1] += np.sum(fw * (1.0 - t), axis=1)
    w[1:] += np.sum(fw * t, axis=1)
    return w


# --------------------------------------------------------------------------- the class


def _fail(message: str, source) -> LedsimError:
    return LedsimError(message, source=None if source is None else str(source))


@dataclass
class _Grid:
    h: np.ndarray          # horizontal (type A/B: H, type C: C) angles, degrees, increasing
    v: np.ndarray          # vertical (type A/B: V, type C: gamma), degrees, increasing
    table: np.ndarray      # (len(h), len(v)) candela
    periodic: bool = False  # type C with full 0..360 coverage


def _expand(ptype: str, h: np.ndarray, v: np.ndarray, cd: np.ndarray, source) -> tuple[_Grid, str]:
    """Unfold LM-63/EULUMDAT symmetries into an explicit grid; returns the grid and the
    name of the symmetry that was used."""
    if ptype == "C":
        if h[0] < 0 or h[-1] > 360:
            raise _fail(f"type C horizontal angles must lie in 0..360, got {h[0]:g}..{h[-1]:g}", source)
        if len(h) == 1:
            if h[0] != 0:
                raise _fail(f"a single type C horizontal angle must be 0, got {h[0]:g}", source)
            return _Grid(np.array([0.0, 360.0]), v, np.vstack([cd, cd]), True), "rotational (C0 only)"
        if h[0] == 0 and h[-1] == 90:        # quadrant symmetry: I(C) = I(-C) = I(180 - C)
            hh = np.concatenate([h, 180 - h[-2::-1], 180 + h[1:], 360 - h[-2::-1]])
            tt = np.vstack([cd, cd[-2::-1], cd[1:], cd[-2::-1]])
            return _Grid(hh, v, tt, True), "quadrants (C0-C90)"
        if h[0] == 0 and h[-1] == 180:       # bilateral about the C0-C180 plane: I(C) = I(360 - C)
            hh = np.concatenate([h, 360 - h[-2::-1]])
            tt = np.vstack([cd, cd[-2::-1]])
            return _Grid(hh, v, tt, True), "plane C0-C180 (C0-C180)"
        if h[0] == 90 and h[-1] == 270:      # bilateral about the C90-C270 plane: I(C) = I(180 - C)
            inner = (h > 90) & (h < 270)
            mirrored = 180.0 - h[inner]       # -90 < C < 90
            hh = np.concatenate([mirrored[::-1], h])
            tt = np.vstack([cd[inner][::-1], cd])
            hh = np.append(hh, hh[0] + 360.0)  # close the circle: nodes span [first, first + 360]
            tt = np.vstack([tt, tt[:1]])
            return _Grid(hh, v, tt, True), "plane C90-C270 (C90-C270)"
        if h[0] == 0 and h[-1] == 360:
            return _Grid(h, v, cd, True), "none (C0-C360)"
        if h[0] == 0 and h[-1] > 180:        # full circle without the closing 360 plane
            return _Grid(np.append(h, 360.0), v, np.vstack([cd, cd[:1]]), True), "none (C0-C360)"
        raise _fail(f"type C horizontal angles {h[0]:g}..{h[-1]:g} match no LM-63 symmetry "
                    "(0, 0-90, 0-180, 90-270, 0-360)", source)
    # type A / B
    hlim = 180 if ptype == "A" else 90
    if h[0] < -hlim or h[-1] > hlim:
        raise _fail(f"type {ptype} horizontal angles must lie in -{hlim}..{hlim}, got {h[0]:g}..{h[-1]:g}",
                    source)
    if len(h) < 2:
        raise _fail(f"type {ptype} needs at least 2 horizontal angles, got {len(h)}", source)
    if h[0] == 0:                            # laterally symmetric: I(-H) = I(H)
        hh = np.concatenate([-h[:0:-1], h])
        tt = np.vstack([cd[:0:-1], cd])
        return _Grid(hh, v, tt, False), "lateral (H 0..)"
    return _Grid(h, v, cd, False), "none"


class Photometry:
    """An interpolated luminous intensity distribution (candela) from one file.

    Build it with :func:`ledsim.photometry.load_photometry`, or directly from arrays::

        Photometry("A", h_deg, v_deg, candela)   # candela[i, j] at (h[i], v[j])

    ``h_deg``/``v_deg`` are the file's own horizontal and vertical angles (type C: C-plane and
    gamma) with the LM-63 symmetry conventions (type C: last C 0, 90, 180; 90..270; 0..360;
    type A/B: first H 0 = laterally symmetric).  Outside the covered angles the intensity is 0.
    """

    def __init__(self, photometric_type: str, h_deg, v_deg, candela, *, path=None, sha256: str = "",
                 keywords: dict | None = None, absolute: bool = False, format: str = "array",
                 meta: dict | None = None):
        src = path
        ptype = str(photometric_type).upper()
        if ptype not in TYPES:
            raise _fail(f"unknown photometric type {photometric_type!r} (expected A, B or C)", src)
        h = np.asarray(h_deg, dtype=float).ravel()
        v = np.asarray(v_deg, dtype=float).ravel()
        cd = np.asarray(candela, dtype=float)
        if cd.shape != (len(h), len(v)):
            raise _fail(f"candela table has shape {cd.shape}, expected ({len(h)} horizontal, "
                        f"{len(v)} vertical)", src)
        if len(v) < 2:
            raise _fail(f"need at least 2 vertical angles, got {len(v)}", src)
        for name, a in (("horizontal", h), ("vertical", v)):
            if not np.all(np.isfinite(a)):
                raise _fail(f"{name} angles contain non-finite values", src)
            if len(a) > 1 and np.any(np.diff(a) <= 0):
                k = int(np.argmax(np.diff(a) <= 0))
                raise _fail(f"{name} angles must increase, but {a[k]:g} is followed by {a[k + 1]:g}", src)
        if not np.all(np.isfinite(cd)):
            raise _fail("candela values contain non-finite numbers", src)
        if np.any(cd < 0):
            raise _fail(f"negative candela value {cd.min():g}", src)
        vlo, vhi = (0.0, 180.0) if ptype == "C" else (-90.0, 90.0)
        if v[0] < vlo or v[-1] > vhi:
            name = "gamma" if ptype == "C" else "vertical"
            raise _fail(f"type {ptype} {name} angles must lie in {vlo:g}..{vhi:g}, got {v[0]:g}..{v[-1]:g}",
                        src)
        self.photometric_type = ptype
        self.path = None if path is None else str(path)
        self.sha256 = sha256
        self.keywords = dict(keywords or {})
        self.absolute = bool(absolute)
        self.format = format
        self.meta = dict(meta or {})
        self.h_angles = h          # as in the file
        self.v_angles = v
        self.candela = cd
        self._grid, self.symmetry = _expand(ptype, h, v, cd, src)
        g = self._grid
        self._ah, self._av = _Axis(g.h), _Axis(g.v)
        self._flat = np.ascontiguousarray(g.table).ravel()
        # peak
        k = int(np.argmax(g.table))
        i, j = divmod(k, len(g.v))
        self.peak_cd = float(g.table[i, j])
        if ptype == "A":
            self.peak_hv = (float(g.h[i]), float(g.v[j]))
        else:
            hh, vv = dir_to_hv(native_to_dir(ptype, g.h[i], g.v[j]))
            self.peak_hv = (round(float(hh), 9) + 0.0, round(float(vv), 9) + 0.0)
        self.flux_lm = self._integrate_flux()

    # ------------------------------------------------------------------ lookups
    def _lookup_native(self, hn, vn) -> np.ndarray:
        g = self._grid
        hn = np.asarray(hn, dtype=float)
        vn = np.asarray(vn, dtype=float)
        if hn.shape != vn.shape:
            hn, vn = np.broadcast_arrays(hn, vn)
        shape = hn.shape
        hn = hn.ravel()
        vn = vn.ravel()
        if g.periodic:  # nodes span [h0, h0 + 360]
            hn = np.mod(hn - g.h[0], 360.0)
            hn += g.h[0]
        i, fh = self._ah.locate(hn)
        j, fv = self._av.locate(vn)
        nv = len(g.v)
        base = i * nv
        base += j
        t = self._flat
        a = t.take(base)
        b = t.take(base + nv)
        lo = b - a
        lo *= fh
        lo += a
        base += 1
        c = t.take(base)
        base += nv
        hi = t.take(base)
        hi -= c
        hi *= fh
        hi += c
        hi -= lo
        hi *= fv
        hi += lo
        # NaN compares False: NaN angles land outside -> 0 cd
        inside = (vn >= g.v[0]) & (vn <= g.v[-1]) & (hn >= g.h[0]) & (hn <= g.h[-1])
        hi[~inside] = 0.0
        return hi.reshape(shape)

    _CHUNK = 1 << 15  # elements per pass: the temporaries stay in cache (docs/photometry.md, API)

    def _chunked(self, fn, *arrays) -> np.ndarray:
        """Apply ``fn`` to 1-D chunks of the broadcast inputs; returns the broadcast shape."""
        arrays = [np.asarray(a, dtype=float) for a in arrays]
        shape = np.broadcast_shapes(*(a.shape for a in arrays))
        flat = [np.broadcast_to(a, shape).ravel() for a in arrays]
        n = flat[0].size
        if n <= self._CHUNK:
            return fn(*flat).reshape(shape)
        out = np.empty(n)
        for s in range(0, n, self._CHUNK):
            out[s:s + self._CHUNK] = fn(*(f[s:s + self._CHUNK] for f in flat))
        return out.reshape(shape)

    def intensity_native(self, h_deg, v_deg) -> np.ndarray:
        """Candela at the file's own angles (type C: C-plane, gamma); broadcasting."""
        return self._chunked(self._lookup_native, h_deg, v_deg)

    def intensity_dir(self, d) -> np.ndarray:
        """Candela toward direction(s) ``d`` (..., 3) in lamp axes (x forward, y left, z up).

        ``d`` need not be normalised; a zero vector gives 0."""
        d = np.asarray(d, dtype=float)
        if d.shape[-1:] != (3,):
            raise ValueError(f"directions must have shape (..., 3), got {d.shape}")
        return self._chunked(self._dir_flat, d[..., 0], d[..., 1], d[..., 2])

    def _dir_flat(self, x, y, z):
        hn, vn = _xyz_to_native(self.photometric_type, x, y, z)
        return self._lookup_native(hn, vn)

    def intensity_hv(self, h_deg, v_deg) -> np.ndarray:
        """Candela at automotive (type A) angles H (> 0 right), V (> 0 up) in degrees;
        numpy-broadcasting, 0 outside the file's coverage, for files of any type."""
        return self._chunked(self._hv_flat, h_deg, v_deg)

    def _hv_flat(self, h, v):
        if v.size and not np.max(np.abs(v)) <= 90.0:     # |V| > 90 (or NaN): through the direction
            with np.errstate(invalid="ignore"):
                d = hv_to_dir(h, v)
            return self._dir_flat(d[:, 0], d[:, 1], d[:, 2])
        ptype = self.photometric_type
        if ptype == "C":
            # d = (cosV cosH, -cosV sinH, sinV) = (sin g cos C, sin g sin C, -cos g)
            # => gamma = 90 + V and C = -H (mod 360), exactly, for |V| <= 90
            return self._lookup_native(-h, v + 90.0)
        if ptype == "B":
            hr, vr = np.radians(h), np.radians(v)
            cv = np.cos(vr)
            with np.errstate(invalid="ignore"):
                hb = np.degrees(np.arcsin(np.clip(cv * np.sin(hr), -1.0, 1.0)))
            vb = np.degrees(np.arctan2(np.sin(vr), cv * np.cos(hr)))
            return self._lookup_native(hb, vb)
        if h.size and not (np.min(h) >= -180.0 and np.max(h) <= 180.0):
            h = np.mod(h + 180.0, 360.0) - 180.0
        if self._grid.h[-1] >= 180.0 and self._grid.h[0] > -180.0:
            h = np.where(h == -180.0, 180.0, h)   # +-180 is one direction
        return self._lookup_native(h, v)

    # ------------------------------------------------------------------ integrals
    def _integrate_flux(self) -> float:
        """Luminous flux (lm) of the bilinear interpolant over the covered solid angle."""
        g = self._grid
        if self.photometric_type == "A":    # V latitude (cos V), H longitude
            wv = _hat_weights(g.v, np.cos)
            wh = _hat_weights(g.h, np.ones_like)
        elif self.photometric_type == "B":  # H latitude (cos H), V longitude
            wh = _hat_weights(g.h, np.cos)
            wv = _hat_weights(g.v, np.ones_like)
        else:                               # gamma polar angle (sin gamma), C azimuth
            wv = _hat_weights(g.v, np.sin)
            wh = _hat_weights(g.h, np.ones_like)
        return float(wh @ g.table @ wv)

    def beam_extent(self, fraction: float) -> tuple[float, float, float, float] | None:
        """(H_min, H_max, V_min, V_max) in type A degrees of the region where
        I >= ``fraction`` * peak (to 0.05 deg); None when nothing reaches it."""
        if self.peak_cd <= 0:
            return None
        level = fraction * self.peak_cd

        def box(h, v):
            hh, vv = np.meshgrid(h, v, indexing="ij")
            m = self.intensity_hv(hh, vv) >= level
            if not m.any():
                return None
            hs = h[m.any(axis=1)]
            vs = v[m.any(axis=0)]
            return float(hs.min()), float(hs.max()), float(vs.min()), float(vs.max())

        coarse = box(np.arange(-180.0, 180.01, 0.5), np.arange(-90.0, 90.01, 0.5))
        if coarse is None:
            return None
        h0, h1, v0, v1 = coarse
        fine_h = np.arange(max(h0 - 1.0, -180.0), min(h1 + 1.0, 180.0) + 1e-9, 0.05)
        fine_v = np.arange(max(v0 - 1.0, -90.0), min(v1 + 1.0, 90.0) + 1e-9, 0.05)
        if fine_h.size * fine_v.size > 4_000_000:
            return coarse
        fine = box(fine_h, fine_v)
        return tuple(round(x, 2) + 0.0 for x in fine) if fine else coarse

    def summary(self) -> dict:
        """A short JSON-friendly description."""
        g = self._grid
        return {
            "path": self.path,
            "format": self.format,
            "photometric_type": self.photometric_type,
            "absolute": self.absolute,
            "peak_cd": round(self.peak_cd, 3),
            "peak_hv_deg": [round(self.peak_hv[0], 4), round(self.peak_hv[1], 4)],
            "flux_lm": round(self.flux_lm, 3),
            "symmetry": self.symmetry,
            "horizontal_deg": [float(self.h_angles[0]), float(self.h_angles[-1]), len(self.h_angles)],
            "vertical_deg": [float(g.v[0]), float(g.v[-1]), len(g.v)],
            "sha256": self.sha256,
        }

    def __repr__(self) -> str:
        return (f"Photometry(type {self.photometric_type}, peak {self.peak_cd:.0f} cd at H {self.peak_hv[0]:g}, "
                f"V {self.peak_hv[1]:g}, {self.flux_lm:.0f} lm, {self.path or 'in memory'})")


def rotation_yaw_pitch(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """In vehicle axes: yaw > 0 turns right (about -z), pitch > 0 tilts up (about -y)."""
    y, p = np.radians(yaw_deg), np.radians(pitch_deg)
    rz = np.array([[np.cos(y), np.sin(y), 0], [-np.sin(y), np.cos(y), 0], [0, 0, 1]])
    ry = np.array([[np.cos(p), 0, -np.sin(p)], [0, 1, 0], [np.sin(p), 0, np.cos(p)]])
    r = np.eye(4)
    r[:3, :3] = rz @ ry
    return r
