"""User meshes placed by the randomizer.

Folder layout (``--assets DIR``)::

    DIR/<class>/<name>.obj|.ply|.glb|.gltf|.stl     any mesh trimesh can read
    DIR/<class>/<name>.json                         optional placement/material settings

``<class>`` is a class of :data:`ledsim.semantics.CLASSES` (``car``, ``person``, ``traffic_sign``...).
The JSON may hold (defaults in brackets): ``scale`` [1], ``up`` ["z"; "y" for glTF], ``forward``
["x": the axis the object faces after the up-conversion; one of x, -x, y, -y], ``rgb`` [[0.3, 0.3, 0.3]]
(a glossy ``roughplastic`` of that colour), ``place`` ["road" for vehicles, "sidewalk" for people,
"roadside" otherwise], ``count`` [[0, 1]: objects per frame, inclusive]. The mesh is re-centred so
that its footprint is centred on the origin and it stands on z = 0.
"""
from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import LedsimError
from ..semantics import CLASS_IDS
from . import geometry as g
from .assets import Asset, Part
from .maps import CURB_H
from .materials import paint

MESH_EXT = (".obj", ".ply", ".glb", ".gltf", ".stl", ".off")
VEHICLES = {"car", "truck", "bus", "motorcycle", "bicycle"}
MAX_HULL_PIECES = 48


@dataclass(frozen=True)
class UserAsset:
    cls: str
    name: str
    path: str
    scale: float
    up: str
    forward: str
    rgb: tuple
    place: str
    count: tuple


def scan(folder) -> list[UserAsset]:
    folder = Path(folder)
    if not folder.is_dir():
        raise LedsimError("asset folder not found", source=str(folder))
    out = []
    for cdir in sorted(p for p in folder.iterdir() if p.is_dir()):
        cls = cdir.name
        for mpath in sorted(p for p in cdir.iterdir() if p.suffix.lower() in MESH_EXT):
            if cls not in CLASS_IDS or cls in ("unlabeled", "sky"):
                raise LedsimError(f"unknown class folder {cls!r} (known: {', '.join(CLASS_IDS)})", source=str(cdir))
            cfg = {}
            side = mpath.with_suffix(".json")
            if side.exists():
                try:
                    cfg = json.loads(side.read_text(encoding="utf-8"))
                except ValueError as exc:
                    raise LedsimError(f"malformed JSON ({exc})", source=str(side)) from None
            place = cfg.get("place", "road" if cls in VEHICLES else "sidewalk" if cls in ("person",) else "roadside")
            if place not in ("road", "sidewalk", "roadside"):
                raise LedsimError(f"place must be road, sidewalk or roadside, not {place!r}", source=str(side))
            count = cfg.get("count", [0, 1])
            out.append(UserAsset(cls, mpath.stem, str(mpath), float(cfg.get("scale", 1.0)),
                                 cfg.get("up", "y" if mpath.suffix.lower() in (".glb", ".gltf") else "z"),
                                 cfg.get("forward", "x"), tuple(cfg.get("rgb", (0.3, 0.3, 0.3))), place,
                                 (int(count[0]), int(count[1]))))
    return out


@functools.lru_cache(maxsize=64)
def _load_mesh(path: str, scale: float, up: str, forward: str, mtime: float):
    import trimesh
    try:
        m = trimesh.load(path, force="mesh")
    except Exception as exc:
        raise LedsimError(f"trimesh cannot read the mesh ({exc})", source=path) from None
    if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
        raise LedsimError("no triangles in the mesh", source=path)
    v = np.asarray(m.vertices, float) * scale
    if up == "y":
        v = v[:, [0, 2, 1]] * [1, -1, 1]   # (x, y, z)_yup -> (x, -z, y): rotate +90 deg about x
    rot = {"x": 0.0, "-x": np.pi, "y": -np.pi / 2, "-y": np.pi / 2}.get(forward)
    if rot is None:
        raise LedsimError(f"forward must be x, -x, y or -y, not {forward!r}", source=path)
    c, s = np.cos(rot), np.sin(rot)
    v = v @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
    lo, hi = v.min(0), v.max(0)
    v -= [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]
    faces = np.asarray(m.faces)
    # convex pieces for the occlusion silhouette: connected components' hull vertices
    comp = trimesh.graph.connected_component_labels(m.face_adjacency, node_count=len(faces))
    sizes = np.bincount(comp)
    keep = np.argsort(-sizes, kind="stable")[:MAX_HULL_PIECES]
    pieces = []
    for k in sorted(keep):
        idx = np.unique(faces[comp == k])
        try:
            pieces.append(np.asarray(trimesh.convex.convex_hull(v[idx]).vertices))
        except Exception:  # degenerate (flat) component: it adds no silhouette area
            continue
    return v, faces, pieces


def build(asset: UserAsset) -> Asset:
    v, faces, pieces = _load_mesh(asset.path, asset.scale, asset.up, asset.forward, Path(asset.path).stat().st_mtime)
    # main mesh for rendering + invisible-to-rendering convex pieces travel in metadata
    m = g.mesh(v, faces)
    hull_mesh = g.concat([g.hull(p) for p in pieces])
    m.metadata["hull_pieces"] = hull_mesh
    return Asset(asset.cls, f"user:{asset.name}", [Part("mesh", m, paint(asset.rgb))], meta={"source": asset.path})


def place_user_assets(b, assets: list[UserAsset]):
    """Place the user's assets near the ego (``b``: a frame.SceneBuilder), drawing from its generator."""
    rng, road, s_ego, direction = b.rng, b.ego.road, b.ego.s, b.ego.direction
    for ua in assets:
        lo, hi = ua.count
        for _ in range(int(rng.integers(lo, hi + 1))):
            asset = build(ua)
            s = s_ego + direction * rng.uniform(8, 80)
            if ua.place == "road":
                off, d2, z = road.lane_offset(int(rng.integers(road.lanes))), int(rng.choice([1, -1])), 0.0
            elif ua.place == "sidewalk":
                off, d2 = road.kerb + rng.uniform(0.4, max(road.sidewalk - 0.4, 0.5)), int(rng.choice([1, -1]))
                z = CURB_H if road.sidewalk > 0 else road.roadside_z
            else:
                off, d2 = road.kerb + 1.0, -direction
                z = CURB_H if road.sidewalk > 0 else road.roadside_z
            b.try_place([asset], road, s, off, d2, z)
