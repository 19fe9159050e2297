"""The file encoders every output layout shares: one plain function per modality, no layout.

`ledsim render`'s folder (render/render_folder.py) and a dataset frame in the NSDD layout
(dataset/nsdd_frame.py) each name their paths and call these; every file is written atomically
(temp file + rename). GROUND_TRUTH_FILES and COLOUR_FILES: the modality names (NSDD / Replicator's)
and their extensions.
"""
from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from ..camera.isp import camera_image
from ..io import atomic_write_bytes, atomic_write_text, write_exr, write_png
from ..semantics import palette
from ..spectra import SRGB_GAMMA, SRGB_LINEAR_KNEE, SRGB_OFFSET, SRGB_TOE_SLOPE


# the sRGB curve's constants (ledsim.spectra) in the float32 the encoders compute in
_KNEE, _TOE = np.float32(SRGB_LINEAR_KNEE), np.float32(SRGB_TOE_SLOPE)
_POWER, _SCALE, _OFFSET = np.float32(1 / SRGB_GAMMA), np.float32(1 + SRGB_OFFSET), np.float32(SRGB_OFFSET)


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 sRGB transfer function, float32 (checked against colour.cctf_encoding in the
    tests; float32 because colour's float64 path is a frame's cost, docs/render.md#speed)."""
    linear = np.asarray(linear, np.float32)
    return np.where(linear <= _KNEE, linear * _TOE,
                    _SCALE * np.power(np.maximum(linear, _KNEE), _POWER) - _OFFSET)


def encode_ldr(hdr_rgb: np.ndarray, white_cd_m2: float) -> np.ndarray:
    """Fixed camera exposure: ``white_cd_m2`` maps to full scale, then the sRGB curve, 8 bits.

    The same exposure for every illumination keeps the pattern's contrast real. The float32 steps
    are :func:`srgb_encode`'s, done in place in one buffer (the same bytes, no temporaries: it is
    a per-image cost of every frame, docs/render.md#speed).
    """
    x = np.nan_to_num(np.asarray(hdr_rgb, np.float32), nan=0.0, posinf=white_cd_m2)   # a copy: ours
    x /= np.float32(white_cd_m2)
    np.clip(x, 0.0, 1.0, out=x)
    low = x <= _KNEE
    lin = x[low] * _TOE
    np.maximum(x, _KNEE, out=x)
    np.power(x, _POWER, out=x)
    x *= _SCALE
    x -= _OFFSET
    x[low] = lin
    x *= np.float32(255.0)
    return np.round(x, out=x).astype(np.uint8)


def write_depth(path, depth: np.ndarray) -> None:
    write_exr(path, {"Y": depth.astype(np.float32)})


def write_normals(path, normals: np.ndarray) -> None:
    write_exr(path, normals.astype(np.float32))


def write_headlight_uv(path, gt) -> None:
    write_exr(path, {"U": gt.headlight_u, "V": gt.headlight_v, "visible": gt.headlight_visible})


def write_json(path, data) -> None:
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n")


# modality -> extension, in the order they are written
GROUND_TRUTH_FILES = {"distance_to_image_plane": ".exr", "distance_to_camera": ".exr", "normals": ".exr",
                      "instance_segmentation": ".png", "semantic_segmentation": ".png", "headlight_uv": ".exr"}
COLOUR_FILES = {"hdr_color": ".exr", "ldr_color": ".png"}
RAW_FILE = "raw"   # where the rig's sensor asks for it: 2-D DN (.png) or a mosaic stack (.npy)


def _write_ground_truth_file(path, modality: str, gt) -> None:
    """One ground-truth modality of a GroundTruth into ``path``."""
    if modality == "distance_to_image_plane":
        write_depth(path, gt.depth_z)
    elif modality == "distance_to_camera":
        write_depth(path, gt.depth_radial)
    elif modality == "normals":
        write_normals(path, gt.normals)
    elif modality == "instance_segmentation":
        write_png(path, gt.instance)
    elif modality == "semantic_segmentation":
        write_png(path, gt.semantic, palette=palette())   # class ids, the class colours as palette
    elif modality == "headlight_uv":
        write_headlight_uv(path, gt)
    else:
        raise KeyError(modality)


def write_ground_truth_files(paths: dict, gt) -> None:
    """Each modality of ``paths`` (modality -> path; the names of GROUND_TRUTH_FILES) from a GroundTruth."""
    for modality, path in paths.items():
        _write_ground_truth_file(path, modality, gt)


def camera_ldr(hdr_rgb: np.ndarray, white_cd_m2: float, rig=None, seed=0):
    """(8-bit ldr_color, raw frame or None) through the rig's camera (ledsim.camera: lens glare,
    sensor noise, ISP) where its ``[glare]`` / ``[sensor]`` enable them, else the clean
    fixed-exposure encoding. ``seed``: the image's temporal noise, e.g. (frame seed, illumination)."""
    if rig is None:
        return encode_ldr(hdr_rgb, white_cd_m2), None
    return camera_ldr_of(hdr_rgb, white_cd_m2, rig.sensor, rig.glare, rig.camera.fov_h_deg, seed)


def illumination_ldr(record, illumination):
    """(8-bit image, raw frame or None) of one illumination of a RenderRecord, as ``ledsim render``
    writes it: :func:`camera_ldr` with the image's noise seed (render seed, illumination name)."""
    return camera_ldr(record.images[illumination.spec], record.rig.camera.exposure_white_cd_m2, record.rig,
                      (record.settings.seed, illumination.name))


def camera_ldr_of(hdr_rgb: np.ndarray, white_cd_m2: float, sensor, glare, fov_h_deg: float, seed):
    """:func:`camera_ldr` from the camera models themselves (a SensorConfig and a GlareConfig, e.g.
    rebuilt from a frame's camera_params.json): what led_depth uses to re-encode recomposed inputs."""
    linear, raw = camera_image(hdr_rgb, sensor, white_cd_m2, seed, fov_h_deg, glare)
    return encode_ldr(linear, white_cd_m2), raw


def colour_files(raw=None, rig=None) -> dict[str, str]:
    """modality -> extension of one image's colour files: ``hdr_color`` (the render, cd/m^2),
    ``ldr_color`` (the camera's 8-bit image: :func:`camera_ldr`) and, where the rig's sensor asks
    for it, ``raw`` (2-D DN as .png, a mosaic stack as .npy)."""
    if raw is None or rig is None or not rig.sensor.write_raw:
        return dict(COLOUR_FILES)
    return {**COLOUR_FILES, RAW_FILE: ".png" if raw.dn.ndim == 2 else ".npy"}


def write_colour_files(paths: dict, hdr_rgb: np.ndarray, ldr: np.ndarray, raw=None) -> None:
    """One image's colour files at ``paths`` (modality -> path, the names of :func:`colour_files`)."""
    write_exr(paths["hdr_color"], hdr_rgb.astype(np.float32))
    write_png(paths["ldr_color"], ldr)
    if RAW_FILE in paths:
        (write_png if paths[RAW_FILE].suffix == ".png" else _write_npy)(paths[RAW_FILE], raw.dn)


def _write_npy(path, array: np.ndarray) -> None:
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=False)
    atomic_write_bytes(path, buf.getvalue())


