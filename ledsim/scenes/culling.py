"""Cull a frame's geometry that no camera ray and no lamp's shadow into the view can involve.

The rule (per convex *piece* of a shape: one tree crown blob, one window quad, one building box):
a piece is removed when

1. its bounding sphere lies wholly outside the camera's view pyramid (the image rectangle - the
   trainer's window's crop box when one is rendered - widened by ``margin_deg``): no camera ray can hit it, so
   depth, normals, segmentation, ``headlight_uv`` and everything directly seen stay bit-identical;
2. and, for every light source that casts shadows - each projector lamp of the scene, each
   emissive piece (lamp lenses, lit windows, signals: their bounding boxes) and the ego rig's lamps
   (their positions) - the sphere lies wholly outside the convex hull of that source and the view
   pyramid cut at ``far`` metres: no segment from the source to a visible point closer than ``far``
   crosses it, so no lamp's shadow in the view moves.

Emissive shapes are never touched, and a shape whose pieces would all go is kept whole (the
segmentation's instance numbers come from the scene's shape list). What the rule does *not*
preserve, and benchmarks/bench_cull.py measures against the image's noise: the ambient sky / fill
light that a culled piece blocked from, or bounced into, the view (ambient occlusion and one bounce
of ambient light), the one-bounce light of a lamp off a culled piece (a wall behind a street light
reflecting it into the view), and shadows falling farther than ``far``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

from .frame import ProceduralScene, mesh_pieces
from .spec import MeshShape

MARGIN_DEG = 2.0


@dataclass(frozen=True)
class View:
    """The camera's view pyramid: apex, camera-to-world (Mitsuba axes: x left, y up, z forward) and
    the image rectangle as tangents x_cv / z in [x0, x1], y_cv / z in [y0, y1] (OpenCV: x right, y down)."""
    camera_to_world: np.ndarray
    x0: float
    x1: float
    y0: float
    y1: float

    @classmethod
    def of_camera(cls, camera_to_world, K, width: int, height: int, crop_box=None) -> "View":
        """The full frame (``K`` of ``width`` x ``height``) or the part of it in ``crop_box``:
        (left, top, right, bottom) in its pixels, e.g. the trainer's window (``Window.crop_box``)."""
        u0, v0, u1, v1 = (0.0, 0.0, float(width), float(height)) if crop_box is None else map(float, crop_box)
        f, cx, cy = K[0, 0], K[0, 2], K[1, 2]
        return cls(np.asarray(camera_to_world, float), (u0 - cx) / f, (u1 - cx) / f, (v0 - cy) / f, (v1 - cy) / f)

    def to_camera(self, p):
        """World points -> camera-frame OpenCV coordinates (x right, y down, z forward)."""
        inv = np.linalg.inv(self.camera_to_world)
        q = np.asarray(p, float) @ inv[:3, :3].T + inv[:3, 3]
        return np.c_[-q[:, 0], -q[:, 1], q[:, 2]]

    def planes(self, margin_deg: float):
        """Inward unit normals (camera frame, through the apex) of the widened pyramid's four sides."""
        m = np.tan(np.radians(margin_deg))
        x0, x1, y0, y1 = self.x0 - m, self.x1 + m, self.y0 - m, self.y1 + m
        n = np.array([[1, 0, -x0], [-1, 0, x1], [0, 1, -y0], [0, -1, y1]], float)
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def corners(self, far: float, margin_deg: float) -> np.ndarray:
        """Apex + the four corners of the widened pyramid cut at depth ``far``, in the world."""
        m = np.tan(np.radians(margin_deg))
        cv = [[0, 0, 0]] + [[x * far, y * far, far] for x in (self.x0 - m, self.x1 + m) for y in (self.y0 - m, self.y1 + m)]
        cam = np.array(cv, float) * [-1, -1, 1]          # back to Mitsuba's camera axes
        return cam @ self.camera_to_world[:3, :3].T + self.camera_to_world[:3, 3]


@dataclass
class CullReport:
    triangles_before: int
    triangles_after: int
    by_class: dict          # class -> [before, after]

    @property
    def share_removed(self) -> float:
        return 1.0 - self.triangles_after / max(self.triangles_before, 1)


def _spheres(s: MeshShape):
    pieces = s.piece_ranges()
    v = s.vertices.astype(np.float64)
    lo = np.array([v[a:b].min(0) for a, b in pieces])
    hi = np.array([v[a:b].max(0) for a, b in pieces])
    return pieces, (lo + hi) / 2, np.linalg.norm(hi - lo, axis=1) / 2, lo, hi


