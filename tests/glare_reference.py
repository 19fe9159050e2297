"""The slow, straightforward glare computation that ``ledsim.render.road_users.frame_glare`` replaced:
the reference its vectorised, per-frame cached version is tested against (tests/test_glare_frame.py)
and timed against (benchmarks/bench_glare.py).

Per frame, one lamp at a time: shadow rays to every eye, each pass a full ``ray_intersect`` whose
results are read back array by array. Per illumination, one eye and one lamp at a time: the
lamp's intensity toward that eye (the HD module through a lens sampler made for that one
direction), then the eye's record. Kept here, not in the package: it is the definition the fast
code must reproduce.
"""
from __future__ import annotations

import numpy as np

from ledsim.road_glare import B50L_CD, DRIVER_EYES, RULES, ZONE_III, summarise_eyes
from ledsim.headlight.emission import field_angle_deg
from ledsim.photometry.regulation import inside_polygon
from ledsim.render.road_users import MAX_PASSES, STEP_M, eye_geometry, hd_emission
from ledsim.rig import HD_MODULE


def _trace(scene, o, d, maxt, ids):
    """(hit, t, hit shape id) of each ray, one ``ray_intersect`` per ray in scalar mode."""
    import drjit as dr
    import mitsuba as mi

    if mi.variant().startswith("scalar"):
        out = []
        for k in range(len(o)):
            ray = mi.Ray3f(mi.Point3f(*map(float, o[k])), mi.Vector3f(*map(float, d[k])))
            ray.maxt = float(maxt[k])
            si = scene.ray_intersect(ray)
            valid = bool(si.is_valid())
            shape = (si.instance if si.instance is not None else si.shape) if valid else None
            out.append((valid, float(si.t) if valid else 0.0, shape.id() if valid else ""))
        return np.array([x[0] for x in out], bool), np.array([x[1] for x in out]), [x[2] for x in out]
    ray = mi.Ray3f(mi.Point3f(*(mi.Float(o[:, i]) for i in range(3))), mi.Vector3f(*(mi.Float(d[:, i]) for i in range(3))))
    ray.maxt = mi.Float(maxt)
    si = scene.ray_intersect(ray)
    inst = np.asarray(dr.reinterpret_array(mi.UInt32, si.instance))
    shape = np.asarray(dr.reinterpret_array(mi.UInt32, si.shape))
    hit = np.asarray(si.is_valid()).astype(bool)
    return hit, np.asarray(si.t, float), [ids.get(int(i or s), "") for i, s in zip(inst, shape)]


def _shape_ids(scene) -> dict:
    import drjit as dr
    import mitsuba as mi

    if mi.variant().startswith("scalar"):
        return {}
    return {int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0]): s.id() for s in scene.shapes()}


def reference_visible(loaded, origin, points, own) -> np.ndarray:
    """Shadow rays from one lamp to every point; the point's own object does not block."""
    points = np.asarray(points, float).reshape(-1, 3)
    o = np.repeat(np.asarray(origin, float)[None, :], len(points), axis=0)
    out, active, ids = np.zeros(len(points), bool), np.ones(len(points), bool), _shape_ids(loaded.scene)
    for _ in range(MAX_PASSES):
        for k in np.nonzero(active)[0]:
            if np.linalg.norm(points[k] - o[k]) <= STEP_M:
                out[k], active[k] = True, False
        idx = np.nonzero(active)[0]
        if not len(idx):
            break
        d = points[idx] - o[idx]
        dist = np.linalg.norm(d, axis=1)
        hit, t, names = _trace(loaded.scene, o[idx], d / dist[:, None], dist * (1 - 1e-6), ids)
        for j, k in enumerate(idx):
            label = loaded.labels.get(loaded.key_to_id.get(names[j], names[j])) if hit[j] else None
            if not hit[j]:
                out[k], active[k] = True, False
            elif getattr(label, "instance", None) != own[k]:
                active[k] = False                       # another object is in the way
            else:
                o[k] += (t[j] + STEP_M) * d[j] / dist[j]   # through the eye's own object
    return out


