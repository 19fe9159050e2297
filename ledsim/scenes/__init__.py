"""Procedural night road scenes: five maps, per-frame randomization, Mitsuba export, annotations.

    from ledsim.scenes import generate_frame, write_frame, MAP_NAMES, SPLITS
    scene = generate_frame("urban_grid", seed=0, index=12)   # a SceneSpec, fully determined by the three
    xml = write_frame(scene, "out/urban_0_12")              # scene.xml + meshes/ + scene.labels.json

    from ledsim.scenes.annotations import compute_annotations, write_annotations, to_coco, to_kitti

Names resolve on first use, so that ``ledsim.scenes.spec`` (imported by the renderer) does not
build the maps. See docs/scenes.md.
"""
from __future__ import annotations

import importlib

_WHERE = {"DESCRIPTIONS": "maps", "MAP_IDS": "maps", "MAP_NAMES": "maps", "SPLITS": "maps", "build_map": "maps",
          "split_of": "maps", "generate_frame": "frame", "ProceduralScene": "frame", "Frame": "frame",
          "write_frame": "export", "SceneSpec": "spec"}
__all__ = list(_WHERE)


def __getattr__(name):
    if name not in _WHERE:
        raise AttributeError(name)
    return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
