"""Anti-glare masking: switch off the HD-module pixels whose light would reach a road user.

An illumination spec takes a ``mask`` token next to its pattern (``checker1.0+mask``):

    mask[MARGIN][:CLASS,CLASS...]     e.g. mask, mask0.8, mask0.5:car,truck,bus

Every road user of the listed classes (default :data:`ROAD_USER_CLASSES`) is projected from the
HD lamp's pose into the module's pixel grid: the angular bounding rectangle (type-A H, V in the
lamp's axes) of its 3D box, grown by MARGIN degrees on every side (default
:data:`DEFAULT_MARGIN_DEG`), is mapped through the lens's inverse distortion (green channel, as
``headlight_uv`` does) to pixel coordinates, and every pixel whose footprint overlaps it is set
to 0. The margin covers the lens blur (sigma 0.15-0.25 deg on ``nsdd``: 0.6 deg is ~3 sigma at
the field centre) and a box that moves between frames; off pixels still emit the lens's contrast
floor.

The masked matrix depends on the frame (its road users), so it is made per frame by the renderer
(:mod:`ledsim.render.road_users`), never memoised across scenes.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ..errors import LedsimError
from ..photometry.model import dir_to_hv
from .emission import field_angle_deg

ROAD_USER_CLASSES = ("car", "truck", "bus", "motorcycle", "bicycle", "person", "rider")
DEFAULT_MARGIN_DEG = 0.6
EDGE_SAMPLES = 17   # points per box edge: elevation extremes of a box can lie inside an edge
_MASK_RE = re.compile(r"mask([0-9]*\.?[0-9]*)(?::([a-z_,]+))?")


@dataclass(frozen=True)
class MaskSpec:
    margin_deg: float = DEFAULT_MARGIN_DEG
    classes: tuple[str, ...] = ROAD_USER_CLASSES


def is_mask_token(token: str) -> bool:
    return re.match(r"mask(?![a-z_])", token) is not None


def parse_mask(token: str) -> MaskSpec:
    m = _MASK_RE.fullmatch(token)
    if not m:
        raise LedsimError(f"bad mask {token!r} (use mask, maskMARGIN or maskMARGIN:CLASS,CLASS, e.g. mask0.6:car,person)")
    margin = DEFAULT_MARGIN_DEG
    if m.group(1):
        try:
            margin = float(m.group(1))
        except ValueError:
            raise LedsimError(f"mask {token!r}: the margin must be a number of degrees") from None
        if not (np.isfinite(margin) and 0 <= margin <= 30):
            raise LedsimError(f"mask {token!r}: the margin must be 0-30 deg")
    classes = ROAD_USER_CLASSES
    if m.group(2):
        classes = tuple(c for c in m.group(2).split(",") if c)
        bad = [c for c in classes if c not in ROAD_USER_CLASSES]
        if bad or not classes:
            raise LedsimError(f"mask {token!r}: unknown road-user class(es) {', '.join(bad) or '(none)'} "
                              f"(known: {', '.join(ROAD_USER_CLASSES)})")
    return MaskSpec(margin, classes)


def lamp_hv(lamp_to_world: np.ndarray, points_world) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Type-A (H, V) in degrees and distance (m) of world points from a lamp whose projector frame
    (x left, y up, z forward, as ``SceneRenderer.lamp_to_world``) is ``lamp_to_world``."""
    m = np.asarray(lamp_to_world, float)
    rel = np.asarray(points_world, float) - m[:3, 3]
    local = rel @ m[:3, :3]                        # projector axes (rotation is orthonormal)
    iso = np.stack([local[..., 2], local[..., 0], local[..., 1]], axis=-1)   # x forward, y left, z up
    h, v = dir_to_hv(iso)
    return h, v, np.linalg.norm(rel, axis=-1)


def pixel_of_direction(module, h_deg, v_deg):
    """Continuous module pixel (u = column, v = row) whose light leaves in output direction (H, V):
    the lens's inverse distortion at 550 nm, then the module's angle grid."""
    h, v = np.asarray(h_deg, np.float64), np.asarray(v_deg, np.float64)
    theta = field_angle_deg(h, v)
    theta_src = module.lens.source_field_angle(theta, 550.0)
    scale = np.where(theta > 1e-6, theta_src / np.maximum(theta, 1e-6), 1.0)
    return module.angles_to_pixel(h * scale, v * scale)


def box_edge_points(corners) -> np.ndarray:
    """Points along the 12 edges of a box given by its 8 corners (ordered by sign bits x, y, z)."""
    c = np.asarray(corners, float)
    t = np.linspace(0.0, 1.0, EDGE_SAMPLES)[:, None]
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
    return np.concatenate([c[a] + t * (c[b] - c[a]) for a, b in edges])


def box_rectangle(lamp_to_world, corners, margin_deg: float):
    """(H0, H1, V0, V1) in the lamp's axes covering the box, grown by the margin; None if the box
    is entirely behind the lamp."""
    pts = box_edge_points(corners)
    local_z = (pts - np.asarray(lamp_to_world, float)[:3, 3]) @ np.asarray(lamp_to_world, float)[:3, 2]
    ahead = pts[local_z > 1e-6]
    if not len(ahead):
        return None
    h, v, _ = lamp_hv(lamp_to_world, ahead)
    return (float(h.min() - margin_deg), float(h.max() + margin_deg),
            float(v.min() - margin_deg), float(v.max() + margin_deg))


def rectangle_pixels(module, rect) -> tuple[int, int, int, int] | None:
    """Inclusive (col0, col1, row0, row1) of the pixels whose footprint overlaps an (H, V)
    rectangle of output directions; None if it misses the matrix."""
    h0, h1, v0, v1 = rect
    s = np.linspace(0.0, 1.0, 65)
    hs = np.concatenate([h0 + (h1 - h0) * s, np.full_like(s, h1), h1 - (h1 - h0) * s, np.full_like(s, h0)])
    vs = np.concatenate([np.full_like(s, v0), v0 + (v1 - v0) * s, np.full_like(s, v1), v1 - (v1 - v0) * s])
    u, w = pixel_of_direction(module, hs, vs)
    c0, c1 = int(np.floor(u.min())), int(np.ceil(u.max())) - 1
    r0, r1 = int(np.floor(w.min())), int(np.ceil(w.max())) - 1
    c0, c1, r0, r1 = max(c0, 0), min(c1, module.cols - 1), max(r0, 0), min(r1, module.rows - 1)
    if c0 > c1 or r0 > r1:
        return None
    return c0, c1, r0, r1


def mask_matrix(module, lamp_to_world, boxes_corners, margin_deg: float = DEFAULT_MARGIN_DEG) -> np.ndarray:
    """(rows, cols) bool: True where a pixel's light would reach one of the boxes (8 world corners each)."""
    out = np.zeros(module.shape, bool)
    for corners in boxes_corners:
        rect = box_rectangle(lamp_to_world, corners, margin_deg)
        px = rectangle_pixels(module, rect) if rect is not None else None
        if px is not None:
            c0, c1, r0, r1 = px
            out[r0:r1 + 1, c0:c1 + 1] = True
    return out


def apply_mask(control: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return np.where(mask, 0.0, np.asarray(control, np.float32)).astype(np.float32)
