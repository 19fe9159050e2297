"""2D/3D boxes, occlusion, COCO and KITTI export from rendered segmentation (pure numpy).

Inputs (what ``ledsim render`` writes and ``<scene>.labels.json`` holds):

* ``instance_seg``: (H, W) uint16, 0 = no object; ``instance_keys``: {instance id: object key}
  (ids are 1-based in sorted key order, :func:`ledsim.semantics.instance_numbers`).
* ``semantic_seg``: (H, W) uint8 class ids (:data:`ledsim.semantics.CLASSES`).
* ``objects``: the sidecar's objects, ``{key: {"class", "box3d": {"center", "size", "yaw"}, "hulls"}}``
  in the world frame (metres, z up). ``hulls`` (optional) lists the vertex sets of the object's
  convex parts: their union is the object, so their projection is its unoccluded silhouette.
* ``camera``: ``{"K": 3x3, "world_to_camera": 4x4 (OpenCV axes x right, y down, z forward),
  "width", "height"}`` as in ``camera_params.json``.

Conventions: pixel (col i, row j) covers [i, i+1) x [j, j+1); boxes are inclusive pixel indices
``x_min, y_min, x_max, y_max``. Tight = bounding box of the visible mask. Loose = the full
projected extent of the 3D box (corners clipped against the near plane, then to the image), so
it ignores occlusion. Occlusion ratio = 1 - visible / unoccluded, where *unoccluded* is the pixel
count (inside the image, at pixel centres, as the segmentation samples) of the union of the
projected part hulls; without hulls it falls back to the loose-box area (an overestimate of the
silhouette, so occlusion is then overestimated). Truncation = the fraction of the projected 3D box
area outside the image.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..io import atomic_write_text
from ..semantics import CLASS_IDS, CLASSES, THING_CLASSES

NEAR = 0.05
ANNOTATION_FILES = {"bounding_box_2d_tight": "bounding_box_2d_tight.json",
                    "bounding_box_2d_loose": "bounding_box_2d_loose.json",
                    "bounding_box_3d": "bounding_box_3d.json",
                    "occlusion": "occlusion.json"}
KITTI_TYPES = {"car": "Car", "truck": "Truck", "bus": "Bus", "person": "Pedestrian", "rider": "Cyclist",
               "bicycle": "Misc", "motorcycle": "Misc", "traffic_sign": "DontCare", "traffic_light": "DontCare",
               "street_light": "DontCare", "pole": "DontCare"}
KITTI_SUBTYPES = {"van": "Van"}


# ----------------------------------------------------------------------------- camera helpers

def camera_from_pose(camera_to_world_mitsuba, width: int, height: int, fov_x_deg: float = 120.0) -> dict:
    """Camera dict for a Mitsuba perspective sensor (fov along x, square pixels, centred)."""
    c2w = np.asarray(camera_to_world_mitsuba, float) @ np.diag([-1.0, -1.0, 1.0, 1.0])
    f = width / (2 * np.tan(np.radians(fov_x_deg) / 2))
    K = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]])
    return {"width": int(width), "height": int(height), "K": K.tolist(),
            "camera_to_world": c2w.tolist(), "world_to_camera": np.linalg.inv(c2w).tolist()}


def box_corners(box3d) -> np.ndarray:
    """(8, 3) world corners of a yawed box (centre, size = (l, w, h) along its x, y, z)."""
    c = np.asarray(box3d["center"], float)
    l, w, h = box3d["size"]
    yaw = float(box3d["yaw"])
    local = np.array([[sx * l / 2, sy * w / 2, sz * h / 2] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    cz, sz_ = np.cos(yaw), np.sin(yaw)
    R = np.array([[cz, -sz_, 0], [sz_, cz, 0], [0, 0, 1]])
    return local @ R.T + c


def _to_cam(points, w2c):
    w2c = np.asarray(w2c, float)
    return np.asarray(points, float) @ w2c[:3, :3].T + w2c[:3, 3]


def clip_near(points_cam, near=NEAR) -> np.ndarray:
    """Vertices of (convex set of points) ∩ {z >= near}: front points + every front-back crossing."""
    p = np.asarray(points_cam, float)
    front, back = p[p[:, 2] >= near], p[p[:, 2] < near]
    if len(front) == 0 or len(back) == 0:
        return front
    a = front[:, None, :]
    b = back[None, :, :]
    t = (a[..., 2] - near) / (a[..., 2] - b[..., 2])
    cross = a + t[..., None] * (b - a)
    return np.vstack([front, cross.reshape(-1, 3)])


def project(points_cam, K) -> np.ndarray:
    K = np.asarray(K, float)
    p = np.asarray(points_cam, float)
    uv = p @ K.T
    return uv[:, :2] / uv[:, 2:3]


def projected_extent(points_world, camera):
    """Continuous (u0, v0, u1, v1) of the points' convex hull in the image plane, or None."""
    pc = clip_near(_to_cam(points_world, camera["world_to_camera"]))
    if len(pc) == 0:
        return None
    uv = project(pc, camera["K"])
    return float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()), float(uv[:, 1].max())


