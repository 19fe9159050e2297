"""The files a dataset's frames are made from, by content: what a resume checks has not changed.

The config's fingerprint (config.py) covers its keys and the top rig and scene files; a frame also
depends on the rig's bases (``base = "..."``, recursively), every photometry file the rig names
(the HD module's included) and the files a fixed scene XML reads (meshes, textures, includes).
``dataset.json`` records each one's sha256 under ``inputs``; a resume whose inputs differ is
refused naming the changed file, so no dataset ever mixes frames of two rigs or scenes.
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

from ..errors import LedsimError
from ..io.files import file_sha256
from .config import DatasetConfig, build_rig


def input_files(cfg: DatasetConfig) -> dict[str, Path]:
    """label -> file, for every file the frames of ``cfg`` read. Labels name the role and the file
    (never an absolute path: the same dataset on another machine has the same labels)."""
    rig = build_rig(cfg)
    files = {}
    for k, path in enumerate(rig.files):
        files[f"rig {Path(path).name}" if k == 0 else f"rig base {k}: {Path(path).name}"] = Path(path)
    for lamp in (rig.hd_module, *rig.lamps.values()):
        files[f"photometry {lamp.name}: {Path(lamp.photometry).name}"] = Path(lamp.photometry)
    for m in cfg.maps:
        if m.scene:
            xml = Path(m.scene)
            for path in scene_files(xml):
                files[f"scene {m.name}: {os.path.relpath(path, xml.parent)}"] = path
    return files


def scene_files(xml: Path, seen: frozenset = frozenset()) -> list[Path]:
    """``xml`` and every file it names (``filename`` values: meshes, textures, included XML, read
    in turn), relative names resolved against its folder. A name built from a ``$parameter`` is
    left out: which file it is depends on the frame's parameters, which the config fingerprints."""
    xml = xml.resolve()
    try:
        root = ET.parse(xml).getroot()
    except (OSError, ET.ParseError) as exc:
        raise LedsimError(f"cannot read the scene ({exc})", source=str(xml)) from None
    found = [xml]
    for el in root.iter():
        name = el.get("filename") if el.tag == "include" else (
            el.get("value") if el.tag == "string" and el.get("name") == "filename" else None)
        if not name or "$" in name:
            continue
        path = (xml.parent / name).resolve()
        if path in seen or path in found or not path.is_file():
            continue   # a missing file is Mitsuba's error to report, with its context
        found += scene_files(path, seen | {xml}) if path.suffix.lower() == ".xml" else [path]
    return found


def input_digests(files: dict[str, Path]) -> dict[str, str]:
    """label -> sha256 of each of :func:`input_files`: ``dataset.json``'s ``inputs``."""
    return {label: file_sha256(path) for label, path in files.items()}


def changed_inputs(recorded: dict, now: dict[str, str], files: dict[str, Path]) -> str:
    """'' when ``now`` matches the ``inputs`` recorded in dataset.json, else the changed files
    (local paths), one phrase."""
    changed = [str(files.get(label, label)) for label in sorted(set(recorded) | set(now))
               if recorded.get(label) != now.get(label)]
    if not changed:
        return ""
    more = f" and {len(changed) - 3} more" if len(changed) > 3 else ""
    return ", ".join(changed[:3]) + more
