"""Generate a dataset: plan frames, skip finished ones, render the rest on local workers or Ray.

    cfg = load_config("configs/default.toml")
    summary = generate(cfg, "out/ds", workers=2)

Crash safety: every file is written atomically (temp file + rename) and a frame is finished only
once its manifest line is committed, after all its files. A rerun removes stray temp files, drops
a cut manifest line and entries whose files are gone, and redoes every unfinished frame; finished
frames are not touched. Output bytes depend only on (config, frame): not on worker count, order
or interruptions.
"""
from __future__ import annotations

import atexit
import ctypes
import dataclasses
import fcntl
import json
import multiprocessing as mp
import os
import shutil
import signal
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from ..errors import LedsimError
from ..headlight import parse_illumination
from ..io import atomic_write_text, ensure_writable_dir, is_disk_full
from ..render.limits import check_frame_size, check_render_samples
from ..render.variant import choose_variant
from ..versions import package_versions
from . import layout, recycling
from .config import DatasetConfig, build_rig
from .frame import FrameFailed, FrameJob, FrameWorker, plan
from .inputs import changed_inputs, input_digests, input_files
from .manifest import ManifestWriter, read_manifest, rewrite_manifest
from .ray_executor import import_ray, ray_results
from .recycling import RECYCLE_FRAMES

FORMAT_VERSION = 1


@dataclass
class Summary:
    root: str
    total: int
    done_before: int
    made: int = 0
    failed: list = field(default_factory=list)       # (frame id, reason)
    wall_s: float = 0.0
    frame_s: list = field(default_factory=list)      # per made frame: worker total seconds
    render_s: dict = field(default_factory=dict)     # illumination -> summed seconds
    stage_s: dict = field(default_factory=dict)      # load / ground_truth / write -> summed seconds
    bytes_written: int = 0
    kernels: dict = field(default_factory=dict)      # launches / cache_hits / from_disk / compiled -> summed
    frames_all_hits: int = 0                         # made frames whose every kernel was in drjit's memory
    interrupted: bool = False

    @property
    def complete(self) -> bool:
        return self.done_before + self.made == self.total

    def text(self) -> str:
        rate = self.made / self.wall_s * 3600 if self.wall_s > 0 and self.made else 0.0
        lines = [f"ledsim dataset: {self.done_before + self.made}/{self.total} frames done "
                 f"({self.made} made now, {self.done_before} already there, {len(self.failed)} failed) "
                 f"in {self.wall_s:.1f} s" + (f", {rate:.0f} frames/h" if rate else "")]
        if self.made:
            n = self.made
            parts = [f"{k} {v / n:.2f} s" for k, v in self.stage_s.items()]
            parts += [f"render {k} {v / n:.2f} s" for k, v in self.render_s.items()]
            lines.append(f"  per frame (worker time): {', '.join(parts)}; {self.bytes_written / n / 1e6:.2f} MB")
            if self.kernels.get("launches"):
                k = self.kernels
                lines.append(f"  kernels per frame: {k['compiled'] / n:.2f} compiled, {k['from_disk'] / n:.2f} from "
                             f"drjit's disk cache, {k['cache_hits'] / n:.1f} cache hits of {k['launches'] / n:.1f} launches; "
                             f"{self.frames_all_hits} of {n} frames found every kernel in memory")
        for fid, reason in self.failed[:20]:
            lines.append(f"  FAILED {reason}" if reason.startswith("frame ") else f"  FAILED frame {fid}: {reason}")
        if len(self.failed) > 20:
            lines.append(f"  ... and {len(self.failed) - 20} more failed frames")
        if self.interrupted:
            lines.append("  interrupted: rerun the same command to finish")
        elif not self.complete:
            lines.append("  incomplete: rerun the same command to retry the missing frames")
        lines.append(f"  -> {self.root}")
        return "\n".join(lines)