def _pixel_box(ext, width, height):
    """Inclusive pixel-index box of pixels whose centres can lie in the continuous extent, clipped."""
    u0, v0, u1, v1 = ext
    x0 = max(int(np.floor(u0)), 0)
    y0 = max(int(np.floor(v0)), 0)
    x1 = min(int(np.ceil(u1)) - 1, width - 1)
    y1 = min(int(np.ceil(v1)) - 1, height - 1)
    if x1 < x0 or y1 < y0:
        return None
    return x0, y0, x1, y1


def _convex_polygon(uv):
    from scipy.spatial import ConvexHull, QhullError
    if len(uv) < 3:
        return None
    try:
        h = ConvexHull(uv)
    except (QhullError, ValueError):
        return None
    return uv[h.vertices]  # counter-clockwise


def rasterize_hulls(hulls_world, camera, *, near=NEAR):
    """Pixel-centre mask (within the image) of the union of projected convex parts.

    Returns (count, (x0, y0, x1, y1) or None, mask of that window)."""
    W, H = int(camera["width"]), int(camera["height"])
    polys = []
    for verts in hulls_world:
        pc = clip_near(_to_cam(verts, camera["world_to_camera"]), near)
        if len(pc) < 3:
            continue
        poly = _convex_polygon(project(pc, camera["K"]))
        if poly is not None:
            polys.append(poly)
    if not polys:
        return 0, None, None
    allp = np.vstack(polys)
    box = _pixel_box((allp[:, 0].min(), allp[:, 1].min(), allp[:, 0].max(), allp[:, 1].max()), W, H)
    if box is None:
        return 0, None, None
    x0, y0, x1, y1 = box
    xs = np.arange(x0, x1 + 1) + 0.5
    ys = np.arange(y0, y1 + 1) + 0.5
    mask = np.zeros((len(ys), len(xs)), bool)
    for poly in polys:
        px0, py0 = poly.min(0)
        px1, py1 = poly.max(0)
        ix = np.nonzero((xs >= px0) & (xs <= px1))[0]
        iy = np.nonzero((ys >= py0) & (ys <= py1))[0]
        if len(ix) == 0 or len(iy) == 0:
            continue
        gx, gy = np.meshgrid(xs[ix], ys[iy])
        inside = np.ones(gx.shape, bool)
        e0, e1 = poly, np.roll(poly, -1, axis=0)
        for (ax, ay), (bx, by) in zip(e0, e1):
            inside &= (bx - ax) * (gy - ay) - (by - ay) * (gx - ax) >= 0
        mask[iy[0]:iy[-1] + 1, ix[0]:ix[-1] + 1] |= inside
    return int(mask.sum()), box, mask


