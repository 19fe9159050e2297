"""The renderer's view of other road users: their boxes in the loaded scene, shadow rays from the
ego lamps to their eyes, the per-frame anti-glare masked HD emission, and the glare report.
What a frame's illuminations share (targets, geometry, every lamp x eye shadow ray in one batch,
the HD lens taps toward the eyes) is computed once per frame (:func:`frame_eyes`).

Road users come from the scene description's ``objects`` (procedural frames: exact yawed 3D
boxes; an XML scene: its sidecar's), else from the world bounding boxes of each labelled object's shapes
(fixed XML scenes; heading inferred from the lane, see :func:`ledsim.road_glare.from_aabb`). The photometry is in
:mod:`ledsim.road_glare` and :mod:`ledsim.headlight.antiglare`; this module only touches Mitsuba.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..road_glare import GLARE_CLASSES, RoadUser, from_aabb, glare_report, glare_target, lamp_geometry
from ..headlight import HeadlightEmission, pattern_matrix
from ..headlight.antiglare import ROAD_USER_CLASSES, apply_mask, mask_matrix
from ..headlight.emission import LensSampler
from ..rig import HD_MODULE
from ..spectra import lamp_rgb, luminance

MAX_PASSES = 16      # a shadow ray may pass through this many surfaces of the eye's own object
STEP_M = 1e-3        # restart a shadow ray this far beyond a surface of the eye's own object


def scene_road_users(renderer) -> list[RoadUser]:
    """Every road user (:data:`ROAD_USER_CLASSES`) of the renderer's scene, sorted by key."""
    cached = renderer.__dict__.get("_road_users")
    if cached is not None:
        return cached
    loaded = renderer.loaded
    users = []
    objects = loaded.spec.objects
    if objects:
        for key, obj in sorted(objects.items()):
            b = obj.get("box3d")
            if obj.get("class") in ROAD_USER_CLASSES and b:
                users.append(RoadUser(key, obj["class"], tuple(map(float, b["center"])),
                                      tuple(map(float, b["size"])), float(b["yaw"])))
    else:
        boxes: dict[str, tuple[str, np.ndarray, np.ndarray]] = {}
        for key, cls, lo, hi in renderer.shape_boxes.of_classes(ROAD_USER_CLASSES):
            if key in boxes:
                _, plo, phi = boxes[key]
                lo, hi = np.minimum(lo, plo), np.maximum(hi, phi)
            boxes[key] = (cls, lo, hi)
        camera, forward = loaded.camera_to_world[:3, 3], loaded.camera_to_world[:3, 2]   # Mitsuba: +z looks
        users = [from_aabb(k, c, lo, hi, camera, forward) for k, (c, lo, hi) in sorted(boxes.items())]
    renderer.__dict__["_road_users"] = users
    return users


