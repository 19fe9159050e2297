"""Exact ground truth from one ray through each pixel centre (no blending across depth edges).

Depth from a filtered multi-sample render mixes foreground and background at object edges,
and Mitsuba's ``depth`` AOV is measured from the near-clip plane along the ray. Here each pixel
centre casts one ray: z-depth = (p - o) . forward, radial = |p - o|, shading normal in the
camera frame (OpenCV axes, flipped to face the camera), the shape hit (-> class / instance),
and the HD-module pixel that lights the point with a shadow ray to the module.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..semantics import SKY, UNLABELED, instance_numbers
from ..rig import MITSUBA_FROM_OPENCV


@dataclass
class GroundTruth:
    depth_z: np.ndarray         # (H, W) float32, metres, inf for sky
    depth_radial: np.ndarray    # (H, W) float32
    normals: np.ndarray         # (H, W, 3) float32, camera frame (OpenCV axes)
    instance: np.ndarray        # (H, W) uint16, 0 = no object
    semantic: np.ndarray        # (H, W) uint8 class ids
    headlight_u: np.ndarray     # (H, W) float32 HD-module column (NaN: no surface)
    headlight_v: np.ndarray     # (H, W) float32 HD-module row
    headlight_visible: np.ndarray  # (H, W) float32, 1 = lit by the module (in field, not shadowed)
    instance_keys: dict[int, str] = field(default_factory=dict)   # instance id -> object key
    instance_classes: dict[int, str] = field(default_factory=dict)


def pixel_centre_rays(sensor, width: int, height: int):
    import drjit as dr
    import mitsuba as mi

    idx = dr.arange(mi.UInt32, width * height)
    x = mi.Float(idx % width) + 0.5
    y = mi.Float(idx // width) + 0.5
    pos = mi.Point2f(x / width, y / height)
    ray, _ = sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
    return ray


def _trace_vector(scene, sensor, width, height, lamp_pos):
    """One ray per pixel centre, in one drjit kernel; returns numpy arrays."""
    import drjit as dr
    import mitsuba as mi

    ray = pixel_centre_rays(sensor, width, height)
    si = scene.ray_intersect(ray, ray_flags=mi.RayFlags.All, coherent=True)
    valid = si.is_valid()
    shape_id = dr.reinterpret_array(mi.UInt32, si.shape)
    inst_ptr = dr.reinterpret_array(mi.UInt32, si.instance)
    hit_id = dr.select(inst_ptr != 0, inst_ptr, shape_id)   # instanced geometry: the instance
    occluded = scene.ray_test(si.spawn_ray_to(mi.Point3f(*lamp_pos)))
    dr.eval(valid, si.p, si.n, si.sh_frame.n, ray.o, ray.d, hit_id, occluded)
    ids = [int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0]) for s in scene.shapes()]
    vec = lambda v: np.stack([np.asarray(v.x), np.asarray(v.y), np.asarray(v.z)], -1).astype(np.float64)  # noqa: E731
    return {"valid": np.asarray(valid, bool), "p": vec(si.p), "n": vec(si.n), "n_sh": vec(si.sh_frame.n),
            "o": vec(ray.o), "d": vec(ray.d), "hit": np.asarray(hit_id, np.int64), "occluded": np.asarray(occluded, bool),
            "shape_keys": dict(zip(ids, (s.id() for s in scene.shapes())))}


def _trace_scalar(scene, sensor, width, height, lamp_pos):
    """The same, one pixel at a time (scalar_rgb fallback: slow but exact)."""
    import mitsuba as mi

    n = width * height
    out = {k: np.zeros((n, 3)) for k in ("p", "n", "n_sh", "o", "d")}
    out.update(valid=np.zeros(n, bool), hit=np.full(n, -1, np.int64), occluded=np.zeros(n, bool))
    names: dict[str, int] = {}
    lamp = mi.Point3f(*lamp_pos)
    for i in range(n):
        pos = mi.Point2f(((i % width) + 0.5) / width, ((i // width) + 0.5) / height)
        ray, _ = sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
        out["o"][i], out["d"][i] = ray.o, ray.d
        si = scene.ray_intersect(ray)
        if not si.is_valid():
            continue
        out["valid"][i] = True
        out["p"][i], out["n"][i], out["n_sh"][i] = si.p, si.n, si.sh_frame.n
        hit = si.instance if si.instance is not None else si.shape
        out["hit"][i] = names.setdefault(hit.id(), len(names))
        out["occluded"][i] = scene.ray_test(si.spawn_ray_to(lamp))
    out["shape_keys"] = {v: k for k, v in names.items()}
    return out


def compute_ground_truth(loaded, width: int, height: int, hd_to_world: np.ndarray, module) -> GroundTruth:
    import mitsuba as mi

    lamp_pos = [float(x) for x in hd_to_world[:3, 3]]
    trace = _trace_scalar if mi.variant().startswith("scalar") else _trace_vector
    t = trace(loaded.scene, loaded.sensor, width, height, lamp_pos)
    shape = (height, width)
    valid = t["valid"].reshape(shape)

    cam = loaded.camera_to_world
    rel = t["p"] - cam[:3, 3]
    depth_z = np.where(t["valid"], rel @ cam[:3, 2], np.inf).reshape(shape).astype(np.float32)
    depth_r = np.where(t["valid"], np.linalg.norm(rel, axis=-1), np.inf).reshape(shape).astype(np.float32)
    # shading normal, turned to face the camera, in OpenCV camera axes
    n = t["n_sh"] * np.where(np.sum(t["n_sh"] * t["d"], -1) > 0, -1.0, 1.0)[:, None]
    normals = (n @ (cam @ MITSUBA_FROM_OPENCV)[:3, :3]).reshape(shape + (3,)).astype(np.float32)
    normals[~valid] = 0.0

    # HD module: which pixel's light lands on the point, and does the module see it
    to_point = t["p"] - hd_to_world[:3, 3]
    local = to_point @ hd_to_world[:3, :3]                    # projector axes: x left, y up, z forward
    h_deg = np.degrees(np.arctan2(-local[:, 0], local[:, 2]))
    v_deg = np.degrees(np.arctan2(local[:, 1], np.hypot(local[:, 0], local[:, 2])))
    theta = np.degrees(np.arccos(np.clip(np.cos(np.radians(v_deg)) * np.cos(np.radians(h_deg)), -1, 1)))
    theta_src = module.lens.source_field_angle(theta, 550.0)  # through the lens (green channel)
    scale = np.where(theta > 1e-9, theta_src / np.maximum(theta, 1e-9), 1.0)
    u, v = module.angles_to_pixel(h_deg * scale, v_deg * scale)
    in_field = (u >= 0) & (u < module.cols) & (v >= 0) & (v < module.rows) & (local[:, 2] > 0)
    # the lamp must be on the side of the surface the camera sees
    facing = (np.sum(t["n"] * -to_point, -1) * np.sum(t["n"] * -t["d"], -1)) > 0
    lit = (in_field & t["valid"] & ~t["occluded"] & facing).reshape(shape)
    u = np.where(t["valid"], u, np.nan).reshape(shape).astype(np.float32)
    v = np.where(t["valid"], v, np.nan).reshape(shape).astype(np.float32)

    # shape -> class and instance
    numbers = instance_numbers(loaded.labels)
    sem_of, inst_of = {}, {}
    for hit_key, name in t["shape_keys"].items():
        lab = loaded.labels.get(loaded.key_to_id.get(name, name))
        if lab is not None:
            sem_of[hit_key] = lab.semantic_id
            inst_of[hit_key] = numbers.get(lab.instance, 0) if lab.instance else 0
    keys = np.array(sorted(sem_of), dtype=np.int64)
    hit = t["hit"]
    semantic = np.where(t["valid"], UNLABELED, SKY).astype(np.uint8)
    instance = np.zeros(hit.shape, np.uint16)
    if len(keys):
        pos = np.clip(np.searchsorted(keys, hit), 0, len(keys) - 1)
        known = t["valid"] & (keys[pos] == hit)
        semantic = np.where(known, np.array([sem_of[k] for k in keys], np.uint8)[pos], semantic).astype(np.uint8)
        instance = np.where(known, np.array([inst_of[k] for k in keys], np.uint16)[pos], 0).astype(np.uint16)

    return GroundTruth(
        depth_z=depth_z, depth_radial=depth_r, normals=normals,
        instance=instance.reshape(shape), semantic=semantic.reshape(shape),
        headlight_u=u, headlight_v=v, headlight_visible=lit.astype(np.float32),
        instance_keys={num: key for key, num in numbers.items()},
        instance_classes={numbers[lab.instance]: lab.semantic for lab in loaded.labels.values() if lab.instance},
    )
