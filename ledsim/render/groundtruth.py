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
    emitter: np.ndarray | None = None   # (H, W) bool: the pixel centre sees an emitter (sky, lamp head, lit window)


def pixel_centre_rays(sensor, width: int, height: int):
    import drjit as dr   # with Mitsuba: loaded only where a render runs
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    idx = dr.arange(mi.UInt32, width * height)
    x = mi.Float(idx % width) + 0.5
    y = mi.Float(idx // width) + 0.5
    pos = mi.Point2f(x / width, y / height)
    ray, _ = sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
    return ray


class _Numpy:
    atan2, sqrt, select, inf = staticmethod(np.arctan2), staticmethod(np.sqrt), staticmethod(np.where), np.inf
    constant = staticmethod(float)


def _xp_drjit():
    import drjit as dr   # with Mitsuba: loaded only where a render runs
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    class _Drjit:
        atan2, sqrt, select, inf = staticmethod(dr.atan2), staticmethod(dr.sqrt), staticmethod(dr.select), dr.inf

        @staticmethod
        def constant(x):
            # a frame's poses as kernel inputs, not literals: every frame's kernel is the same code
            return dr.opaque(mi.Float, float(x))

    return _Drjit


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _apply(m, v):
    """3x3 matrix (nested lists of scalars) times a vector given as 3 component arrays."""
    return [m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2] for i in range(3)]


def _constants(constant, m: np.ndarray) -> list[list]:
    return [[constant(x) for x in row] for row in m]


def derive(xp, valid, p, n, n_sh, d, cam: np.ndarray, hd_to_world: np.ndarray) -> dict:
    """Per-pixel geometry from hit points; written once for numpy (scalar variant) and drjit arrays.

    Vectors are lists of 3 component arrays. Returns z-depth, radial distance, camera-frame normal,
    the type-A direction (H, V) from the HD module to the point, whether it lies ahead of the module,
    and whether the module lights the side of the surface the camera sees.
    """
    const = xp.constant
    rel = [p[i] - const(cam[i, 3]) for i in range(3)]
    depth_z = xp.select(valid, _dot(rel, [const(x) for x in cam[:3, 2]]), xp.inf)
    depth_r = xp.select(valid, xp.sqrt(_dot(rel, rel)), xp.inf)
    flip = _dot(n_sh, d) > 0                                   # shading normal facing the camera
    n_sh = [xp.select(flip, -c, c) for c in n_sh]
    normal = _apply(_constants(const, (cam @ MITSUBA_FROM_OPENCV)[:3, :3].T), n_sh)   # world -> OpenCV camera axes
    to_point = [p[i] - const(hd_to_world[i, 3]) for i in range(3)]
    lx, ly, lz = _apply(_constants(const, hd_to_world[:3, :3].T), to_point)  # projector axes: x left, y up, z forward
    deg = 180.0 / np.pi
    h = xp.atan2(-lx, lz) * deg
    v = xp.atan2(ly, xp.sqrt(lz * lz + lx * lx)) * deg
    facing = (_dot(n, [-c for c in to_point]) * _dot(n, [-c for c in d])) > 0
    return {"depth_z": depth_z, "depth_r": depth_r, "normal": normal, "h": h, "v": v, "ahead": lz > 0,
            "facing": facing}


def _trace_vector(scene, sensor, width, height, cam, hd_to_world):
    """One ray per pixel centre, every quantity in one drjit kernel; returns numpy arrays."""
    import drjit as dr   # with Mitsuba: loaded only where a render runs
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    ray = pixel_centre_rays(sensor, width, height)
    si = scene.ray_intersect(ray, ray_flags=mi.RayFlags.All, coherent=True)
    valid = si.is_valid()
    shape_id = dr.reinterpret_array(mi.UInt32, si.shape)
    inst_ptr = dr.reinterpret_array(mi.UInt32, si.instance)
    hit_id = dr.select(inst_ptr != 0, inst_ptr, shape_id)   # instanced geometry: the instance
    lamp = mi.Point3f(*[dr.opaque(mi.Float, float(x)) for x in hd_to_world[:3, 3]])   # an input, as in derive
    occluded = scene.ray_test(si.spawn_ray_to(lamp))
    comps = lambda vec: [vec.x, vec.y, vec.z]  # noqa: E731
    out = derive(_xp_drjit(), valid, comps(si.p), comps(si.n), comps(si.sh_frame.n), comps(ray.d), cam, hd_to_world)
    out.update(valid=valid, hit=hit_id, occluded=occluded)
    dr.eval(out)
    result = {k: ([np.asarray(c, np.float32) for c in v] if isinstance(v, list) else np.asarray(v)) for k, v in out.items()}
    ids = [int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0]) for s in scene.shapes()]
    result["hit"] = result["hit"].astype(np.int64)
    result["shape_keys"] = dict(zip(ids, (s.id() for s in scene.shapes())))
    result["emitter_hits"] = [i for i, s in zip(ids, scene.shapes()) if s.is_emitter()]
    return result