# -- the dataset folder ----------------------------------------------------------------------------
def dataset_header(cfg: DatasetConfig, inputs: dict[str, str]) -> dict:
    """dataset.json: the config, its fingerprint, ``inputs`` (label -> sha256, see inputs.py) and
    ``made_with``, the software of the run that made the folder (a resumed run may differ: each frame's
    camera_params.json records its own)."""
    return {"format": "ledsim-nsdd", "version": FORMAT_VERSION, "fingerprint": cfg.fingerprint(),
            "made_with": package_versions(), "config": cfg.to_json(), "inputs": inputs,
            "illuminations": dict(cfg.illuminations), "shared_ground_truth_in": next(iter(cfg.illuminations)),
            "modalities": {"per_illumination": layout.COLOUR_MODALITIES,
                           "shared": layout.GROUND_TRUTH_MODALITIES}}


def read_header(root: Path) -> dict:
    path = Path(root) / layout.DATASET_FILE
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise LedsimError(f"not a ledsim dataset (no {layout.DATASET_FILE})", source=str(root)) from None
    except (OSError, ValueError) as exc:
        raise LedsimError(f"cannot read {layout.DATASET_FILE} ({exc})", source=str(root)) from None


def _config_changes(old: dict, new: dict) -> str:
    """'key (old -> new), ...' over the top-level config keys that differ."""
    keys = sorted(set(old) | set(new))
    return ", ".join(f"{k} ({old.get(k, 'absent')!r} -> {new.get(k, 'absent')!r})" if k != "maps" else "maps"
                     for k in keys if old.get(k) != new.get(k))