def _tracer(loaded):
    """fn(origins (k, 3), unit directions (k, 3), maxt (k,)) -> (hit (k,) bool, t (k,), hit shape ids):
    one preliminary intersection of the whole batch (one kernel launch) in the llvm / cuda
    variants, a loop in scalar mode. The preliminary one is all a shadow ray needs (distance and
    shape), and it spares tracing the surface-interaction call of every shape of the scene."""
    import drjit as dr   # with Mitsuba: loaded only where a render runs
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    scene = loaded.scene
    if mi.variant().startswith("scalar"):
        def trace_scalar(o, d, maxt):
            hit, t, names = np.zeros(len(o), bool), np.zeros(len(o)), [""] * len(o)
            for k in range(len(o)):
                ray = mi.Ray3f(mi.Point3f(*map(float, o[k])), mi.Vector3f(*map(float, d[k])))
                ray.maxt = float(maxt[k])
                pi = scene.ray_intersect_preliminary(ray)
                if pi.is_valid():
                    hit[k], t[k] = True, float(pi.t)
                    names[k] = (pi.instance if pi.instance is not None else pi.shape).id()
            return hit, t, names
        return trace_scalar
    pointers = np.asarray(dr.reinterpret_array(mi.UInt32, scene.shapes_dr()))
    ids = {int(p): s.id() for p, s in zip(pointers, scene.shapes())}

    def floats(a):
        # copied into drjit's own memory: an array it maps from numpy would put the buffer's
        # alignment into the kernel, which then compiles anew for each call
        return mi.Float(np.asarray(a, np.float32).tolist())

    # Not recursive (the one-ray case pads, then goes on): a function that calls itself through
    # its own closure is a reference cycle, which would keep this frame's Scene alive until the
    # cyclic garbage collector frees it - on whatever thread runs then, e.g. the I/O thread while
    # the next frame renders (docs/architecture.md, The render record)
    def trace_vector(o, d, maxt):
        n = len(o)
        if n == 1:   # a one-ray batch would enter the kernel as literals: a compile per ray
            o, d, maxt = np.repeat(o, 2, axis=0), np.repeat(d, 2, axis=0), np.repeat(maxt, 2)
        ray = mi.Ray3f(mi.Point3f(*(floats(o[:, i]) for i in range(3))), mi.Vector3f(*(floats(d[:, i]) for i in range(3))))
        ray.maxt = floats(maxt)
        pi = scene.ray_intersect_preliminary(ray)
        valid, inst = pi.is_valid(), dr.reinterpret_array(mi.UInt32, pi.instance)
        shape = dr.reinterpret_array(mi.UInt32, pi.shape)
        dr.eval(valid, pi.t, inst, shape)   # one kernel launch for the batch, not one per array read
        hit, t, inst, shape = (np.asarray(x) for x in (valid, pi.t, inst, shape))
        names = [ids.get(int(i or s), "") for i, s in zip(inst[:n], shape[:n])]
        return hit[:n].astype(bool), t[:n].astype(float), names
    return trace_vector


def visible_from(loaded, origins, targets, own: list[str]) -> np.ndarray:
    """(N,) bool: a shadow ray from each origin (``origins``: (N, 3), or one point for all) reaches
    its target point, all rays traced as one batch per pass. Surfaces of the target's own object
    (``own[i]``, an instance key) do not block it: a driver's eye sits inside the car body (no
    glass is modelled) and a pedestrian's inside the body mesh."""
    targets = np.asarray(targets, float).reshape(-1, 3)
    o = np.array(np.broadcast_to(np.asarray(origins, float), targets.shape))
    out, active = np.zeros(len(targets), bool), np.ones(len(targets), bool)
    trace = _tracer(loaded)
    instance_of = lambda sid: getattr(loaded.labels.get(loaded.key_to_id.get(sid, sid)), "instance", None)  # noqa: E731
    for _ in range(MAX_PASSES):
        idx = np.nonzero(active)[0]
        d = targets[idx] - o[idx]
        dist = np.linalg.norm(d, axis=1)
        arrived = dist <= STEP_M
        out[idx[arrived]], active[idx[arrived]] = True, False
        idx, d, dist = idx[~arrived], d[~arrived], dist[~arrived]
        if not len(idx):
            break
        hit, t, names = trace(o[idx], d / dist[:, None], dist * (1 - 1e-6))
        through = np.array([h and instance_of(n) == own[k] for h, n, k in zip(hit, names, idx)], bool)
        out[idx[~hit]] = True
        active[idx[~through]] = False            # reached the eye, or another object is in the way
        step = (t[through] + STEP_M)[:, None] * (d[through] / dist[through][:, None])
        o[idx[through]] += step                  # through the eye's own object
    return out


def hd_emission(renderer, illumination):
    """The HD module's emission under the illumination's pattern, masked for this frame's road
    users when the illumination asks for it (memoised per renderer = per frame)."""
    lamps = renderer.lamps
    if illumination.mask is None:
        return lamps.emission(illumination.pattern)
    cache = renderer.__dict__.setdefault("_masked_emissions", {})
    if illumination.spec not in cache:
        mask = illumination.mask
        boxes = [u.corners() for u in scene_road_users(renderer) if u.cls in mask.classes]
        pixels = mask_matrix(renderer.module, renderer.lamp_to_world[HD_MODULE], boxes, mask.margin_deg)
        control = apply_mask(pattern_matrix(illumination.pattern, renderer.module), pixels)
        cache[illumination.spec] = HeadlightEmission(renderer.module, control, lamps.photometry[HD_MODULE], lamps.hd_rgb)
    return cache[illumination.spec]