# ----------------------------------------------------------------------------- 3D boxes in the camera

def box_in_camera(box3d, camera) -> dict:
    w2c = np.asarray(camera["world_to_camera"], float)
    c = _to_cam([box3d["center"]], w2c)[0]
    yaw = float(box3d["yaw"])
    R_obj = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    R = w2c[:3, :3] @ R_obj                    # object axes (x fwd, y left, z up) -> camera
    heading = R[:, 0]
    rotation_y = float(np.arctan2(-heading[2], heading[0]))   # KITTI: about camera y (down)
    bottom = _to_cam([np.asarray(box3d["center"], float) - [0, 0, box3d["size"][2] / 2]], w2c)[0]
    return {"center": np.round(c, 5).tolist(), "size": [float(x) for x in box3d["size"]],
            "yaw": round(rotation_y, 6), "rotation": np.round(R, 6).tolist(),
            "bottom_center": np.round(bottom, 5).tolist()}


# ----------------------------------------------------------------------------- main entry

def _mask_stats(instance_seg):
    ys, xs = np.nonzero(instance_seg)
    ids = instance_seg[ys, xs].astype(np.int64)
    stats = {}
    if len(ids) == 0:
        return stats
    order = np.argsort(ids, kind="stable")
    ids, xs, ys = ids[order], xs[order], ys[order]
    starts = np.r_[0, np.nonzero(np.diff(ids))[0] + 1]
    ends = np.r_[starts[1:], len(ids)]
    for a, b in zip(starts, ends):
        stats[int(ids[a])] = (int(b - a), int(xs[a:b].min()), int(ys[a:b].min()), int(xs[a:b].max()), int(ys[a:b].max()))
    return stats


def _instance_ids(instance_keys) -> dict[int, str]:
    """{instance id: object key} with int ids, from either direction ({key: id} is accepted too)."""
    if instance_keys and isinstance(next(iter(instance_keys)), str):
        instance_keys = {int(v): k for k, v in instance_keys.items()}
    return {int(k): v for k, v in instance_keys.items()}


def _unoccluded_pixels(obj, camera, lbox, n_vis: int) -> tuple[int, str]:
    """The object's pixel count without occluders and how it was found: its projected part hulls,
    else the loose-box area (an overestimate); never below the pixels actually seen."""
    if obj.get("hulls"):
        n_full, _, _ = rasterize_hulls(obj["hulls"], camera)
        method = "hulls"
    else:
        n_full = (lbox[2] - lbox[0] + 1) * (lbox[3] - lbox[1] + 1) if lbox else 0
        method = "loose_box"
    return max(n_full, n_vis), method


def _truncation(ext, W: int, H: int) -> float:
    """The share of the projected 3D box's area outside the image (0 when nothing projects)."""
    if ext is None:
        return 0.0
    full_area = max((ext[2] - ext[0]) * (ext[3] - ext[1]), 1e-9)
    cu0, cv0 = max(ext[0], 0), max(ext[1], 0)
    cu1, cv1 = min(ext[2], W), min(ext[3], H)
    inside = max(cu1 - cu0, 0) * max(cv1 - cv0, 0)
    return float(np.clip(1 - inside / full_area, 0, 1))


def _occlusion(base: dict, obj, camera, n_vis: int, lbox, ext, W: int, H: int) -> dict:
    """Occlusion = 1 - visible / unoccluded pixels (1 for an object with no unoccluded pixel), and truncation."""
    n_full, method = _unoccluded_pixels(obj, camera, lbox, n_vis)
    ratio = 1.0 - n_vis / n_full if n_full > 0 else 1.0
    return {**base, "visible_pixels": n_vis, "unoccluded_pixels": int(n_full),
            "occlusion_ratio": round(float(ratio), 6), "truncation": round(_truncation(ext, W, H), 6),
            "method": method}


