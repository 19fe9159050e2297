"""Glare at other road users' eyes from the ego rig's lamps: eye points, intensities, flags.

Pure photometry and geometry (no Mitsuba): the renderer side (:mod:`ledsim.render.road_users`)
finds the road users in a scene, casts the shadow rays and calls :func:`glare_report`.

Per eye and per lamp that is on:

* I (cd): the lamp's luminous intensity toward the eye, at the type-A direction (H, V) of the eye
  in the lamp's own axes (its aim included). HD module: the luminance of
  ``HeadlightEmission.intensity`` under the current (possibly masked) pattern - the function its
  projector texture is built from; low / high beams: their photometry file x the luminance of
  their colour (1 by construction). An eye hidden from the lamp by scene geometry (a shadow ray)
  gets I = 0.
* E (lux) = I / d^2: the illuminance at the eye on a plane normal to the line of sight to that
  lamp (the worst-case orientation of the pupil), d the lamp-eye distance.
* A driver whose vehicle heads away from the ego camera (a preceding or an overtaken car: the ego
  lamps lie behind the plane through the eye normal to the vehicle's heading) sees them only in
  a mirror (``view: "mirror"``): I is taken toward the mirror (a car's interior mirror, a truck's
  or bus's left door mirror), d to the mirror, and E = I / (d + m)^2 with m the mirror-eye
  distance - a plane mirror's image of the lamp lies d behind it; reflectance 1, an upper bound.
* the angle between the lamp's optical axis and the eye.

Totals are the sums over the lamps. Flags (ledsim's reading of UN R112 class B, see docs/glare.md):

* ``B50L``: the eye of another vehicle's driver, looking toward the ego lamps, receives more than
  350 cd from one lamp. R112's B50L point (3.43L, 0.57U) is an oncoming driver 50 m ahead; ledsim
  applies its limit to every driver with a direct view, wherever they are, and not to a mirror
  view (R112 states no limit for it).
* ``zone_III``: an eye whose direction from the lamp, in the ego vehicle's axes (H-H level with
  the vehicle), lies inside R112's zone III (the glare region above the cut-off) receives more
  than 625 cd from one lamp.

R112 states these limits for a passing beam; a driving (high) beam has no glare limit there (it
is to be switched off when meeting), so its flags say how far it is from passing-beam behaviour.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .headlight.antiglare import lamp_hv
from .headlight.emission import field_angle_deg
from .photometry.regulation import B50L_CD, ZONE_III, inside_polygon

RULES = {
    "B50L": f"driver eye, direct view, one lamp: I <= {B50L_CD:g} cd (UN R112 class B, point B50L, applied to "
            "any driver looking toward the ego)",
    "zone_III": f"eye inside zone III in the ego's vehicle axes, one lamp: I <= {ZONE_III.limit:g} cd (UN R112 class B)",
}


@dataclass(frozen=True)
class DriverEye:
    """Where a driver's eye sits in a vehicle box (metres; the box's own frame, x forward, y left),
    and the mirror they see what is behind them in (offsets from the eye)."""
    behind_front_m: float   # from the front face of the box
    lateral_m: float        # left of the centreline (driver side in right-hand traffic) ...
    from_side: bool         # ... or, if True, inward from the left side
    height_m: float         # above the bottom of the box (the road)
    mirror: tuple[float, float, float]   # mirror - eye: ahead, left, up


# Eye heights: passenger car 1.08 m (3.5 ft, AASHTO "Green Book" design driver eye height);
# truck / bus 2.33 m (AASHTO's truck driver value). Driver and mirror positions: ledsim's
# typical values (a passenger car's driver sits near mid-length, ~0.35 m left of the centreline,
# the interior mirror on the centreline ahead of and above the eye; a cab-over truck / bus driver
# ~1 m behind the front, ~0.6 m in from the left side, the left door mirror just outside the
# cab, ahead of the eye: such a vehicle has no rear window). See docs/glare.md.
DRIVER_EYES = {
    "car": DriverEye(2.3, 0.35, False, 1.08, (0.5, -0.35, 0.15)),
    "truck": DriverEye(1.0, 0.6, True, 2.33, (0.7, 0.85, 0.0)),
    "bus": DriverEye(1.0, 0.6, True, 2.33, (0.7, 0.85, 0.0)),
}
LANE_WIDTH_M = 3.5    # an axis-aligned box more than half a lane left of the camera is oncoming
# Pedestrians and riders: eye height = 0.936 x stature (Drillis & Contini 1966 body-segment
# proportions), at the centre of the body's box; a rider's box top is taken as the head top.
BODY_EYE_FRACTION = 0.936
BODY_CLASSES = ("person", "rider")
GLARE_CLASSES = tuple(DRIVER_EYES) + BODY_CLASSES
HEAD_CLEARANCE_M = 0.1   # an eye stays at least this far below the box top (a low car / a small truck)


@dataclass(frozen=True)
class RoadUser:
    key: str                     # instance key, e.g. "car.3"
    cls: str
    center: tuple[float, float, float]   # world, metres (box centre)
    size: tuple[float, float, float]     # length (along the heading), width, height
    yaw: float                   # heading, radians from world +x (counter-clockwise seen from above)
    yaw_known: bool = True       # False: an axis-aligned box, heading assumed (docs/glare.md)

    def corners(self) -> np.ndarray:
        from .scenes.annotations import box_corners

        return box_corners({"center": self.center, "size": self.size, "yaw": self.yaw})

    def to_world(self, local) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        x, y, z = np.asarray(local, float)
        return np.asarray(self.center, float) + [c * x - s * y, s * x + c * y, z]


def from_aabb(key: str, cls: str, lo, hi, camera, forward) -> RoadUser:
    """A road user from a world axis-aligned box, its heading inferred (right-hand traffic): the
    longer horizontal side is the travel axis. On an axis within 45 deg of the camera's ``forward``
    (world), a box more than half a lane (:data:`LANE_WIDTH_M`) left of the ``camera`` point is
    oncoming and faces the camera; one in the ego lane or right of it drives the ego's way. On a
    crossing axis it faces the camera's side."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c, ext = (lo + hi) / 2, hi - lo
    axis = np.array([1.0, 0.0]) if ext[0] >= ext[1] else np.array([0.0, 1.0])
    fwd = np.asarray(forward, float)[:2] / max(np.linalg.norm(np.asarray(forward, float)[:2]), 1e-12)
    to_camera = np.asarray(camera, float)[:2] - c[:2]
    if abs(axis @ fwd) >= np.cos(np.pi / 4):
        left_of_camera = float(fwd[1] * to_camera[0] - fwd[0] * to_camera[1])   # of the box
        heading = -fwd if left_of_camera > LANE_WIDTH_M / 2 else fwd
        direction = axis * np.sign(axis @ heading)
    else:
        direction = axis * (1.0 if axis @ to_camera >= 0 else -1.0)
    size = (ext[0], ext[1], ext[2]) if axis[0] else (ext[1], ext[0], ext[2])
    yaw = float(np.arctan2(direction[1] + 0.0, direction[0]))   # + 0.0: -0.0 -> 0.0, an oncoming box has yaw pi
    return RoadUser(key, cls, tuple(float(x) for x in c), tuple(float(x) for x in size), yaw, False)