def hd_texture(renderer, illumination):
    """The HD projector texture of an illumination with a pattern (masked ones built per frame)."""
    if illumination.mask is None:
        return renderer.lamps.hd_texture(illumination.pattern)
    return renderer.lamps.hd_grid.texture(hd_emission(renderer, illumination))


@dataclass
class FrameEyes:
    """What every illumination of a frame shares at the road users' eyes: the glare targets (eyes
    or mirrors), each lamp's geometry and shadow-ray visibility, the HD module's lens taps toward
    the targets and the beams' intensities. An illumination then only looks its lamps' light up."""
    users: list
    targets: list
    geometry: dict
    visible: dict
    photometry: dict
    beam_luminance: dict                  # lamp -> luminance of its colour (1 by construction)
    _hd_sampler: LensSampler | None = field(default=None, init=False, repr=False)
    _beam_cd: dict = field(default_factory=dict, init=False, repr=False)

    def hd_intensity(self, emission) -> np.ndarray:
        """(N,) cd of the HD module under ``emission`` toward each target."""
        g = self.geometry[HD_MODULE]
        if not len(g["h"]):
            return np.zeros(0)
        if self._hd_sampler is None:   # the lens geometry toward the targets: the same for every pattern
            self._hd_sampler = LensSampler(emission.module, g["h"], g["v"])
        return np.asarray(luminance(emission.intensity(g["h"], g["v"], self._hd_sampler)), float)

    def beam_intensity(self, name: str) -> np.ndarray:
        """(N,) cd of a beam lamp toward each target (the same under every illumination that lights it)."""
        if name not in self._beam_cd:
            g = self.geometry[name]
            self._beam_cd[name] = np.asarray(self.photometry[name].intensity_hv(g["h"], g["v"]), float) \
                * self.beam_luminance[name]
        return self._beam_cd[name]


def eye_geometry(renderer) -> tuple[list, list, dict]:
    """(road users with an eye, their glare targets, :func:`ledsim.road_glare.lamp_geometry` of every
    lamp at the targets) of the renderer's scene."""
    users = [u for u in scene_road_users(renderer) if u.cls in GLARE_CLASSES]
    camera_to_world = renderer.loaded.camera_to_world
    targets = [glare_target(u, camera_to_world[:3, 3]) for u in users]
    level = {}
    for name, m in renderer.lamp_to_world.items():
        v = np.eye(4)
        v[:3, :3], v[:3, 3] = camera_to_world[:3, :3], m[:3, 3]
        level[name] = v
    points = np.array([t.point for t in targets], float).reshape(-1, 3)
    return users, targets, lamp_geometry(renderer.lamp_to_world, level, points)


def frame_eyes(renderer) -> FrameEyes:
    """The renderer's :class:`FrameEyes` (memoised per renderer = per frame): one batch of shadow
    rays for every lamp x target."""
    cached = renderer.__dict__.get("_frame_eyes")
    if cached is not None:
        return cached
    users, targets, geometry = eye_geometry(renderer)
    points = np.array([t.point for t in targets], float).reshape(-1, 3)
    names = list(renderer.lamp_to_world)
    origins = np.repeat([renderer.lamp_to_world[n][:3, 3] for n in names], len(points), axis=0)
    seen = visible_from(renderer.loaded, origins, np.tile(points, (len(names), 1)), [u.key for u in users] * len(names))
    eyes = FrameEyes(users, targets, geometry, dict(zip(names, seen.reshape(len(names), len(points)))), renderer.photometry,
                     {name: float(luminance(np.asarray(lamp_rgb(lamp.spectrum)))) for name, lamp in renderer.rig.lamps.items()})
    renderer.__dict__["_frame_eyes"] = eyes
    return eyes


def frame_glare(renderer, illumination) -> dict:
    """The glare report (:func:`ledsim.road_glare.glare_report`) of the renderer's scene under one illumination."""
    eyes = frame_eyes(renderer)
    cd = {}
    if illumination.pattern is not None:
        cd[HD_MODULE] = eyes.hd_intensity(hd_emission(renderer, illumination))
    for name in renderer.rig.lamps:
        if name.startswith(illumination.lamps):
            cd[name] = eyes.beam_intensity(name)
    return glare_report(eyes.users, eyes.targets, eyes.geometry, eyes.visible, cd, illumination.spec)
