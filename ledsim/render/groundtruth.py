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


def shape_registry_ids(scene):
    """The runtime id of each shape pointer (what si.shape holds), for this process."""
    import drjit as dr
    import mitsuba as mi

    return [int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0]) for s in scene.shapes()]


def compute_ground_truth(loaded, width: int, height: int, hd_to_world: np.ndarray, module) -> GroundTruth:
    import drjit as dr
    import mitsuba as mi

    scene = loaded.scene
    ray = pixel_centre_rays(loaded.sensor, width, height)
    si = scene.ray_intersect(ray, ray_flags=mi.RayFlags.All, coherent=True)
    valid = si.is_valid()

    cam = loaded.camera_to_world
    origin = mi.Point3f(*[float(x) for x in cam[:3, 3]])
    forward = mi.Vector3f(*[float(x) for x in cam[:3, 2]])
    rel = si.p - origin
    depth_z = dr.select(valid, dr.dot(rel, forward), dr.inf)
    depth_r = dr.select(valid, dr.norm(rel), dr.inf)

    n = si.sh_frame.n
    n = dr.select(dr.dot(n, ray.d) > 0, -n, n)  # face the camera
    # world -> OpenCV camera axes
    r_cv = (cam @ MITSUBA_FROM_OPENCV)[:3, :3].T.tolist()
    n_cam = [r_cv[i][0] * n.x + r_cv[i][1] * n.y + r_cv[i][2] * n.z for i in range(3)]

    # Which shape: si.instance (instanced geometry) wins over si.shape.
    shape_id = dr.reinterpret_array(mi.UInt32, si.shape)
    inst_ptr = dr.reinterpret_array(mi.UInt32, si.instance)
    hit_id = dr.select(inst_ptr != 0, inst_ptr, shape_id)

    # HD module: pixel coordinate of the point and whether the module sees it.
    m_pos = mi.Point3f(*[float(x) for x in hd_to_world[:3, 3]])
    to_lamp = m_pos - si.p
    shadow = si.spawn_ray_to(m_pos)
    occluded = scene.ray_test(shadow)
    facing = dr.dot(si.n, to_lamp) * dr.dot(si.n, -ray.d) > 0  # lamp on the side the camera sees
    world_to_lamp = np.linalg.inv(hd_to_world)[:3, :3].tolist()
    d = -to_lamp
    lx = world_to_lamp[0][0] * d.x + world_to_lamp[0][1] * d.y + world_to_lamp[0][2] * d.z  # left
    ly = world_to_lamp[1][0] * d.x + world_to_lamp[1][1] * d.y + world_to_lamp[1][2] * d.z  # up
    lz = world_to_lamp[2][0] * d.x + world_to_lamp[2][1] * d.y + world_to_lamp[2][2] * d.z  # forward
    dr.eval(depth_z, depth_r, n_cam, hit_id, occluded, facing, lx, ly, lz, valid)

    shape = (height, width)
    valid_np = np.asarray(valid, bool).reshape(shape)
    h_deg = np.degrees(np.arctan2(-np.asarray(lx), np.asarray(lz))).reshape(shape)
    v_deg = np.degrees(np.arctan2(np.asarray(ly), np.hypot(np.asarray(lz), np.asarray(lx)))).reshape(shape)
    # Through the lens: which pixel's light lands here (inverse distortion, green channel).
    theta = np.degrees(np.arccos(np.clip(np.cos(np.radians(v_deg)) * np.cos(np.radians(h_deg)), -1, 1)))
    theta_src = module.lens.source_field_angle(theta, 550.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(theta > 1e-9, theta_src / np.maximum(theta, 1e-9), 1.0)
    u, v = module.angles_to_pixel(h_deg * scale, v_deg * scale)
    in_field = (u >= 0) & (u < module.cols) & (v >= 0) & (v < module.rows) & (np.asarray(lz).reshape(shape) > 0)
    lit = in_field & valid_np & ~np.asarray(occluded, bool).reshape(shape) & np.asarray(facing, bool).reshape(shape)
    u = np.where(valid_np, u, np.nan).astype(np.float32)
    v = np.where(valid_np, v, np.nan).astype(np.float32)

    # Shape -> class and instance
    numbers = instance_numbers(loaded.labels)
    ids = shape_registry_ids(scene)
    names = [loaded.key_to_id.get(s.id(), s.id()) for s in scene.shapes()]
    lut_sem, lut_inst = {}, {}
    for rid, name in zip(ids, names):
        lab = loaded.labels.get(name)
        if lab is None:
            continue
        lut_sem[rid] = lab.semantic_id
        lut_inst[rid] = numbers.get(lab.instance, 0) if lab.instance else 0
    hit = np.asarray(hit_id, np.uint32).reshape(shape)
    keys = np.array(sorted(lut_sem), dtype=np.uint32)
    semantic = np.full(shape, SKY, np.uint8)
    instance = np.zeros(shape, np.uint16)
    if len(keys):
        pos = np.clip(np.searchsorted(keys, hit), 0, len(keys) - 1)
        known = keys[pos] == hit
        sem_vals = np.array([lut_sem[k] for k in keys], np.uint8)
        inst_vals = np.array([lut_inst[k] for k in keys], np.uint16)
        semantic = np.where(valid_np, np.where(known, sem_vals[pos], UNLABELED), SKY).astype(np.uint8)
        instance = np.where(valid_np & known, inst_vals[pos], 0).astype(np.uint16)
    else:
        semantic = np.where(valid_np, UNLABELED, SKY).astype(np.uint8)

    key_of = {num: key for key, num in numbers.items()}
    cls_of = {numbers[lab.instance]: lab.semantic for lab in loaded.labels.values() if lab.instance}
    normals = np.stack([np.asarray(c, np.float32).reshape(shape) for c in n_cam], axis=-1)
    normals[~valid_np] = 0.0
    return GroundTruth(
        depth_z=np.asarray(depth_z, np.float32).reshape(shape),
        depth_radial=np.asarray(depth_r, np.float32).reshape(shape),
        normals=normals,
        instance=instance, semantic=semantic,
        headlight_u=u, headlight_v=v, headlight_visible=lit.astype(np.float32),
        instance_keys=key_of, instance_classes=cls_of,
    )
