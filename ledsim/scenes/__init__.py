"""Procedural night road scenes: five maps, per-frame randomization, Mitsuba export, annotations.

    from ledsim.scenes import generate_frame, write_frame, MAP_NAMES, SPLITS
    frame = generate_frame("urban_grid", seed=0, index=12)   # fully determined by the three
    xml = write_frame(frame, "out/urban_0_12")              # scene.xml + meshes/ + scene.labels.json

    from ledsim.scenes.annotations import compute_annotations, write_annotations, to_coco, to_kitti

See docs/scenes.md.
"""
from __future__ import annotations

from .maps import DESCRIPTIONS, MAP_IDS, MAP_NAMES, SPLITS, build_map, split_of

__all__ = ["DESCRIPTIONS", "MAP_IDS", "MAP_NAMES", "SPLITS", "build_map", "split_of", "generate_frame",
           "write_frame", "Frame"]


def __getattr__(name):
    if name in ("generate_frame", "Frame"):
        from . import frame
        return getattr(frame, name)
    if name == "write_frame":
        from .export import write_frame
        return write_frame
    raise AttributeError(name)
