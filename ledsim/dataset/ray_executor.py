"""``--executor ray``: the same frames on a Ray cluster, each actor a :class:`FrameWorker`.

Actors write frame files straight into ROOT, which must be a folder every node sees at the same
path (NFS, a shared volume); the driver alone writes the manifest, as with local workers.
Ray is optional (``pip install 'ledsim[ray]'``) and imported only here.
"""
from __future__ import annotations

import os

from ..errors import LedsimError


def import_ray():
    try:
        import ray
    except ImportError:
        raise LedsimError("--executor ray needs Ray: pip install 'ledsim[ray]'") from None
    return ray


class _Actor:
    def __init__(self, cfg, root, threads):
        from .frame import FrameWorker

        self.worker = FrameWorker(cfg, root, threads=threads)

    def run(self, job):
        from .frame import FrameFailed

        try:
            return ("ok", self.worker.run(job))
        except FrameFailed as exc:
            return ("failed", (exc.frame, exc.reason, exc.disk_full))

    def close(self):
        self.worker.close()
        return True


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
        actors = [Actor.remote(cfg, str(root), threads) for _ in range(n)]
        pending = list(reversed(jobs))
        running = {}
        for actor in actors:           # two frames in flight per actor keeps it busy
            for _ in range(2):
                if pending:
                    job = pending.pop()
                    running[actor.run.remote(job)] = (actor, job)
        while running:
            ready, _ = ray.wait(list(running), num_returns=1)
            ref = ready[0]
            actor, job = running.pop(ref)
            try:
                result = ray.get(ref)
            except Exception as exc:  # RayActorError, RayTaskError
                result = ("failed", (job.id, f"Ray task failed: {type(exc).__name__}", False))
            if pending:
                nxt = pending.pop()
                running[actor.run.remote(nxt)] = (actor, nxt)
            yield result
        ray.get([a.close.remote() for a in actors])
    finally:
        if started:
            ray.shutdown()
