"""Where a frame's scene comes from: a procedural map of ``ledsim.scenes`` or a fixed XML scene.

A procedural frame's XML (and its ``.labels.json`` sidecar and meshes) is generated into the
worker's own cache folder, never into the dataset. A fixed scene is used in place, with its XML
``<default>`` parameters from the config (``params``) plus per-frame draws (``vary``) from the
frame seed.
"""
from __future__ import annotations

import hashlib
import importlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import LedsimError


@dataclass(frozen=True)
class FrameScene:
    xml: str                  # path of the scene file to load
    params: dict              # XML <default> parameters
    label: str                # stable description for camera_params ("map:town01#7", "scene:wall.xml")
    sha256: str               # of the XML text (procedural scenes: of the generated file)


def _scenes_api():
    """The procedural-map API of ledsim.scenes, or None while it is not there."""
    try:
        mod = importlib.import_module("ledsim.scenes")
    except ImportError:
        return None
    for name in ("maps", "procedural", "generate"):
        try:
            sub = importlib.import_module(f"ledsim.scenes.{name}")
        except ImportError:
            continue
        if hasattr(sub, "MAPS") or hasattr(sub, "available_maps"):
            return sub
    if hasattr(mod, "MAPS") or hasattr(mod, "available_maps"):
        return mod
    return None


def available_maps() -> dict | None:
    api = _scenes_api()
    if api is None:
        return None
    maps = api.available_maps() if hasattr(api, "available_maps") else api.MAPS
    return {name: name for name in maps} if not isinstance(maps, dict) else maps


def _generate_procedural(map_name: str, seed: int, index: int, out_dir: Path) -> Path:
    api = _scenes_api()
    if api is None:
        raise LedsimError(f"procedural map {map_name!r} needs ledsim.scenes")
    for fn_name in ("generate_frame", "export_frame", "write_frame"):
        fn = getattr(api, fn_name, None)
        if fn is not None:
            result = fn(map_name, seed=seed, index=index, out_dir=out_dir)
            path = getattr(result, "xml", result)
            return Path(path)
    raise LedsimError("ledsim.scenes has maps but no generate_frame(map, seed=, index=, out_dir=)")


def frame_scene(map_cfg, index: int, seed: int, cache_dir: Path) -> FrameScene:
    """The scene of frame ``index`` of ``map_cfg`` (a :class:`MapConfig`)."""
    if map_cfg.procedural:
        out_dir = Path(cache_dir) / f"{map_cfg.procedural}-{index}"
        xml = _generate_procedural(map_cfg.procedural, seed, index, out_dir)
        return FrameScene(str(xml), {}, f"map:{map_cfg.procedural}#{index}",
                          hashlib.sha256(Path(xml).read_bytes()).hexdigest())
    params = dict(map_cfg.params)
    if map_cfg.vary:
        rng = np.random.default_rng(seed)
        for key in sorted(map_cfg.vary):
            lo, hi = map_cfg.vary[key]
            params[key] = float(f"{rng.uniform(lo, hi):.6g}")  # short, exact text for the XML default
    text = Path(map_cfg.scene).read_bytes()
    return FrameScene(map_cfg.scene, {k: str(v) for k, v in params.items()}, f"scene:{Path(map_cfg.scene).name}",
                      hashlib.sha256(text).hexdigest())
