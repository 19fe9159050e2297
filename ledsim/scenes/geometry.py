"""Mesh building blocks (trimesh + numpy) and a deterministic binary PLY writer.

Local asset frame: x forward, y left, z up, origin on the ground under the object's centre.
Every part is a convex solid (box, cylinder, icosphere, convex hull) so that the union of the
parts' convex hulls *is* the object: annotations use these hulls as the unoccluded silhouette.
"""
from __future__ import annotations

import functools

import numpy as np
import trimesh

_NO_PROCESS = dict(process=False)


def mesh(vertices, faces, pieces=None) -> trimesh.Trimesh:
    """A mesh that remembers its convex pieces (vertex index ranges) in ``metadata['pieces']``."""
    m = trimesh.Trimesh(np.asarray(vertices, np.float64).reshape(-1, 3), np.asarray(faces, np.int64).reshape(-1, 3),
                        **_NO_PROCESS)
    m.metadata["pieces"] = list(pieces) if pieces is not None else [(0, len(m.vertices))]
    return m


def piece_vertices(m: trimesh.Trimesh) -> list[np.ndarray]:
    """The vertex set of each convex piece of ``m``."""
    return [m.vertices[a:b] for a, b in m.metadata.get("pieces", [(0, len(m.vertices))]) if b > a]


def box(size, center=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    l, w, h = size
    cx, cy, cz = center
    v = np.array([[x, y, z] for x in (-l / 2, l / 2) for y in (-w / 2, w / 2) for z in (-h / 2, h / 2)])
    v += (cx, cy, cz)
    f = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
         [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    return mesh(v, f)


def hull(points) -> trimesh.Trimesh:
    m = trimesh.convex.convex_hull(np.asarray(points, float))
    return mesh(m.vertices, m.faces)


@functools.lru_cache(maxsize=None)
def _unit_cylinder(sections):
    m = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=sections)
    v = np.array(m.vertices)
    v[:, 2] += 0.5   # z from 0 to 1
    return v, np.array(m.faces)


@functools.lru_cache(maxsize=None)
def _unit_sphere(subdivisions):
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    return np.array(m.vertices), np.array(m.faces)


def _frame_z(d):
    """Rotation taking +z to unit vector d."""
    z = d / np.linalg.norm(d)
    a = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def cylinder(radius, p0, p1, sections=12) -> trimesh.Trimesh:
    p0 = np.asarray(p0, float)
    d = np.asarray(p1, float) - p0
    length = float(np.linalg.norm(d))
    v, f = _unit_cylinder(sections)
    v = v * (radius, radius, max(length, 1e-6))
    return mesh(v @ _frame_z(d if length > 0 else np.array([0, 0, 1.0])).T + p0, f)


def wheel(radius, width, center, sections=14) -> trimesh.Trimesh:
    cx, cy, cz = center
    return cylinder(radius, (cx, cy - width / 2, cz), (cx, cy + width / 2, cz), sections)


def sphere(radius, center, subdivisions=1) -> trimesh.Trimesh:
    v, f = _unit_sphere(subdivisions)
    return mesh(v * radius + np.asarray(center, float), f)


def quads(centers, normal, u_axis, size_u, size_v, offset=0.02) -> trimesh.Trimesh:
    """Many rectangles (two triangles each) in one mesh: windows on a facade."""
    c = np.asarray(centers, float).reshape(-1, 3)
    n = np.asarray(normal, float)
    u = np.asarray(u_axis, float)
    v = np.cross(n, u)
    c = c + offset * n
    du, dv = u * size_u / 2, v * size_v / 2
    verts = np.stack([c - du - dv, c + du - dv, c + du + dv, c - du + dv], axis=1).reshape(-1, 3)
    base = 4 * np.arange(len(c))[:, None]
    faces = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]], axis=1).reshape(-1, 3)
    return mesh(verts, faces, [(4 * i, 4 * i + 4) for i in range(len(c))])


def ribbon(points_xy, off_a, off_b, z=0.0, normals_xy=None) -> trimesh.Trimesh:
    """Flat strip between lateral offsets off_a < off_b (left positive) along a polyline."""
    p = np.asarray(points_xy, float)
    n = polyline_normals(p) if normals_xy is None else normals_xy
    a = p + off_a * n
    b = p + off_b * n
    k = len(p)
    verts = np.vstack([np.c_[a, np.full(k, z)], np.c_[b, np.full(k, z)]])
    i = np.arange(k - 1)
    faces = np.concatenate([np.stack([i, i + 1, k + i + 1], 1), np.stack([i, k + i + 1, k + i], 1)])
    return mesh(verts, faces)  # materials are two-sided: winding does not matter


def wall_strip(points_xy, offset, z0, z1, thickness=0.05, normals_xy=None) -> trimesh.Trimesh:
    """Thin vertical band (guardrail beam, noise wall, fence rail) along a polyline."""
    p = np.asarray(points_xy, float)
    n = polyline_normals(p) if normals_xy is None else normals_xy
    parts = []
    for j in range(len(p) - 1):
        a = p[j] + offset * n[j]
        b = p[j + 1] + offset * n[j + 1]
        d = b - a
        length = float(np.hypot(*d))
        if length < 1e-6:
            continue
        yaw = float(np.arctan2(d[1], d[0]))
        m = box((length, thickness, z1 - z0), (0, 0, 0))
        parts.append(transformed(m, pose((a + b) / 2, (z0 + z1) / 2, yaw)))
    return concat(parts)


def polyline_normals(p) -> np.ndarray:
    p = np.asarray(p, float)
    t = np.gradient(p, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    return np.c_[-t[:, 1], t[:, 0]]


def pose(xy, z, yaw) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    m[:3, 3] = (xy[0], xy[1], z)
    return m


def transformed(m: trimesh.Trimesh, matrix) -> trimesh.Trimesh:
    matrix = np.asarray(matrix, float)
    v = m.vertices @ matrix[:3, :3].T + matrix[:3, 3]
    return mesh(v, m.faces, m.metadata.get("pieces"))


def concat(meshes) -> trimesh.Trimesh:
    meshes = [m for m in meshes if m is not None and len(m.faces)]
    if not meshes:
        return mesh(np.zeros((0, 3)), np.zeros((0, 3), int))
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    v = np.vstack([m.vertices for m in meshes])
    f = np.vstack([m.faces + o for m, o in zip(meshes, offsets)])
    pieces = [(a + o, b + o) for m, o in zip(meshes, offsets) for a, b in m.metadata.get("pieces", [(0, len(m.vertices))])]
    return mesh(v, f, pieces)


def ply_bytes(vertices, faces) -> bytes:
    """Binary little-endian PLY (float32 xyz, int32 triangles): deterministic, no comments."""
    v = np.ascontiguousarray(vertices, dtype="<f4")
    f = np.ascontiguousarray(faces, dtype="<i4")
    header = ("ply\nformat binary_little_endian 1.0\n"
              f"element vertex {len(v)}\nproperty float x\nproperty float y\nproperty float z\n"
              f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n").encode("ascii")
    faces = np.empty(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    faces["n"] = 3
    faces["i"] = f
    return header + v.tobytes() + faces.tobytes()
