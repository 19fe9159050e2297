"""Per-frame randomization: (map, seed, index) -> a fully determined :class:`ProceduralScene`.

The frame's generator is ``Generator(PCG64(SeedSequence([seed, map_id, index])))``; the global
RNG is never used. :func:`generate_frame` runs named stages (ego pose, static meshes, street
furniture, traffic, people, cyclists, signs, user assets, lamp selection) on one
:class:`SceneBuilder`, in a fixed order. The ego rig (camera + headlamps) is not part of the
scene: ``ledsim render`` adds it, so the pattern and high-beam images of a frame share one scene.

Naming: the result was called ``Frame``; it is the *scene* of dataset frame ``index`` (a
:class:`~ledsim.scenes.spec.SceneSpec` plus its map, seed and index), hence ProceduralScene.
``Frame`` stays as a deprecated alias because ``ledsim.scenes`` exported it.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from ..camera.config import SKY_MODELS
from ..camera.sky import NightSky, sample_night_sky, split_ambient
from ..errors import LedsimError
from ..semantics import ShapeLabel
from . import assets as A
from . import geometry as g
from .maps import CURB_H, MAP_IDS, MapData, Road, build_map, split_of
from .spec import Lamp, MeshShape, SceneSpec
from .user_assets import place_user_assets

CAMERA_HEIGHT = 1.4
MAX_LAMP_PROJECTORS = 6       # other road users' lamps (each lamp is one projector)
MAX_STREET_PROJECTORS = 4     # nearest lit street lights; farther ones only glow
# Next-event estimation picks one emitter per vertex with probability ~ sampling_weight. The ego
# lamps that ``ledsim render`` adds weigh 1 each; the scene's own lamps together weigh ~1-3 so they
# do not starve the ego lamps, nearer (larger on screen) lamps weigh more (~ 1 / distance).
STREET_WEIGHT, VEHICLE_WEIGHT, TAIL_WEIGHT = 0.4, 0.3, 0.03
SKY_STREAM = 0x5C7       # the sky's own random stream: the scene's content does not depend on it


def lamp_weight(kind: str, distance: float) -> float:
    if kind == "tail":
        return TAIL_WEIGHT
    base = STREET_WEIGHT if kind == "street" else VEHICLE_WEIGHT
    return round(base * float(np.clip(15.0 / max(distance, 1e-3), 0.08, 1.0)), 4)


MAX_LIT_BUILDINGS = 12
WINDOW_RADIANCE = (5.0, 3.5, 1.8)    # cd/m^2, warm interior light behind glass


def mesh_pieces(m, pieces):
    """The quads of ``pieces`` (vertex ranges of a windows mesh) as a new mesh."""
    if not pieces:
        return g.mesh(np.zeros((0, 3)), np.zeros((0, 3), int))
    idx = np.concatenate([np.arange(a, b_) for a, b_ in pieces])
    remap = -np.ones(len(m.vertices), np.int64)
    remap[idx] = np.arange(len(idx))
    faces = remap[m.faces]
    faces = faces[(faces >= 0).all(1)]
    new_pieces, o = [], 0
    for a, b_ in pieces:
        new_pieces.append((o, o + b_ - a))
        o += b_ - a
    return g.mesh(m.vertices[idx], faces, new_pieces)


def procedural_label(shape_id: str) -> ShapeLabel:
    """A procedural shape id's class and object: ``car.3.body`` -> (car, car.3)."""
    parts = shape_id.split(".")
    return ShapeLabel(parts[0], ".".join(parts[:2]))