def _box_corners(lo, hi) -> np.ndarray:
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def _outside_hull(points, centres, radii) -> np.ndarray:
    """True where a sphere lies wholly beyond one facet of the hull of ``points``."""
    eq = ConvexHull(points).equations          # n . x + d <= 0 inside, n unit
    return ((centres @ eq[:, :3].T + eq[:, 3]) > radii[:, None]).any(1)


def light_points(frame: ProceduralScene, ego_positions) -> list[np.ndarray]:
    """Each shadow-casting source as the points its hull with the view starts from."""
    out = [np.asarray(p.matrix, float)[:3, 3][None] for p in frame.lamps]
    out += [np.asarray(e, float)[None] for e in ego_positions]
    for s in frame.shapes:
        if s.emission is not None and len(s.faces):
            _, _, _, lo, hi = _spheres(s)
            out += [_box_corners(a, b) for a, b in zip(lo, hi)]
    return out


def cull_frame(frame: ProceduralScene, view: View, ego_positions=(), *, far: float | None = None,
               margin_deg: float = MARGIN_DEG) -> tuple[ProceduralScene, CullReport]:
    """``frame`` without the pieces the rule above removes (a new scene; ``frame`` is unchanged).
    ``far`` defaults to twice the largest distance from the camera of any finite piece."""
    apex = view.camera_to_world[:3, 3]
    shapes = [(s, *_spheres(s)) for s in frame.shapes]
    if far is None:
        far = 2.0 * max(float(np.max(np.linalg.norm(c - apex, axis=1) + r)) for _, _, c, r, _, _ in shapes
                        if np.all(r < 1e6))
    planes = view.planes(margin_deg)
    pyramid = view.corners(far, margin_deg)
    # candidates: non-emissive pieces outside the view pyramid; then keep those in a light's hull
    owner = np.concatenate([np.full(len(p), i) for i, (_, p, *_r) in enumerate(shapes)])
    centres = np.concatenate([c for _, _, c, _, _, _ in shapes])
    radii = np.concatenate([r for _, _, _, r, _, _ in shapes])
    emissive = np.array([shapes[i][0].emission is not None for i in owner])
    cand = ~emissive & ((view.to_camera(centres) @ planes.T) < -radii[:, None]).any(1)
    for pts in light_points(frame, ego_positions):
        idx = np.flatnonzero(cand)
        if not len(idx):
            break
        cand[idx[~_outside_hull(np.vstack([pyramid, pts]), centres[idx], radii[idx])]] = False
    new_shapes, by_class, before, after = [], {}, 0, 0
    for i, (s, pieces, *_r) in enumerate(shapes):
        keep = ~cand[owner == i]
        n_tri = len(s.faces)
        shape = s
        if not keep.all() and keep.any():
            shape = MeshShape.of(s.shape_id, mesh_pieces(s, [p for p, k in zip(pieces, keep) if k]), s.material, s.emission)
        new_shapes.append(shape)
        cls = s.shape_id.split(".")[0]
        b, a = by_class.get(cls, [0, 0])
        by_class[cls] = [b + n_tri, a + len(shape.faces)]
        before, after = before + n_tri, after + len(shape.faces)
    culled = dataclasses.replace(frame, shapes=new_shapes,
                                 info={**frame.info, "culled_triangles": before - after})
    return culled, CullReport(before, after, by_class)


def rig_view(frame: ProceduralScene, rig, crop_box=None) -> tuple[View, list[np.ndarray]]:
    """The view (``crop_box``: see :meth:`View.of_camera`) and ego-lamp positions of ``rig`` looking
    from the frame's camera."""
    cam = rig.camera
    view = View.of_camera(frame.camera_to_world, cam.intrinsics(), cam.width, cam.height, crop_box)
    lamps = [rig.hd_module, *rig.lamps.values()]
    return view, [rig.lamp_to_world(lamp, frame.camera_to_world)[:3, 3] for lamp in lamps]


def cull_for_rig(frame: ProceduralScene, rig, crop_box=None, **kw) -> tuple[ProceduralScene, CullReport]:
    view, ego = rig_view(frame, rig, crop_box)
    return cull_frame(frame, view, ego, **kw)


__all__ = ["View", "CullReport", "cull_frame", "cull_for_rig", "rig_view"]
