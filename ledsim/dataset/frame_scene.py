"""Where a frame's scene comes from: a procedural map of ``ledsim.scenes`` or a fixed XML scene.

A procedural frame's XML (and its ``.labels.json`` sidecar and meshes) is generated into the
worker's own cache folder, never into the dataset. A fixed scene is used in place, with its XML
``<default>`` parameters from the config (``params``) plus per-frame draws (``vary``) from the
frame seed.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..io.files import file_sha256


@dataclass(frozen=True)
class FrameScene:
    xml: str                  # path of the scene file to load
    params: dict              # XML <default> parameters
    label: str                # stable description for camera_params ("map:urban_grid#7", "scene:wall.xml")
    sha256: str               # of the XML text (procedural scenes: of the generated file)
    objects: dict | None = None   # the sidecar's objects (3D boxes, hulls) of a procedural frame


def available_maps() -> dict | None:
    """Procedural map name -> split suggested by ledsim.scenes, or None while it has no maps."""
    try:
        from ledsim.scenes import MAP_NAMES, split_of
    except ImportError:
        return None
    return {name: split_of(name) for name in MAP_NAMES}


def _generate_procedural(map_name: str, seed: int, index: int, out_dir: Path, cull=None) -> Path:
    from ledsim.scenes import generate_frame, write_frame

    frame = generate_frame(map_name, seed, index)
    if cull is not None:   # (rig, window): what that camera and its lamps cannot involve goes
        from ledsim.scenes.culling import cull_for_rig

        frame = cull_for_rig(frame, *cull)[0]
    return Path(write_frame(frame, out_dir))


def frame_scene(map_cfg, index: int, seed: int, cache_dir: Path, *, dataset_seed: int = 0,
                cull=None) -> FrameScene:
    """The scene of frame ``index`` of ``map_cfg`` (a :class:`MapConfig`).

    A procedural frame is ledsim.scenes' (map, dataset seed, index) - the same scene as
    ``ledsim scene generate MAP --seed S --index K``; ``seed`` (the frame seed) drives the
    ``vary`` draws of fixed scenes and the renderer's sampler. ``cull``: None, or (rig, window) to
    cull a procedural frame for (ledsim.scenes.culling; fixed scenes are never culled).
    """
    import json

    if map_cfg.procedural:
        out_dir = Path(cache_dir) / f"{map_cfg.procedural}-{index}"
        xml = _generate_procedural(map_cfg.procedural, dataset_seed, index, out_dir, cull)
        labels = json.loads(xml.with_name(xml.stem + ".labels.json").read_text(encoding="utf-8"))
        return FrameScene(str(xml), {}, f"map:{map_cfg.procedural}#{index}",
                          file_sha256(xml), labels.get("objects") or {})
    params = dict(map_cfg.params)
    if map_cfg.vary:
        rng = np.random.default_rng(seed)
        for key in sorted(map_cfg.vary):
            lo, hi = map_cfg.vary[key]
            params[key] = float(f"{rng.uniform(lo, hi):.6g}")  # short, exact text for the XML default
    return FrameScene(map_cfg.scene, {k: str(v) for k, v in params.items()}, f"scene:{Path(map_cfg.scene).name}",
                      file_sha256(map_cfg.scene))