def camera_params(record, illuminations: list[str], scene: dict | None = None, exposure: dict | None = None,
                  white_cd_m2: float | None = None) -> dict:
    """Intrinsics, extrinsics, every lamp's pose and photometry, settings and versions of a
    :class:`~ledsim.render.record.RenderRecord`. ``scene``: how to name the scene (default: its
    file name and sha256). ``exposure``: an auto exposure's white points (render/exposure.py
    describe); else the fixed ``white_cd_m2`` (default: the rig's, as in datasets)."""
    rig, s, cam, m = record.rig, record.settings, record.camera, record.module
    if scene is None:
        scene = {"file": Path(record.scene_source).name, "sha256": record.scene_sha256}
    # Files by name + sha256, never by absolute path: the same render on another machine or
    # checkout gives the same bytes.
    lamps = {name: {"to_world": lamp.to_world.tolist(), "photometry": lamp.photometry, "sha256": lamp.sha256,
                    "peak_cd": lamp.peak_cd} for name, lamp in record.lamps.items()}
    images = {"width": cam.width, "height": cam.height, "K": cam.K.tolist(), "K_opencv": cam.K_opencv.tolist()}
    if cam.window is not None:
        images["window"] = cam.window
    return {
        **images,                                    # width, height, K, K_opencv (+ window) of the images
        "fov_h_deg": rig.camera.fov_h_deg,           # of the full frame
        "K_convention": "K: pixel i spans [i, i+1], centre i+0.5, principal point (W/2, H/2); "
                        "K_opencv: pixel i centred on i, principal point ((W-1)/2, (H-1)/2)",
        "camera_to_world": cam.camera_to_world_opencv.tolist(),   # OpenCV camera axes (x right, y down, z forward)
        "world_to_camera": cam.world_to_camera_opencv.tolist(),
        "camera_to_world_mitsuba": cam.camera_to_world.tolist(),
        # a fixed white point (datasets, --exposure CD_M2), or each image's metered one (--exposure auto)
        **({"exposure": exposure} if exposure else
           {"exposure_white_cd_m2": white_cd_m2 if white_cd_m2 is not None else rig.camera.exposure_white_cd_m2}),
        "sensor": rig.sensor.describe(), "glare": rig.glare.describe(),   # ledsim.camera models
        "units": {"hdr_color": "cd/m^2 (linear sRGB, luminance Y)", "depth": "m", "lamps": "cd"},
        "hd_module": {"preset": m.name, "cols": m.cols, "rows": m.rows, "fov_h_deg": m.fov_h_deg,
                      "fov_v_deg": m.fov_v_deg, "lens": m.lens.__dict__},
        "lamps": lamps, "rig": rig.name, "rig_file": Path(rig.source).name if rig.source else "",
        "illuminations": illuminations,
        "scene": scene,
        "spp": record.spp, "seed": s.seed, "max_depth": s.max_depth, "ambient_lux": s.ambient_lux,
        "sampler": s.sampler, "light_groups": ({"scene_spp": record.spp, "ego_spp_per_lamp": record.ego_spp_per_lamp,
                                                "ego_seed": record.ego_seed} if record.ego_spp_per_lamp else None),
        "variant": record.variant,
        **({"denoise": s.denoise} if s.denoise != "none" else {}),   # absent: the raw render (older files)
        # absent: one ego render per illumination (scalar variant, joint_ego off, older files)
        **({"ego_trace": "joint"} if record.joint_ego else {}),
        **({"relight": record.relight} if s.relight else {}),   # None: relighting asked, every image true (scalar)
        "versions": record.versions,
    }