def _trace_scalar(scene, sensor, width, height, cam, hd_to_world):
    """The same, one pixel at a time (scalar_rgb fallback: slow but exact)."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    n = width * height
    vecs = {k: np.zeros((3, n)) for k in ("p", "n", "n_sh", "d")}
    valid, hit, occluded = np.zeros(n, bool), np.full(n, -1, np.int64), np.zeros(n, bool)
    names: dict[str, int] = {}
    emitters: set[int] = set()
    lamp = mi.Point3f(*[float(x) for x in hd_to_world[:3, 3]])
    for i in range(n):
        pos = mi.Point2f(((i % width) + 0.5) / width, ((i // width) + 0.5) / height)
        ray, _ = sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
        vecs["d"][:, i] = ray.d
        si = scene.ray_intersect(ray)
        if not si.is_valid():
            continue
        valid[i] = True
        vecs["p"][:, i], vecs["n"][:, i], vecs["n_sh"][:, i] = si.p, si.n, si.sh_frame.n
        shape = si.instance if si.instance is not None else si.shape
        hit[i] = names.setdefault(shape.id(), len(names))
        if shape.is_emitter():
            emitters.add(int(hit[i]))
        occluded[i] = scene.ray_test(si.spawn_ray_to(lamp))
    with np.errstate(invalid="ignore"):
        out = derive(_Numpy, valid, *(list(vecs[k]) for k in ("p", "n", "n_sh", "d")), cam, hd_to_world)
    out = {k: ([c.astype(np.float32) for c in v] if isinstance(v, list) else np.asarray(v)) for k, v in out.items()}
    out.update(valid=valid, hit=hit, occluded=occluded, shape_keys={v: k for k, v in names.items()},
               emitter_hits=sorted(emitters))
    return out


def compute_ground_truth(loaded, width: int, height: int, hd_to_world: np.ndarray, module) -> GroundTruth:
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    trace = _trace_scalar if mi.variant().startswith("scalar") else _trace_vector
    t = trace(loaded.scene, loaded.sensor, width, height, loaded.camera_to_world, hd_to_world)
    shape = (height, width)
    valid = t["valid"].reshape(shape)
    normals = np.stack([c.reshape(shape) for c in t["normal"]], axis=-1)
    normals[~valid] = 0.0

    # Through the lens: which module pixel's light lands on the point (inverse distortion, green)
    h_deg, v_deg = t["h"].astype(np.float32), t["v"].astype(np.float32)
    theta = np.degrees(np.arccos(np.clip(np.cos(np.radians(v_deg)) * np.cos(np.radians(h_deg)), -1, 1)))
    theta_src = module.lens.source_field_angle(theta, 550.0).astype(np.float32)
    scale = np.where(theta > 1e-6, theta_src / np.maximum(theta, 1e-6), 1.0).astype(np.float32)
    u, v = module.angles_to_pixel(h_deg * scale, v_deg * scale)
    in_field = (u >= 0) & (u < module.cols) & (v >= 0) & (v < module.rows) & t["ahead"].astype(bool)
    lit = (in_field & t["valid"] & ~t["occluded"].astype(bool) & t["facing"].astype(bool)).reshape(shape)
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
        depth_z=t["depth_z"].reshape(shape).astype(np.float32),
        depth_radial=t["depth_r"].reshape(shape).astype(np.float32),
        normals=normals,
        instance=instance.reshape(shape), semantic=semantic.reshape(shape),
        headlight_u=u, headlight_v=v, headlight_visible=lit.astype(np.float32),
        instance_keys={num: key for key, num in numbers.items()},
        instance_classes={numbers[lab.instance]: lab.semantic for lab in loaded.labels.values() if lab.instance},
        emitter=(~t["valid"] | np.isin(hit, t["emitter_hits"])).reshape(shape),
    )
