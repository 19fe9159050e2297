"""Where a frame's scene comes from: a procedural map of ``ledsim.scenes`` or a fixed XML scene.

A procedural frame's scene is built in memory and handed to the renderer as it is (a
:class:`~ledsim.scenes.spec.SceneSpec`): nothing is written or read for it. A fixed scene is used
in place, with its XML ``<default>`` parameters from the config (``params``) plus per-frame draws
(``vary``) from the frame seed.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..scenes.culling import cull_for_rig
from ..scenes.export import scene_digest
from ..scenes.frame import generate_frame
from ..scenes.spec import SceneSpec


@dataclass(frozen=True)
class FrameScene:
    spec: SceneSpec           # what the renderer loads
    label: str                # stable description for camera_params ("map:urban_grid#7", "scene:wall.xml")
    sha256: str               # of the XML text (procedural scenes: of the XML their export would write)
    objects: dict | None = None   # 3D boxes and hulls of a procedural frame's objects

    @property
    def params(self) -> dict:
        """XML ``<default>`` parameters (none for a procedural scene)."""
        return dict(self.spec.xml.params) if self.spec.xml else {}


def frame_scene(map_cfg, index: int, seed: int, *, dataset_seed: int = 0, cull=None) -> FrameScene:
    """The scene of frame ``index`` of ``map_cfg`` (a :class:`MapConfig`).

    A procedural frame is ledsim.scenes' (map, dataset seed, index) - the same scene as
    ``ledsim scene generate MAP --seed S --index K``; ``seed`` (the frame seed) drives the
    ``vary`` draws of fixed scenes and the renderer's sampler. ``cull``: None, or (rig, crop box or
    None) to cull a procedural frame for (ledsim.scenes.culling; fixed scenes are never culled).
    """
    if map_cfg.procedural:
        spec = generate_frame(map_cfg.procedural, dataset_seed, index)
        if cull is not None:   # (rig, crop box): what that camera and its lamps cannot involve goes
            spec = cull_for_rig(spec, *cull)[0]
        return FrameScene(spec, spec.name, scene_digest(spec), spec.objects)
    params = dict(map_cfg.params)
    if map_cfg.vary:
        rng = np.random.default_rng(seed)
        for key in sorted(map_cfg.vary):
            lo, hi = map_cfg.vary[key]
            params[key] = float(f"{rng.uniform(lo, hi):.6g}")  # short, exact text for the XML default
    spec = SceneSpec.from_xml(map_cfg.scene, {k: str(v) for k, v in params.items()})
    return FrameScene(spec, f"scene:{Path(map_cfg.scene).name}", scene_digest(spec))
