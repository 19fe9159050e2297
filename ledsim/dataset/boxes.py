"""2D / 3D boxes and occlusion for one frame.

For procedural frames ``ledsim.scenes.annotations`` (exact, from the assets' convex hulls and
3D boxes in the scene's sidecar) is used; for fixed XML scenes this module's fallback: tight 2D boxes from the instance mask, loose 2D and 3D boxes from the world-space
bounding boxes of each object's shapes, and the occlusion ratio
``1 - visible pixels / pixels of the projected part boxes`` (an estimate: a part's axis-aligned
box is larger than the part, so rotated objects read as somewhat more occluded).

Every value is rounded so the JSON is the same bytes on every run.
"""
from __future__ import annotations

import numpy as np

from ..scenes.annotations import compute_annotations
from ..semantics import CLASS_IDS, THING_CLASSES


def _r(x, nd=4):
    return float(round(float(x), nd))


def frame_annotations(record, objects: dict | None = None) -> dict:
    """modality -> JSON-ready dict for bounding_box_2d_tight / _loose, bounding_box_3d, occlusion
    of a :class:`~ledsim.render.record.RenderRecord`.

    ``objects``: the procedural frame's sidecar objects (3D boxes and part hulls); then
    ``ledsim.scenes.annotations.compute_annotations`` gives exact boxes and occlusion.
    """
    if objects is not None:
        cam, gt = record.camera, record.ground_truth   # the window's pixels when rendering a window
        camera = {"width": cam.width, "height": cam.height, "K": cam.K.tolist(),
                  "camera_to_world": cam.camera_to_world_opencv.tolist(),
                  "world_to_camera": cam.world_to_camera_opencv.tolist()}
        return compute_annotations(gt.instance, gt.semantic, gt.instance_keys, objects, camera)
    return fallback_annotations(record)


def _object_boxes(record) -> dict[int, list[tuple[np.ndarray, np.ndarray]]]:
    """instance id -> world AABBs (min, max) of its shapes."""
    number_of = {key: num for num, key in record.ground_truth.instance_keys.items()}
    out: dict[int, list] = {}
    for key, _cls, lo, hi in record.shapes.of_classes(THING_CLASSES):
        num = number_of.get(key)
        if num is not None:
            out.setdefault(num, []).append((lo, hi))
    return out


def _corners(lo, hi) -> np.ndarray:
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def _to_camera(world_to_cam: np.ndarray, points: np.ndarray) -> np.ndarray:
    return (world_to_cam[:3, :3] @ points.T).T + world_to_cam[:3, 3]


def _box_3d(base: dict, parts, world_to_cam) -> dict:
    lo = np.min([p[0] for p in parts], axis=0)
    hi = np.max([p[1] for p in parts], axis=0)
    corners_c = _to_camera(world_to_cam, _corners(lo, hi))
    return {**base, "world_min": [_r(v) for v in lo], "world_max": [_r(v) for v in hi],
            "corners_camera": [[_r(v) for v in c] for c in corners_c]}


def _project_parts(parts, world_to_cam, K, w: int, h: int):
    """(silhouette mask, projected corners of the parts in front (k, 2) or None, every part in front):
    the union of the projected part boxes' hulls is the unoccluded silhouette."""
    # heavy (matplotlib, qhull): loaded only when a frame has part hulls to rasterise
    from matplotlib.path import Path as MplPath
    from scipy.spatial import ConvexHull, QhullError

    silhouette = np.zeros((h, w), bool)
    in_front = True
    pts_all = []
    for plo, phi in parts:
        pc = _to_camera(world_to_cam, _corners(plo, phi))
        if (pc[:, 2] <= 0.05).any():
            in_front = False
            continue
        uv = (K @ pc.T).T
        uv = uv[:, :2] / uv[:, 2:3]
        pts_all.append(uv)
        x0, y0 = np.floor(uv.min(axis=0)).astype(int)
        x1, y1 = np.ceil(uv.max(axis=0)).astype(int)
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
        if x0 >= x1 or y0 >= y1:
            continue
        try:
            hull = uv[ConvexHull(uv).vertices]
        except (QhullError, ValueError):
            continue
        gx, gy = np.meshgrid(np.arange(x0, x1) + 0.5, np.arange(y0, y1) + 0.5)
        inside = MplPath(hull).contains_points(np.c_[gx.ravel(), gy.ravel()]).reshape(gx.shape)
        silhouette[y0:y1, x0:x1] |= inside
    return silhouette, (np.concatenate(pts_all) if pts_all else None), in_front


def _loose_box(base: dict, uv: np.ndarray, in_front: bool, w: int, h: int) -> dict | None:
    x_min, y_min = np.clip(uv.min(axis=0), 0, [w - 1, h - 1])
    x_max, y_max = np.clip(uv.max(axis=0), 0, [w - 1, h - 1])
    if not (x_min < x_max and y_min < y_max):
        return None
    return {**base, "x_min": _r(x_min, 2), "y_min": _r(y_min, 2), "x_max": _r(x_max, 2), "y_max": _r(y_max, 2),
            "truncated": bool(not in_front or (uv < 0).any() or (uv[:, 0] > w).any() or (uv[:, 1] > h).any())}


def fallback_annotations(record) -> dict:
    cam, gt = record.camera, record.ground_truth   # the window's pixels when rendering a window
    w, h = cam.width, cam.height
    K = np.asarray(cam.K, float)
    world_to_cam = cam.world_to_camera_opencv
    boxes = _object_boxes(record)
    ids = sorted(set(boxes) | {int(i) for i in np.unique(gt.instance) if i and int(i) in gt.instance_classes
                               and gt.instance_classes[int(i)] in THING_CLASSES})
    tight, loose, box3d, occl = [], [], [], []
    for num in ids:
        cls = gt.instance_classes.get(num, "unlabeled")
        base = {"instance_id": num, "instance": gt.instance_keys.get(num, ""), "class": cls,
                "semantic_id": CLASS_IDS.get(cls, 0)}
        mask = gt.instance == num
        visible = int(mask.sum())
        if visible:
            ys, xs = np.nonzero(mask)
            tight.append({**base, "x_min": int(xs.min()), "y_min": int(ys.min()), "x_max": int(xs.max()),
                          "y_max": int(ys.max()), "pixels": visible})
        parts = boxes.get(num, [])
        if not parts:
            continue
        box3d.append(_box_3d(base, parts, world_to_cam))
        silhouette, uv, in_front = _project_parts(parts, world_to_cam, K, w, h)
        box = None if uv is None else _loose_box(base, uv, in_front, w, h)
        if box is not None:
            loose.append(box)
        area = int(silhouette.sum())
        ratio = None if area == 0 else _r(min(max(1.0 - visible / area, 0.0), 1.0))
        occl.append({**base, "visible_pixels": visible, "silhouette_pixels": area, "occlusion_ratio": ratio})
    meta = {"source": "ledsim.dataset.boxes fallback", "image": [w, h]}
    return {
        "bounding_box_2d_tight": {**meta, "boxes": tight},
        "bounding_box_2d_loose": {**meta, "boxes": loose},
        "bounding_box_3d": {**meta, "frame": "world (z up); corners in the OpenCV camera frame", "boxes": box3d},
        "occlusion": {**meta, "objects": occl},
    }
