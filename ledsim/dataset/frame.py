"""One frame: scene -> renderer -> RenderRecord (ground truth + one image per illumination) -> files
in the NSDD layout.

A worker builds one :class:`FrameWorker` (Mitsuba loaded, variant chosen, lamp textures cached
for the life of the process) and calls :meth:`FrameWorker.run` for many frames. Every file is
written atomically; shared ground truth is written once under the first illumination and
hard-linked into the others. The returned manifest entry (checksums, statistics) is what the driver
commits to the manifest - a frame is finished only then.
"""
from __future__ import annotations

import contextlib
import errno
import os
import shutil
import tempfile
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from ..errors import LedsimError
from ..headlight import parse_illumination
from ..io import atomic_path, is_disk_full
from ..io.files import file_digest
from ..render import RigLamps, SceneRenderer, outputs
from ..render.outputs import camera_params, write_json
from ..render.variant import choose_variant, kernel_counts, kernels_between, set_thread_count
from ..signals import interrupt_pending
from ..spectra import luminance
from . import layout
from .boxes import frame_annotations
from .config import DatasetConfig, build_rig, frame_seed
from .frame_scene import frame_scene
from .recycling import rss_mb

FAULT_ENV = "LEDSIM_DATASET_FAULT"   # testing aid: "<frame id>=<errno name>|raise|kill", comma-separated


@dataclass(frozen=True)
class FrameJob:
    split: str
    map_name: str
    index: int
    seed: int

    @property
    def id(self) -> str:
        return layout.frame_id(self.split, self.map_name, self.index)


def plan(cfg: DatasetConfig) -> list[FrameJob]:
    """Every frame of the dataset, in a fixed order."""
    return [FrameJob(m.split, m.name, k, frame_seed(cfg.seed, m.name, k)) for m in cfg.maps for k in range(m.frames)]


class FrameFailed(Exception):
    """A frame could not be made; carries the frame id and a one-line reason."""

    def __init__(self, frame: str, reason: str, disk_full: bool = False):
        super().__init__(f"frame {frame}: {reason}")
        self.frame, self.reason, self.disk_full = frame, reason, disk_full

    def __reduce__(self):
        return (FrameFailed, (self.frame, self.reason, self.disk_full))


def _failure(frame: str, exc: Exception) -> FrameFailed:
    """``exc`` (raised while making ``frame``) as a FrameFailed with a one-line reason: a failing
    frame must not take the run down."""
    if isinstance(exc, FrameFailed):
        return exc
    if isinstance(exc, OSError):
        return FrameFailed(frame, f"{exc.strerror or exc} ({errno.errorcode.get(exc.errno, exc.errno)})"
                           + (f": {exc.filename}" if exc.filename else ""), disk_full=is_disk_full(exc))
    if isinstance(exc, LedsimError):
        return FrameFailed(frame, str(exc))
    msg = str(exc).strip().splitlines()
    return FrameFailed(frame, f"{type(exc).__name__}: {msg[-1] if msg else ''}"[:400])


# -- file helpers ----------------------------------------------------------------------------------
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


def _maybe_fault(frame: str, stage: str) -> None:
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return
    for item in spec.split(","):
        fid, _, what = item.partition("=")
        what, _, at = what.partition("@")
        if fid != frame or (at or "files") != stage:
            continue
        if what == "kill":
            os.kill(os.getpid(), 9)
        if what == "raise":
            raise RuntimeError("injected failure")
        code = getattr(errno, what, errno.EIO)
        raise OSError(code, os.strerror(code))


def stable_camera_params(record, illuminations: list[str], scene) -> dict:
    """camera_params of a RenderRecord without per-run paths: the scene is named by its stable
    label and XML hash."""
    return camera_params(record, illuminations, scene={"label": scene.label, "sha256": scene.sha256,
                                                       "params": dict(sorted(scene.params.items()))})


