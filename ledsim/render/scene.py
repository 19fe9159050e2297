"""Turn a scene description into one Mitsuba scene with the ego rig added.

The description (:class:`ledsim.scenes.spec.SceneSpec`) comes in memory from a procedural map or
from a user's XML file. In memory, every mesh becomes an ``mi.Mesh`` filled from its arrays and
every material, lamp and sky a ``mi.load_dict`` entry (no file written or read). A user's XML
loads with ``optimize=False`` (merging meshes would lose per-object ids); its shapes, own emitters
(street lamps, area lights), environment and integrator are handed, as already-built objects, to
the same assembly. The assembled scene also holds the rig's camera and one projector per lamp.
Lamps are switched per illumination through ``mi.traverse`` (texture, scale, sampling weight):
one load, no recompilation between illuminations.

Shape and emitter order are those of the description (= the exported XML's), so the in-memory
scene and its export are the same scene, bit for bit (tests/test_scenes.py).
"""
from __future__ import annotations

import functools
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..camera.fill import PLUGIN, register
from ..camera.sky import ENVMAP_TO_WORLD, SKY_SAMPLING_WEIGHT, ambient_emitter_dicts
from ..errors import LedsimError
from ..photometry.projector import projector_dict
from ..scenes.export import MAX_DEPTH
from ..scenes.lights import lamp_texture
from ..scenes.materials import bsdf_dict, procedural_materials
from ..scenes.spec import LENS_SAMPLING_WEIGHT, Lamp, MATRIX_DIGITS, MeshShape, SceneSpec, ambient_weight, rounded
from ..semantics import ShapeLabel, resolve_labels
from .settings import RenderSettings
from .structure import PAD_DEPTH_M, PAD_FACES, PAD_TRIANGLE, Padding, padding


@dataclass
class LoadedScene:
    scene: object                   # mi.Scene with the rig
    sensor: object                  # the rig camera
    camera_to_world: np.ndarray     # Mitsuba camera axes -> world, 4x4
    shape_ids: list[str]            # the user's shape ids
    key_to_id: dict[str, str]       # id in the assembled scene -> the user's shape id
    labels: dict[str, ShapeLabel]
    has_environment: bool
    source: str                     # the XML path, or the description's name
    spec: SceneSpec                 # what was loaded (objects, identity)


def _one_line(exc: Exception) -> str:
    text = str(exc).strip().splitlines()
    msg = text[-1] if text else type(exc).__name__
    # mitsuba prefixes "[xml.cpp:123] Error while loading ..." - keep the informative tail
    return re.sub(r"^\[[^\]]*\]\s*", "", msg)[:400]


def _check_xml(path: Path) -> ET.Element:
    if not path.is_file():
        raise LedsimError("scene file not found", source=str(path))
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise LedsimError(f"malformed XML ({exc})", source=str(path)) from None
    except OSError as exc:
        raise LedsimError(f"cannot read scene ({exc.strerror})", source=str(path)) from None
    if root.tag != "scene":
        raise LedsimError(f"not a Mitsuba scene (root element <{root.tag}>, expected <scene>)", source=str(path))
    return root


def to_scalar_transform(matrix: np.ndarray):
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    return mi.ScalarTransform4f(np.asarray(matrix, dtype=np.float64).tolist())


def parsed_transform(matrix: np.ndarray):
    """The transform Mitsuba's XML parser makes of ``<matrix value="...">`` as ledsim.scenes.export
    writes it: 9 significant digits, composed in double precision onto the identity (the inverse's
    signed zeros included), then handed to the plugin."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    return mi.ScalarTransform4d(rounded(matrix, MATRIX_DIGITS).tolist()) @ mi.ScalarTransform4d()


def transform_matrix(transform) -> np.ndarray:
    return np.array(transform.matrix, dtype=np.float64).reshape(4, 4)


def load_user_scene(path: str | Path, params: dict | None = None):
    """Parse + load the user's scene; every failure is a one-line LedsimError naming the file."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    path = Path(path)
    _check_xml(path)
    register()  # ledsim's night-sky scenes use the hidden-fill emitter
    resolver = mi.file_resolver()
    parent = str(path.resolve().parent)
    if parent not in [str(p) for p in resolver]:
        resolver.prepend(parent)
    try:
        import drjit as dr   # with Mitsuba: loaded only where a render runs

        # parallel loading with a one-thread drjit pool deadlocks on multi-file scenes
        return mi.load_file(str(path), parallel=dr.thread_count() > 1, optimize=False,
                            **{k: str(v) for k, v in (params or {}).items()})
    except Exception as exc:  # mitsuba raises RuntimeError / ValueError with C++ context
        raise LedsimError(f"Mitsuba cannot load the scene: {_one_line(exc)}", source=str(path)) from None


