"""One dataset frame's files in the NSDD layout (dataset/layout.py), written while it renders.

:func:`write_nsdd_frame` runs a frame's render and writes its files on the I/O thread, in the order
the render hands them over: the shared ground truth and the frame's JSON (annotations, camera)
under the first illumination folder, then each illumination's colour files (the camera model runs
there, off the render thread) and road glare, then the shared files linked into the other
illumination folders (copied where links are impossible). Every file is written atomically;
:class:`FrameFiles` holds what was written and its checksums, which the manifest entry lists.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import time
from pathlib import Path

from ..io import atomic_path, is_disk_full
from ..io.files import file_digest
from ..render import outputs
from . import layout
from .faults import maybe_fault


def link_or_copy(src: Path, dst: Path) -> bool:
    """Atomically make ``dst`` a hard link to ``src`` (True) or, where links fail, a copy (False).

    A ``dst`` that already is ``src`` (a frame redone after its links were made) is left as it
    is: renaming a link onto another link of the same file is a no-op that would leave the
    temporary link behind.
    """
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        if os.path.samefile(src, dst):
            return True
    except FileNotFoundError:
        pass
    fd, tmp = tempfile.mkstemp(dir=dst.parent, prefix=f".{dst.stem}.", suffix=".tmp" + dst.suffix)
    os.close(fd)
    os.unlink(tmp)
    try:
        os.link(src, tmp)
        os.replace(tmp, dst)
        return True
    except OSError as exc:
        if is_disk_full(exc):
            raise
    finally:
        # after a no-op rename (dst became a link of src meanwhile) or a failed one
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    with atomic_path(dst) as t:
        shutil.copyfile(src, t)
    return False


class FrameFiles:
    """One frame's files in the NSDD layout and their manifest checksums. Its write steps run on the
    I/O thread in the order they are handed to it: ground truth, then per illumination its colour
    files and glare, then the links."""

    def __init__(self, root: Path, job, folder_of: dict[str, str]):
        self.root, self.job = root, job
        self.folder_of = folder_of                 # illumination spec -> its folder, in order
        self.folders = list(folder_of.values())
        self.files: dict[str, dict] = {}     # path relative to the root -> sha256 and size
        self.shared: list = []               # (modality, path, digest) of the ground truth, written once
        self.links = 0                       # how many of its copies are hard links

    def path(self, folder: str, modality: str) -> Path:
        return layout.frame_path(self.root, folder, self.job.split, self.job.map_name, modality, self.job.index)

    def _checksum(self, p: Path, digest=None):
        digest = digest or file_digest(p)
        self.files[layout.rel(self.root, p)] = {"sha256": digest[0], "bytes": digest[1]}
        return digest

    def _shared_paths(self, files: dict) -> dict:
        """modality -> path under the first illumination, for ``files`` (modality -> extension)."""
        for modality, ext in files.items():
            assert ext == layout.GROUND_TRUTH_MODALITIES[modality], (modality, ext)
        return {modality: self.path(self.folders[0], modality) for modality in files}

    def write_ground_truth(self, gt, shared_json: dict) -> None:
        """The shared ground truth and JSON files (annotations, camera), under the first illumination only."""
        paths = self._shared_paths(outputs.GROUND_TRUTH_FILES)
        outputs.write_ground_truth_files(paths, gt)
        json_paths = self._shared_paths({name: ".json" for name in shared_json})
        for name, data in shared_json.items():
            outputs.write_json(json_paths[name], data)
        for name, p in {**paths, **json_paths}.items():
            self.shared.append((name, p, self._checksum(p)))
        maybe_fault(self.job.id, "files")

    def write_colour(self, folder: str, hdr_rgb, rig, glare: dict) -> None:
        """One illumination's colour files through the rig's camera (seeded by frame and folder) and
        its glare at other road users' eyes (ledsim.road_glare)."""
        ldr, raw = outputs.camera_ldr(hdr_rgb, rig.camera.exposure_white_cd_m2, rig, (self.job.seed, folder))
        paths = {modality: self.path(folder, modality) for modality in outputs.colour_files(raw, rig)}
        outputs.write_colour_files(paths, hdr_rgb, ldr, raw)
        for p in paths.values():
            self._checksum(p)
        p = self.path(folder, "glare")
        outputs.write_json(p, glare)
        self._checksum(p)

    def link(self) -> None:
        """The shared ground truth into every other illumination's folder."""
        for folder in self.folders[1:]:
            for name, src, digest in self.shared:
                dst = self.path(folder, name)
                self.links += link_or_copy(src, dst)
                self._checksum(dst, digest)


class _Writes:
    """Calls handed to the I/O thread, in order. Leaving the block never leaves one running into
    the next frame: each is cancelled or waited for."""

    def __init__(self, pool):
        self.pool, self.futures = pool, []

    def submit(self, fn, *args) -> None:
        self.futures.append(self.pool.submit(fn, *args))

    def wait(self) -> None:
        """Wait for every call; re-raise the first failure."""
        for fut in self.futures:
            fut.result()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        for fut in self.futures:
            fut.cancel()
            if not fut.cancelled():
                fut.exception()


def write_nsdd_frame(root: Path, job, folder_of: dict[str, str], render, pool, *, rig, shared_json):
    """Render a frame with ``render(on_ground_truth=..., on_image=...)`` (a SceneRenderer's
    ``record`` bound to its illuminations) while its files are written through ``pool`` (the I/O
    thread, or one that runs each call at once); ``folder_of``: illumination spec -> folder, in
    order; ``shared_json(record)``: the frame's JSON files besides the ground truth (name -> data).
    Returns (RenderRecord, FrameFiles, {"ground_truth": when it arrived, "wait": when the render
    ended}, perf_counter times)."""
    files, times = FrameFiles(root, job, folder_of), {}
    with _Writes(pool) as writes:
        def on_ground_truth(record):
            data = shared_json(record)
            times["ground_truth"] = time.perf_counter()
            writes.submit(files.write_ground_truth, record.ground_truth, data)

        def on_image(ill, record):
            writes.submit(files.write_colour, folder_of[ill.spec], record.images[ill.spec], rig, record.glare[ill.spec])

        record = render(on_ground_truth=on_ground_truth, on_image=on_image)
        writes.submit(files.link)
        times["wait"] = time.perf_counter()
        writes.wait()
    return record, files, times