def _lamp_entry(user, target, g, i, seen, fn):
    cd = float(np.asarray(fn(g["h"][i:i + 1], g["v"][i:i + 1])).ravel()[0]) if seen else 0.0
    lux = cd / (float(g["d"][i]) + target.mirror_to_eye_m) ** 2
    rules = []
    if user.cls in DRIVER_EYES and target.view == "direct" and cd > B50L_CD:
        rules.append("B50L")
    if cd > ZONE_III.limit and bool(inside_polygon(ZONE_III.polygon, g["vh"][i], g["vv"][i])):
        rules.append("zone_III")
    r = lambda x, nd=4: float(round(float(x), nd))   # noqa: E731
    return cd, lux, {"visible": seen, "distance_m": r(g["d"][i], 3), "h_deg": r(g["h"][i]), "v_deg": r(g["v"][i]),
                     "axis_angle_deg": r(field_angle_deg(g["h"][i], g["v"][i])), "vehicle_h_deg": r(g["vh"][i]),
                     "vehicle_v_deg": r(g["vv"][i]), "intensity_cd": r(cd, 3), "illuminance_lx": r(lux, 6),
                     "exceeds": rules}


def reference_record(users, targets, geometry, visible, fns: dict, spec: str) -> dict:
    """The record, eye by eye and lamp by lamp; ``fns``: lamp -> fn(H, V) -> cd."""
    r = lambda x, nd=4: float(round(float(x), nd))   # noqa: E731
    records = []
    for i, (user, target) in enumerate(zip(users, targets)):
        lamps, total_i, total_e = {}, 0.0, 0.0
        for name, fn in fns.items():
            cd, lux, lamps[name] = _lamp_entry(user, target, geometry[name], i, bool(visible[name][i]), fn)
            total_i, total_e = total_i + cd, total_e + lux
        mirror = {} if target.mirror is None else {"mirror_world": [r(x) for x in target.mirror],
                                                   "mirror_to_eye_m": r(target.mirror_to_eye_m)}
        records.append({"instance": user.key, "class": user.cls, "eye_world": [r(x) for x in target.eye],
                        "heading_known": user.yaw_known, "view": target.view, **mirror, "lamps": lamps,
                        "intensity_cd": r(total_i, 3), "illuminance_lx": r(total_e, 6),
                        "exceeds": sorted({x for lamp in lamps.values() for x in lamp["exceeds"]})})
    return {"illumination": spec, "lamps_on": sorted(fns), "rules": RULES,
            "illuminance": "E = I / d^2 per lamp, on a plane normal to the line of sight (mirror view: "
                           "E = I / (d + mirror_to_eye_m)^2, I and d toward the mirror); totals are sums",
            "eyes": records, "summary": summarise_eyes(records)}


def _lamp_functions(renderer, illumination) -> dict:
    from ledsim.spectra import lamp_rgb, luminance

    fns = {}
    if illumination.pattern is not None:
        emission = hd_emission(renderer, illumination)
        fns[HD_MODULE] = lambda h, v: luminance(emission.intensity(h, v))   # a lens sampler per call
    for name, lamp in renderer.rig.lamps.items():
        if name.startswith(illumination.lamps):
            p, y = renderer.photometry[name], float(luminance(np.asarray(lamp_rgb(lamp.spectrum))))
            fns[name] = lambda h, v, p=p, y=y: p.intensity_hv(h, v) * y
    return fns


def reference_frame_glare(renderer, illuminations) -> list[dict]:
    """Every illumination's record of the renderer's frame; shadow rays once per frame, lamp by lamp."""
    users, targets, geometry = eye_geometry(renderer)
    points, own = np.array([t.point for t in targets], float).reshape(-1, 3), [u.key for u in users]
    visible = {name: reference_visible(renderer.loaded, m[:3, 3], points, own) for name, m in renderer.lamp_to_world.items()}
    return [reference_record(users, targets, geometry, visible, _lamp_functions(renderer, ill), ill.spec)
            for ill in illuminations]