class _Assembly:
    """The entries of the assembled scene's ``load_dict``, in order: shapes first, then emitters."""

    def __init__(self):
        self.entries: dict = {"type": "scene"}
        self.shape_ids: list[str] = []
        self.key_to_id: dict[str, str] = {}
        self.has_env = False

    def add_shape(self, shape_id: str, shape) -> None:
        key = shape_id.replace(".", "__")  # load_dict reserves '.' for parameter paths
        while key in self.entries:
            key += "_"
        self.entries[key] = shape
        self.shape_ids.append(shape_id)
        self.key_to_id[key] = shape_id


def _xml_entries(spec: SceneSpec, out: _Assembly):
    """A user's XML scene: its shapes and non-area emitters as built objects; returns the
    scene's sensor pose (or None) and its integrator."""
    user = load_user_scene(spec.xml.path, spec.xml.params)
    for i, shape in enumerate(user.shapes()):
        out.add_shape(shape.id() or f"_unnamed_{i}", shape)
    for i, emitter in enumerate(user.emitters()):
        if emitter.get_shape() is not None:
            continue  # area lights travel with their shape
        out.has_env |= emitter.is_environment()
        out.entries[f"_user_emitter_{i}"] = emitter
    sensors = user.sensors()
    return (transform_matrix(sensors[0].world_transform()) if sensors else None), user.integrator()


@functools.lru_cache(maxsize=None)
def _bsdf(variant: str, material: str):
    """One BSDF object per material and variant, shared by every mesh of every scene of the
    process: a material's name fixes its values (scenes/materials.py), a render never changes a
    BSDF, and a rough plastic precomputes tables on creation (what that costs: docs/scenes.md)."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    return mi.load_dict(bsdf_dict(material))


def warm_materials(variant: str, materials) -> None:
    """Create the BSDF objects of ``materials`` now. drjit's virtual calls dispatch over every live
    BSDF of the process, so a material first met by a later frame changes the render kernels of
    every frame after it (render/structure.py); a material made before the first render does not."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    mi.set_variant(variant)
    for material in dict.fromkeys(materials):
        _bsdf(variant, material)


def _mesh(mi, shape, bsdf, dark: bool = False):
    """An ``mi.Mesh`` filled from the shape's arrays (what its exported PLY holds); ``dark``: with
    an area light of radiance 0 and sampling weight 0 (padding, render/structure.py)."""
    props = mi.Properties()
    props["bsdf"] = bsdf
    props["face_normals"] = True
    if shape.emission is not None or dark:
        radiance, weight = ([0.0] * 3, 0.0) if dark else (list(rounded(shape.emission)), rounded(LENS_SAMPLING_WEIGHT))
        props["emitter"] = mi.load_dict({"type": "area", "radiance": {"type": "rgb", "value": radiance},
                                         "sampling_weight": weight})
    mesh = mi.Mesh(shape.shape_id, len(shape.vertices), len(shape.faces), props)
    fill_mesh(mesh, {"vertex_positions": np.ascontiguousarray(shape.vertices, np.float32).ravel(),
                     "faces": np.ascontiguousarray(shape.faces, np.uint32).ravel()})
    return mesh


MESH_BUFFERS = ("vertex_positions", "faces")


