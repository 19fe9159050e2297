"""The five procedural maps: static geometry (built once per process) and drivable roads.

A map is a list of :class:`Road` (centre polylines with lanes, right-hand traffic), static
*stuff* items (road surface, markings, sidewalks, buildings, walls, fences, vegetation,
terrain; merged per class into few shapes per frame) and static *things* (street lights,
utility poles, traffic lights: each its own object, switched per frame). Everything is
deterministic: the map's own generator is seeded by SeedSequence([map_id, 7919]).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from ..errors import LedsimError
from . import geometry as g
from .assets import tree
from .materials import FACADE_COLOURS, OLD_TOWN_COLOURS, jitter, matte

CURB_H = 0.15
MARK_Z = 0.006


@dataclass
class Road:
    points: np.ndarray          # (N, 2) centre polyline, metres
    lanes: int                  # lanes per direction
    lane_w: float
    median: float = 0.0         # half-width of the median (0: a painted centre line)
    parking: float = 0.0        # parking-lane width on each side
    shoulder: float = 0.0       # paved shoulder width on each side
    sidewalk: float = 0.0       # sidewalk width (raised by CURB_H) beyond the kerb; 0: terrain
    blocked: list = field(default_factory=list)   # (s0, s1) intervals inside intersections
    roadside_z: float = CURB_H

    def __post_init__(self):
        self.points = np.asarray(self.points, float)
        d = np.diff(self.points, axis=0)
        self.s = np.r_[0.0, np.cumsum(np.hypot(d[:, 0], d[:, 1]))]
        self.normals = g.polyline_normals(self.points)

    @property
    def length(self) -> float:
        return float(self.s[-1])

    @property
    def carriage_half(self) -> float:
        """Centre line to the outer edge of the outermost driving lane."""
        return self.median + self.lanes * self.lane_w

    @property
    def kerb(self) -> float:
        return self.carriage_half + self.parking + self.shoulder

    def lane_offset(self, k: int) -> float:
        """Lateral offset (travel-left positive) of lane k (0 = innermost) in one's own direction."""
        return -(self.median + (k + 0.5) * self.lane_w)

    def at(self, s: float):
        s = float(np.clip(s, 0, self.length))
        i = int(np.clip(np.searchsorted(self.s, s) - 1, 0, len(self.s) - 2))
        t = (s - self.s[i]) / max(self.s[i + 1] - self.s[i], 1e-9)
        p = self.points[i] * (1 - t) + self.points[i + 1] * t
        tan = self.points[i + 1] - self.points[i]
        tan = tan / np.linalg.norm(tan)
        return p, tan, np.array([-tan[1], tan[0]])

    def pose(self, s: float, offset: float, direction: int):
        """(xy, heading) of a point at arc length s, travel-left offset, travelling +1/-1 along the road."""
        p, tan, n = self.at(s)
        xy = p + direction * offset * n
        t = direction * tan
        return xy, float(np.arctan2(t[1], t[0]))

    def is_clear(self, s: float, margin: float = 0.0) -> bool:
        if s < margin or s > self.length - margin:
            return False
        return all(not (a - margin <= s <= b + margin) for a, b in self.blocked)


@dataclass
class StaticItem:
    shape_id: str
    mesh: object
    material: str
    center: np.ndarray
    radius: float
    emission: tuple | None = None


@dataclass
class StaticThing:
    kind: str                   # "street_light", "utility_pole", "traffic_light"
    xy: np.ndarray
    z: float
    yaw: float
    params: dict


@dataclass
class MapData:
    name: str
    map_id: int
    style: str
    roads: list[Road]
    items: list[StaticItem]
    things: list[StaticThing]
    crop_radius: float
    road_material: str = "asphalt"
    parking_prob: float = 0.5
    pedestrian_range: tuple = (2, 8)
    sign_range: tuple = (2, 5)
    street_lights_on_prob: float = 0.8
    street_scale: float = 1.0      # street-light intensity factor (old-town lanterns are dimmer)
    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))   # (x, y, radius) trunks


