"""One frame: scene -> ground truth + one image per illumination -> files in the NSDD layout.

A worker builds one :class:`FrameWorker` (Mitsuba loaded, variant chosen, lamp textures cached
for the life of the process) and calls :meth:`FrameWorker.run` for many frames. Every file is
written atomically; shared ground truth is written once under the first illumination and
hard-linked into the others. The returned record (checksums, statistics) is what the driver
commits to the manifest - a frame is finished only then.
"""
from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import LedsimError
from ..io import is_disk_full
from ..io.files import file_digest
from ..spectra import luminance
from . import layout
from .config import DatasetConfig, build_rig, frame_seed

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


# -- file helpers ----------------------------------------------------------------------------------
def link_or_copy(src: Path, dst: Path) -> bool:
    """Atomically make ``dst`` a hard link to ``src`` (True) or, where links fail, a copy (False).

    A ``dst`` that already is ``src`` (a frame redone after its links were made) is left as it
    is: renaming a link onto another link of the same file is a no-op that would leave the
    temporary link behind.
    """
    from ..io import atomic_path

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


def _json_bytes(data) -> str:
    return json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n"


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


def stable_camera_params(params: dict, scene) -> dict:
    """camera_params without per-run paths: the scene is named by its stable label and XML hash."""
    out = dict(params)
    out["scene"] = {"label": scene.label, "sha256": scene.sha256, "params": dict(sorted(scene.params.items()))}
    return out


class _Inline:
    """An executor that runs each call at once (``overlap_io=False``)."""

    def submit(self, fn, *args):
        from concurrent.futures import Future

        fut = Future()
        try:
            fut.set_result(fn(*args))
        except BaseException as exc:  # re-raised by result(), like a pool's future
            fut.set_exception(exc)
        return fut


