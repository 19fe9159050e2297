"""Semantic classes and the shape-labelling convention.

Class table: Cityscapes' 19 evaluation classes (same names, same colours) plus
``lane_marking`` and ``street_light``; id 0 is ``unlabeled``. The ids are what
``semantic_segmentation.png`` stores (8-bit, one id per pixel).

Labelling a Mitsuba scene: a shape whose ``id`` reads ``<class>.<instance>[.<part>...]``
(``car.3.body``, ``car.3.wheel_fl``, ``road.0``) belongs to semantic class
``<class>`` and to the object ``<class>.<instance>``; every part of one object
shares one instance. A sidecar ``<scene>.labels.json`` next to the XML may map
shape ids explicitly: ``{"shapes": {"my_mesh": {"class": "car", "instance": "car.7"}}}``;
it wins over the id prefix. Shapes matching neither are ``unlabeled`` and get no instance.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import LedsimError

# (name, RGB colour) in id order; colours follow the Cityscapes palette.
CLASSES: list[tuple[str, tuple[int, int, int]]] = [
    ("unlabeled", (0, 0, 0)),
    ("road", (128, 64, 128)),
    ("sidewalk", (244, 35, 232)),
    ("building", (70, 70, 70)),
    ("wall", (102, 102, 156)),
    ("fence", (190, 153, 153)),
    ("pole", (153, 153, 153)),
    ("traffic_light", (250, 170, 30)),
    ("traffic_sign", (220, 220, 0)),
    ("vegetation", (107, 142, 35)),
    ("terrain", (152, 251, 152)),
    ("sky", (70, 130, 180)),
    ("person", (220, 20, 60)),
    ("rider", (255, 0, 0)),
    ("car", (0, 0, 142)),
    ("truck", (0, 0, 70)),
    ("bus", (0, 60, 100)),
    ("motorcycle", (0, 0, 230)),
    ("bicycle", (119, 11, 32)),
    ("lane_marking", (255, 255, 255)),
    ("street_light", (255, 200, 90)),
]
CLASS_IDS: dict[str, int] = {name: i for i, (name, _) in enumerate(CLASSES)}
SKY = CLASS_IDS["sky"]
UNLABELED = CLASS_IDS["unlabeled"]
# Classes whose objects are counted as things (get instance ids and boxes).
THING_CLASSES = {"person", "rider", "car", "truck", "bus", "motorcycle", "bicycle",
                 "traffic_light", "traffic_sign", "street_light", "pole"}


def palette() -> "list[tuple[int, int, int]]":
    """The class colours in id order: ``semantic_segmentation.png`` carries them as its PNG
    palette, so viewers show Cityscapes colours while the pixel values stay the class ids."""
    return [colour for _, colour in CLASSES]


# ledsim class -> Cityscapes label id (labelIds, 0-33) and train id (the 19 evaluation classes, 255
# = ignored). Lane markings are road in Cityscapes; street lights are labelled as their poles there.
CITYSCAPES = {
    "unlabeled": (0, 255), "road": (7, 0), "sidewalk": (8, 1), "building": (11, 2), "wall": (12, 3),
    "fence": (13, 4), "pole": (17, 5), "traffic_light": (19, 6), "traffic_sign": (20, 7),
    "vegetation": (21, 8), "terrain": (22, 9), "sky": (23, 10), "person": (24, 11), "rider": (25, 12),
    "car": (26, 13), "truck": (27, 14), "bus": (28, 15), "motorcycle": (32, 17), "bicycle": (33, 18),
    "lane_marking": (7, 0), "street_light": (17, 5),
}


def cityscapes_ids(semantic, *, train_ids: bool = False):
    """A ledsim class-id image (``semantic_segmentation.png``) as Cityscapes label ids (uint8), or
    train ids with ``train_ids`` (255 for what Cityscapes does not evaluate)."""
    lut = np.array([CITYSCAPES[name][1 if train_ids else 0] for name, _ in CLASSES], np.uint8)
    ids = np.asarray(semantic)
    if ids.size and int(ids.max()) >= len(lut):
        raise LedsimError(f"class id {int(ids.max())} is not a ledsim class (ids 0-{len(lut) - 1})")
    return lut[ids]


@dataclass(frozen=True)
class ShapeLabel:
    semantic: str          # class name from CLASSES
    instance: str | None   # object key, e.g. "car.3"; None for unlabeled shapes

    @property
    def semantic_id(self) -> int:
        return CLASS_IDS[self.semantic]


def label_from_id(shape_id: str) -> ShapeLabel:
    """Apply the ``<class>.<instance>[.<part>]`` convention to one shape id."""
    parts = shape_id.split(".")
    if parts[0] in CLASS_IDS and parts[0] not in ("unlabeled", "sky"):
        instance = ".".join(parts[:2]) if len(parts) >= 2 else f"{parts[0]}.0"
        return ShapeLabel(parts[0], instance)
    return ShapeLabel("unlabeled", None)


def sidecar_path(scene_path: str | Path) -> Path:
    """``<scene>.labels.json`` beside a scene file."""
    scene_path = Path(scene_path)
    return scene_path.with_name(scene_path.stem + ".labels.json")


@dataclass(frozen=True)
class Sidecar:
    labels: dict[str, ShapeLabel]   # shape id -> label, as the file maps them
    objects: dict                   # object key -> class, 3D box, hulls (ledsim.scenes.annotations)


def read_sidecar(scene_path: str | Path) -> Sidecar:
    """Read ``<scene>.labels.json`` beside a scene file, if there is one (else an empty Sidecar)."""
    sidecar = sidecar_path(scene_path)
    if not sidecar.exists():
        return Sidecar({}, {})
    try:
        data = json.loads(sidecar.read_text(encoding="utf-8"))
        shapes = data["shapes"]
        labels = {}
        for shape_id, entry in shapes.items():
            cls = entry["class"]
            if cls not in CLASS_IDS:
                raise LedsimError(f"unknown class {cls!r} for shape {shape_id!r} "
                                  f"(known: {', '.join(CLASS_IDS)})", source=str(sidecar))
            labels[shape_id] = ShapeLabel(cls, entry.get("instance"))
        return Sidecar(labels, data.get("objects") or {})
    except LedsimError:
        raise
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise LedsimError(f"malformed labels file ({type(exc).__name__}: {exc})", source=str(sidecar)) from None


def load_sidecar(scene_path: str | Path) -> dict[str, ShapeLabel]:
    """The shape labels of ``<scene>.labels.json`` beside a scene file (empty without one)."""
    return read_sidecar(scene_path).labels


def resolve_labels(shape_ids: list[str], sidecar: dict[str, ShapeLabel]) -> dict[str, ShapeLabel]:
    return {sid: sidecar.get(sid) or label_from_id(sid) for sid in shape_ids}


def instance_numbers(labels: dict[str, ShapeLabel]) -> dict[str, int]:
    """Stable 1-based instance numbers: objects sorted by key (0 stays for background/sky)."""
    keys = sorted({lab.instance for lab in labels.values() if lab.instance})
    return {key: i + 1 for i, key in enumerate(keys)}