class _FrameFiles:
    """One frame's files in the NSDD layout and their manifest checksums. The write steps run on
    the I/O thread in the order they are handed to it: ground truth, then per illumination its
    colour files and glare, then the links."""

    def __init__(self, root: Path, job: FrameJob, folders: list[str]):
        self.root, self.job, self.folders = root, job, folders
        self.files: dict[str, dict] = {}     # path relative to the root -> sha256 and size
        self.shared: list = []               # (modality, path, digest) of the ground truth, written once
        self.links = 0                       # how many of its copies are hard links

    def path(self, folder: str, modality: str) -> Path:
        return layout.frame_path(self.root, folder, self.job.split, self.job.map_name, modality, self.job.index)

    def _checksum(self, p: Path, digest=None):
        digest = digest or file_digest(p)
        self.files[layout.rel(self.root, p)] = {"sha256": digest[0], "bytes": digest[1]}
        return digest

    def write_ground_truth(self, writers: dict) -> None:
        """The shared ground truth (and annotations, camera), under the first illumination only."""
        for name, (ext, write) in writers.items():
            assert ext == layout.GROUND_TRUTH_MODALITIES[name], (name, ext)
            p = self.path(self.folders[0], name)
            write(p)
            self.shared.append((name, p, self._checksum(p)))
        _maybe_fault(self.job.id, "files")

    def write_colour(self, folder: str, make_files) -> None:
        """``make_files()``: modality -> (extension, write(path)) (the camera model runs here, off the render thread)."""
        for name, (_ext, write) in make_files().items():
            p = self.path(folder, name)
            write(p)
            self._checksum(p)

    def write_glare(self, folder: str, data: dict) -> None:   # glare at other road users' eyes (ledsim.road_glare)
        p = self.path(folder, "glare")
        write_json(p, data)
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


class _Inline:
    """An executor that runs each call at once (``overlap_io=False``)."""

    def submit(self, fn, *args):
        fut = Future()
        try:
            fut.set_result(fn(*args))
        except BaseException as exc:  # re-raised by result(), like a pool's future
            fut.set_exception(exc)
        return fut


