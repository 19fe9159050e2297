"""What a render made, as plain data: the one thing the writers and the annotation code read.

    rec = SceneRenderer("scenes/wall.xml", rig, settings).record([parse_illumination("hb")])
    rec.camera.K, rec.lamps["hd_module"].to_world, rec.images["hb"], rec.ground_truth.depth_z

The data flows one way: scene + rig -> :class:`~ledsim.render.SceneRenderer` -> :class:`RenderRecord`
-> writers (render/outputs.py, dataset/frame.py, dataset/boxes.py). Only ``ledsim.render`` touches
Mitsuba; a record holds numpy arrays, numbers, strings and the (plain) rig and HD-module objects.

Units: images cd/m^2 (linear RGB), depths and boxes metres (world frame, z up), K pixels.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..rig import MITSUBA_FROM_OPENCV, Rig, opencv_intrinsics
from .groundtruth import GroundTruth
from .settings import RenderSettings, RenderStats


@dataclass(frozen=True)
class CameraRecord:
    """The camera of the images: the window's when rendering a window, else the full frame's."""
    width: int
    height: int
    K: np.ndarray                  # (3, 3) pixels; pixel i spans [i, i+1], principal point (W/2, H/2)
    K_opencv: np.ndarray           # the same camera with pixel centres at integers
    camera_to_world: np.ndarray    # (4, 4) Mitsuba camera axes (x left, y up, z forward)
    window: dict | None = None     # camera_params.json's window entry (crop, film, the full frame's K)

    @property
    def camera_to_world_opencv(self) -> np.ndarray:
        """OpenCV camera axes (x right, y down, z forward) -> world."""
        return self.camera_to_world @ MITSUBA_FROM_OPENCV

    @property
    def world_to_camera_opencv(self) -> np.ndarray:
        return np.linalg.inv(self.camera_to_world_opencv)


def image_camera(rig: Rig, window, camera_to_world: np.ndarray) -> CameraRecord:
    """The :class:`CameraRecord` of a rig's camera at a pose, cropped to ``window`` if any."""
    cam = rig.camera
    full_k = cam.intrinsics()
    if window is None:
        width, height, k, win = cam.width, cam.height, full_k, None
    else:
        width, height, k, win = window.width, window.height, window.intrinsics(full_k), window.camera_entry(full_k)
    return CameraRecord(width, height, k, opencv_intrinsics(k), np.asarray(camera_to_world, float), win)


@dataclass(frozen=True)
class LampRecord:
    """One ego lamp: its pose and the photometry file it emits (by name + digest, never a path)."""
    to_world: np.ndarray           # (4, 4) projector frame (x left, y up, z forward) -> world
    photometry: str                # file name
    sha256: str
    peak_cd: float


@dataclass(frozen=True)
class ShapeBoxes:
    """World axis-aligned boxes of the scene's shapes that belong to a labelled object, one row per
    shape in the scene's order (objects made of several shapes have several rows)."""
    instance: tuple[str, ...]      # object key of each shape
    semantic: tuple[str, ...]      # its class name
    lo: np.ndarray                 # (N, 3) metres, world
    hi: np.ndarray                 # (N, 3)

    def of_classes(self, classes):
        """(instance, class, lo, hi) of every shape whose class is in ``classes``."""
        for k, cls in enumerate(self.semantic):
            if cls in classes:
                yield self.instance[k], cls, self.lo[k], self.hi[k]


@dataclass(frozen=True)
class RenderRecord:
    """Everything one render of one scene made, and what it was made with."""
    rig: Rig
    module: object                 # the HD module (headlight.HDModule)
    camera: CameraRecord
    lamps: dict[str, LampRecord]   # lamp name (hd_module first) -> pose and photometry
    scene_source: str              # the file the scene was loaded from, or the description's name
    scene_sha256: str              # of the scene's XML (a description: of the XML its export writes)
    settings: RenderSettings
    variant: str                   # the Mitsuba variant
    versions: dict                 # ledsim.versions.package_versions()
    ground_truth: GroundTruth
    shapes: ShapeBoxes
    images: dict[str, np.ndarray]  # illumination spec -> (H, W, 3) float32 cd/m^2, in render order
    glare: dict[str, dict]         # illumination spec -> glare at other road users' eyes (ledsim.road_glare)
    stats: RenderStats             # seconds per stage (render_s / setup_s per illumination spec)
    spp: int                       # samples per pixel of the scene lights (or of each one-pass image), as rendered
    ego_spp_per_lamp: int | None   # ego-lamp samples per pixel per lit lamp; None: no light groups (one pass)
    ego_seed: int                  # the seed of the ego-lamp images (settings.ego_seed)
    joint_ego: bool                # ego images from joint traces (render/ego_pass.py), not one render each
    relight: dict | None = None    # how the pattern images were relit (render/relight.py); None: true renders

    @property
    def lamp_to_world(self) -> dict[str, np.ndarray]:
        return {name: lamp.to_world for name, lamp in self.lamps.items()}


__all__ = ["CameraRecord", "LampRecord", "RenderRecord", "ShapeBoxes", "image_camera"]