class FrameWorker:
    """Renders frames of one dataset; one per worker process (Mitsuba is loaded once)."""

    def __init__(self, cfg: DatasetConfig, root: str | Path, *, threads: int | None = None,
                 cache_dir: str | Path | None = None, overlap_io: bool = True):
        from ..headlight import parse_illumination
        from ..render.variant import choose_variant

        self.cfg = cfg
        self.root = Path(root)
        self.rig = build_rig(cfg)
        self.illuminations = {folder: parse_illumination(spec) for folder, spec in cfg.illuminations.items()}
        self.variant, _ = choose_variant(cfg.variant)
        if threads:
            import drjit as dr

            # At least 2: with a pool of one thread, mi.load_file's parallel loading of a scene
            # with many files (PLY meshes, textures) deadlocks (drjit 1.5 / mitsuba 3.9.1).
            dr.set_thread_count(max(int(threads), 2))
        from ..render import RigLamps

        self.lamps = RigLamps(self.rig)   # lamp textures built once, reused for every scene
        self.maps = {(m.split, m.name): m for m in cfg.maps}
        self._io = None
        self.overlap_io = overlap_io
        self._own_cache = cache_dir is None
        self.cache_dir = Path(cache_dir or tempfile.mkdtemp(prefix="ledsim-dataset-scenes-"))

    def make_renderer(self, scene, settings):
        """A SceneRenderer of ``scene`` (a FrameScene) sharing this worker's lamps."""
        from ..render import SceneRenderer

        return SceneRenderer(scene.xml, self.rig, settings, scene_params=scene.params, lamps=self.lamps)

    def _io_pool(self):
        if not self.overlap_io:
            return _Inline()
        if self._io is None:
            from concurrent.futures import ThreadPoolExecutor

            self._io = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ledsim-io")
        return self._io

    def close(self) -> None:
        if self._io is not None:
            self._io.shutdown(wait=True)
            self._io = None
        if self._own_cache:
            shutil.rmtree(self.cache_dir, ignore_errors=True)

    def run(self, job: FrameJob) -> dict:
        """Make every file of ``job``; return its manifest record. Raises :class:`FrameFailed`."""
        try:
            return self._run(job)
        except FrameFailed:
            raise
        except OSError as exc:
            raise FrameFailed(job.id, f"{exc.strerror or exc} ({errno.errorcode.get(exc.errno, exc.errno)})"
                              + (f": {exc.filename}" if exc.filename else ""),
                              disk_full=is_disk_full(exc)) from None
        except LedsimError as exc:
            raise FrameFailed(job.id, str(exc)) from None
        except Exception as exc:  # a failing frame must not take the run down
            msg = str(exc).strip().splitlines()
            raise FrameFailed(job.id, f"{type(exc).__name__}: {msg[-1] if msg else ''}"[:400]) from None
        finally:
            # generated scene files are per frame; keep the cache folder small
            for p in self.cache_dir.glob(f"*-{job.index}"):
                shutil.rmtree(p, ignore_errors=True)

    def _run(self, job: FrameJob) -> dict:
        from ..render import outputs
        from ..render.renderer import RenderSettings
        from ..render.road_users import frame_glare
        from .boxes import frame_annotations
        from .frame_scene import frame_scene

        t_start = time.perf_counter()
        cfg = self.cfg
        m = self.maps[(job.split, job.map_name)]
        scene = frame_scene(m, job.index, job.seed, self.cache_dir, dataset_seed=cfg.seed,
                            cull=(self.rig, cfg.window) if cfg.cull else None)
        settings = RenderSettings(spp=cfg.spp, seed=job.seed, max_depth=cfg.max_depth,
                                  ambient_lux=cfg.ambient_lux, variant=self.variant, window=cfg.window,
                                  sampler=cfg.sampler, light_groups=cfg.light_groups, ego_spp=cfg.ego_spp)
        r = self.make_renderer(scene, settings)
        t_loaded = time.perf_counter()
        gt = r.ground_truth()
        ann = frame_annotations(r, gt, scene.objects)
        t_gt = time.perf_counter()

        folders = list(self.illuminations)
        first = folders[0]
        white = self.rig.camera.exposure_white_cd_m2
        files: dict[str, dict] = {}
        shared = []
        links = [0]

        def path(folder, modality):
            return layout.frame_path(self.root, folder, job.split, job.map_name, modality, job.index)

        def record(p: Path, digest=None):
            digest = digest or file_digest(p)
            files[layout.rel(self.root, p)] = {"sha256": digest[0], "bytes": digest[1]}
            return digest

        cam = stable_camera_params(outputs.camera_params(r, [self.illuminations[f].spec for f in folders]), scene)
        cam["frame"] = {"id": job.id, "index": job.index, "seed": job.seed, "illuminations": dict(cfg.illuminations)}
        writers = dict(outputs.ground_truth_files(gt))
        for name, data in {**ann, "camera_params": cam}.items():
            writers[name] = (".json", (lambda d: lambda p: outputs.write_json(p, d))(data))

        def write_ground_truth():   # shared ground truth: written once, linked into the others
            for name, (ext, write) in writers.items():
                assert ext == layout.GROUND_TRUTH_MODALITIES[name], (name, ext)
                p = path(first, name)
                write(p)
                shared.append((name, p, record(p)))
            _maybe_fault(job.id, "files")

        def write_colour(folder, img):
            for name, (_ext, write) in outputs.colour_files(img, white, rig=self.rig, seed=(job.seed, folder)).items():
                p = path(folder, name)
                write(p)
                record(p)

        def write_glare(folder, data):   # glare at other road users' eyes (ledsim.glare), per illumination
            p = path(folder, "glare")
            outputs.write_json(p, data)
            record(p)

        def write_links():
            for folder in folders[1:]:
                for name, src, digest in shared:
                    dst = path(folder, name)
                    links[0] += link_or_copy(src, dst)
                    record(dst, digest)

        # Files are written by one I/O thread in a fixed order while the next image renders.
        io = self._io_pool()
        pending = [io.submit(write_ground_truth)]
        images = {}
        t_render = 0.0
        try:
            for folder, ill in self.illuminations.items():
                t0 = time.perf_counter()
                images[folder] = r.render(ill)
                t_render += time.perf_counter() - t0
                pending.append(io.submit(write_colour, folder, images[folder]))
                pending.append(io.submit(write_glare, folder, frame_glare(r, ill)))
            pending.append(io.submit(write_links))
            t_wait = time.perf_counter()
            for fut in pending:
                fut.result()
        finally:
            for fut in pending:   # never leave a write running into the next frame
                fut.cancel()
                if not fut.cancelled():
                    fut.exception()
        links = links[0]
        _maybe_fault(job.id, "done")
        t_end = time.perf_counter()
        lum = {f: luminance(img) for f, img in images.items()}
        st = r.stats
        return {
            "frame": job.id, "split": job.split, "map": job.map_name, "index": job.index, "seed": job.seed,
            "scene": scene.label,
            "files": dict(sorted(files.items())),
            "luminance_cd_m2": {f: {"mean": float(v.mean()), "p99": float(np.percentile(v, 99))} for f, v in lum.items()},
            "stats": {"load_s": round(t_loaded - t_start, 4), "ground_truth_s": round(t_gt - t_loaded, 4),
                      "render_s": {f: round(st.render_s[self.illuminations[f].spec], 4) for f in folders},
                      "setup_s": {f: round(st.setup_s[self.illuminations[f].spec], 4) for f in folders},
                      "write_wait_s": round(t_end - t_wait, 4), "total_s": round(t_end - t_start, 4),
                      "hard_links": links, "pid": os.getpid(), "variant": self.variant},
        }
