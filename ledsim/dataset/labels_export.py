"""``ledsim dataset export ROOT --format coco|kitti``: a whole dataset's boxes in COCO or KITTI form.

COCO: ``OUT/instances_<split>.json``, one per split, every frame of the split one image whose
``file_name`` is the real path of its 8-bit image relative to ROOT
(``<illumination>/<split>/<map>/ldr_color/<frame>.png``: open it as ``ROOT / file_name``), tight
boxes and RLE masks of the thing classes (category ids = ledsim class ids, ledsim.semantics).

KITTI: ``OUT/<split>/label_2/<map>_<frame:06d>.txt`` (object lines as
``ledsim.scenes.annotations.to_kitti`` writes them), ``calib/<same>.txt`` (``P2`` = the image's
OpenCV intrinsics, pixel centres at integers, as KITTI's; the other matrices identity or zero)
and ``image_2/<same>.png`` (a hard link to the frame's ``ldr_color``, a copy where links are
impossible). KITTI needs 3D boxes in the camera frame: only frames with exact annotations
(procedural maps) have them; a fixed-scene frame is refused with one line.

Both read the dataset's own per-frame annotation files; nothing is written into ROOT.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..errors import LedsimError
from ..io import atomic_write_text, read_png
from ..scenes.annotations import to_coco, to_kitti
from . import layout
from .manifest import read_manifest
from .verify import complete_dataset

BOX_MODALITIES = ("bounding_box_2d_tight", "bounding_box_2d_loose", "bounding_box_3d", "occlusion")
FORMATS = ("coco", "kitti")


def _frames(root: Path, illumination: str | None):
    """(header, illumination folder, manifest entries) of a complete dataset."""
    header = complete_dataset(root)
    folders = list(header["illuminations"])
    folder = illumination or folders[0]
    if folder not in folders:
        raise LedsimError(f"no illumination folder {folder!r} (folders: {', '.join(folders)})", source=str(root))
    return header, folder, read_manifest(root)[0]


def frame_annotations(root: Path, folder: str, r: dict) -> dict:
    """The frame's four annotation files, in ``compute_annotations``' form (``data`` + ``camera``);
    the fixed-scene fallback's files (``boxes`` / ``objects``) get the same keys, without 3D."""
    ann = {}
    for mod in BOX_MODALITIES:
        path = layout.frame_path(root, folder, r["split"], r["map"], mod, r["index"])
        try:
            ann[mod] = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise LedsimError(f"cannot read the frame's {mod} ({exc})", source=str(path)) from None
    if "data" in ann["bounding_box_2d_tight"]:
        return ann
    width, height = ann["bounding_box_2d_tight"]["image"]
    camera = {"width": width, "height": height}
    tight = [{**b, "key": b.get("instance", "")} for b in ann["bounding_box_2d_tight"]["boxes"]]
    occl = [{**o, "occlusion_ratio": o.get("occlusion_ratio") or 0.0} for o in ann["occlusion"]["objects"]]
    return {"bounding_box_2d_tight": {"data": tight, "camera": camera}, "occlusion": {"data": occl, "camera": camera},
            "bounding_box_3d": None}


def image_name(folder: str, r: dict) -> str:
    """The frame's 8-bit image, relative to ROOT (COCO ``file_name``)."""
    return layout.frame_path("", folder, r["split"], r["map"], "ldr_color", r["index"]).as_posix()


def export_coco(root, out, *, illumination: str | None = None) -> list[Path]:
    """One COCO file per split (see the module doc); returns their paths."""
    root, out = Path(root), Path(out)
    _, folder, entries = _frames(root, illumination)
    by_split: dict[str, list] = {}
    for r in entries:
        inst = read_png(layout.frame_path(root, folder, r["split"], r["map"], "instance_segmentation", r["index"]))
        by_split.setdefault(r["split"], []).append(
            {"file_name": image_name(folder, r), "annotations": frame_annotations(root, folder, r),
             "instance_seg": inst})
    paths = []
    for split, images in by_split.items():
        coco = to_coco(images)
        coco["info"]["image_root"] = "the dataset folder: open ROOT / file_name"
        path = out / f"instances_{split}.json"
        atomic_write_text(path, json.dumps(coco, sort_keys=True) + "\n")
        paths.append(path)
    return paths


def kitti_calib(K_opencv) -> str:
    """A KITTI calib file for a camera with these intrinsics (P0..P3 the same, no rectification)."""
    P = np.hstack([np.asarray(K_opencv, float), np.zeros((3, 1))])
    p = " ".join(f"{v:.6e}" for v in P.ravel())
    eye = " ".join(f"{v:.6e}" for v in np.eye(3).ravel())
    zero = " ".join(f"{v:.6e}" for v in np.hstack([np.eye(3), np.zeros((3, 1))]).ravel())
    return "".join(f"P{i}: {p}\n" for i in range(4)) + f"R0_rect: {eye}\nTr_velo_to_cam: {zero}\nTr_imu_to_velo: {zero}\n"


def _link_or_copy(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)


def export_kitti(root, out, *, illumination: str | None = None) -> int:
    """KITTI object folders per split (see the module doc); returns the number of frames. Every
    frame is checked before anything is written."""
    root, out = Path(root), Path(out)
    _, folder, entries = _frames(root, illumination)
    frames = [(r, frame_annotations(root, folder, r)) for r in entries]
    for r, ann in frames:
        if ann["bounding_box_3d"] is None:
            raise LedsimError(f"frame {layout.frame_id(r['split'], r['map'], r['index'])} has no exact 3D boxes "
                              f"(a fixed XML scene): KITTI needs them; use --format coco", source=str(root))
    for r, ann in frames:
        stem = f"{r['map']}_{r['index']:06d}"
        cam = json.loads(layout.frame_path(root, folder, r["split"], r["map"], "camera_params", r["index"])
                         .read_text(encoding="utf-8"))
        base = out / r["split"]
        atomic_write_text(base / "label_2" / f"{stem}.txt", to_kitti(ann))
        atomic_write_text(base / "calib" / f"{stem}.txt", kitti_calib(cam["K_opencv"]))
        _link_or_copy(layout.frame_path(root, folder, r["split"], r["map"], "ldr_color", r["index"]),
                      base / "image_2" / f"{stem}.png")
    return len(frames)


def export_labels(fmt: str, root, out, *, illumination: str | None = None):
    """``export_coco`` or ``export_kitti`` into a staging folder beside ``out``, renamed to ``out``
    when complete: an error leaves no half-written export, and ``out`` must be new or empty."""
    out = check_out(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        result = {"coco": export_coco, "kitti": export_kitti}[fmt](root, staging, illumination=illumination)
        if out.exists():
            out.rmdir()   # empty (check_out): replaced by the finished export
        os.replace(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return result


def check_out(out) -> Path:
    """An export folder that does not exist or is empty: an export never mixes with other files."""
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise LedsimError("export folder exists and is not empty (choose a new --out)", source=str(out))
    return out