def eye_point(user: RoadUser) -> np.ndarray | None:
    """World position of the road user's eye (None for classes that have no eye of their own)."""
    l, w, h = user.size
    if user.cls in DRIVER_EYES:
        e = DRIVER_EYES[user.cls]
        x = l / 2 - min(e.behind_front_m, l)
        y = (w / 2 - min(e.lateral_m, w / 2)) if e.from_side else min(e.lateral_m, w / 2)
        z = min(e.height_m, h - HEAD_CLEARANCE_M)
        return user.to_world((x, y, z - h / 2))
    if user.cls in BODY_CLASSES:
        return user.to_world((0.0, 0.0, BODY_EYE_FRACTION * h - h / 2))
    return None


@dataclass(frozen=True)
class GlareTarget:
    """Where a road user receives the ego light: the eye, or the mirror a driver sees it in."""
    eye: np.ndarray                      # world, metres
    mirror: np.ndarray | None = None     # a driver who sees the ego lamps only in this mirror

    @property
    def point(self) -> np.ndarray:
        return self.eye if self.mirror is None else self.mirror

    @property
    def view(self) -> str:
        return "direct" if self.mirror is None else "mirror"

    @property
    def mirror_to_eye_m(self) -> float:
        return 0.0 if self.mirror is None else float(np.linalg.norm(self.mirror - self.eye))


def glare_target(user: RoadUser, ego_position) -> GlareTarget | None:
    """The user's :class:`GlareTarget` for lamps at ``ego_position`` (world; the lamps of a rig
    sit within a metre of it). A driver with the ego behind the plane through the eye normal to
    the vehicle's heading sees it in the mirror; everyone else looks at it."""
    eye = eye_point(user)
    if eye is None:
        return None
    heading = np.array([np.cos(user.yaw), np.sin(user.yaw), 0.0])
    if user.cls not in DRIVER_EYES or heading @ (np.asarray(ego_position, float) - eye) >= 0:
        return GlareTarget(eye)
    offset = user.to_world(DRIVER_EYES[user.cls].mirror) - np.asarray(user.center, float)   # rotated
    return GlareTarget(eye, eye + offset)


def _r(x, nd=4):
    return float(round(float(x), nd))


