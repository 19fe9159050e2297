"""``ledsim dataset export ROOT --format webdataset``: tar shards, one folder per split.

``OUT/<split>/shard-000000.tar`` holds ``shard_size`` frames in frame order. A frame's files share
the key ``<map>-<frame, 6 digits>``: shared ground truth as ``<key>.<modality>.<ext>``, images as
``<key>.<illumination>.<modality>.<ext>``, and ``<key>.json`` (frame id, seed, scene, checksums).
Tar members have fixed owners and mtime 0: the same dataset gives the same shard bytes.
"""
from __future__ import annotations

import io
import json
import tarfile
from pathlib import Path

from ..io import atomic_path
from . import layout
from .manifest import read_manifest
from .verify import complete_dataset


def _key(map_name: str, index: int) -> str:
    return f"{map_name.replace('.', '_')}-{index:06d}"


def _add(tar: tarfile.TarFile, name: str, data: bytes) -> None:
    info = tarfile.TarInfo(name)
    info.size, info.mtime, info.mode = len(data), 0, 0o644
    info.uid = info.gid = 0
    info.uname = info.gname = ""
    tar.addfile(info, io.BytesIO(data))


def export_webdataset(root, out, *, shard_size: int = 1000) -> list[Path]:
    root, out = Path(root), Path(out)
    header = complete_dataset(root)
    folders = list(header["illuminations"])
    entries, _ = read_manifest(root)
    by_split: dict[str, list] = {}
    for r in entries:
        by_split.setdefault(r["split"], []).append(r)
    shards = []
    for split, recs in by_split.items():
        for s in range(0, len(recs), shard_size):
            path = out / split / f"shard-{s // shard_size:06d}.tar"
            with atomic_path(path) as tmp:
                with tarfile.open(tmp, "w", format=tarfile.PAX_FORMAT) as tar:
                    for r in recs[s:s + shard_size]:
                        key = _key(r["map"], r["index"])
                        meta = {k: r[k] for k in ("frame", "split", "map", "index", "seed", "scene")}
                        meta["files"] = r["files"]
                        _add(tar, f"{key}.json", (json.dumps(meta, sort_keys=True) + "\n").encode())
                        for mod, ext in layout.GROUND_TRUTH_MODALITIES.items():
                            p = layout.frame_path(root, folders[0], r["split"], r["map"], mod, r["index"])
                            _add(tar, f"{key}.{mod}{ext}", p.read_bytes())
                        for f in folders:
                            for mod, ext in layout.PER_ILLUMINATION_MODALITIES.items():
                                p = layout.frame_path(root, f, r["split"], r["map"], mod, r["index"])
                                _add(tar, f"{key}.{f}.{mod}{ext}", p.read_bytes())
            shards.append(path)
    return shards