def _tight_box(base: dict, vis, iid: int, instance_seg, semantic_seg) -> dict:
    """The visible mask's box, with the class most of its pixels carry in the semantic image."""
    sem = semantic_seg[instance_seg == iid]
    sem_id = int(np.bincount(sem.astype(np.int64)).argmax())
    return {**base, "x_min": vis[1], "y_min": vis[2], "x_max": vis[3], "y_max": vis[4],
            "pixels": vis[0], "mask_semantic_id": sem_id}


def compute_annotations(instance_seg, semantic_seg, instance_keys, objects, camera) -> dict:
    """Annotations of every object that is visible or projects into the image.

    ``instance_keys``: {id: key} (a {key: id} dict is accepted too). Returns
    ``{"bounding_box_2d_tight", "bounding_box_2d_loose", "bounding_box_3d", "occlusion"}``,
    each JSON-able: ``{"data": [per-object dicts sorted by instance id], "camera": ...}``.
    """
    instance_seg = np.asarray(instance_seg)
    semantic_seg = np.asarray(semantic_seg)
    instance_keys = _instance_ids(instance_keys)
    W, H = int(camera["width"]), int(camera["height"])
    if instance_seg.shape != (H, W):
        raise ValueError(f"instance_segmentation is {instance_seg.shape}, camera says {(H, W)}")
    stats = _mask_stats(instance_seg)
    tight, loose, boxes3d, occl = [], [], [], []
    for iid in sorted(instance_keys):
        key = instance_keys[iid]
        obj = objects.get(key)
        if obj is None or "box3d" not in obj:
            continue
        cls = obj["class"]
        base = {"instance_id": iid, "key": key, "class": cls, "semantic_id": CLASS_IDS.get(cls, 0)}
        ext = projected_extent(box_corners(obj["box3d"]), camera)
        lbox = _pixel_box(ext, W, H) if ext is not None else None
        vis = stats.get(iid)
        if vis is None and lbox is None:
            continue   # neither visible nor in the field of view
        if vis:
            tight.append(_tight_box(base, vis, iid, instance_seg, semantic_seg))
        if lbox is not None:
            loose.append({**base, "x_min": lbox[0], "y_min": lbox[1], "x_max": lbox[2], "y_max": lbox[3]})
        occl.append(_occlusion(base, obj, camera, vis[0] if vis else 0, lbox, ext, W, H))
        boxes3d.append({**base, "world": {k: obj["box3d"][k] for k in ("center", "size", "yaw")},
                        "camera": box_in_camera(obj["box3d"], camera)})
    cam = {k: camera[k] for k in ("width", "height", "K", "world_to_camera") if k in camera}
    cam = json.loads(json.dumps(cam, default=lambda a: np.asarray(a).tolist()))
    return {"bounding_box_2d_tight": {"data": tight, "camera": cam},
            "bounding_box_2d_loose": {"data": loose, "camera": cam},
            "bounding_box_3d": {"data": boxes3d, "camera": cam},
            "occlusion": {"data": occl, "camera": cam}}


