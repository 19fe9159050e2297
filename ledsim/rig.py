"""The ego rig: camera + HD module + low/high beams, from a TOML file.

``Rig.load(None)`` gives the default (the paper's synthetic set-up, ``ledsim/data/rig_nsdd.toml``);
``ledsim rig show`` prints that file. Poses: the camera's world pose comes from the scene's
``<sensor>`` when it has one (else from ``[camera] position / yaw / pitch``); every lamp sits at
an ``offset`` from the camera in vehicle axes (x forward, y left, z up) with its own aim.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .camera.config import GlareConfig, SensorConfig, SkyConfig, parse_glare, parse_sensor, parse_sky
from .camera.lens_glare import check_fits
from .errors import LedsimError
from .headlight.module import module_preset
from .io.fields import Table
from .io.files import PHOTOMETRY_DIR
from .io.toml import read_toml
from .photometry.model import rotation_yaw_pitch

DATA_DIR = Path(__file__).resolve().parent / "data"
RIG_PRESETS = {"nsdd": DATA_DIR / "rig_nsdd.toml", "prototype": DATA_DIR / "rig_prototype.toml"}
HD_MODULE = "hd_module"


@dataclass(frozen=True)
class CameraConfig:
    width: int = 1920
    height: int = 1080
    fov_h_deg: float = 120.0
    position: tuple[float, float, float] = (0.0, 0.0, 1.4)
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    exposure_white_cd_m2: float = 5.0

    def intrinsics(self) -> np.ndarray:
        """Pinhole K (pixels) in ledsim's continuous convention: pixel i spans [i, i + 1], its
        centre is at i + 0.5, and the principal point (the optical axis) is the image centre
        (W/2, H/2). A 3-D point projects to (u, v) = K x; its pixel index is floor(u), floor(v).

        OpenCV puts pixel i's centre at integer i instead: use :meth:`intrinsics_opencv`, whose
        principal point is ((W - 1)/2, (H - 1)/2), with cv2.projectPoints / undistort etc."""
        f = (self.width / 2) / np.tan(np.radians(self.fov_h_deg) / 2)
        return np.array([[f, 0, self.width / 2], [0, f, self.height / 2], [0, 0, 1.0]])

    def intrinsics_opencv(self) -> np.ndarray:
        return opencv_intrinsics(self.intrinsics())


def opencv_intrinsics(k: np.ndarray) -> np.ndarray:
    """The same camera in OpenCV's convention (pixel centres at integers): K with the principal
    point shifted by -0.5 px, so round(u) is the pixel index."""
    k = np.array(k, dtype=float)
    k[0, 2] -= 0.5
    k[1, 2] -= 0.5
    return k


@dataclass(frozen=True)
class LampConfig:
    name: str
    photometry: str            # resolved path ("" for the HD module = its preset's base file)
    offset: tuple[float, float, float]
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    spectrum: str = "LED-B5"
    preset: str | None = None  # HD module preset (only for the HD module)


@dataclass(frozen=True)
class Rig:
    name: str
    camera: CameraConfig
    hd_module: LampConfig
    lamps: dict[str, LampConfig] = field(default_factory=dict)
    source: str = ""
    sky: SkyConfig = SkyConfig()           # [sky], [sensor], [glare]: ledsim.camera.config
    sensor: SensorConfig = SensorConfig()
    glare: GlareConfig = GlareConfig()
    files: tuple[str, ...] = field(default=(), compare=False)   # the rig file, then its bases: where it was read

    def __post_init__(self):
        check_fits(self.glare, self.camera.width, self.camera.height, self.camera.fov_h_deg)   # also after with_camera

    # -- loading ---------------------------------------------------------------------------
    @staticmethod
    def load(path: str | Path | None = None) -> "Rig":
        if path is None or str(path) in RIG_PRESETS:
            path = RIG_PRESETS[str(path) if path else "nsdd"]
        path = Path(path)
        chain = [path]
        rig = _parse_rig(_with_base(read_toml(path, "rig"), path, (), chain), path)
        return dataclasses.replace(rig, files=tuple(str(p.resolve()) for p in chain))

    def with_photometry(self, overrides: dict[str, str]) -> "Rig":
        """Replace lamp photometry files: ``{"low_beam_left": "my.ies", "hd_module": "x.ldt"}``."""
        lamps, hd = dict(self.lamps), self.hd_module
        for name, file in overrides.items():
            if name != HD_MODULE and name not in lamps:
                raise LedsimError(f"unknown lamp {name!r} in --photometry (lamps: {', '.join(self.lamp_names())})")
            resolved = _resolve_photometry(file, Path.cwd(), f"--photometry {name}")
            if name == HD_MODULE:
                hd = dataclasses.replace(hd, photometry=resolved)
            else:
                lamps[name] = dataclasses.replace(lamps[name], photometry=resolved)
        return dataclasses.replace(self, hd_module=hd, lamps=lamps)

    def with_module(self, module, photometry: str | None = None) -> "Rig":
        """The HD module swapped for another preset (``--module``, a dataset's ``module``): lit
        by ``photometry`` (a resolved file) or, when None, by the preset's own base file."""
        hd = dataclasses.replace(self.hd_module, preset=module.name, photometry=photometry or module.base_photometry)
        return dataclasses.replace(self, hd_module=hd)

    def with_camera(self, **changes) -> "Rig":
        return dataclasses.replace(self, camera=dataclasses.replace(self.camera, **changes))

    def lamp_names(self) -> list[str]:
        return [HD_MODULE, *self.lamps]

    # -- poses -----------------------------------------------------------------------------
    def default_camera_to_world(self) -> np.ndarray:
        """Mitsuba camera frame (x left, y up, z forward) -> world (z up) for the configured pose."""
        c = self.camera
        return vehicle_to_world(c.position, c.yaw_deg, c.pitch_deg) @ VEHICLE_FROM_MITSUBA_CAMERA

    def lamp_to_world(self, lamp: LampConfig, camera_to_world: np.ndarray) -> np.ndarray:
        """Projector frame (x left, y up, z forward) -> world, for a Mitsuba camera pose."""
        offset_cam = MITSUBA_CAMERA_FROM_VEHICLE[:3, :3] @ np.asarray(lamp.offset, float)
        aim = MITSUBA_CAMERA_FROM_VEHICLE @ rotation_yaw_pitch(lamp.yaw_deg, lamp.pitch_deg) @ VEHICLE_FROM_MITSUBA_CAMERA
        t = np.eye(4)
        t[:3, 3] = offset_cam
        return camera_to_world @ t @ aim


def vehicle_to_world(position, yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """A vehicle-axes frame at ``position`` heading ``yaw`` (0 = +x; > 0 turns right) in a z-up world."""
    m = rotation_yaw_pitch(yaw_deg, pitch_deg)
    m[:3, 3] = position
    return m


# Mitsuba camera / projector local axes (x left, y up, z forward) <-> vehicle axes (x fwd, y left, z up)
VEHICLE_FROM_MITSUBA_CAMERA = np.array([[0, 0, 1, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]])
MITSUBA_CAMERA_FROM_VEHICLE = VEHICLE_FROM_MITSUBA_CAMERA.T.copy()
# OpenCV camera axes (x right, y down, z forward) -> Mitsuba camera axes
MITSUBA_FROM_OPENCV = np.diag([-1.0, -1.0, 1.0, 1.0])


# -- parsing ---------------------------------------------------------------------------------
_CAMERA_KEYS = {f.name for f in dataclasses.fields(CameraConfig)}
_LAMP_KEYS = {"photometry", "offset", "yaw_deg", "pitch_deg", "spectrum"}
# a lamp sits on the vehicle: the longest road vehicles (articulated trucks) are under 20 m
LAMP_OFFSET_LIMIT_M = 20.0
# drjit's 2^32 samples per render allow 65536 x 65536 at one spp
MAX_IMAGE_SIDE_PX = 65536
# the sun's disc (~1.6e9 cd/m^2) is the brightest thing a camera can be exposed for
MAX_WHITE_CD_M2 = 2e9


def _resolve_photometry(file: str, base: Path, where: str) -> str:
    for cand in (Path(file), base / file, PHOTOMETRY_DIR / file):
        if cand.is_file():
            return str(cand.resolve())
    raise LedsimError(f"{where}: photometry file {file!r} not found (looked beside the rig file and in {PHOTOMETRY_DIR})")


def _parse_lamp(name: str, table, base: Path, where: str, hd: bool) -> LampConfig:
    t = Table(table, f"[{where}]", _LAMP_KEYS | ({"preset"} if hd else set()))
    preset = None
    if hd:
        preset = t.get("preset", "nsdd")
        file = t.get("photometry") or module_preset(preset).base_photometry
    else:
        if "photometry" not in t.data:
            raise LedsimError(f"[{where}] needs a photometry file")
        file = t.get("photometry")
    if not isinstance(file, str):
        raise LedsimError(f"[{where}].photometry must be a file name")
    return LampConfig(name=name, photometry=_resolve_photometry(file, base, f"[{where}]"),
                      offset=t.vec3("offset", [0.0, 0.0, 0.0], limit_m=LAMP_OFFSET_LIMIT_M),
                      yaw_deg=t.number("yaw_deg", 0.0, minimum=-180, maximum=180),
                      pitch_deg=t.number("pitch_deg", 0.0, minimum=-90, maximum=90),
                      spectrum=str(t.get("spectrum", "LED-B5")), preset=preset)


def _parse_camera(table) -> CameraConfig:
    t, d = Table(table, "[camera]", _CAMERA_KEYS), CameraConfig()
    width = t.number("width", d.width, positive=True, maximum=MAX_IMAGE_SIDE_PX)
    height = t.number("height", d.height, positive=True, maximum=MAX_IMAGE_SIDE_PX)
    if int(width) != width or int(height) != height:
        raise LedsimError("[camera] width and height must be whole numbers of pixels")
    fov = t.number("fov_h_deg", d.fov_h_deg, positive=True)
    if not fov < 179:
        raise LedsimError(f"[camera].fov_h_deg must be below 179 deg, got {fov}")
    return CameraConfig(int(width), int(height), fov, t.vec3("position", list(d.position)),
                        t.number("yaw_deg", 0.0, minimum=-360, maximum=360),
                        t.number("pitch_deg", 0.0, minimum=-90, maximum=90),
                        t.number("exposure_white_cd_m2", d.exposure_white_cd_m2, positive=True, maximum=MAX_WHITE_CD_M2))


def _with_base(data: dict, path: Path, seen: tuple, chain: list) -> dict:
    """``base = "nsdd"`` (a preset or a rig file, relative to this one): start from that rig and
    override it key by key, e.g. only ``[camera] fov_h_deg``. Tables merge key by key (``[lamps.X]``
    lamp by lamp), anything else replaces; the base's relative photometry files stay relative to it.
    Each base file read is appended to ``chain``."""
    ref = data.get("base")
    if ref is None:
        return data
    if not isinstance(ref, str) or not ref:
        raise LedsimError("base must be a rig preset name or a rig file", source=str(path))
    base_path = RIG_PRESETS[ref] if ref in RIG_PRESETS else (path.parent / ref)
    if base_path.resolve() in seen:
        raise LedsimError(f"base {ref!r} includes itself", source=str(path))
    chain.append(base_path)
    base = _with_base(read_toml(base_path, "rig"), base_path, (*seen, path.resolve()), chain)
    lamps = base.get("lamps") if isinstance(base.get("lamps"), dict) else {}
    for where, table in (("hd_module", base.get("hd_module")), *((f"lamps.{n}", t) for n, t in lamps.items())):
        if isinstance(table, dict) and table.get("photometry"):
            table["photometry"] = _resolve_photometry(table["photometry"], base_path.parent, f"[{where}] of {base_path}")
    return _merged(base, {k: v for k, v in data.items() if k != "base"})


def _merged(base: dict, over: dict) -> dict:
    return {**base, **{k: _merged(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
                       for k, v in over.items()}}


def _parse_rig(data: dict, path: Path) -> Rig:
    try:
        Table(data, "", {"name", "camera", "hd_module", "lamps", "sky", "sensor", "glare"})
        camera = _parse_camera(data.get("camera", {}))
        hd = _parse_lamp(HD_MODULE, data.get("hd_module", {}), path.parent, "hd_module", hd=True)
        lamps_t = data.get("lamps", {})
        if not isinstance(lamps_t, dict):
            raise LedsimError("[lamps] must be a table of lamp tables")
        lamps = {n: _parse_lamp(n, t, path.parent, f"lamps.{n}", hd=False) for n, t in lamps_t.items()}
        return Rig(str(data.get("name", path.stem)), camera, hd, lamps, str(path), sky=parse_sky(data.get("sky")),
                   sensor=parse_sensor(data.get("sensor")), glare=parse_glare(data.get("glare")))
    except LedsimError as exc:
        if exc.source:
            raise
        raise LedsimError(str(exc), source=str(path)) from None
