"""One frame: scene -> renderer -> RenderRecord (ground truth + one image per illumination) -> files
in the NSDD layout (dataset/nsdd_frame.py).

A worker builds one :class:`FrameWorker` (Mitsuba loaded, variant chosen, lamp textures cached
for the life of the process) and calls :meth:`FrameWorker.run` for many frames. The returned
manifest entry (checksums, statistics) is what the driver commits to the manifest - a frame is
finished only then.
"""
from __future__ import annotations

import errno
import os
import time
import traceback
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from ..errors import LedsimError
from ..headlight import parse_illumination
from ..io import is_disk_full
from ..render import RigLamps, SceneRenderer
from ..render.outputs import camera_params
from ..render.variant import choose_variant, kernel_counts, kernels_between, set_thread_count
from ..signals import interrupt_pending
from ..spectra import luminance
from . import layout
from .boxes import frame_annotations
from .config import DatasetConfig, build_rig, frame_seed
from .faults import maybe_fault
from .frame_scene import frame_scene
from .nsdd_frame import FrameFiles, write_nsdd_frame
from .recycling import rss_mb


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


def stable_camera_params(record, illuminations: list[str], scene) -> dict:
    """camera_params of a RenderRecord without per-run paths: the scene is named by its stable
    label and XML hash."""
    return camera_params(record, illuminations, scene={"label": scene.label, "sha256": scene.sha256,
                                                       "params": dict(sorted(scene.params.items()))})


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
            # The failed render's frames hold its scene: clear them here, so that the scene is freed now,
            # on this thread, and not later by the cyclic collector on whichever thread allocates (the I/O
            # thread of the next frame, while this thread renders: a crash in Mitsuba)
            traceback.clear_frames(exc.__traceback__)
            # Ctrl-C / SIGTERM, maybe wrapped by drjit: stop, do not fail the frame
            failure = KeyboardInterrupt("interrupted") if interrupt_pending() else _failure(job.id, exc)
        raise failure   # outside the handler: the new exception does not keep the old one as its context

    def _run(self, job: FrameJob) -> dict:
        """Load the scene, render it (ground truth, then each illumination) while its files are
        written on the I/O thread, link the shared ground truth, and say what was made."""
        t = {"start": time.perf_counter(), "kernels": kernel_counts()}
        scene, renderer = self._load(job)
        t["loaded"] = time.perf_counter()
        record, files, written = write_nsdd_frame(self.root, job, self._folder_of,
                                                  partial(renderer.record, self.illuminations.values()),
                                                  self._io_pool(), rig=self.rig,
                                                  shared_json=partial(self._shared_json, job, scene))
        t.update(written)
        maybe_fault(job.id, "done")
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

    def _shared_json(self, job: FrameJob, scene, record) -> dict:
        """The frame's JSON files besides the ground truth: its annotations (boxes, occlusion) and camera."""
        cam = stable_camera_params(record, [ill.spec for ill in self.illuminations.values()], scene)
        cam["frame"] = {"id": job.id, "index": job.index, "seed": job.seed, "illuminations": dict(self.cfg.illuminations)}
        return {**frame_annotations(record, scene.objects), "camera_params": cam}

    def _manifest_entry(self, job: FrameJob, scene, record, files: FrameFiles, t: dict) -> dict:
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