class RootLock:
    """The exclusive flock on ``ROOT/.ledsim-dataset.lock``; held for a whole run."""

    def __init__(self, fd: int | None):
        self.fd = fd

    @property
    def held(self) -> bool:
        return self.fd is not None

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def _lock(root: Path) -> RootLock:
    """Take ROOT's lock before anything else is written: two generators never both proceed.

    The lock file is created with O_CREAT (not renamed into place), so every process flocks the
    same inode whichever of them created it.
    """
    fd = os.open(root / layout.LOCK_FILE, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise LedsimError("another 'ledsim dataset generate' is writing this dataset", source=str(root)) from None
    except OSError:   # no locks on this file system (some NFS set-ups): go on unlocked
        os.close(fd)
        return RootLock(None)
    return RootLock(fd)


def open_root(cfg: DatasetConfig, root: Path) -> RootLock:
    """Create or reopen ``root`` for ``cfg`` under its lock; returns the lock (close it at the end).

    Every failure is one LedsimError line, and a ROOT this call created is removed again.
    """
    if root.exists() and not root.is_dir():
        raise LedsimError("is a file, not a dataset folder; use another --out", source=str(root))
    created = _make_dir(root)
    ensure_writable_dir(root)   # a one-line error for a read-only or impossible ROOT
    lock = None
    try:
        lock = _lock(root)
        files = input_files(cfg)
        header = dataset_header(cfg, input_digests(files))
        path = root / layout.DATASET_FILE
        if path.exists():
            old = read_header(root)
            _check_resume(old, header, files, root)
            if "inputs" not in old:   # made before inputs were recorded: from now on they are checked
                atomic_write_text(path, json.dumps(header, indent=2, sort_keys=True) + "\n")
        else:
            if any(p.name not in layout.ROOT_FILES and not layout.is_temp(p.name) for p in root.iterdir()):
                raise LedsimError("exists and is not a ledsim dataset (no dataset.json); use an empty or new folder",
                                  source=str(root))
            atomic_write_text(path, json.dumps(header, indent=2, sort_keys=True) + "\n")
        return lock
    except BaseException as exc:
        # Remove ROOT only if this process made it and holds its lock: without the lock ROOT may
        # already be another generator's, which started at the same moment.
        if created and lock is not None and lock.held:
            shutil.rmtree(root, ignore_errors=True)
        if lock is not None:
            lock.close()
        if isinstance(exc, OSError):
            raise LedsimError(_os_error_text(exc, root), source=str(root)) from None
        raise


def _check_resume(old: dict, header: dict, files: dict, root: Path) -> None:
    """Refuse to add frames to a dataset made from another config or from other input files."""
    if old.get("fingerprint") != header["fingerprint"]:
        changed = _config_changes(old.get("config") or {}, header["config"])
        raise LedsimError(f"holds a dataset made from a different config ({changed or 'fingerprint '}"
                          f"{'' if changed else old.get('fingerprint')}); use another --out or the same "
                          f"config and options", source=str(root))
    changed = changed_inputs(old["inputs"], header["inputs"], files) if "inputs" in old else ""
    if changed:
        raise LedsimError(f"holds a dataset made from other inputs: {changed} changed since; restore the "
                          f"file(s) to finish it, or use another --out", source=str(root))


def _make_dir(root: Path) -> bool:
    """Create ROOT; True only if this call created it (mkdir is atomic: one process wins)."""
    try:
        root.parent.mkdir(parents=True, exist_ok=True)
        os.mkdir(root)
        return True
    except FileExistsError:
        return False
    except OSError:
        return False   # ensure_writable_dir then names the problem in one line


def _os_error_text(exc: OSError, root: Path) -> str:
    where = f" ({layout.rel(root, Path(exc.filename))})" if exc.filename and str(exc.filename).startswith(str(root)) \
        else ""
    if is_disk_full(exc):
        return f"the disk is full{where}; free space and rerun (finished frames are kept)"
    return f"cannot write the dataset{where}: {exc.strerror or exc}"


def remove_temp_files(root: Path) -> int:
    """Remove temporary files of interrupted writes. Only call this holding ROOT's lock: then no
    other live generator writes here, so every temporary file is a dead run's."""
    n = 0
    for dirpath, _dirs, names in os.walk(root):
        for name in names:
            if layout.is_temp(name):
                try:
                    os.unlink(os.path.join(dirpath, name))
                    n += 1
                except FileNotFoundError:
                    pass
    return n


def finished_frames(root: Path, jobs: list[FrameJob]) -> dict[str, dict]:
    """Manifest entries of finished frames whose files are all there (size checked)."""
    entries, bad = read_manifest(root)
    wanted = {j.id for j in jobs}
    done, dropped = {}, bad
    for entry in entries:
        fid = entry["frame"]
        ok = fid in wanted and all((root / p).is_file() and (root / p).stat().st_size == f["bytes"]
                                   for p, f in entry["files"].items())
        if ok:
            done[fid] = entry
        else:
            dropped += 1
    if dropped:
        rewrite_manifest(root, list(done.values()))
    return done


# -- executors -------------------------------------------------------------------------------------
_WORKER: FrameWorker | None = None
_SETUP_ERROR: str | None = None   # why this worker could not start (reported per frame, stops the run)


def _die_with_parent() -> None:
    """Linux: a worker gets SIGKILL when the driver dies (no orphan writing after a kill -9)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL))   # PR_SET_PDEATHSIG
        if os.getppid() == 1:                # the driver died before prctl
            os._exit(1)
    except (OSError, AttributeError):
        pass


def _init_worker(cfg, root, threads):
    global _WORKER, _SETUP_ERROR
    _die_with_parent()
    try:
        _WORKER = FrameWorker(cfg, root, threads=threads)
    except Exception as exc:   # an initializer's exception would break the pool with a traceback
        msg = str(exc).strip().splitlines()
        _SETUP_ERROR = f"worker set-up failed: {msg[-1] if msg else type(exc).__name__}"
        return
    atexit.register(_WORKER.close)


def _run_job(job: FrameJob):
    if _SETUP_ERROR:
        return ("failed", (job.id, _SETUP_ERROR, _SETUP_ERROR))
    try:
        return ("ok", _WORKER.run(job))
    except FrameFailed as exc:
        return ("failed", (exc.frame, exc.reason, exc.disk_full))


def default_workers() -> int:
    return max(len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1), 1)


def _local_results(cfg, root, jobs, workers, threads):
    """Yield ("ok", manifest entry) / ("failed", (id, reason, stop)) as frames finish; ``stop`` is True for a
    full disk, a reason string for a failure every later frame would repeat, else False."""
    if workers == 1 and len(jobs) <= RECYCLE_FRAMES:
        worker = FrameWorker(cfg, root, threads=threads)
        try:
            for job in jobs:
                try:
                    yield "ok", worker.run(job)
                except FrameFailed as exc:
                    yield "failed", (exc.frame, exc.reason, exc.disk_full)
        finally:
            worker.close()
        return
    pool = _worker_pool(cfg, root, workers, threads)
    pending = list(reversed(jobs))
    running, recycle = {}, False
    try:
        while pending or running:
            while pending and not recycle and len(running) < 2 * workers:   # a small queue: cancel is quick
                job = pending.pop()
                running[pool.submit(_run_job, job)] = job
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in finished:
                job = running.pop(fut)
                try:
                    result = fut.result()
                except BrokenProcessPool:
                    yield "failed", (job.id, "a worker process died (killed or crashed)", False)
                    for j in list(running.values()) + pending[::-1]:
                        yield "failed", (j.id, "not run: the worker pool broke", False)
                    running.clear()
                    pending.clear()
                    break
                recycle = recycle or _over_budget(result)
                yield result
            if recycle and not running:   # every worker replaced once the frames in flight are done
                pool.shutdown(wait=True)
                pool, recycle = _worker_pool(cfg, root, workers, threads), False
    finally:
        for fut in running:
            fut.cancel()
        pool.shutdown(wait=True, cancel_futures=True)


def _worker_pool(cfg, root, workers: int, threads):
    """Worker processes, each replaced after RECYCLE_FRAMES frames (``max_tasks_per_child``)."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                               initargs=(cfg, str(root), threads), max_tasks_per_child=RECYCLE_FRAMES)


def _over_budget(result) -> bool:
    """Whether a finished frame left its worker above the memory budget (recycling.RSS_BUDGET_MB). A
    pool cannot replace one chosen worker, so the whole pool is replaced, between frames."""
    status, entry = result
    return status == "ok" and recycling.worker_spent(0, entry.get("stats", {}).get("rss_mb"),
                                                     budget_mb=recycling.RSS_BUDGET_MB)


def _ray_results(cfg, root, jobs, workers, threads, address):
    yield from ray_results(cfg, root, jobs, workers, threads, address)


# -- the driver ------------------------------------------------------------------------------------
def generate(cfg: DatasetConfig, root: str | Path, *, workers: int | None = None, threads: int | None = None,
             executor: str = "local", address: str | None = None, progress: bool = True,
             log=lambda msg: print(msg, file=sys.stderr)) -> Summary:
    if executor not in ("local", "ray"):
        raise LedsimError(f"unknown executor {executor!r} (local, ray)")
    if workers is not None and workers < 1:
        raise LedsimError(f"--workers must be at least 1, got {workers}")
    if threads is not None and threads < 1:
        raise LedsimError(f"--threads must be at least 1, got {threads}")
    if executor == "ray":
        import_ray()   # a one-line error before anything is written
    cfg = resolve_variant(cfg)
    check_folders(cfg)
    root = Path(root).absolute()
    jobs = plan(cfg)
    local = min(workers or default_workers(), max(len(jobs), 1)) if executor == "local" else 1
    check_frame_size(cfg.width, cfg.height, cfg.spp, processes=local)
    check_render_samples(cfg.render, build_rig(cfg), [parse_illumination(s) for s in cfg.illuminations.values()])
    lock = open_root(cfg, root)
    try:
        return _generate(cfg, root, jobs, lock, workers, threads, executor, address, progress, log)
    except OSError as exc:   # the driver's own writes (manifest, sweep) on a full or read-only disk
        raise LedsimError(_os_error_text(exc, root), source=str(root)) from None
    finally:
        lock.close()


def resolve_variant(cfg: DatasetConfig) -> DatasetConfig:
    """``cfg`` with the Mitsuba variant this run uses (checked here, in the parent, before any
    worker starts); it is part of the fingerprint, so a resume cannot mix variants."""
    return dataclasses.replace(cfg, render=dataclasses.replace(cfg.render, variant=choose_variant(cfg.variant)[0]))


def check_folders(cfg: DatasetConfig) -> None:
    for folder in cfg.illuminations:
        if layout.collides_with_root_file(folder):
            raise LedsimError(f"[illuminations] folder name {folder!r} is taken by the dataset's own "
                              f"{folder} file; choose another name", source=cfg.source or None)


def _generate(cfg, root, jobs, lock, workers, threads, executor, address, progress, log) -> Summary:
    if lock.held:
        removed = remove_temp_files(root)
    else:   # another generator may be writing these: leave them ('verify' names any left over)
        removed = 0
        log("ledsim dataset: warning: this file system has no locks; run one generator per ROOT")
    done = finished_frames(root, jobs)
    todo = [j for j in jobs if j.id not in done]
    summary = Summary(str(root), len(jobs), len(done))
    if removed:
        log(f"ledsim dataset: removed {removed} stray temporary file(s) of an interrupted run")
    if not todo:
        _finalise(root, jobs, summary)
        return summary
    if executor == "local":
        n = min(workers or default_workers(), len(todo))
        threads = threads or max(default_workers() // n, 1)
        results = _local_results(cfg, root, todo, n, threads)
    else:
        results = _ray_results(cfg, root, todo, workers, threads, address)
    _drive(root, results, summary, progress, log)
    _finalise(root, jobs, summary)
    return summary


def _drive(root: Path, results, summary: Summary, progress: bool, log) -> None:
    writer = ManifestWriter(root)
    bar = tqdm(total=summary.total, initial=summary.done_before, unit="frame", desc="frames", dynamic_ncols=True,
               disable=not progress, file=sys.stderr, smoothing=0.1)
    t0 = time.perf_counter()
    stop = False
    try:
        for status, value in results:
            if status == "ok":
                try:
                    writer.append(value)
                except OSError as exc:
                    summary.failed.append((value["frame"], f"frame {value['frame']}: cannot append to the manifest "
                                                           f"({exc.strerror or exc})"))
                    stop = True if is_disk_full(exc) else "the manifest cannot be written"
                    break
                summary.made += 1
                st = value["stats"]
                summary.frame_s.append(st["total_s"])
                for k in ("load_s", "ground_truth_s", "write_wait_s"):
                    summary.stage_s[k[:-2]] = summary.stage_s.get(k[:-2], 0.0) + st[k]
                for k, v in st["render_s"].items():
                    summary.render_s[k] = summary.render_s.get(k, 0.0) + v
                kernels = st.get("kernels", {})
                for k, v in kernels.items():
                    summary.kernels[k] = summary.kernels.get(k, 0) + v
                summary.frames_all_hits += bool(kernels.get("launches")) and kernels["cache_hits"] == kernels["launches"]
                summary.bytes_written += sum(f["bytes"] for f in value["files"].values())
                bar.set_postfix_str(f"{st['total_s']:.2f} s/frame (worker)", refresh=False)
                bar.update(1)
            else:
                fid, reason, stop = value
                summary.failed.append((fid, reason if reason.startswith("frame ") else f"frame {fid}: {reason}"))
                bar.write(f"ledsim dataset: FAILED {summary.failed[-1][1]}", file=sys.stderr)
                if stop:
                    break
    except KeyboardInterrupt:
        summary.interrupted = True
    finally:
        close = getattr(results, "close", None)
        if close:
            close()   # stops the workers (generator's finally)
        bar.close()
        writer.close()
        summary.wall_s = time.perf_counter() - t0
    if stop is True:
        log("ledsim dataset: stopped: the disk is full (finished frames are kept; free space and rerun)")
    elif stop:
        log(f"ledsim dataset: stopped: {stop}")


def _finalise(root: Path, jobs: list[FrameJob], summary: Summary) -> None:
    """Once complete: rewrite the manifest in frame order (deterministic row order)."""
    if not summary.complete:
        return
    entries, _ = read_manifest(root)
    by_id = {r["frame"]: r for r in entries}
    order = [by_id[j.id] for j in jobs if j.id in by_id]
    if [r["frame"] for r in entries] != [r["frame"] for r in order]:
        rewrite_manifest(root, order)