@dataclass
class ProceduralScene(SceneSpec):
    """The scene of frame ``index`` of ``map_name`` under ``seed``: a SceneSpec that knows where it
    came from (the labels record, the split) and what was drawn (``info``)."""
    map_name: str = ""
    seed: int = 0
    index: int = 0
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        # a procedural shape's label follows from its id (what the exported labels.json says)
        self.shape_labels = {s.shape_id: procedural_label(s.shape_id) for s in self.shapes}

    def title(self) -> str:
        return f"map={self.map_name} seed={self.seed} index={self.index}"

    @property
    def split(self) -> str:
        return split_of(self.map_name)

    def labels(self) -> dict:
        """The ``.labels.json`` record: shape labels, objects, camera, what was drawn."""
        shapes = {sid: {"class": lab.semantic, "instance": lab.instance} for sid, lab in self.shape_labels.items()}
        return {"map": self.map_name, "split": self.split, "seed": int(self.seed), "index": int(self.index),
                "ambient_lux": round(float(self.ambient_lux), 6),
                "sky": self.sky.describe() if self.sky else {"model": "uniform"},
                "camera_to_world": np.round(self.camera_to_world, 9).tolist(),
                "info": self.info, "shapes": shapes, "objects": self.objects}


Frame = ProceduralScene   # deprecated name (``from ledsim.scenes import Frame``): it is a scene, not a frame


def frame_rng(seed: int, map_name: str, index: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), MAP_IDS[map_name], int(index)])))


