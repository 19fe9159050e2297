"""``ROOT/manifest.jsonl``: one JSON line per finished frame, appended atomically.

Only the driver writes it. A line is appended with one ``write`` on an ``O_APPEND`` descriptor and
fsynced; a line cut short by a crash is not valid JSON and is dropped (and the file rewritten
without it) on the next open. The manifest is the only file with timings in it.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

from ..io import atomic_write_text
from .layout import MANIFEST_FILE


def read_manifest(root: Path) -> tuple[list[dict], int]:
    """(entries, number of damaged lines)."""
    path = Path(root) / MANIFEST_FILE
    if not path.exists():
        return [], 0
    entries, bad = [], 0
    data = path.read_bytes()
    for line in data.split(b"\n"):
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
            if not isinstance(entry, dict) or "frame" not in entry or "files" not in entry:
                raise ValueError
            entries.append(entry)
        except ValueError:
            bad += 1
    return entries, bad


def rewrite_manifest(root: Path, entries: list[dict]) -> None:
    atomic_write_text(Path(root) / MANIFEST_FILE, "".join(_line(r) for r in entries))


def _line(entry: dict) -> str:
    return json.dumps(entry, sort_keys=True, allow_nan=False, separators=(",", ":")) + "\n"


class ManifestWriter:
    def __init__(self, root: Path):
        self.path = Path(root) / MANIFEST_FILE
        self.fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        # A previous run killed mid-append may have left a line without its newline.
        size = os.fstat(self.fd).st_size
        if size:
            with open(self.path, "rb") as fh:
                fh.seek(size - 1)
                if fh.read(1) != b"\n":
                    os.write(self.fd, b"\n")

    def append(self, entry: dict) -> None:
        data = _line(entry).encode()
        written = os.write(self.fd, data)
        if written != len(data):  # short write (disk full): cut line, dropped on the next read
            raise OSError(28, "No space left on device (manifest)")
        os.fsync(self.fd)

    def close(self) -> None:
        os.close(self.fd)