class FrameWorker:
    """Renders frames of one dataset; one per worker process (Mitsuba is loaded once)."""

    def __init__(self, cfg: DatasetConfig, root: str | Path, *, threads: int | None = None,
                 overlap_io: bool = True):
        self.cfg = cfg
        self.root = Path(root)
        self.rig = build_rig(cfg)
        self.illuminations = {folder: parse_illumination(spec) for folder, spec in cfg.illuminations.items()}
        self._folder_of = {ill.spec: folder for folder, ill in self.illuminations.items()}
        self.variant, _ = choose_variant(cfg.variant)
        if threads:
            set_thread_count(threads)
        self.lamps = RigLamps(self.rig)   # lamp textures built once, reused for every scene
        self.maps = {(m.split, m.name): m for m in cfg.maps}
        self._io = None
        self.overlap_io = overlap_io

    def make_renderer(self, scene, settings):
        """A SceneRenderer of ``scene`` (a FrameScene: its description, loaded in memory) sharing
        this worker's lamps."""
        return SceneRenderer(scene.spec, self.rig, settings, lamps=self.lamps)

    def _io_pool(self):
        if not self.overlap_io:
            return _Inline()
        if self._io is None:
            self._io = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ledsim-io")
        return self._io

    def close(self) -> None:
        if self._io is not None:
            self._io.shutdown(wait=True)
            self._io = None

    def run(self, job: FrameJob) -> dict:
        """Make every file of ``job``; return its manifest entry. Raises :class:`FrameFailed`."""
        try:
            return self._run(job)
        except Exception as exc:
            if interrupt_pending():   # Ctrl-C / SIGTERM, maybe wrapped by drjit: stop, do not fail the frame
                raise KeyboardInterrupt("interrupted") from None
            raise _failure(job.id, exc) from None

    def _run(self, job: FrameJob) -> dict:
        """Load the scene, render it (ground truth, then each illumination) while its files are
        written on the I/O thread, link the shared ground truth, and say what was made."""
        t = {"start": time.perf_counter(), "kernels": kernel_counts()}
        scene, renderer = self._load(job)
        t["loaded"] = time.perf_counter()
        files = _FrameFiles(self.root, job, list(self.illuminations))
        with _Writes(self._io_pool()) as writes:
            record = renderer.record(self.illuminations.values(),
                                     on_ground_truth=partial(self._write_ground_truth, writes, files, job, scene, t),
                                     on_image=partial(self._write_colour, writes, files, job))
            writes.submit(files.link)
            t["wait"] = time.perf_counter()
            writes.wait()
        _maybe_fault(job.id, "done")
        t["end"] = time.perf_counter()
        t["kernels"] = kernels_between(t["kernels"], kernel_counts())
        return self._manifest_entry(job, scene, record, files, t)

    def _load(self, job: FrameJob):
        """The frame's scene and a renderer of it."""
        cfg = self.cfg
        m = self.maps[(job.split, job.map_name)]
        scene = frame_scene(m, job.index, job.seed, dataset_seed=cfg.seed,
                            cull=(self.rig, cfg.window and cfg.window.crop_box) if cfg.cull else None)
        return scene, self.make_renderer(scene, cfg.frame_settings(job.seed, self.variant))

    def _write_ground_truth(self, writes: _Writes, files: _FrameFiles, job: FrameJob, scene, t: dict, record) -> None:
        """Annotate the frame and hand its shared files (ground truth, boxes, camera) to the I/O thread."""
        annotations = frame_annotations(record, scene.objects)
        cam = stable_camera_params(record, [ill.spec for ill in self.illuminations.values()], scene)
        cam["frame"] = {"id": job.id, "index": job.index, "seed": job.seed, "illuminations": dict(self.cfg.illuminations)}
        writers = dict(outputs.ground_truth_files(record.ground_truth))
        for name, data in {**annotations, "camera_params": cam}.items():
            writers[name] = (".json", (lambda d: lambda p: outputs.write_json(p, d))(data))
        t["ground_truth"] = time.perf_counter()
        writes.submit(files.write_ground_truth, writers)

    def _write_colour(self, writes: _Writes, files: _FrameFiles, job: FrameJob, ill, record) -> None:
        """Hand one illumination's colour files and glare to the I/O thread."""
        folder = self._folder_of[ill.spec]
        img, white = record.images[ill.spec], self.rig.camera.exposure_white_cd_m2
        writes.submit(files.write_colour, folder,
                      lambda: outputs.colour_files(img, white, rig=self.rig, seed=(job.seed, folder)))
        writes.submit(files.write_glare, folder, record.glare[ill.spec])

    def _manifest_entry(self, job: FrameJob, scene, record, files: _FrameFiles, t: dict) -> dict:
        specs = {folder: ill.spec for folder, ill in self.illuminations.items()}
        lum = {f: luminance(record.images[spec]) for f, spec in specs.items()}
        st = record.stats
        return {
            "frame": job.id, "split": job.split, "map": job.map_name, "index": job.index, "seed": job.seed,
            "scene": scene.label,
            "files": dict(sorted(files.files.items())),
            "luminance_cd_m2": {f: {"mean": float(v.mean()), "p99": float(np.percentile(v, 99))} for f, v in lum.items()},
            "stats": {"load_s": round(t["loaded"] - t["start"], 4),
                      "ground_truth_s": round(t["ground_truth"] - t["loaded"], 4),
                      "render_s": {f: round(st.render_s[spec], 4) for f, spec in specs.items()},
                      # a scene-lights image switches no lamp: no setup of its own
                      "setup_s": {f: round(st.setup_s.get(spec, 0.0), 4) for f, spec in specs.items()},
                      "write_wait_s": round(t["end"] - t["wait"], 4), "total_s": round(t["end"] - t["start"], 4),
                      "hard_links": files.links, "pid": os.getpid(), "variant": self.variant,
                      "kernels": t["kernels"], "rss_mb": rss_mb()},
        }
