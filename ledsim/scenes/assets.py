"""Procedural assets (several variants each), built in the local frame x fwd, y left, z up,
origin on the ground under the object. Every part is convex (see geometry.py).

An :class:`Asset` is one labelled object: its parts become shapes ``<class>.<n>.<part>``.
Lamps are projector poses in the local frame (``kind`` names a texture in lights.py).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import geometry as g
from .materials import BUS_COLOURS, CAR_COLOURS, CARGO_COLOURS, CLOTHING_COLOURS, HELMET_COLOUR, jitter, matte, paint

# Lens luminances are nominal, not physical (real lamps: 1e5-1e7 cd/m^2): bright enough to saturate
# any night exposure (white point ~2 cd/m^2) so lamps read as glare, dim enough that these small
# area emitters add few fireflies. The light a lamp casts comes from its projector (candela).
HEADLAMP_LENS_RADIANCE = (400.0, 400.0, 370.0)
TAIL_LENS_RADIANCE = (300.0, 5.0, 3.0)
STREET_LAMP_RADIANCE = (200.0, 180.0, 135.0)
SIGNAL_RADIANCE = {"red": (300.0, 10.0, 2.0), "amber": (250.0, 110.0, 5.0), "green": (10.0, 220.0, 100.0)}


@dataclass
class Part:
    name: str
    mesh: object            # trimesh.Trimesh (local frame until placed)
    material: str
    emission: tuple | None = None   # area-emitter radiance (cd/m^2, linear RGB) when lit


@dataclass
class LampSpec:
    kind: str               # "low_beam", "tail", "street"
    matrix: np.ndarray      # projector to_world (Mitsuba local axes x left, y up, z fwd), local frame
    scale: float = 1.0


@dataclass
class Asset:
    cls: str
    subtype: str
    parts: list[Part]
    lamps: list[LampSpec] = field(default_factory=list)
    meta: dict = field(default_factory=dict)

    def bounds(self):
        v = np.vstack([p.mesh.vertices for p in self.parts])
        return v.min(0), v.max(0)


def projector_matrix(position, forward, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    f = np.asarray(forward, float)
    f /= np.linalg.norm(f)
    u = np.asarray(up, float)
    left = np.cross(u, f)
    left /= np.linalg.norm(left)
    u = np.cross(f, left)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = left, u, f, position
    return m


# ----------------------------------------------------------------------------- vehicles

def _lenses(x, ys, z, w, h, forward):
    n = (1.0, 0.0, 0.0) if forward else (-1.0, 0.0, 0.0)
    centers = [(x, y, z) for y in ys]
    return g.quads(centers, n, (0.0, 1.0, 0.0), w, h, offset=0.01)


def _vehicle_lights(parts, lamps, l, w, z_head, z_tail, lit_front, lit_rear, lens_w=0.24, lens_h=0.10,
                    x_front=None, x_rear=None):
    xf = l / 2 if x_front is None else x_front
    xr = -l / 2 if x_rear is None else x_rear
    ys = (w / 2 - 0.28, -(w / 2 - 0.28))
    parts.append(Part("headlamps", _lenses(xf, ys, z_head, lens_w, lens_h, True), "lamp_lens",
                      HEADLAMP_LENS_RADIANCE if lit_front else None))
    parts.append(Part("taillights", _lenses(xr, ys, z_tail, lens_w, lens_h * 0.9, False), "tail_lens",
                      TAIL_LENS_RADIANCE if lit_rear else None))
    if lit_front:
        for y in ys:
            lamps.append(LampSpec("low_beam", projector_matrix((xf + 0.03, y, z_head), (1, 0, 0))))
    if lit_rear:
        lamps.append(LampSpec("tail", projector_matrix((xr - 0.03, 0.0, z_tail), (-1, 0, 0))))


def _wheels(parts, xs, w, r, width=0.22):
    ws = [g.wheel(r, width, (x, y, r)) for x in xs for y in (w / 2 - width / 2 - 0.02, -(w / 2 - width / 2 - 0.02))]
    parts.append(Part("wheels", g.concat(ws), "tyre"))


def car(rng, subtype: str | None = None, *, lit_front=False, lit_rear=False, colour=None) -> Asset:
    """Passenger car: sedan, suv or van (class ``car``)."""
    subtype = subtype or str(rng.choice(["sedan", "sedan", "hatchback", "suv", "van"]))
    colour = colour or jitter(CAR_COLOURS[int(rng.integers(len(CAR_COLOURS)))], rng)
    body_mat = paint(colour)
    if subtype in ("sedan", "hatchback"):
        l = rng.uniform(4.3, 4.9) if subtype == "sedan" else rng.uniform(3.8, 4.3)
        w, h, r = rng.uniform(1.74, 1.88), rng.uniform(1.40, 1.52), rng.uniform(0.30, 0.33)
        belt, front_cab, rear_cab = 0.85, 0.05 * l, -0.30 * l if subtype == "sedan" else -0.46 * l
        hood_drop = 0.08
    elif subtype == "suv":
        l, w, h, r = rng.uniform(4.4, 4.95), rng.uniform(1.85, 2.0), rng.uniform(1.65, 1.85), rng.uniform(0.35, 0.39)
        belt, front_cab, rear_cab, hood_drop = 1.05, 0.10 * l, -0.47 * l, 0.05
    else:  # van
        l, w, h, r = rng.uniform(4.8, 5.6), rng.uniform(1.9, 2.05), rng.uniform(1.95, 2.45), rng.uniform(0.33, 0.36)
        belt, front_cab, rear_cab, hood_drop = 1.05, 0.30 * l, -0.49 * l, 0.15
    zb = 0.28
    lower = g.hull([(x, y, z) for x in (-l / 2, l / 2) for y in (-w / 2, w / 2) for z in (zb, belt)]
                   + [(l / 2 + 0.0, y, belt - hood_drop) for y in (-w / 2, w / 2)])
    top_w = w - 0.16
    cab_front_top = front_cab - (0.35 if subtype != "van" else 0.25) * (h - belt)
    cabin = g.hull([(x, y, belt) for x in (rear_cab + 0.02, min(front_cab + 0.55, l / 2 - 0.1)) for y in (-w / 2 + 0.05, w / 2 - 0.05)]
                   + [(x, y, h - 0.04) for x in (rear_cab + 0.18, cab_front_top) for y in (-top_w / 2, top_w / 2)])
    roof = g.box(((cab_front_top - rear_cab - 0.2), top_w - 0.04, 0.04), ((cab_front_top + rear_cab + 0.18) / 2, 0, h - 0.02))
    parts = [Part("body", lower, body_mat), Part("windows", cabin, "car_glass"), Part("roof", roof, body_mat)]
    _wheels(parts, (l / 2 - 0.85, -l / 2 + 0.8), w, r)
    lamps: list[LampSpec] = []
    _vehicle_lights(parts, lamps, l, w, 0.68 if subtype != "van" else 0.8, 0.8 if subtype != "van" else 0.95,
                    lit_front, lit_rear, x_front=l / 2 - 0.02 * hood_drop, x_rear=-l / 2)
    return Asset("car", subtype, parts, lamps, {"colour": [round(c, 4) for c in colour]})


def truck(rng, *, lit_front=False, lit_rear=False) -> Asset:
    l, w, h = rng.uniform(7.0, 10.0), rng.uniform(2.40, 2.55), rng.uniform(3.2, 3.8)
    cab_l, r = 2.2, 0.50
    cab_colour = jitter(CAR_COLOURS[int(rng.integers(len(CAR_COLOURS)))], rng)
    cargo_colour = CARGO_COLOURS[int(rng.integers(4))]
    x_cab = l / 2 - cab_l / 2
    cab = g.box((cab_l, w, 2.9), (x_cab, 0, 0.5 + 1.45))
    wind = g.box((0.05, w - 0.3, 0.9), (l / 2 + 0.01, 0, 2.6))
    cargo = g.box((l - cab_l - 0.25, w, h - 1.1), (-cab_l / 2 - 0.125, 0, 1.1 + (h - 1.1) / 2))
    chassis = g.box((l - 0.3, w - 0.5, 0.4), (0, 0, 0.7))
    parts = [Part("cab", cab, paint(cab_colour)), Part("windows", wind, "car_glass"),
             Part("cargo", cargo, matte(cargo_colour, "cargo")), Part("chassis", chassis, "tyre")]
    _wheels(parts, (l / 2 - 1.2, -l / 2 + 1.6, -l / 2 + 2.9), w, r, 0.3)
    lamps: list[LampSpec] = []
    _vehicle_lights(parts, lamps, l, w, 0.9, 1.0, lit_front, lit_rear, lens_w=0.3, lens_h=0.14)
    return Asset("truck", "box_truck", parts, lamps)


def bus(rng, *, lit_front=False, lit_rear=False) -> Asset:
    l, w, h, r = rng.uniform(10.5, 12.5), 2.55, rng.uniform(3.0, 3.3), 0.5
    colour = BUS_COLOURS[int(rng.integers(4))]
    body = g.box((l, w, h - 0.3), (0, 0, 0.3 + (h - 0.3) / 2))
    band = g.box((l - 1.0, w + 0.02, 1.1), (0.3, 0, 1.95))
    front = g.box((0.02, w - 0.2, 1.4), (l / 2 + 0.005, 0, 1.8))
    parts = [Part("body", body, paint(colour)), Part("windows", g.concat([band, front]), "car_glass")]
    _wheels(parts, (l / 2 - 2.5, -l / 2 + 3.0), w, r, 0.3)
    lamps: list[LampSpec] = []
    _vehicle_lights(parts, lamps, l, w, 0.75, 0.9, lit_front, lit_rear, lens_w=0.3, lens_h=0.14)
    return Asset("bus", "city_bus", parts, lamps)


# ----------------------------------------------------------------------------- people

def person(rng, *, height=None, pose=None, clothing=None) -> Asset:
    """Pedestrian: adults 1.55-1.95 m, children 1.05-1.40 m; poses standing / walking / arms_up."""
    if height is None:
        height = rng.uniform(1.05, 1.40) if rng.random() < 0.15 else rng.uniform(1.55, 1.95)
    pose = pose or str(rng.choice(["standing", "walking", "walking", "phone"]))
    s = height / 1.75
    top_c = clothing or CLOTHING_COLOURS[int(rng.integers(len(CLOTHING_COLOURS)))]
    leg_c = CLOTHING_COLOURS[int(rng.integers(len(CLOTHING_COLOURS)))]
    hip_z, shoulder_z = 0.93 * s, 1.45 * s
    head_r = 0.115 * s
    stride = {"standing": 0.0, "walking": rng.uniform(0.35, 0.55), "phone": 0.0}[pose]
    half_w = 0.19 * s
    parts = []
    legs = []
    for side, sign in ((1, 1), (-1, -1)):
        hip = np.array([0, side * 0.09 * s, hip_z])
        foot = hip + [sign * stride * hip_z * 0.5, 0, -hip_z + 0.05]
        legs.append(g.cylinder(0.07 * s, hip, foot, 8))
        legs.append(g.box((0.24 * s, 0.09 * s, 0.07 * s), (foot[0] + 0.05 * s, foot[1], 0.035 * s)))
    parts.append(Part("legs", g.concat(legs), matte(leg_c, "cloth")))
    torso = g.hull([(x, y, z) for x in (-0.10 * s, 0.10 * s) for y in (-half_w, half_w) for z in (shoulder_z,)]
                   + [(x, y, hip_z - 0.05 * s) for x in (-0.11 * s, 0.11 * s) for y in (-0.16 * s, 0.16 * s)])
    parts.append(Part("torso", torso, matte(top_c, "cloth")))
    arms = []
    for side, sign in ((1, -1), (-1, 1)):
        sh = np.array([0, side * (half_w + 0.05 * s), shoulder_z - 0.04 * s])
        if pose == "phone" and side == 1:
            hand = sh + [0.25 * s, -0.12 * s, 0.05 * s]
        else:
            hand = sh + [sign * stride * 0.6 * 0.6 * s, side * 0.03, -0.62 * s]
        arms.append(g.cylinder(0.045 * s, sh, hand, 8))
    parts.append(Part("arms", g.concat(arms), matte(top_c, "cloth")))
    neck_top = shoulder_z + 0.06 * s
    parts.append(Part("head", g.sphere(head_r, (0.01, 0, neck_top + head_r)), "skin"))
    return Asset("person", f"{pose}_{'child' if height < 1.45 else 'adult'}", parts, meta={"height": round(float(height), 3)})


def rider(rng, seat_z, hands_x, foot_x=0.15, clothing=None, *, height=None) -> Asset:
    """A seated person (class ``rider``) for a bicycle or motorbike."""
    s = (height or rng.uniform(1.6, 1.9)) / 1.75
    c = clothing or CLOTHING_COLOURS[int(rng.integers(len(CLOTHING_COLOURS)))]
    hip = np.array([-0.05, 0, seat_z + 0.05])
    shoulder = hip + [0.25 * s, 0, 0.50 * s]
    parts = []
    legs = []
    for y in (0.13, -0.13):
        knee = np.array([hip[0] + 0.35 * s, y, hip[2] - 0.05])
        foot = np.array([foot_x, y, max(seat_z - 0.75 * s, 0.1)])
        legs += [g.cylinder(0.07 * s, hip + [0, y, 0], knee, 8), g.cylinder(0.06 * s, knee, foot, 8)]
    parts.append(Part("legs", g.concat(legs), matte(CLOTHING_COLOURS[0], "cloth")))
    torso = g.hull([hip + [dx, dy, 0] for dx in (-0.1, 0.1) for dy in (-0.16, 0.16)]
                   + [shoulder + [dx, dy, 0] for dx in (-0.08, 0.08) for dy in (-0.19 * s, 0.19 * s)])
    parts.append(Part("torso", torso, matte(c, "cloth")))
    arms = [g.cylinder(0.045 * s, shoulder + [0, y, -0.03], np.array([hands_x, y * 1.2, seat_z + 0.35]), 8) for y in (0.2 * s, -0.2 * s)]
    parts.append(Part("arms", g.concat(arms), matte(c, "cloth")))
    parts.append(Part("head", g.sphere(0.13 * s, shoulder + [0.05, 0, 0.2 * s]), matte(HELMET_COLOUR, "helmet")))
    return Asset("rider", "seated", parts)


def bicycle(rng, *, lit=False) -> list[Asset]:
    r = rng.uniform(0.33, 0.35)
    wb = 1.05
    frame_c = CAR_COLOURS[int(rng.integers(len(CAR_COLOURS)))]
    wheels = g.concat([g.wheel(r, 0.04, (x, 0, r), 16) for x in (wb / 2, -wb / 2)])
    seat = np.array([-0.2, 0, 0.95])
    head = np.array([wb / 2 - 0.12, 0, 1.0])
    bb = np.array([0.0, 0, 0.32])
    tubes = [g.cylinder(0.02, a, b, 6) for a, b in ((seat, bb), (bb, head), (seat, head), (bb, (-wb / 2, 0, r)),
                                                     (seat, (-wb / 2, 0, r)), (head, (wb / 2, 0, r)))]
    parts = [Part("wheels", wheels, "tyre"), Part("frame", g.concat(tubes), paint(frame_c))]
    lamps = []
    if lit:
        parts.append(Part("lamp", g.quads([head + [0.06, 0, -0.1]], (1, 0, 0), (0, 1, 0), 0.06, 0.05), "lamp_lens",
                          (800.0, 800.0, 750.0)))
    bike = Asset("bicycle", "city_bike", parts, lamps)
    person_ = rider(rng, seat[2], head[0], 0.1)
    return [bike, person_]


def motorbike(rng, *, lit_front=False, lit_rear=False) -> list[Asset]:
    r = rng.uniform(0.30, 0.33)
    wb = rng.uniform(1.35, 1.5)
    colour = jitter(CAR_COLOURS[int(rng.integers(len(CAR_COLOURS)))], rng)
    wheels = g.concat([g.wheel(r, 0.13, (x, 0, r), 16) for x in (wb / 2, -wb / 2)])
    body = g.concat([g.hull([(-0.35, -0.15, 0.35), (0.45, -0.15, 0.35), (-0.35, 0.15, 0.35), (0.45, 0.15, 0.35),
                             (-0.2, -0.17, 0.85), (0.45, -0.17, 0.95), (-0.2, 0.17, 0.85), (0.45, 0.17, 0.95)]),
                     g.box((0.6, 0.22, 0.1), (-0.45, 0, 0.85)),
                     g.cylinder(0.03, (wb / 2, 0, r), (wb / 2 - 0.2, 0, 1.05), 6)])
    parts = [Part("wheels", wheels, "tyre"), Part("body", body, paint(colour))]
    head = (wb / 2 - 0.12, 0.0, 0.95)
    parts.append(Part("headlamps", g.quads([head], (1, 0, 0), (0, 1, 0), 0.16, 0.12, offset=0.05), "lamp_lens",
                      HEADLAMP_LENS_RADIANCE if lit_front else None))
    parts.append(Part("taillights", g.quads([(-0.76, 0, 0.85)], (-1, 0, 0), (0, 1, 0), 0.12, 0.06), "tail_lens",
                      TAIL_LENS_RADIANCE if lit_rear else None))
    lamps = []
    if lit_front:
        lamps.append(LampSpec("low_beam", projector_matrix((head[0] + 0.1, 0, head[2]), (1, 0, 0)), 0.8))
    if lit_rear:
        lamps.append(LampSpec("tail", projector_matrix((-0.8, 0, 0.85), (-1, 0, 0))))
    bike = Asset("motorcycle", "motorbike", parts, lamps)
    return [bike, rider(rng, 0.9, wb / 2 - 0.25, 0.25)]


# ----------------------------------------------------------------------------- street furniture

SIGN_SHAPES = ("circle", "triangle", "square", "rectangle", "octagon", "diamond")


def sign_plate(rng, shape=None):
    shape = shape or str(rng.choice(SIGN_SHAPES))
    size = rng.uniform(0.55, 0.95)
    colours = {"circle": ["sign_red", "sign_blue", "sign_white"], "triangle": ["sign_red", "sign_yellow"],
               "square": ["sign_blue", "sign_white", "sign_green"], "rectangle": ["sign_blue", "sign_green", "sign_white"],
               "octagon": ["sign_red"], "diamond": ["sign_yellow"]}[shape]
    mat = str(rng.choice(colours))
    t = 0.03
    if shape in ("circle", "octagon"):
        n = 24 if shape == "circle" else 8
        a = np.linspace(0, 2 * np.pi, n, endpoint=False) + (np.pi / 8 if shape == "octagon" else 0)
        yz = np.c_[np.cos(a), np.sin(a)] * size / 2
    elif shape == "triangle":
        a = np.radians([90, 210, 330]) + (np.pi if rng.random() < 0.2 else 0)  # yield signs point down
        yz = np.c_[np.cos(a), np.sin(a)] * size * 0.6
    elif shape == "diamond":
        a = np.radians([0, 90, 180, 270])
        yz = np.c_[np.cos(a), np.sin(a)] * size / 2 * 1.2
    elif shape == "square":
        yz = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * size / 2
    else:
        yz = np.array([[-1.4, -0.5], [1.4, -0.5], [1.4, 0.5], [-1.4, 0.5]]) * size / 2
    front = g.hull(np.vstack([np.c_[np.full(len(yz), 0.0), yz], np.c_[np.full(len(yz), t * 0.5), yz]]))
    back = g.hull(np.vstack([np.c_[np.full(len(yz), -t), yz * 0.98], np.c_[np.full(len(yz), 0.0), yz * 0.98]]))
    return shape, mat, front, back, float(np.ptp(yz[:, 1]))


def traffic_sign(rng) -> list[Asset]:
    """Sign plate (``traffic_sign``) facing +x on its own pole (``pole``)."""
    shape, mat, front, back, plate_h = sign_plate(rng)
    bottom = rng.uniform(1.9, 2.6)
    z = bottom + plate_h / 2
    pole_h = z + plate_h / 2 + 0.05
    pole = Asset("pole", "sign_pole", [Part("pole", g.cylinder(0.035, (-0.06, 0, 0), (-0.06, 0, pole_h), 8), "galvanised")])
    m = np.eye(4)
    m[2, 3] = z
    plate = Asset("traffic_sign", shape, [Part("face", g.transformed(front, m), mat),
                                           Part("back", g.transformed(back, m), "sign_back")])
    return [plate, pole]


def street_light(rng, height=None, arm=None, *, on=True, double=False) -> Asset:
    """Pole + arm(s) + luminaire (class ``street_light``); the arm reaches toward local +x."""
    height = height or rng.uniform(7.5, 10.0)
    arm = arm if arm is not None else rng.uniform(1.2, 2.2)
    parts = [Part("pole", g.cylinder(0.09, (0, 0, 0), (0, 0, height), 10), "metal_pole")]
    arms, heads, lenses, lamps = [], [], [], []
    for sign in ((1, -1) if double else (1,)):
        arms.append(g.cylinder(0.045, (0, 0, height - 0.05), (sign * arm, 0, height + 0.25), 6))
        hx = sign * (arm + 0.25)
        heads.append(g.box((0.65, 0.28, 0.12), (hx, 0, height + 0.25)))
        lenses.append(g.quads([(hx, 0, height + 0.19)], (0, 0, -1), (1, 0, 0), 0.5, 0.2, offset=0.005))
        if on:
            lamps.append(LampSpec("street", projector_matrix((hx, 0, height + 0.17), (0, 0, -1), (sign, 0, 0))))
    parts += [Part("arm", g.concat(arms), "metal_pole"), Part("head", g.concat(heads), "housing_dark"),
              Part("lamp", g.concat(lenses), "luminaire", STREET_LAMP_RADIANCE if on else None)]
    return Asset("street_light", "double" if double else "single", parts, lamps, {"on": bool(on)})


def traffic_light(rng, state=None, pole_h=None) -> list[Asset]:
    """Signal head facing +x (``traffic_light``) on a pole (``pole``)."""
    state = state or str(rng.choice(["red", "red", "green", "green", "amber"]))
    pole_h = pole_h or rng.uniform(3.2, 4.2)
    pole = Asset("pole", "signal_pole", [Part("pole", g.cylinder(0.07, (-0.12, 0, 0), (-0.12, 0, pole_h), 10), "metal_pole")])
    zc = pole_h - 0.5
    parts = [Part("housing", g.box((0.22, 0.32, 0.95), (0, 0, zc)), "housing_dark")]
    for k, colour in enumerate(("red", "amber", "green")):
        disc = g.quads([(0.11, 0, zc + 0.3 - 0.3 * k)], (1, 0, 0), (0, 1, 0), 0.2, 0.2, offset=0.006)
        lit = colour == state
        parts.append(Part(f"lamp_{colour}", disc, {"red": "tail_lens", "amber": "amber_lens", "green": "sign_green"}[colour]
                          if lit else "signal_off", SIGNAL_RADIANCE[colour] if lit else None))
    return [Asset("traffic_light", state, parts, meta={"state": state}), pole]


def tree(rng, scale=1.0):
    """Trunk + one to three crown blobs (class ``vegetation``); returns (trunk_mesh, crown_mesh)."""
    h = rng.uniform(4.0, 9.0) * scale
    trunk_r = rng.uniform(0.12, 0.25) * scale
    crowns = []
    for _ in range(int(rng.integers(1, 4))):
        r = rng.uniform(0.3, 0.45) * h
        zc = max(h * 0.55 + r * rng.uniform(0.4, 0.9), r + 2.4)   # crowns clear heads (>= 2.4 m)
        crowns.append(g.sphere(r, (rng.uniform(-0.4, 0.4) * r, rng.uniform(-0.4, 0.4) * r, zc), 1))
    top = max(c.vertices[:, 2].min() for c in crowns) + 0.3
    trunk = g.cylinder(trunk_r, (0, 0, 0), (0, 0, max(h * 0.55, top)), 8)
    return trunk, g.concat(crowns), h