def _item(items, shape_id, m, material, emission=None):
    if m is None or len(m.faces) == 0:
        return
    lo, hi = m.vertices.min(0), m.vertices.max(0)
    c = (lo + hi)[:2] / 2
    items.append(StaticItem(shape_id, m, material, c, float(np.hypot(*(hi - lo)[:2]) / 2), emission))


def _up_quads(centres_xy, along, length, width, z=MARK_Z):
    c = np.c_[np.asarray(centres_xy, float).reshape(-1, 2), np.full(len(np.asarray(centres_xy).reshape(-1, 2)), z)]
    u = np.array([along[0], along[1], 0.0])
    return g.quads(c, (0, 0, 1), u, length, width, offset=0.0)


# ----------------------------------------------------------------------------- buildings

def _windows_for_box(x0, x1, y0, y1, z0, z1, rng, floor_h=3.2, spacing=3.0, win=(1.3, 1.5), sides=(0, 1, 2, 3)):
    out = []
    faces = [((x0 + x1) / 2, y0, (1, 0), (0, -1), x1 - x0), ((x0 + x1) / 2, y1, (1, 0), (0, 1), x1 - x0),
             (x0, (y0 + y1) / 2, (0, 1), (-1, 0), y1 - y0), (x1, (y0 + y1) / 2, (0, 1), (1, 0), y1 - y0)]
    for k in sides:
        cx, cy, u, n, length = faces[k]
        ncol = int(length // spacing)
        nrow = int((z1 - z0 - 1.0) // floor_h)
        if ncol < 1 or nrow < 1:
            continue
        us = (np.arange(ncol) - (ncol - 1) / 2) * (length / ncol)
        zs = z0 + 1.6 + np.arange(nrow) * floor_h
        if zs[-1] + win[1] / 2 > z1 - 0.3:
            zs = zs[:-1]
        if len(zs) == 0:
            continue
        uu, zz = np.meshgrid(us, zs)
        centres = np.c_[cx + uu.ravel() * u[0], cy + uu.ravel() * u[1], zz.ravel()]
        out.append(g.quads(centres, (n[0], n[1], 0), (u[0], u[1], 0), win[0], win[1], offset=0.03))
    return g.concat(out)


def _building(items, idx, rect, z0, height, colour, rng, roof="flat", win_spacing=3.0, floor_h=3.2):
    x0, y0, x1, y1 = rect
    key = f"building.{idx}"
    body = g.box((x1 - x0, y1 - y0, height), ((x0 + x1) / 2, (y0 + y1) / 2, z0 + height / 2))
    _item(items, f"{key}.facade", body, matte(colour, "facade"))
    _item(items, f"{key}.windows", _windows_for_box(x0, x1, y0, y1, z0, z0 + height, rng, floor_h, win_spacing), "window_glass")
    if roof == "pitched":
        rh = min(x1 - x0, y1 - y0) * rng.uniform(0.25, 0.4)
        if x1 - x0 > y1 - y0:
            ridge = [(x0, (y0 + y1) / 2, z0 + height + rh), (x1, (y0 + y1) / 2, z0 + height + rh)]
        else:
            ridge = [((x0 + x1) / 2, y0, z0 + height + rh), ((x0 + x1) / 2, y1, z0 + height + rh)]
        eave = [(x, y, z0 + height) for x in (x0 - 0.3, x1 + 0.3) for y in (y0 - 0.3, y1 + 0.3)]
        _item(items, f"{key}.roof", g.hull(eave + ridge), str(rng.choice(["roof_tiles", "roof_dark"])))


# ----------------------------------------------------------------------------- grid maps

def _grid(name, map_id, style, rng, xs, ys, lanes, lane_w, sidewalk, parking, margin):
    roads: list[Road] = []
    items: list[StaticItem] = []
    things: list[StaticThing] = []
    xmin, xmax = xs[0] - margin, xs[-1] + margin
    ymin, ymax = ys[0] - margin, ys[-1] + margin
    half = lanes * lane_w + parking
    # drivable roads (vertical ones first), blocked where they cross the others
    for x in xs:
        r = Road([(x, ymin), (x, ymax)], lanes, lane_w, parking=parking, sidewalk=sidewalk)
        r.blocked = [(y - ymin - half, y - ymin + half) for y in ys]
        roads.append(r)
    for y in ys:
        r = Road([(xmin, y), (xmax, y)], lanes, lane_w, parking=parking, sidewalk=sidewalk)
        r.blocked = [(x - xmin - half, x - xmin + half) for x in xs]
        roads.append(r)
    # asphalt: one plane under everything (blocks stand on it)
    road = g.quads([((xmin + xmax) / 2, (ymin + ymax) / 2, 0.0)], (0, 0, 1), (1, 0, 0), xmax - xmin, ymax - ymin, 0.0)
    items.append(StaticItem("road.0", road, "asphalt", np.zeros(2), 1e9))
    # markings per street segment between intersections
    for r in roads:
        p0, tan, n = r.at(0)
        cuts = [0.0] + [v for ab in r.blocked for v in ab] + [r.length]
        for a, b in zip(cuts[::2], cuts[1::2]):
            if b - a < 4:
                continue
            marks = []
            mid = (a + b) / 2
            seg = b - a - 2.0
            centre = p0 + tan * mid
            if lanes >= 2:
                marks.append(_up_quads([centre + n * 0.12, centre - n * 0.12], tan, seg, 0.12))
                for k in range(1, lanes):
                    for side in (1, -1):
                        ss = np.arange(a + 3, b - 3, 9.0)
                        c = p0 + np.outer(ss, tan) + side * k * lane_w * n
                        marks.append(_up_quads(c, tan, 3.0, 0.12))
            else:
                ss = np.arange(a + 2, b - 2, 6.0)
                marks.append(_up_quads(p0 + np.outer(ss, tan), tan, 3.0, 0.12))
            if parking:
                for side in (1, -1):
                    marks.append(_up_quads([centre + side * lanes * lane_w * n], tan, seg, 0.12))
            if style == "urban":  # zebra crossings and stop lines before intersections
                for end, sgn in ((a, 1), (b, -1)):
                    if end in (0.0, r.length):
                        continue
                    cz = p0 + tan * (end + sgn * 2.5)
                    offs = np.arange(-half + 0.6, half - 0.3, 1.0)
                    marks.append(_up_quads(cz[None, :] + np.outer(offs, n), tan, 3.0, 0.5))
            _item(items, "lane_marking.0", g.concat(marks), "lane_paint")
    # blocks
    bx = [(xmin, xs[0] - half)] + [(xs[i] + half, xs[i + 1] - half) for i in range(len(xs) - 1)] + [(xs[-1] + half, xmax)]
    by = [(ymin, ys[0] - half)] + [(ys[i] + half, ys[i + 1] - half) for i in range(len(ys) - 1)] + [(ys[-1] + half, ymax)]
    b_idx = 0
    for (x0, x1) in bx:
        for (y0, y1) in by:
            slab = g.box((x1 - x0, y1 - y0, CURB_H), ((x0 + x1) / 2, (y0 + y1) / 2, CURB_H / 2))
            _item(items, "sidewalk.0", slab, "paving" if style != "old_town" else "cobble")
            ix0, iy0, ix1, iy1 = x0 + sidewalk, y0 + sidewalk, x1 - sidewalk, y1 - sidewalk
            if ix1 - ix0 < 6 or iy1 - iy0 < 6:
                continue
            if style == "suburban":
                lawn = g.box((ix1 - ix0, iy1 - iy0, 0.02), ((ix0 + ix1) / 2, (iy0 + iy1) / 2, CURB_H + 0.01))
                _item(items, "terrain.0", lawn, "grass")
                b_idx = _suburban_block(items, b_idx, (ix0, iy0, ix1, iy1), rng)
            else:
                b_idx = _perimeter_buildings(items, b_idx, (ix0, iy0, ix1, iy1), rng, style)
    # street furniture along every street segment
    sl_spacing = {"urban": 28.0, "suburban": 36.0, "old_town": 24.0}[style]
    tree_spacing = {"urban": 14.0, "suburban": 11.0, "old_town": 0.0}[style]
    tree_trunks, tree_crowns, bollards, obstacles = [], [], [], []
    for ri, r in enumerate(roads):
        for side in (1, -1):
            for s in np.arange(6.0 + (ri % 3) * 5, r.length - 6, sl_spacing):
                if not r.is_clear(s, 4.0):
                    continue
                if style == "suburban" and side == -1:
                    continue
                xy, yaw = r.pose(s, r.kerb + 0.45, side)  # on the sidewalk, arm toward the road
                if style == "old_town":
                    xy, yaw = r.pose(s, r.kerb + 0.6, side)
                things.append(StaticThing("street_light", xy, CURB_H, yaw - np.pi / 2,
                                          {"height": float(rng.uniform(6.0, 7.0) if style == "old_town" else rng.uniform(7.5, 9.5)),
                                           "arm": 0.8 if style == "old_town" else float(rng.uniform(1.2, 2.0)),
                                           "seed": int(rng.integers(1 << 30))}))
            if tree_spacing:
                for s in np.arange(10.0 + (ri % 2) * 4, r.length - 6, tree_spacing):
                    if not r.is_clear(s, 6.0) or rng.random() < 0.35:
                        continue
                    xy, _ = r.pose(s + sl_spacing / 4, r.kerb + min(1.3, sidewalk / 2), side)
                    trunk, crown, _ = tree(rng, 0.9 if style == "urban" else 1.0)
                    obstacles.append((xy[0], xy[1], 0.5))
                    m = g.pose(xy, CURB_H, 0)
                    tree_trunks.append(g.transformed(trunk, m))
                    tree_crowns.append(g.transformed(crown, m))
            if style == "old_town":
                for s in np.arange(3.0, r.length - 3, 4.0):
                    if not r.is_clear(s, 1.0) or rng.random() < 0.5:
                        continue
                    xy, _ = r.pose(s, r.kerb + 0.3, side)
                    bollards.append(g.cylinder(0.09, (xy[0], xy[1], CURB_H), (xy[0], xy[1], CURB_H + 0.9), 8))
                    obstacles.append((xy[0], xy[1], 0.25))
    _chunked(items, "vegetation.0.trunks", tree_trunks, "bark")
    _chunked(items, "vegetation.0.crowns", tree_crowns, "foliage")
    _chunked(items, "pole.bollards", bollards, "metal_pole")
    # traffic lights: one per approach at urban intersections, on the approach's right
    if style in ("urban",):
        for x in xs:
            for y in ys:
                for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                    heading = np.arctan2(dy, dx)
                    back = np.array([x, y]) - half * 1.0 * np.array([dx, dy]) - 1.0 * np.array([dx, dy])
                    right = np.array([dy, -dx])
                    xy = back + right * (half + 0.6)
                    things.append(StaticThing("traffic_light", xy, CURB_H, heading + np.pi,
                                              {"seed": int(rng.integers(1 << 30))}))
    return roads, items, things, np.array(obstacles, float).reshape(-1, 3)


def _chunked(items, shape_id, meshes, material, chunk=40.0):
    """Merge many small static meshes into one per ~chunk x chunk tile (cropped per frame)."""
    tiles: dict = {}
    for m in meshes:
        c = m.vertices.mean(0)
        tiles.setdefault((int(c[0] // chunk), int(c[1] // chunk)), []).append(m)
    for key in sorted(tiles):
        _item(items, shape_id, g.concat(tiles[key]), material)


def _perimeter_buildings(items, b_idx, rect, rng, style):
    x0, y0, x1, y1 = rect
    depth = min(rng.uniform(10, 18), (x1 - x0) / 2 - 0.5, (y1 - y0) / 2 - 0.5)
    if style == "urban":
        hr, colours, roof, fr = (12.0, 42.0), FACADE_COLOURS, "flat", (10.0, 24.0)
    else:
        hr, colours, roof, fr = (7.0, 14.0), OLD_TOWN_COLOURS, "pitched", (5.0, 11.0)
    strips = [((x0, y0, x1, y0 + depth), 0), ((x0, y1 - depth, x1, y1), 0),
              ((x0, y0 + depth, x0 + depth, y1 - depth), 1), ((x1 - depth, y0 + depth, x1, y1 - depth), 1)]
    for (sx0, sy0, sx1, sy1), axis in strips:
        lo, hi = (sx0, sx1) if axis == 0 else (sy0, sy1)
        t = lo
        while hi - t > 3:
            w = min(rng.uniform(*fr), hi - t)
            if hi - (t + w) < 4:
                w = hi - t
            if style == "old_town" and rng.random() < 0.12:
                # a garden wall instead of a house
                rect_w = (t, sy0, t + w, sy0 + 0.4) if axis == 0 else (sx0, t, sx0 + 0.4, t + w)
                if axis == 0 and sy0 > y0 + 1:
                    rect_w = (t, sy1 - 0.4, t + w, sy1)
                if axis == 1 and sx0 > x0 + 1:
                    rect_w = (sx1 - 0.4, t, sx1, t + w)
                wm = g.box((rect_w[2] - rect_w[0], rect_w[3] - rect_w[1], 2.2),
                           ((rect_w[0] + rect_w[2]) / 2, (rect_w[1] + rect_w[3]) / 2, CURB_H + 1.1))
                _item(items, f"wall.{b_idx}", wm, matte(jitter(OLD_TOWN_COLOURS[int(rng.integers(len(OLD_TOWN_COLOURS)))], rng), "wall"))
                b_idx += 1
                t += w
                continue
            r = (t, sy0, t + w, sy1) if axis == 0 else (sx0, t, sx1, t + w)
            colour = colours[int(rng.integers(len(colours)))]
            h = rng.uniform(*hr)
            _building(items, b_idx, r, CURB_H, h, colour, rng, roof, win_spacing=rng.uniform(2.6, 4.0),
                      floor_h=rng.uniform(3.0, 3.6))
            b_idx += 1
            t += w
    return b_idx


def _suburban_block(items, b_idx, rect, rng):
    x0, y0, x1, y1 = rect
    lot_w = rng.uniform(18, 26)
    fences = []
    for side in (0, 1):  # houses along the two long sides
        yy0, yy1 = (y0, (y0 + y1) / 2) if side == 0 else ((y0 + y1) / 2, y1)
        front = y0 if side == 0 else y1
        t = x0
        while x1 - t > lot_w * 0.7:
            w = min(lot_w, x1 - t)
            setback = rng.uniform(5, 9)
            hw, hd = rng.uniform(9, 14), rng.uniform(8, 11)
            hd = min(hd, (yy1 - yy0) - setback - 1)
            if hd > 5 and w > hw + 2:
                cx = t + w / 2 + rng.uniform(-1, 1)
                hy0 = front + setback if side == 0 else front - setback - hd
                colour = OLD_TOWN_COLOURS[int(rng.integers(len(OLD_TOWN_COLOURS)))]
                _building(items, b_idx, (cx - hw / 2, hy0, cx + hw / 2, hy0 + hd), CURB_H + 0.02,
                          rng.uniform(3.0, 6.5), colour, rng, "pitched", win_spacing=3.5, floor_h=3.0)
                b_idx += 1
            # front fence or hedge
            fy = front + (0.6 if side == 0 else -0.6)
            if rng.random() < 0.6:
                fences.append(g.box((w - 4.0, 0.06, rng.uniform(0.8, 1.2)), (t + w / 2, fy, CURB_H + 0.5)))
            t += w
    _chunked(items, "fence.0", fences, "wood")
    return b_idx


# ----------------------------------------------------------------------------- open-road maps

def _curve(rng, length, amp, wavelength, step=2.0):
    s = np.arange(0, length + step, step)
    phases = rng.uniform(0, 2 * np.pi, 3)
    y = sum(a * np.sin(2 * np.pi * s / w + p) for a, w, p in zip(amp, wavelength, phases))
    return np.c_[s - length / 2, y - y[len(y) // 2]]


def _open_road(name, map_id, style, rng):
    items: list[StaticItem] = []
    things: list[StaticThing] = []
    if style == "rural":
        pts = _curve(rng, 1600, (40, 12, 3), (700, 260, 90))
        road = Road(pts, 1, 3.25, shoulder=0.5, roadside_z=-0.03)
    else:
        pts = _curve(rng, 2400, (70, 15), (1600, 700))
        road = Road(pts, 3, 3.6, median=1.6, shoulder=2.5, roadside_z=-0.03)
    n = road.normals
    ground = g.quads([(0.0, 0.0, -0.03)], (0, 0, 1), (1, 0, 0), 2600, 2600, 0.0)
    items.append(StaticItem("terrain.0", ground, "grass" if style == "rural" else "soil", np.zeros(2), 1e9))
    step = 20  # polyline points per chunk (40 m)
    for a in range(0, len(pts) - 1, step):
        sl = slice(a, min(a + step + 1, len(pts)))
        p, nn = pts[sl], n[sl]
        k = road.kerb
        _item(items, "road.0", g.ribbon(p, -k, k, 0.0, nn), "asphalt_light" if style == "rural" else "asphalt")
        marks = []
        ss = road.s[sl]
        if style == "rural":
            for side in (1, -1):  # edge lines
                marks.append(g.ribbon(p, side * road.carriage_half - 0.07, side * road.carriage_half + 0.07, MARK_Z, nn))
            for s0 in np.arange(np.ceil(ss[0] / 12) * 12, ss[-1] - 4, 12.0):  # centre dashes 4 m / 8 m
                pp, tt, _ = road.at(s0 + 2)
                marks.append(_up_quads([pp], tt, 4.0, 0.12))
            gravel = [g.ribbon(p, k, k + 1.2, -0.02, nn), g.ribbon(p, -k - 1.2, -k, -0.02, nn)]
            _item(items, "terrain.0", g.concat(gravel), "gravel")
        else:
            for side in (1, -1):
                for off in (road.median + 0.3, road.carriage_half + 0.1):
                    marks.append(g.ribbon(p, side * off - 0.1, side * off + 0.1, MARK_Z, nn))
                for lane in (1, 2):
                    off = side * (road.median + lane * road.lane_w)
                    for s0 in np.arange(np.ceil(ss[0] / 18) * 18, ss[-1] - 6, 18.0):
                        pp, tt, nv = road.at(s0 + 3)
                        marks.append(_up_quads([pp + off * nv], tt, 6.0, 0.15))
            # guardrails on both sides, concrete barrier in the median
            rails = [g.wall_strip(p, side * (k + 0.4), 0.55, 0.85, 0.05, nn) for side in (1, -1)]
            posts = []
            for s0 in np.arange(np.ceil(ss[0] / 4) * 4, ss[-1], 4.0):
                pp, tt, nv = road.at(s0)
                for side in (1, -1):
                    c = pp + side * (k + 0.48) * nv
                    posts.append(g.box((0.12, 0.12, 0.8), (c[0], c[1], 0.4)))
            _item(items, "fence.0", g.concat(rails + posts), "galvanised")
            barrier = g.concat([g.wall_strip(p, 0.0, 0.0, 0.9, 0.5, nn)])
            _item(items, "wall.0", barrier, "concrete")
        _item(items, "lane_marking.0", g.concat(marks), "lane_paint")
    # roadside: trees, fences, houses, noise walls, utility poles / street lights
    trunks, crowns, fences, walls = [], [], [], []
    b_idx = 0
    for s0 in np.arange(10, road.length - 10, 9.0 if style == "rural" else 14.0):
        for side in (1, -1):
            if rng.random() < (0.45 if style == "rural" else 0.3):
                off = road.kerb + rng.uniform(3.0, 14.0) + (3.0 if style == "highway" else 0)
                xy, _ = road.pose(s0 + rng.uniform(-3, 3), off, side)
                trunk, crown, _ = tree(rng, rng.uniform(0.8, 1.3))
                m = g.pose(xy, -0.03, 0)
                trunks.append(g.transformed(trunk, m))
                crowns.append(g.transformed(crown, m))
    if style == "rural":
        for s0 in np.arange(20, road.length - 60, 60.0):
            side = 1 if (int(s0 // 60) % 2) else -1
            if rng.random() < 0.5:  # field fence along 60 m
                seg = [road.pose(s, road.kerb + 2.2, side)[0] for s in np.arange(s0, s0 + 60, 3.0)]
                fences.append(g.wall_strip(np.array(seg), 0.0, 0.7, 0.8, 0.05))
                fences.append(g.wall_strip(np.array(seg), 0.0, 0.35, 0.45, 0.05))
                for c in seg:
                    fences.append(g.box((0.1, 0.1, 1.1), (c[0], c[1], 0.5)))
            if rng.random() < 0.12:  # farm house
                xy, yaw = road.pose(s0 + 30, road.kerb + rng.uniform(12, 25), side)
                hw, hd = rng.uniform(8, 12), rng.uniform(7, 10)
                colour = jitter(OLD_TOWN_COLOURS[int(rng.integers(len(OLD_TOWN_COLOURS)))], rng)
                _building(items, b_idx, (xy[0] - hw / 2, xy[1] - hd / 2, xy[0] + hw / 2, xy[1] + hd / 2), -0.03,
                          rng.uniform(3.5, 6.5), colour, rng, "pitched", 3.5, 3.0)
                b_idx += 1
        for s0 in np.arange(15, road.length - 15, 45.0):  # utility poles on the left side
            xy, yaw = road.pose(s0, road.kerb + 2.8, -1)
            things.append(StaticThing("utility_pole", xy, -0.03, yaw, {"height": float(rng.uniform(7, 9))}))
        for s0 in np.arange(road.length / 2 - 150, road.length / 2 + 150, 35.0):  # a lit village stretch
            xy, yaw = road.pose(s0, road.kerb + 1.0, 1)
            things.append(StaticThing("street_light", xy, -0.03, yaw - np.pi / 2,
                                      {"height": 7.5, "arm": 1.5, "seed": int(rng.integers(1 << 30))}))
    else:
        for s0 in np.arange(30, road.length - 30, 50.0):  # median double-arm lights
            xy, yaw = road.pose(s0, 0.0, 1)
            things.append(StaticThing("street_light", xy, 0.0, yaw + np.pi / 2,
                                      {"height": 11.0, "arm": road.median + 1.2, "double": True,
                                       "seed": int(rng.integers(1 << 30))}))
        for s0 in np.arange(0, road.length - 120, 120.0):
            if rng.random() < 0.4:  # noise walls
                side = 1 if rng.random() < 0.5 else -1
                seg = np.array([road.pose(s, road.kerb + 2.0, side)[0] for s in np.arange(s0, s0 + 120, 4.0)])
                walls.append(g.wall_strip(seg, 0.0, -0.03, rng.uniform(3.0, 4.5), 0.25))
    _chunked(items, "vegetation.0.trunks", trunks, "bark")
    _chunked(items, "vegetation.0.crowns", crowns, "foliage_dark")
    _chunked(items, "fence.1", fences, "wood")
    _chunked(items, "wall.1", walls, "concrete")
    return [road], items, things, np.zeros((0, 3))


# ----------------------------------------------------------------------------- registry

MAP_NAMES = ["urban_grid", "suburban", "rural", "highway", "old_town"]
MAP_IDS = {name: i for i, name in enumerate(MAP_NAMES)}
SPLITS = {"train": ["urban_grid", "suburban", "highway"], "val": ["rural"], "test": ["old_town"]}
DESCRIPTIONS = {
    "urban_grid": "dense downtown grid: 2+2 lanes, parking lanes, 12-42 m buildings, zebra crossings, traffic lights",
    "suburban": "residential streets: 1+1 lanes with parking, detached houses with pitched roofs, lawns, fences, many trees",
    "rural": "winding two-lane country road: edge lines, gravel shoulders, fields, fences, utility poles, a lit village stretch",
    "highway": "3+3-lane motorway: concrete median barrier, guardrails, median lights, noise walls, gentle curves",
    "old_town": "old town: narrow irregular blocks, 1+1 narrow lanes, cobbled sidewalks, bollards, walls, pitched roofs",
}


def split_of(name: str) -> str:
    return next(s for s, names in SPLITS.items() if name in names)


@functools.lru_cache(maxsize=None)
def build_map(name: str) -> MapData:
    if name not in MAP_IDS:
        raise LedsimError(f"unknown map {name!r} (known: {', '.join(MAP_NAMES)})")
    map_id = MAP_IDS[name]
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([map_id, 7919])))
    if name == "urban_grid":
        xs = list(np.arange(-210.0, 211.0, 70.0))
        roads, items, things, obst = _grid(name, map_id, "urban", rng, xs, xs, 2, 3.2, 4.0, 2.2, 50.0)
        return MapData(name, map_id, "urban", roads, items, things, 150.0, pedestrian_range=(3, 10), obstacles=obst)
    if name == "suburban":
        xs = list(np.arange(-240.0, 241.0, 120.0))
        ys = list(np.arange(-180.0, 181.0, 60.0))
        roads, items, things, obst = _grid(name, map_id, "suburban", rng, xs, ys, 1, 3.25, 2.0, 2.2, 40.0)
        return MapData(name, map_id, "suburban", roads, items, things, 150.0, pedestrian_range=(1, 5),
                       street_lights_on_prob=0.7, obstacles=obst)
    if name == "old_town":
        xs = list(np.cumsum(np.r_[-150.0, rng.uniform(28, 48, 7)]))
        ys = list(np.cumsum(np.r_[-140.0, rng.uniform(26, 44, 7)]))
        roads, items, things, obst = _grid(name, map_id, "old_town", rng, xs, ys, 1, 2.9, 1.6, 0.0, 30.0)
        return MapData(name, map_id, "old_town", roads, items, things, 110.0, road_material="asphalt_dark", street_scale=0.4,
                       pedestrian_range=(2, 8), parking_prob=0.0, obstacles=obst)
    if name == "rural":
        roads, items, things, obst = _open_road(name, map_id, "rural", rng)
        return MapData(name, map_id, "rural", roads, items, things, 200.0, road_material="asphalt_light",
                       pedestrian_range=(0, 2), parking_prob=0.0, sign_range=(1, 4), street_lights_on_prob=0.6)
    roads, items, things, obst = _open_road(name, map_id, "highway", rng)
    return MapData(name, map_id, "highway", roads, items, things, 220.0, pedestrian_range=(0, 0),
                   parking_prob=0.0, sign_range=(1, 3), street_lights_on_prob=0.5)