def lamp_geometry(lamp_to_world: dict, vehicle_to_world: dict, eyes) -> dict:
    """Per lamp, arrays over the eyes: (H, V, distance) in the lamp's axes, (H, V) in the vehicle's
    axes, the angle from the lamp's axis and whether the eye lies in zone III - everything that
    does not depend on what the lamp emits, so a frame computes it once for all its illuminations.

    ``vehicle_to_world``: per lamp, the lamp's frame without its own aim (the camera's rotation at
    the lamp's position), where R112's zones are drawn."""
    out = {}
    for name, m in lamp_to_world.items():
        h, v, d = lamp_hv(m, eyes)
        vh, vv, _ = lamp_hv(vehicle_to_world[name], eyes)
        out[name] = {"h": h, "v": v, "d": d, "vh": vh, "vv": vv, "axis": field_angle_deg(h, v),
                     "zone_III": np.asarray(inside_polygon(ZONE_III.polygon, vh, vv), bool)}
    return out


def lamp_figures(geometry: dict, visible, intensity, targets: list[GlareTarget], drivers) -> dict:
    """One lamp's figures at every target, as arrays: I (0 where the shadow ray is blocked), E and
    the rules it breaks. ``drivers``: (N,) bool, the target is a vehicle driver's eye or mirror."""
    seen = np.asarray(visible, bool)
    cd = np.where(seen, np.asarray(intensity, float).reshape(seen.shape), 0.0)
    mirror_m = np.array([t.mirror_to_eye_m for t in targets], float)
    direct = np.array([t.view == "direct" for t in targets], bool)
    return {"visible": seen, "cd": cd, "lux": cd / (geometry["d"] + mirror_m) ** 2,
            "B50L": np.asarray(drivers, bool) & direct & (cd > B50L_CD),
            "zone_III": geometry["zone_III"] & (cd > ZONE_III.limit)}


def _lamp_entry(g: dict, f: dict, i: int) -> dict:
    return {"visible": bool(f["visible"][i]), "distance_m": _r(g["d"][i], 3), "h_deg": _r(g["h"][i]),
            "v_deg": _r(g["v"][i]), "axis_angle_deg": _r(g["axis"][i]),
            "vehicle_h_deg": _r(g["vh"][i]), "vehicle_v_deg": _r(g["vv"][i]),
            "intensity_cd": _r(f["cd"][i], 3), "illuminance_lx": _r(f["lux"][i], 6),
            "exceeds": [rule for rule in RULES if f[rule][i]]}


def glare_report(users: list[RoadUser], targets: list[GlareTarget], geometry: dict, visible: dict,
                 intensity: dict, illumination: str) -> dict:
    """The glare report (glare.json) of one frame under one illumination.

    ``geometry``: :func:`lamp_geometry` of every lamp at the targets' points; ``visible``: lamp ->
    (N,) bool from the shadow rays; ``intensity``: lamp -> (N,) cd toward each target, for the
    lamps that are on (whether or not the target is in the lamp's shadow)."""
    drivers = np.array([u.cls in DRIVER_EYES for u in users], bool)
    figures = {name: lamp_figures(geometry[name], visible[name], cd, targets, drivers) for name, cd in intensity.items()}
    total_i = sum((f["cd"] for f in figures.values()), np.zeros(len(users)))
    total_e = sum((f["lux"] for f in figures.values()), np.zeros(len(users)))
    eyes = []
    for i, (user, target) in enumerate(zip(users, targets)):
        lamps = {name: _lamp_entry(geometry[name], f, i) for name, f in figures.items()}
        mirror = {} if target.mirror is None else {"mirror_world": [_r(x) for x in target.mirror],
                                                   "mirror_to_eye_m": _r(target.mirror_to_eye_m)}
        eyes.append({"instance": user.key, "class": user.cls, "eye_world": [_r(x) for x in target.eye],
                     "heading_known": user.yaw_known, "view": target.view, **mirror, "lamps": lamps,
                     "intensity_cd": _r(total_i[i], 3), "illuminance_lx": _r(total_e[i], 6),
                     "exceeds": sorted({rule for lamp in lamps.values() for rule in lamp["exceeds"]})})
    return {"illumination": illumination, "lamps_on": sorted(intensity), "rules": RULES,
            "illuminance": "E = I / d^2 per lamp, on a plane normal to the line of sight (mirror view: "
                           "E = I / (d + mirror_to_eye_m)^2, I and d toward the mirror); totals are sums",
            "eyes": eyes, "summary": summarise_eyes(eyes)}


def summarise_eyes(eyes: list[dict]) -> dict:
    """Counts and extremes over eye entries (one frame's, or many frames')."""
    lit = [r for r in eyes if r["intensity_cd"] > 0]
    return {"eyes": len(eyes), "lit_eyes": len(lit),
            "exceeding": {rule: sum(rule in r["exceeds"] for r in eyes) for rule in RULES},
            "max_intensity_cd": max((r["intensity_cd"] for r in eyes), default=0.0),
            "max_illuminance_lx": max((r["illuminance_lx"] for r in eyes), default=0.0)}
