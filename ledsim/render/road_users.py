"""The renderer's view of other road users: their boxes in the loaded scene, shadow rays from the
ego lamps to their eyes, the per-frame anti-glare masked HD emission, and the glare record.

Road users come from the scene description's ``objects`` (procedural frames: exact yawed 3D
boxes; an XML scene: its sidecar's), else from the world bounding boxes of each labelled object's shapes
(fixed XML scenes; heading inferred from the lane, see :func:`ledsim.glare.from_aabb`). The photometry is in
:mod:`ledsim.glare` and :mod:`ledsim.headlight.antiglare`; this module only touches Mitsuba.
"""
from __future__ import annotations

import numpy as np

from ..glare import GLARE_CLASSES, RoadUser, from_aabb, glare_record, glare_target, lamp_geometry
from ..headlight import HeadlightEmission, pattern_matrix
from ..headlight.antiglare import ROAD_USER_CLASSES, apply_mask, mask_matrix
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
    one vectorised ray_intersect in the llvm / cuda variants, a loop in scalar mode."""
    import drjit as dr   # with Mitsuba: loaded only where a render runs
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    scene = loaded.scene
    if mi.variant().startswith("scalar"):
        def trace_scalar(o, d, maxt):
            hit, t, names = np.zeros(len(o), bool), np.zeros(len(o)), [""] * len(o)
            for k in range(len(o)):
                ray = mi.Ray3f(mi.Point3f(*map(float, o[k])), mi.Vector3f(*map(float, d[k])))
                ray.maxt = float(maxt[k])
                si = scene.ray_intersect(ray)
                if si.is_valid():
                    hit[k], t[k] = True, float(si.t)
                    names[k] = (si.instance if si.instance is not None else si.shape).id()
            return hit, t, names
        return trace_scalar
    ids = {int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0]): s.id() for s in scene.shapes()}

    def trace_vector(o, d, maxt):
        ray = mi.Ray3f(mi.Point3f(*(mi.Float(o[:, i]) for i in range(3))),
                       mi.Vector3f(*(mi.Float(d[:, i]) for i in range(3))))
        ray.maxt = mi.Float(maxt)
        si = scene.ray_intersect(ray)
        inst = np.asarray(dr.reinterpret_array(mi.UInt32, si.instance))
        shape = np.asarray(dr.reinterpret_array(mi.UInt32, si.shape))
        hit = np.asarray(si.is_valid()).astype(bool)
        return hit, np.asarray(si.t, float), [ids.get(int(i or s), "") for i, s in zip(inst, shape)]
    return trace_vector


def visible_from(loaded, origin, targets, own: list[str]) -> np.ndarray:
    """(N,) bool: a shadow ray from ``origin`` reaches each target point. Surfaces of the target's
    own object (``own[i]``, an instance key) do not block it: a driver's eye sits inside the car
    body (no glass is modelled) and a pedestrian's inside the body mesh."""
    targets = np.asarray(targets, float).reshape(-1, 3)
    o = np.repeat(np.asarray(origin, float)[None, :], len(targets), axis=0)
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


def _eye_geometry(renderer):
    """Glare targets (eyes or mirrors), lamp geometry and shadow-ray visibility: the same for every
    illumination of a frame."""
    cached = renderer.__dict__.get("_eye_geometry")
    if cached is not None:
        return cached
    users = [u for u in scene_road_users(renderer) if u.cls in GLARE_CLASSES]
    camera = renderer.loaded.camera_to_world[:3, 3]
    targets = [glare_target(u, camera) for u in users]
    eyes = np.array([t.point for t in targets], float).reshape(-1, 3)
    rot = renderer.loaded.camera_to_world[:3, :3]
    level = {}
    for name, m in renderer.lamp_to_world.items():
        v = np.eye(4)
        v[:3, :3], v[:3, 3] = rot, m[:3, 3]
        level[name] = v
    geometry = lamp_geometry(renderer.lamp_to_world, level, eyes)
    own = [u.key for u in users]
    visible = {name: visible_from(renderer.loaded, m[:3, 3], eyes, own) for name, m in renderer.lamp_to_world.items()}
    renderer.__dict__["_eye_geometry"] = (users, targets, geometry, visible)
    return renderer.__dict__["_eye_geometry"]


def frame_glare(renderer, illumination) -> dict:
    """The glare record (:func:`ledsim.glare.glare_record`) of the renderer's scene under one illumination."""
    users, targets, geometry, visible = _eye_geometry(renderer)
    fns = {}
    if illumination.pattern is not None:
        emission = hd_emission(renderer, illumination)
        fns[HD_MODULE] = lambda h, v: luminance(emission.intensity(h, v))
    for name, lamp in renderer.rig.lamps.items():
        if name.startswith(illumination.lamps):
            p, y = renderer.photometry[name], float(luminance(np.asarray(lamp_rgb(lamp.spectrum))))
            fns[name] = lambda h, v, p=p, y=y: p.intensity_hv(h, v) * y
    return glare_record(users, targets, geometry, visible, fns, illumination.spec)
