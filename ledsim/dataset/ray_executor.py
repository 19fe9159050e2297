"""``--executor ray``: the same frames on a Ray cluster, each actor a :class:`FrameWorker`.

Actors write frame files straight into ROOT, which must be a folder every node sees at the same
path (NFS, a shared volume); the driver alone writes the manifest, as with local workers.
Ray is optional (``pip install 'ledsim[ray]'``) and imported only here.
"""
from __future__ import annotations

import os

from ..errors import LedsimError
from .frame import FrameFailed, FrameWorker
from .recycling import worker_spent


def import_ray():
    try:
        import ray   # optional (the ray extra) and heavy: only for --executor ray
    except ImportError:
        raise LedsimError("--executor ray needs Ray: pip install 'ledsim[ray]'") from None
    return ray


class _Actor:
    def __init__(self, cfg, root, threads):
        self.worker = FrameWorker(cfg, root, threads=threads)

    def run(self, job):
        try:
            return ("ok", self.worker.run(job))
        except FrameFailed as exc:
            return ("failed", (exc.frame, exc.reason, exc.disk_full))

    def close(self):
        self.worker.close()
        return True


class ActorPool:
    """Ray actors running frames, two in flight each, each replaced by a fresh actor once spent
    (recycling.worker_spent: a frame count or a memory budget, as local workers are recycled).

    ``ray``: the ray module (or a stand-in with ``wait``, ``get``, ``kill``); ``make_actor()``
    starts one actor. :meth:`results` yields each job's ("ok", record) / ("failed", ...)."""

    IN_FLIGHT = 2   # frames queued per actor: it never waits for the driver

    def __init__(self, ray, make_actor, n: int, spent=None):
        self.ray, self.make_actor, self.spent = ray, make_actor, spent or worker_spent
        self.actors = [self._fresh() for _ in range(n)]
        self.recycled = 0

    def _fresh(self) -> dict:
        return {"actor": self.make_actor(), "submitted": 0, "in_flight": 0, "retiring": False}

    def _submit(self, slot: dict, pending: list, running: dict) -> None:
        """Queue frames on the actor up to IN_FLIGHT, never past its frame count."""
        while pending and slot["in_flight"] < self.IN_FLIGHT and not slot["retiring"]:
            job = pending.pop()
            running[slot["actor"].run.remote(job)] = (slot, job)
            slot["in_flight"] += 1
            slot["submitted"] += 1
            slot["retiring"] = self.spent(slot["submitted"], None)

    def _finished(self, slot: dict, result, replace: bool) -> dict:
        """A frame came back: past the memory budget the actor takes no more frames (the one already
        queued still runs); a spent, idle actor is replaced while frames are left."""
        slot["in_flight"] -= 1
        rss = result[1].get("stats", {}).get("rss_mb") if result[0] == "ok" else None
        slot["retiring"] |= self.spent(slot["submitted"], rss)
        if not (slot["retiring"] and slot["in_flight"] == 0 and replace):
            return slot
        self.ray.get(slot["actor"].close.remote())
        self.ray.kill(slot["actor"])
        self.recycled += 1
        fresh = self._fresh()
        self.actors[self.actors.index(slot)] = fresh
        return fresh

    def results(self, jobs):
        pending, running = list(reversed(jobs)), {}
        for slot in self.actors:
            self._submit(slot, pending, running)
        while running:
            ready, _ = self.ray.wait(list(running), num_returns=1)
            slot, job = running.pop(ready[0])
            try:
                result = self.ray.get(ready[0])
            except Exception as exc:  # RayActorError, RayTaskError
                result = ("failed", (job.id, f"Ray task failed: {type(exc).__name__}", False))
            slot = self._finished(slot, result, replace=bool(pending))
            self._submit(slot, pending, running)
            yield result
        self.ray.get([slot["actor"].close.remote() for slot in self.actors])


def ray_results(cfg, root, jobs, workers, threads, address):
    ray = import_ray()
    started = False
    if not ray.is_initialized():
        kwargs = dict(address=address, ignore_reinit_error=True, log_to_driver=False)
        if address is None:
            # a private local instance (no dashboard: fewer processes, quicker start)
            kwargs.update(include_dashboard=False, num_cpus=os.cpu_count())
        try:
            ray.init(**kwargs)
        except Exception as exc:  # ConnectionError, RuntimeError, ...
            raise LedsimError(f"cannot start or reach Ray{' at ' + address if address else ''}: "
                              f"{str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__}") from None
        started = True
    try:
        cpus = int(ray.cluster_resources().get("CPU", 1))
        threads = threads or 1
        n = min(workers or max(cpus // threads, 1), len(jobs))
        Actor = ray.remote(num_cpus=threads)(_Actor)
        yield from ActorPool(ray, lambda: Actor.remote(cfg, str(root), threads), n).results(jobs)
    finally:
        if started:
            ray.shutdown()