def write_annotations(out_dir, annotations: dict) -> list[Path]:
    """Write each annotation as ``<name>.json`` in out_dir (atomically); returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in sorted(annotations):
        p = out / ANNOTATION_FILES.get(name, f"{name}.json")
        atomic_write_text(p, json.dumps(annotations[name], indent=1, sort_keys=True) + "\n")
        paths.append(p)
    return paths


# ----------------------------------------------------------------------------- exports

def mask_to_rle(mask) -> dict:
    """Uncompressed COCO RLE (column-major run lengths, starting with a run of zeros)."""
    flat = np.asarray(mask, bool).ravel(order="F")
    change = np.nonzero(np.diff(flat.astype(np.int8)))[0] + 1
    bounds = np.r_[0, change, len(flat)]
    runs = np.diff(bounds).tolist()
    if flat[0]:
        runs = [0] + runs
    return {"counts": runs, "size": [int(mask.shape[0]), int(mask.shape[1])]}


def coco_categories() -> list[dict]:
    return [{"id": i, "name": name, "supercategory": "thing"} for i, (name, _) in enumerate(CLASSES)
            if name in THING_CLASSES]


def to_coco(images: list[dict]) -> dict:
    """COCO detection JSON. ``images``: [{"file_name", "annotations" (compute_annotations output),
    optional "instance_seg" (for RLE masks), optional "image_id"}]; boxes are the tight ones."""
    out_images, out_anns = [], []
    ann_id = 1
    for n, im in enumerate(images):
        ann = im["annotations"]
        cam = ann["bounding_box_2d_tight"]["camera"]
        image_id = int(im.get("image_id", n + 1))
        out_images.append({"id": image_id, "file_name": im["file_name"], "width": cam["width"], "height": cam["height"]})
        occ = {o["instance_id"]: o for o in ann["occlusion"]["data"]}
        seg = im.get("instance_seg")
        for t in ann["bounding_box_2d_tight"]["data"]:
            if t["class"] not in THING_CLASSES:
                continue
            w, h = t["x_max"] - t["x_min"] + 1, t["y_max"] - t["y_min"] + 1
            a = {"id": ann_id, "image_id": image_id, "category_id": t["semantic_id"],
                 "bbox": [t["x_min"], t["y_min"], w, h], "area": int(t["pixels"]), "iscrowd": 0,
                 "ledsim_key": t["key"],
                 "occlusion_ratio": occ.get(t["instance_id"], {}).get("occlusion_ratio", 0.0)}
            if seg is not None:
                a["segmentation"] = mask_to_rle(np.asarray(seg) == t["instance_id"])
            else:
                x0, y0, x1, y1 = t["x_min"], t["y_min"], t["x_max"] + 1, t["y_max"] + 1
                a["segmentation"] = [[x0, y0, x1, y0, x1, y1, x0, y1]]
            out_anns.append(a)
            ann_id += 1
    return {"info": {"description": "ledsim synthetic night driving", "version": "1.0"},
            "images": out_images, "annotations": out_anns, "categories": coco_categories()}


def to_kitti(annotations: dict, objects: dict | None = None, *, min_pixels: int = 1) -> str:
    """KITTI object label lines (type trunc occ alpha x1 y1 x2 y2 h w l x y z ry), visible objects."""
    tight = {t["instance_id"]: t for t in annotations["bounding_box_2d_tight"]["data"]}
    occ = {o["instance_id"]: o for o in annotations["occlusion"]["data"]}
    lines = []
    for b in annotations["bounding_box_3d"]["data"]:
        t = tight.get(b["instance_id"])
        if t is None or t["pixels"] < min_pixels:
            continue
        subtype = (objects or {}).get(b["key"], {}).get("subtype")
        typ = KITTI_SUBTYPES.get(subtype, KITTI_TYPES.get(b["class"], "Misc"))
        o = occ[b["instance_id"]]
        r = o["occlusion_ratio"]
        occ_level = 0 if r < 0.1 else 1 if r < 0.5 else 2
        l, w, h = b["camera"]["size"]
        x, y, z = b["camera"]["bottom_center"]
        ry = b["camera"]["yaw"]
        alpha = float(np.arctan2(np.sin(ry - np.arctan2(x, z)), np.cos(ry - np.arctan2(x, z))))
        lines.append(f"{typ} {o['truncation']:.2f} {occ_level} {alpha:.2f} "
                     f"{t['x_min']:.2f} {t['y_min']:.2f} {t['x_max'] + 1:.2f} {t['y_max'] + 1:.2f} "
                     f"{h:.2f} {w:.2f} {l:.2f} {x:.2f} {y:.2f} {z:.2f} {ry:.2f}")
    return "\n".join(lines) + ("\n" if lines else "")
