"""``ledsim dataset verify ROOT``: every frame complete, checksums right, pairs aligned, no orphans.

Checks, each problem one line:
- every planned frame (from dataset.json) has a manifest entry, and every entry's files exist
  with the recorded size and SHA-256;
- every frame has every modality in every illumination folder;
- the official loader's pairing holds: per map folder, natsorted ``ldr_color/*.png`` and
  ``distance_to_image_plane/*.exr`` have equal counts and equal stems position by position, and
  every illumination holds the same stems;
- no file under ROOT that no manifest entry accounts for (orphans), and no stray temporary file;
- with checksums on (the default), depth that no renderer means: NaN or negative metres in
  ``distance_to_image_plane`` / ``distance_to_camera`` (sky is +inf), counted per frame.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import LedsimError
from ..io import read_exr
from ..io.files import file_digest
from . import layout
from .generate import read_header
from .manifest import read_manifest


DEPTH_MODALITIES = ("distance_to_image_plane", "distance_to_camera")


def _bad_depth(path: Path) -> str:
    """'N NaN and M negative pixel(s)', or '' for depth that is finite >= 0 or +inf."""
    try:
        chans = read_exr(path)
    except LedsimError as exc:
        return f"an unreadable depth image ({exc})"
    d = chans.get("Y")
    if d is None:
        return f"no depth channel Y (has {', '.join(chans)})"
    nan, neg = int(np.isnan(d).sum()), int((d < 0).sum())
    parts = [f"{nan} NaN" if nan else "", f"{neg} negative" if neg else ""]
    return " and ".join(t for t in parts if t) + " depth pixel(s)" if nan or neg else ""


def verify(root: str | Path, *, checksums: bool = True) -> tuple[list[str], int]:
    """(problems, number of finished frames)."""
    root = Path(root)
    header = read_header(root)
    folders = list(header["illuminations"])
    problems: list[str] = []
    by_id = _manifest_records(root, problems)
    expected = _expected_frames(header["config"], by_id, problems)
    known = _check_frame_files(root, folders, by_id, expected, checksums, problems)
    _check_pairing(root, folders, problems)
    _check_strays(root, known, problems)
    return problems, len(by_id)


def complete_dataset(root: str | Path) -> dict:
    """The header (dataset.json) of a dataset that verifies (sizes, not checksums), else one
    LedsimError naming the first problem: what an export reads."""
    header = read_header(Path(root))
    problems, _ = verify(root, checksums=False)
    if problems:
        raise LedsimError(f"dataset has {len(problems)} problem(s) ('ledsim dataset verify' lists them); "
                          f"first: {problems[0]}", source=str(root))
    return header

def _manifest_records(root: Path, problems: list[str]) -> dict[str, dict]:
    """Frame id -> its manifest entry (damaged and repeated lines reported)."""
    entries, bad = read_manifest(root)
    if bad:
        problems.append(f"{layout.MANIFEST_FILE}: {bad} damaged line(s)")
    by_id: dict[str, dict] = {}
    for entry in entries:
        if entry["frame"] in by_id:
            problems.append(f"{layout.MANIFEST_FILE}: frame {entry['frame']} recorded twice")
        by_id[entry["frame"]] = entry
    return by_id


def _expected_frames(cfg: dict, by_id: dict, problems: list[str]) -> dict[str, tuple[str, str, int]]:
    """Frame id -> (split, map, index) of every frame the config asks for; unfinished and unknown
    frames reported."""
    expected: dict[str, tuple[str, str, int]] = {}
    for m in cfg["maps"]:
        for k in range(m["frames"]):
            expected[layout.frame_id(m["split"], m["name"], k)] = (m["split"], m["name"], k)
    problems += [f"frame {fid}: not finished (no manifest entry)" for fid in expected if fid not in by_id]
    problems += [f"frame {fid}: in the manifest but not in the dataset's config" for fid in by_id if fid not in expected]
    return expected


def _check_frame_files(root: Path, folders, by_id, expected, checksums: bool, problems: list[str]) -> set[str]:
    """Every recorded file present, of its size and checksum, depth without NaN / negatives;
    returns the files the manifest knows."""
    known: set[str] = set()
    for fid, entry in by_id.items():
        split, map_name, k = expected.get(fid, (entry["split"], entry["map"], entry["index"]))
        want = {layout.rel(root, layout.frame_path(root, f, split, map_name, mod, k))
                for f in folders for mod in layout.MODALITIES}
        files = entry["files"]
        for rel in sorted(want - set(files)):
            problems.append(f"frame {fid}: {rel} missing from its manifest entry")
        for rel, info in sorted(files.items()):
            known.add(rel)
            problem = _file_problem(root / rel, rel, info, checksums, rel.split("/")[0] == folders[0])
            if problem:
                problems.append(f"frame {fid}: {rel} {problem}")
    return known


def _file_problem(p: Path, rel: str, info: dict, checksums: bool, first_folder: bool) -> str:
    if not p.is_file():
        return "missing"
    size = p.stat().st_size
    if size != info["bytes"]:
        return f"has {size} bytes, expected {info['bytes']} (truncated or changed)"
    if checksums and file_digest(p)[0] != info["sha256"]:
        return "checksum mismatch"
    if checksums and first_folder and p.parent.name in DEPTH_MODALITIES:
        bad_depth = _bad_depth(p)   # shared ground truth: the first folder's copy is every folder's
        return f"has {bad_depth}" if bad_depth else ""
    return ""


def _check_pairing(root: Path, folders, problems: list[str]) -> None:
    """Pairing as the official loader does it: natsort each modality per map folder, pair by position."""
    stems_of: dict[tuple[str, str], list] = {}
    for f in folders:
        for split_dir in sorted((root / f).glob("*")) if (root / f).is_dir() else []:
            for map_dir in sorted(p for p in split_dir.iterdir() if p.is_dir()):
                imgs = sorted((p.stem for p in (map_dir / "ldr_color").glob("*.png")), key=layout.natural_key)
                deps = sorted((p.stem for p in (map_dir / "distance_to_image_plane").glob("*.exr")),
                              key=layout.natural_key)
                where = layout.rel(root, map_dir)
                if len(imgs) != len(deps):
                    problems.append(f"{where}: {len(imgs)} ldr_color vs {len(deps)} distance_to_image_plane files "
                                    f"(the official loader would misalign pairs)")
                for a, b in zip(imgs, deps):
                    if a != b:
                        problems.append(f"{where}: pair by position misaligned: ldr_color/{a}.png with "
                                        f"distance_to_image_plane/{b}.exr")
                        break
                stems_of.setdefault((split_dir.name, map_dir.name), []).append((f, imgs))
    for (split, map_name), entries in sorted(stems_of.items()):
        ref_f, ref = entries[0]
        for f, stems in entries[1:]:
            if stems != ref:
                problems.append(f"{split}/{map_name}: {f} and {ref_f} hold different frames")
        if len(entries) != len(folders):
            problems.append(f"{split}/{map_name}: present in {len(entries)} of {len(folders)} illumination folders")


def _check_strays(root: Path, known: set[str], problems: list[str]) -> None:
    """Orphans and stray temporary files."""
    for dirpath, _dirs, names in os.walk(root):
        for name in names:
            rel = layout.rel(root, Path(dirpath) / name)
            if rel in known or rel in layout.ROOT_FILES:
                continue
            if layout.is_temp(name):
                problems.append(f"{rel}: stray temporary file (an interrupted write; 'generate' removes it)")
            else:
                problems.append(f"{rel}: orphan file (no manifest entry lists it)")
