"""The scene description: what a scene holds, in memory, before any Mitsuba object exists.

A :class:`SceneSpec` is built by the procedural maps (:func:`ledsim.scenes.frame.generate_frame`
returns a :class:`~ledsim.scenes.frame.ProceduralScene`, a SceneSpec that also knows its map,
seed and index) or read from a user's Mitsuba XML scene (:meth:`SceneSpec.from_xml`, with its
``<scene>.labels.json`` sidecar). Two views are made of it, never a second description:

* ``ledsim.render.scene.build_scene`` turns it into a Mitsuba scene with ``mi.load_dict``
  (meshes straight from the arrays, no file in between);
* ``ledsim.scenes.export`` writes it as plain-Mitsuba XML + PLY + labels for users.

A user's XML scene may hold any Mitsuba plugin (spheres, OBJ files, textured BSDFs), so its
spec keeps the XML as the source of its shapes and emitters (:class:`XmlScene`) and carries what
ledsim adds: the labels and objects of the sidecar, read once here.

Precision: the exported XML writes matrices with 9 significant digits (enough to give back every
float32 exactly) and colours, weights and scalars with 6. The in-memory load rounds to the same
digits (:func:`rounded`), so a scene loaded from its description and the same scene loaded from
its export are the same Mitsuba scene bit for bit (tests/test_scenes.py checks every parameter).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..camera.sky import split_ambient
from ..semantics import ShapeLabel, read_sidecar

MATRIX_DIGITS = 9   # significant digits of a matrix entry in the exported XML
VALUE_DIGITS = 6    # ... of a colour component, weight or scalar
LENS_SAMPLING_WEIGHT = 0.003  # area-emitting lenses: visible glare, little light -> few NEE samples


def ambient_weight(lux: float) -> float:
    """Light-sampling weight of the ambient emitter (more ambient, more samples)."""
    return round(0.25 + 0.15 * float(lux), 4)


def fmt(values, digits: int = VALUE_DIGITS, sep: str = ", ") -> str:
    """Numbers as the exported XML writes them."""
    return sep.join(f"{x:.{digits}g}" for x in np.asarray(values, float).ravel())


def rounded(values, digits: int = VALUE_DIGITS):
    """What the exported XML gives back when Mitsuba parses it: ``values`` through :func:`fmt`."""
    a = np.asarray(values, float)
    out = np.array([float(f"{x:.{digits}g}") for x in a.ravel()]).reshape(a.shape)
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class MeshShape:
    """A triangle mesh with its material: one Mitsuba shape, one PLY file when exported."""
    shape_id: str              # <class>.<instance>[.<part>] (ledsim.semantics)
    vertices: np.ndarray       # (n, 3) float32, world metres: exactly the exported PLY's values
    faces: np.ndarray          # (m, 3) int32 vertex indices
    material: str              # a name of ledsim.scenes.materials.MATERIALS
    emission: tuple | None = None   # area light: linear-RGB radiance, cd/m^2
    # convex pieces as (start, stop) vertex ranges (ledsim.scenes.geometry.mesh), what culling
    # removes one by one; None: the whole mesh is one piece. Never exported: not in XML, PLY or hash.
    pieces: tuple | None = None

    @classmethod
    def of(cls, shape_id: str, mesh, material: str, emission=None) -> "MeshShape":
        """From any mesh with ``vertices`` / ``faces`` (a trimesh, its ``metadata["pieces"]`` if
        any): float32 / int32 copies."""
        pieces = getattr(mesh, "metadata", {}).get("pieces")
        return cls(shape_id, np.ascontiguousarray(mesh.vertices, np.float32),
                   np.ascontiguousarray(mesh.faces, np.int32), material, emission,
                   None if pieces is None else tuple((int(a), int(b)) for a, b in pieces))

    def piece_ranges(self) -> tuple:
        """The convex pieces' vertex ranges (the whole mesh when it has none recorded)."""
        return self.pieces if self.pieces is not None else ((0, len(self.vertices)),)


@dataclass(frozen=True)
class Lamp:
    """A photometric emitter of the scene (another road user's lamp, a street light): a Mitsuba
    projector whose texture is the candela distribution of ``kind`` (ledsim.scenes.lights)."""
    emitter_id: str
    kind: str                  # "low_beam" | "tail" | "street"
    matrix: np.ndarray         # lamp frame (x left, y up, z forward) -> world, 4x4
    scale: float = 1.0         # intensity multiplier
    weight: float = 1.0        # light-sampling weight


@dataclass(frozen=True)
class XmlScene:
    """A user's Mitsuba XML file, the source of its scene's shapes and emitters."""
    path: str
    params: dict = field(default_factory=dict)   # XML <default> parameters


@dataclass
class SceneSpec:
    """Shapes, lamps, camera, ambient and objects of one scene (see the module doc)."""
    name: str                                   # how records name the scene
    shapes: list[MeshShape] = field(default_factory=list)
    lamps: list[Lamp] = field(default_factory=list)
    camera_to_world: np.ndarray | None = None   # Mitsuba camera axes (x left, y up, z forward) -> world
    ambient_lux: float = 0.0                    # horizontal illuminance of the scene's own sky
    sky: object = None                          # a camera.sky.NightSky; None: uniform sky of radiance lux / pi
    objects: dict = field(default_factory=dict)  # object key -> class, 3D box, hulls (world frame)
    shape_labels: dict[str, ShapeLabel] = field(default_factory=dict)   # explicit labels (sidecar)
    xml: XmlScene | None = None                 # set: shapes and emitters come from this XML file

    @classmethod
    def from_xml(cls, path, params: dict | None = None) -> "SceneSpec":
        """A user's XML scene and its ``<scene>.labels.json`` sidecar (labels and objects)."""
        sidecar = read_sidecar(path)
        return cls(str(path), objects=sidecar.objects, shape_labels=sidecar.labels,
                   xml=XmlScene(str(path), dict(params or {})))

    def title(self) -> str:
        """What the exported XML's header comment says the scene is."""
        return f"name={self.name}"

    @property
    def fill_lux(self) -> float:
        """The hidden fill's share of the ambient (all of it for the uniform sky)."""
        return split_ambient(self.ambient_lux, self.sky)[1] if self.sky else float(self.ambient_lux)