@functools.lru_cache(maxsize=None)
def _buffer_finder(variant: str):
    """A traversal callback class that keeps a mesh's own buffers and skips its child objects."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    class BufferFinder(mi.TraversalCallback):
        def __init__(self):
            super().__init__()
            self.found: dict = {}

        def put(self, name, value, flags, cpptype=None):
            if name in MESH_BUFFERS and not isinstance(value, mi.Object):
                self.found[name] = (value, cpptype)

        def put_value(self, name, value, flags, cpptype=None):
            self.put(name, value, flags, cpptype)

        def put_object(self, name, value, flags):
            pass

    return BufferFinder


def fill_mesh(mesh, arrays: dict) -> None:
    """Write ``arrays`` (MESH_BUFFERS names -> flat numpy arrays) into ``mesh`` and let it update:
    what ``mi.traverse(mesh)``, assignment and ``update()`` do, the same calls in the same order,
    without a parameter map of the mesh's BSDF and emitter, which ``mi.traverse`` builds in Python
    for every mesh (most of a frame's load; docs/benchmarks.md). Not the faster
    ``mesh.initialize()``: that one renders a few pixels differently in the llvm variant from the
    PLY-loaded mesh (tests/test_scenes.py)."""
    import drjit as dr   # with Mitsuba: loaded only where a render runs
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    finder = _buffer_finder(mi.variant())()
    mesh.traverse(finder)
    for name in MESH_BUFFERS:
        ref, cpptype = finder.found[name]
        mi.set_property(ref, cpptype, arrays[name])
    for ref, cpptype in finder.found.values():   # update()'s order: the mesh's traversal order
        dr.schedule(mi.get_property(ref, cpptype, mesh))
    mesh.parameters_changed(list(MESH_BUFFERS))
    dr.eval()


def _ambient_entries(spec: SceneSpec) -> dict:
    """The description's sky: the night sky (seen) + hidden fill, or a uniform sky of radiance lux / pi."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    if spec.sky is None:
        lux = float(spec.ambient_lux)
        return {"ambient": {"type": "constant", "radiance": {"type": "rgb", "value": list(rounded([lux / np.pi] * 3))},
                            "sampling_weight": rounded(ambient_weight(lux))}}
    fill = spec.fill_lux
    return {"sky": {"type": "envmap", "bitmap": mi.Bitmap(spec.sky.texture()),
                    "to_world": parsed_transform(ENVMAP_TO_WORLD), "sampling_weight": rounded(SKY_SAMPLING_WEIGHT)},
            "ambient": {"type": PLUGIN, "illuminance": rounded(fill), "sampling_weight": rounded(ambient_weight(fill))}}


def _lamp_entry(lamp) -> dict:
    """A scene lamp as a projector, with the values its exported XML element carries."""
    entry = projector_dict(lamp_texture(lamp.kind).texture, parsed_transform(lamp.matrix), intensity_scale=lamp.scale)
    entry.update(fov=rounded(entry["fov"], MATRIX_DIGITS), scale=rounded(entry["scale"], MATRIX_DIGITS),
                 sampling_weight=rounded(lamp.weight))
    return entry


@functools.lru_cache(maxsize=None)
def _pad_bsdf(variant: str):
    """The one BSDF of every pad shape (render/structure.py), kept for the process: a BSDF object
    per frame would be one more virtual-call target of every kernel after it."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    return mi.load_dict({"type": "diffuse"})


def _pad_shapes(mi, out: _Assembly, fill) -> None:
    """Inert triangles below the world: the plain pads, then the dark area lights
    (render/structure.py); not the user's shapes: unlabelled."""
    bsdf = _pad_bsdf(mi.variant())
    for k in range(fill.shapes + fill.area_lights):
        shape = MeshShape(f"ledsim_pad_{k}", PAD_TRIANGLE, PAD_FACES, "pad")
        out.entries[shape.shape_id] = _mesh(mi, shape, bsdf, dark=k >= fill.shapes)


def _pad_lamps(out: _Assembly, lamps) -> None:
    """Projectors of scale 0 and sampling weight 0 below the world, per kind (render/structure.py)."""
    matrix = np.eye(4)
    matrix[2, 3] = PAD_DEPTH_M
    for kind, n in lamps:
        for k in range(n):
            entry = _lamp_entry(Lamp(f"ledsim_pad_{kind}_{k}", kind, matrix, weight=0.0))
            entry["scale"] = 0.0
            out.entries[f"ledsim_pad_{kind}_{k}"] = entry


def _spec_entries(spec: SceneSpec, out: _Assembly, pad: bool = False):
    """An in-memory description: meshes, materials (one BSDF object per material), area lights,
    sky and lamps, in the order the exported XML lists them; returns its camera pose as the
    export gives it back (float32) and the export's integrator. ``pad``: inert shapes and lamps
    after the description's own, up to its kernel structure (render/structure.py)."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    register()
    if pad:   # every material a map can draw, made first and in one order: no later frame brings a new BSDF

        warm_materials(mi.variant(), procedural_materials())
    for shape in spec.shapes:
        out.add_shape(shape.shape_id, _mesh(mi, shape, _bsdf(mi.variant(), shape.material)))
    fill = padding(spec) if pad else Padding(0, 0, ())
    _pad_shapes(mi, out, fill)
    out.entries.update(_ambient_entries(spec))
    out.has_env = True
    for lamp in spec.lamps:
        out.entries[lamp.emitter_id.replace(".", "__")] = _lamp_entry(lamp)
    _pad_lamps(out, fill.lamps)
    camera = None if spec.camera_to_world is None else \
        np.asarray(np.array(parsed_transform(spec.camera_to_world).matrix), np.float32).astype(np.float64)
    return camera, {"type": "path", "max_depth": MAX_DEPTH}


def build_scene(scene: "SceneSpec | str | Path", rig, lamp_dicts: dict[str, dict], settings: RenderSettings, *,
                camera_to_world: np.ndarray | None = None, params: dict | None = None,
                pad: bool = False) -> LoadedScene:
    """The scene (a description, or the path of a user's XML file with ``params`` for its
    ``<default>`` values) + rig camera + lamps (``lamp_dicts``: load_dict entries keyed by emitter id),
    as ``settings`` ask: the ambient sky, the path length, the pixel sampler (``mi.render`` sets
    the count per render) and the window (the film is then the scaled full frame with its crop
    window: same camera, only the window's pixels rendered).
    ``pad``: a description padded to its kernel structure (render/structure.py; XML scenes never)."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    ambient_lux, max_depth, window = settings.ambient_lux, settings.max_depth, settings.window

    spec = scene if isinstance(scene, SceneSpec) else SceneSpec.from_xml(scene, params)
    out = _Assembly()
    scene_camera, scene_integrator = _xml_entries(spec, out) if spec.xml else _spec_entries(spec, out, pad)
    if camera_to_world is None:
        camera_to_world = scene_camera if scene_camera is not None else rig.default_camera_to_world()
    cam = rig.camera
    scene_dict = out.entries
    if ambient_lux > 0 and not out.has_env:
        # E = ambient_lux on an unoccluded horizontal plane; the rig's [sky] says what the camera sees
        scene_dict.update(ambient_emitter_dicts(ambient_lux, rig.sky.night_sky()))
    scene_dict.update(lamp_dicts)
    scene_dict["ledsim_camera"] = {
        "type": "perspective",
        "fov": cam.fov_h_deg, "fov_axis": "x",
        "near_clip": 0.05, "far_clip": 1e5,
        "to_world": to_scalar_transform(camera_to_world),
        "sampler": {"type": settings.sampler, "sample_count": settings.scene_spp},
        "film": {"type": "hdrfilm", "rfilter": {"type": "box"}, "pixel_format": "rgb",
                 **(window.film_dict() if window else {"width": cam.width, "height": cam.height})},
    }
    scene_dict["ledsim_integrator"] = ({"type": "path", "max_depth": max_depth, "hide_emitters": False}
                                       if scene_integrator is None or max_depth else scene_integrator)
    try:
        # padded: loaded on this thread, so the loader's kernels are the same from frame to frame
        # (its worker threads queue their work in varying order: a new kernel per frame)
        assembled = mi.load_dict(scene_dict, optimize=False, parallel=not pad)
    except Exception as exc:
        raise LedsimError(f"cannot assemble scene with the rig: {_one_line(exc)}", source=spec.name) from None
    sensor = next(s for s in assembled.sensors() if s.id() == "ledsim_camera")
    labels = resolve_labels(out.shape_ids, spec.shape_labels)
    return LoadedScene(assembled, sensor, np.asarray(camera_to_world, float), out.shape_ids, out.key_to_id, labels,
                       out.has_env, spec.name, spec)
