"""The network's input recomposed from a frame's HDR components at load time, at no render cost.

With light groups every illumination X of a frame is S + E_X: one scene-lights image S (street
lights, other cars, sky, ambient fill), written by a dataset as its own ``scene-lights`` folder,
plus the illumination's ego lamps E_X = X - S. An input spec

    input = {k_scene = 1.0, k_ego = 1.0, camera = "rig"}

makes the image ``camera(k_scene * S + k_ego * (X - S))`` from the two ``hdr_color`` EXRs, X the
frame's own illumination, computed as ``k_ego * X + (k_scene - k_ego) * S``: with equal weights S
is never read and the default spec is X itself, bit for bit. Cameras:

- ``rig``: the dataset's own camera, through the very function its writer made ``ldr_color``
  with (``ledsim.render.outputs.camera_ldr_of``: lens glare, sensor if the rig enabled it, fixed
  exposure, sRGB, 8 bits), with the frame's camera_params.json models and the writer's noise
  seed (frame seed, illumination folder): the default spec gives ``ldr_color.png`` exactly;
- ``sensor``: the same with the rig's sensor model switched on (photon / read noise, ISP);
- ``log``: log-luminance, ``log10(Y / 1e-3 cd/m^2) / 6`` clipped to [0, 1] (1e-3 to 1e3 cd/m^2,
  no lens or sensor), float, one channel repeated to three.

Every step is deterministic per frame and seed. Decoded components may be kept in memory
(``cache``) as float32 arrays: float16 would move some pixels across an 8-bit step.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ledsim.errors import LedsimError
from ledsim.headlight.patterns import SCENE_LIGHTS
from ledsim.io import read_exr

from .errors import LedDepthError

CAMERAS = ("rig", "sensor", "log")
LOG_FLOOR_CD_M2 = 1e-3      # log encoding: 0 at this luminance ...
LOG_DECADES = 6.0           # ... 1 this many decades above it (1e3 cd/m^2: street lamps' glow)
HDR_DIR = "hdr_color"


@dataclass(frozen=True)
class InputSpec:
    k_scene: float = 1.0    # weight of the scene's own lights S
    k_ego: float = 1.0      # weight of the ego lamps X - S
    camera: str = "rig"     # rig | sensor | log

    @classmethod
    def parse(cls, table) -> "InputSpec":
        """From a TrainConfig's ``input`` table; LedDepthError naming the bad key or value."""
        if isinstance(table, InputSpec):
            return table
        known = {f.name for f in fields(cls)}
        if not isinstance(table, dict) or set(table) - known:
            raise LedDepthError(f"input must be a table of {', '.join(sorted(known))}, got {table!r}")
        spec = cls(**table)
        for name in ("k_scene", "k_ego"):
            v = getattr(spec, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise LedDepthError(f"input.{name} must be a finite number >= 0, not {v!r}")
        if spec.camera not in CAMERAS:
            raise LedDepthError(f"input.camera must be one of {', '.join(CAMERAS)}, not {spec.camera!r}")
        return spec

    @property
    def needs_scene(self) -> bool:
        return self.k_scene != self.k_ego


def compose(x: np.ndarray, s: np.ndarray | None, spec: InputSpec) -> np.ndarray:
    """``k_scene * S + k_ego * (X - S)`` in cd/m^2, as ``k_ego * X + (k_scene - k_ego) * S``."""
    out = x if spec.k_ego == 1 else np.float32(spec.k_ego) * x
    if spec.needs_scene:
        out = out + np.float32(spec.k_scene - spec.k_ego) * s
    return out


def log_luminance(hdr: np.ndarray) -> np.ndarray:
    """HxW float32 in [0, 1]: log10(Y / LOG_FLOOR_CD_M2) / LOG_DECADES, clipped (Y <= floor -> 0)."""
    from ledsim.spectra import luminance

    y = np.nan_to_num(luminance(np.asarray(hdr, np.float32)), nan=0.0, posinf=np.float32(1e30))
    v = np.log10(np.maximum(y, np.float32(LOG_FLOOR_CD_M2)) / np.float32(LOG_FLOOR_CD_M2)) / np.float32(LOG_DECADES)
    return np.clip(v, 0.0, 1.0).astype(np.float32)


@dataclass(frozen=True)
class FrameCamera:
    """What the dataset writer encoded a frame's images with, from its camera_params.json."""
    white_cd_m2: float
    fov_h_deg: float
    sensor: object          # ledsim.camera.config.SensorConfig
    glare: object           # ledsim.camera.config.GlareConfig
    seed: int               # the frame's seed

    @classmethod
    def read(cls, path: Path) -> "FrameCamera":
        from ledsim.camera.config import GlareConfig, SensorConfig

        try:
            cam = json.loads(path.read_text())
            return cls(float(cam["exposure_white_cd_m2"]), float(cam["fov_h_deg"]), SensorConfig(**cam["sensor"]),
                       GlareConfig(**cam["glare"]), int(cam["frame"]["seed"]))
        except FileNotFoundError:
            raise LedDepthError("no camera_params for the frame (an input spec needs a ledsim dataset)",
                                source=str(path)) from None
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise LedDepthError(f"unreadable camera params for an input spec ({type(exc).__name__}: {exc})",
                                source=str(path)) from None

    def encode(self, hdr: np.ndarray, camera: str, folder: str) -> np.ndarray:
        """The 8-bit image (rig, sensor) or log encoding (log) of ``hdr``, a frame of ``folder``."""
        if camera == "log":
            return log_luminance(hdr)
        import dataclasses

        from ledsim.render.outputs import camera_ldr_of

        sensor = self.sensor if camera == "rig" else dataclasses.replace(self.sensor, enabled=True)
        # the writer's temporal-noise seed (dataset/frame.py): (frame seed, illumination folder)
        return camera_ldr_of(hdr, self.white_cd_m2, sensor, self.glare, self.fov_h_deg, (self.seed, folder))[0]


def read_hdr(path: Path) -> np.ndarray:
    """An hdr_color EXR as HxWx3 float32 cd/m^2."""
    if not path.is_file():
        raise LedDepthError("no such file (an input spec reads the frames' hdr_color EXRs)", source=str(path))
    try:
        ch = read_exr(path)
    except LedsimError as exc:
        raise LedDepthError(str(exc)) from None
    if not {"R", "G", "B"} <= set(ch):
        raise LedDepthError(f"hdr_color needs channels R, G, B (has {', '.join(ch)})", source=str(path))
    return np.stack([ch["R"], ch["G"], ch["B"]], -1).astype(np.float32, copy=False)


class InputLoader:
    """Makes a frame's input image from its HDR components under one :class:`InputSpec`; with
    ``cache`` keeps every decoded component (and camera) in memory, decoded once."""

    def __init__(self, spec: InputSpec, *, cache: bool = False):
        self.spec, self.cache = spec, cache
        self._store: dict = {}
        self._scene_folder: dict[Path, str] = {}

    def _memo(self, key, make):
        if not self.cache:
            return make()
        if key not in self._store:
            self._store[key] = make()
        return self._store[key]

    def image(self, f) -> np.ndarray:
        """``f``: a led_depth.data.Sample. HxWx3 uint8 (rig, sensor) or HxW float32 (log)."""
        map_dir = Path(f.image).parent.parent                       # ROOT/<illumination>/<split>/<map>
        camera = self._memo(("camera", f.key), lambda: FrameCamera.read(map_dir / "camera_params" / f"{f.stem}.json"))
        x = self._memo((f.illumination, f.key), lambda: read_hdr(map_dir / HDR_DIR / f"{f.stem}.exr"))
        s = None
        if self.spec.needs_scene:
            root = map_dir.parents[2]
            folder = self.scene_folder(root, map_dir / "camera_params" / f"{f.stem}.json")
            s = self._memo((folder, f.key), lambda: read_hdr(root / folder / f.split / f.map / HDR_DIR / f"{f.stem}.exr"))
            if s.shape != x.shape:
                raise LedDepthError(f"{f}: the scene-lights image is {s.shape[1]}x{s.shape[0]} but the frame's is "
                                    f"{x.shape[1]}x{x.shape[0]}")
        return camera.encode(compose(x, s, self.spec), self.spec.camera, f.illumination)

    def scene_folder(self, root: Path, camera_params: Path) -> str:
        """The dataset's ``scene-lights`` folder, named by the frames' camera_params.json."""
        if root not in self._scene_folder:
            try:
                ills = json.loads(camera_params.read_text())["frame"]["illuminations"]
            except (OSError, ValueError, KeyError, TypeError) as exc:
                raise LedDepthError(f"cannot tell the dataset's illuminations ({type(exc).__name__}: {exc})",
                                    source=str(camera_params)) from None
            folder = next((k for k, v in ills.items() if v == SCENE_LIGHTS), None)
            if folder is None:
                raise LedDepthError(f"input k_scene != k_ego needs the scene-lights image: the dataset has no "
                                    f"'{SCENE_LIGHTS}' illumination (add e.g. Scene = \"{SCENE_LIGHTS}\" to its "
                                    f"[illuminations]; light groups only)", source=str(root))
            self._scene_folder[root] = folder
        return self._scene_folder[root]


def input_loader(table, *, cache: bool = False) -> InputLoader | None:
    """The InputLoader of a TrainConfig's ``input`` table (None: read ldr_color as written)."""
    return None if table is None else InputLoader(InputSpec.parse(table), cache=cache)