def camera_matrix(xy, z, heading) -> np.ndarray:
    f = np.array([np.cos(heading), np.sin(heading), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    left = np.cross(up, f)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = left, up, f, (xy[0], xy[1], z)
    return m


@dataclass(frozen=True)
class Ego:
    """Where the ego car drives: road ``road_index`` at arc length ``s``, in ``lane``."""
    road_index: int
    road: Road
    direction: int        # +1 along the road's polyline, -1 against it
    s: float
    lane: int
    xy: np.ndarray
    heading: float        # radians, world frame

    def to_json(self) -> dict:
        return {"road": self.road_index, "s": round(self.s, 4), "lane": self.lane, "direction": self.direction,
                "xy": np.round(self.xy, 4).tolist(), "heading": round(float(self.heading), 6)}


class SceneBuilder:
    """The scene under construction: shapes, objects, lamp requests and the occupancy of the ground.

    Every stage of :func:`generate_frame` adds to it and draws from its one generator ``rng``."""

    def __init__(self, mp: MapData, rng, ego: Ego):
        self.mp, self.rng, self.ego = mp, rng, ego
        self.ego_xy, self.fwd = np.asarray(ego.xy, float), np.array([np.cos(ego.heading), np.sin(ego.heading)])
        self.others = [r for k, r in enumerate(mp.roads) if k != ego.road_index]   # every road but the ego's
        self.shapes: list[MeshShape] = []
        self.objects: dict = {}
        self.lamp_requests: list = []     # (priority, distance, key, lamp index, assets.LampSpec, world matrix)
        self.counters: dict[str, int] = {}
        # occupancy circles: ego car (camera ~1.5 m behind the bonnet front), tree trunks, bollards
        back = self.ego_xy - 1.6 * self.fwd
        self.occ = [(back[0], back[1], 3.0)] + [tuple(o) for o in mp.obstacles]

    # --- occupancy
    def free(self, xy, r) -> bool:
        arr = np.asarray(self.occ, float)
        d = np.hypot(arr[:, 0] - xy[0], arr[:, 1] - xy[1])
        return bool(np.all(d >= arr[:, 2] + r))

    def in_view_range(self, xy, r=0.0, behind=40.0) -> bool:
        rel = np.asarray(xy) - self.ego_xy
        return bool(np.hypot(*rel) - r < self.mp.crop_radius and rel @ self.fwd + r > -behind)

    def key(self, cls) -> str:
        n = self.counters.get(cls, 0)
        self.counters[cls] = n + 1
        return f"{cls}.{n}"

    def along(self, road: Road) -> float:
        """Arc length on ``road`` nearest the ego (its start segment's direction), clipped to the road."""
        return float(np.clip(np.dot(self.ego_xy - road.points[0], road.at(0)[1]), 0, road.length))

    # --- objects
    def add(self, asset: A.Asset, xy, z, yaw, *, priority=0, extra=None) -> str:
        key = self.key(asset.cls)
        m = g.pose(xy, z, yaw)
        hulls = []
        for part in asset.parts:
            wm = g.transformed(part.mesh, m)
            self.shapes.append(MeshShape.of(f"{key}.{part.name}", wm, part.material, part.emission))
            src = part.mesh.metadata.get("hull_pieces")
            pieces = g.piece_vertices(g.transformed(src, m)) if src is not None else g.piece_vertices(wm)
            hulls += [np.round(p, 3).tolist() for p in pieces]
        lo, hi = asset.bounds()
        c_local = np.r_[(lo + hi) / 2, 1.0]
        centre = (m @ c_local)[:3]
        obj = {"class": asset.cls, "subtype": asset.subtype,
               "box3d": {"center": np.round(centre, 4).tolist(), "size": np.round(hi - lo, 4).tolist(),
                         "yaw": round(float(np.arctan2(np.sin(yaw), np.cos(yaw))), 6)},
               "hulls": hulls}
        if asset.meta:
            obj["meta"] = dict(asset.meta)   # a fresh dict: assets may be shared (_street_light)
        if extra:
            obj.update(extra)
        self.objects[key] = obj
        dist = float(np.hypot(*(np.asarray(xy) - self.ego_xy)))
        for j, lamp in enumerate(asset.lamps):
            self.lamp_requests.append((priority, dist, key, j, lamp, m @ lamp.matrix))
        return key

    def add_group(self, group: list, xy, z, yaw, **kw) -> list[str]:
        keys = [self.add(a, xy, z, yaw, **kw) for a in group]
        if len(keys) == 2:
            self.objects[keys[1]]["rides"] = keys[0]
        return keys

    def try_place(self, group, road: Road, s, offset, direction, z, yaw_extra=0.0, clear_margin=None, **kw):
        """Place ``group`` (one object, or a vehicle and its rider) at arc length ``s``, lateral
        ``offset`` on ``road`` if it is in view and its ground is free; its keys, else None."""
        if not (0 <= s <= road.length):
            return None
        if clear_margin is not None and not road.is_clear(s, clear_margin):
            return None
        xy, heading = road.pose(s, offset, direction)
        r = _radius(group) * 0.85
        if not self.in_view_range(xy, r, behind=15.0) or not self.free(xy, r):
            return None
        self.occ.append((xy[0], xy[1], r))
        return self.add_group(group, xy, z, heading + yaw_extra, **kw)


def _choose_ego(mp: MapData, rng) -> Ego:
    lengths = np.array([r.length for r in mp.roads])
    for _ in range(200):
        ri = int(rng.choice(len(mp.roads), p=lengths / lengths.sum()))
        road = mp.roads[ri]
        direction = int(rng.choice([1, -1]))
        s = float(rng.uniform(0.2, 0.8) * road.length)
        if not road.is_clear(s, 3.0):
            continue
        lane = int(rng.integers(road.lanes))
        xy, heading = road.pose(s, road.lane_offset(lane) + rng.uniform(-0.25, 0.25), direction)
        return Ego(ri, road, direction, s, lane, xy, heading + rng.normal(0, np.radians(1.2)))
    raise RuntimeError("no ego pose found")


def _vehicle(rng, lit_front, lit_rear):
    u = rng.random()
    if u < 0.74:
        return [A.car(rng, lit_front=lit_front, lit_rear=lit_rear)]
    if u < 0.82:
        return [A.truck(rng, lit_front=lit_front, lit_rear=lit_rear)]
    if u < 0.89:
        return [A.bus(rng, lit_front=lit_front, lit_rear=lit_rear)]
    return A.motorbike(rng, lit_front=lit_front, lit_rear=lit_rear)


def _radius(group):
    lo = np.min([a.bounds()[0] for a in group], axis=0)
    hi = np.max([a.bounds()[1] for a in group], axis=0)
    return float(np.hypot(*(hi - lo)[:2]) / 2)


def frame_sky(seed: int, map_name: str, index: int, style: str) -> NightSky:
    """The frame's night sky, from its own stream (the same scene under either sky model)."""
    ss = np.random.SeedSequence([int(seed), MAP_IDS[map_name], int(index), SKY_STREAM])
    return sample_night_sky(np.random.Generator(np.random.PCG64(ss)), style)


# --- the stages of generate_frame, in the order they draw from the frame's generator ------------
def _add_static_items(b: SceneBuilder, road_mat: str) -> None:
    """The map's static meshes inside the crop, merged per shape id in map order; in the nearest
    buildings a random share of the windows glows (split off as ``<id>_lit``)."""
    merged: dict[str, list] = {}
    mats: dict[str, tuple] = {}
    for it in b.mp.items:
        if it.radius < 1e8 and not b.in_view_range(it.center, it.radius):
            continue
        merged.setdefault(it.shape_id, []).append(it.mesh)
        mats.setdefault(it.shape_id, (it.material, it.emission))
    window_ids = [sid for sid in merged if sid.startswith("building.") and sid.endswith(".windows")]
    centre = {sid: np.mean([m.vertices[:, :2].mean(0) for m in merged[sid]], axis=0) for sid in window_ids}
    lit_ids = sorted(window_ids, key=lambda sid: (float(np.hypot(*(centre[sid] - b.ego_xy))), sid))[:MAX_LIT_BUILDINGS]
    lit_share = float(b.rng.uniform(0.0, 0.35))
    for sid, meshes in merged.items():
        mat, em = mats[sid]
        if sid.startswith("road."):
            mat = road_mat
        m = g.concat(meshes)
        if sid in lit_ids and lit_share > 0:
            pieces = m.metadata["pieces"]
            lit = b.rng.random(len(pieces)) < lit_share
            if lit.any():
                dark = [p for p, on in zip(pieces, lit) if not on]
                glow = [p for p, on in zip(pieces, lit) if on]
                b.shapes.append(MeshShape.of(sid, mesh_pieces(m, dark), mat, em))
                b.shapes.append(MeshShape.of(sid + "_lit", mesh_pieces(m, glow), "lit_window", WINDOW_RADIANCE))
                continue
        b.shapes.append(MeshShape.of(sid, m, mat, em))


# A map's street lights and poles are the same objects in every frame that sees them (their own
# seed, not the frame's generator): built once per process, not once per frame. Bounded: a map
# holds a few hundred; the few parameters of each are the key.
FURNITURE_CACHE = 2048


@functools.lru_cache(maxsize=FURNITURE_CACHE)
def _street_light(seed: int, height: float, arm: float, on: bool, double: bool) -> A.Asset:
    return A.street_light(np.random.default_rng(seed), height, arm, on=on, double=double)


@functools.lru_cache(maxsize=FURNITURE_CACHE)
def _utility_pole(height: float) -> A.Asset:
    return A.Asset("pole", "utility_pole", [
        A.Part("pole", g.cylinder(0.14, (0, 0, 0), (0, 0, height), 10), "wood"),
        A.Part("crossarm", g.box((0.12, 1.6, 0.12), (0, 0, height - 0.5)), "wood")])


def _add_street_furniture(b: SceneBuilder, lights_on: bool) -> None:
    """Street lights (on / off), utility poles and traffic lights near the ego, in map order."""
    near = sorted((float(np.hypot(*(t.xy - b.ego_xy))), i) for i, t in enumerate(b.mp.things)
                  if b.in_view_range(t.xy, 2.0, behind=30.0))
    for _, i in sorted(near, key=lambda x: x[1]):
        t = b.mp.things[i]
        if t.kind == "street_light":
            on = lights_on and b.rng.random() > 0.05
            asset = _street_light(t.params.get("seed", i), t.params["height"], t.params["arm"], on,
                                  t.params.get("double", False))
            b.add(asset, t.xy, t.z, t.yaw, priority=5)
        elif t.kind == "utility_pole":
            b.add(_utility_pole(t.params["height"]), t.xy, t.z, t.yaw)
        else:
            b.add_group(A.traffic_light(b.rng), t.xy, t.z, t.yaw)
        b.occ.append((t.xy[0], t.xy[1], 0.4))


def _add_ego_road_traffic(b: SceneBuilder) -> None:
    """Vehicles on the ego road: same direction ahead (tail lights), oncoming (low beams)."""
    rng, e = b.rng, b.ego
    road, on_road = e.road, 0.0
    for _ in range(int(rng.integers(0, 4))):
        grp = _vehicle(rng, lit_front=True, lit_rear=True)
        b.try_place(grp, road, e.s + e.direction * rng.uniform(8, 90), road.lane_offset(int(rng.integers(road.lanes))),
                    e.direction, on_road, priority=2)
    n_oncoming = int(rng.integers(0, 4 if b.mp.style != "highway" else 5))
    for _ in range(n_oncoming):
        grp = _vehicle(rng, lit_front=True, lit_rear=True)
        b.try_place(grp, road, e.s + e.direction * rng.uniform(10, 150),
                    road.lane_offset(int(rng.integers(road.lanes))), -e.direction, on_road, priority=3)


def _add_other_road_traffic(b: SceneBuilder) -> None:
    """Cross / other-street traffic and parked cars (grid maps)."""
    rng, e, others = b.rng, b.ego, b.others
    if others:
        for _ in range(int(rng.integers(0, 3))):
            r2 = others[int(rng.integers(len(others)))]
            grp = _vehicle(rng, lit_front=True, lit_rear=True)
            s2 = float(rng.uniform(0, r2.length))
            b.try_place(grp, r2, s2, r2.lane_offset(int(rng.integers(r2.lanes))), int(rng.choice([1, -1])),
                        0.0, clear_margin=0.0, priority=1)
    if b.mp.parking_prob > 0:
        cand = [e.road] * 3 + others
        for _ in range(int(rng.integers(2, 12))):
            r2 = cand[int(rng.integers(len(cand)))]
            if rng.random() > b.mp.parking_prob * 1.6:
                continue
            d2 = int(rng.choice([1, -1]))
            # parked along the kerb, within 90 m of the ego's position on that road
            s2 = b.along(r2) + rng.uniform(-30, 90) * (e.direction if r2 is e.road else 1)
            grp = [A.car(rng, str(rng.choice(["sedan", "hatchback", "suv", "van"])))]
            b.try_place(grp, r2, s2, -(r2.carriage_half + r2.parking / 2), d2, 0.0, clear_margin=5.0)


def _add_pedestrians(b: SceneBuilder) -> None:
    """People on the sidewalks, and sometimes one crossing ahead."""
    rng, e, others, road = b.rng, b.ego, b.others, b.ego.road
    lo, hi = b.mp.pedestrian_range
    for _ in range(int(rng.integers(lo, hi + 1)) if hi > 0 else 0):
        r2 = road if (not others or rng.random() < 0.6) else others[int(rng.integers(len(others)))]
        proj = b.along(r2)
        s2 = proj + rng.uniform(-20, 70) * (e.direction if r2 is road else 1) if r2 is road else proj + rng.uniform(-60, 60)
        width = r2.sidewalk if r2.sidewalk > 0 else 1.0
        off = r2.kerb + rng.uniform(0.35, max(width - 0.35, 0.4))
        yaw_extra = float(rng.choice([0.0, np.pi, rng.uniform(-np.pi, np.pi)]))
        b.try_place([A.person(rng)], r2, s2, off, int(rng.choice([1, -1])),
                    CURB_H if r2.sidewalk > 0 else r2.roadside_z, yaw_extra, clear_margin=1.0)
    if b.mp.style in ("urban", "suburban", "old_town") and rng.random() < 0.25:  # someone crossing ahead
        s2 = e.s + e.direction * rng.uniform(10, 40)
        b.try_place([A.person(rng, pose="walking")], road, s2, rng.uniform(-road.kerb + 0.5, road.kerb - 0.5),
                    e.direction, 0.0, float(rng.choice([np.pi / 2, -np.pi / 2])))


def _add_cyclists(b: SceneBuilder) -> None:
    rng, e = b.rng, b.ego
    if b.mp.style == "highway":
        return
    for _ in range(int(rng.integers(0, 3))):
        d2 = int(rng.choice([1, -1]))
        grp = A.bicycle(rng, lit=bool(rng.random() < 0.6))
        b.try_place(grp, e.road, e.s + e.direction * rng.uniform(6, 70), -(e.road.carriage_half - 0.6), d2, 0.0,
                    priority=0)


def _add_signs(b: SceneBuilder) -> None:
    """Traffic signs along the ego road: right side facing the ego, some for the other direction."""
    rng, e, road = b.rng, b.ego, b.ego.road
    z_side = CURB_H if road.sidewalk > 0 else road.roadside_z
    slo, shi = b.mp.sign_range
    for _ in range(int(rng.integers(slo, shi + 1))):
        same = rng.random() < 0.75
        d2 = e.direction if same else -e.direction
        s2 = e.s + e.direction * rng.uniform(8, 90)
        off = -(road.kerb + (0.5 if road.sidewalk > 0 else 1.0))
        b.try_place(A.traffic_sign(rng), road, s2, off, d2, z_side, np.pi)


def _select_lamps(b: SceneBuilder) -> list[Lamp]:
    """The lamps that become projectors, within budget: nearest of each category first."""
    lamps: list[Lamp] = []
    vehicle_reqs = sorted([r for r in b.lamp_requests if r[4].kind != "street"], key=lambda r: (-r[0], r[1], r[2], r[3]))
    street_reqs = sorted([r for r in b.lamp_requests if r[4].kind == "street"], key=lambda r: (r[1], r[2], r[3]))
    for reqs, budget in ((vehicle_reqs, MAX_LAMP_PROJECTORS), (street_reqs, MAX_STREET_PROJECTORS)):
        for prio, dist, key, j, lamp, wm in reqs[:budget]:
            lamps.append(Lamp(f"lamp.{key}.{j}", lamp.kind, wm, lamp.scale * b.mp.street_scale
                              if lamp.kind == "street" else lamp.scale, lamp_weight(lamp.kind, dist)))
    return lamps


def generate_frame(map_name: str, seed: int, index: int, *, user_assets=None, sky: str = "night") -> ProceduralScene:
    """Build the scene of frame ``index`` of ``map_name`` under ``seed`` (pure function of the three).

    ``sky``: "night" (a dark sky seen by the camera + a hidden fill for the ambient, see
    ledsim.camera.sky) or "uniform" (the old NSDD-like sky of radiance ambient / pi, seen).
    The stages below draw from one generator in this fixed order: reordering them changes every
    frame (tests/test_golden.py and the per-map scene hashes of tests/test_scenes.py fail)."""
    if sky not in SKY_MODELS:
        raise LedsimError(f"unknown sky model {sky!r} (known: {', '.join(SKY_MODELS)})")
    mp = build_map(map_name)
    rng = frame_rng(seed, map_name, index)
    ego = _choose_ego(mp, rng)
    ambient = float(rng.uniform(0.0, 10.0))
    lights_on = bool(rng.random() < mp.street_lights_on_prob)
    wet = bool(rng.random() < 0.2)
    road_mat = "asphalt_wet" if wet else mp.road_material
    b = SceneBuilder(mp, rng, ego)
    _add_static_items(b, road_mat)
    _add_street_furniture(b, lights_on)
    _add_ego_road_traffic(b)
    _add_other_road_traffic(b)
    _add_pedestrians(b)
    _add_cyclists(b)
    _add_signs(b)
    if user_assets:
        place_user_assets(b, user_assets)
    lamps = _select_lamps(b)
    info = {"ego": ego.to_json(), "street_lights_on": lights_on, "wet_road": wet, "road_material": road_mat,
            "lamp_projectors": len(lamps)}
    night = frame_sky(seed, map_name, index, mp.style) if sky == "night" else None
    return ProceduralScene(f"map:{map_name}#{index}", b.shapes, lamps, camera_matrix(ego.xy, CAMERA_HEIGHT, ego.heading),
                           split_ambient(ambient, night)[0], night, b.objects,
                           map_name=map_name, seed=int(seed), index=int(index), info=info)
