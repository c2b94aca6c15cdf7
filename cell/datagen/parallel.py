"""The job's scenes computed in parallel: local worker processes, or Ray tasks; results as they finish."""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Iterable, Iterator

from cell.datagen.protocol import JobSpec, generate_scene


def _scene_task(args) -> dict:  # a module-level function for the process pool
    job, number = args
    return generate_scene(job, number)


def local_results(job: JobSpec, todo: list[int], workers: int) -> Iterator[dict]:
    if workers == 1 or len(todo) <= 1:
        return (generate_scene(job, k) for k in todo)
    # spawn: workers start clean (no copied MuJoCo or OpenMP state); each computes whole scenes
    pool = multiprocessing.get_context("spawn").Pool(min(workers, len(todo)), initializer=_ignore_interrupts)
    return _PoolResults(pool, pool.imap_unordered(_scene_task, [(job, k) for k in todo], chunksize=1))


def _ignore_interrupts() -> None:
    """Ctrl-C is for the writer (it stops the pool), not a traceback from every worker."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _PoolResults:
    def __init__(self, pool, iterator):
        self._pool, self._iterator = pool, iterator

    def __iter__(self):
        return self._iterator

    def close(self) -> None:
        self._pool.terminate()
        self._pool.join()


def ray_results(job: JobSpec, todo: list[int], address: str) -> Iterable[dict]:
    """The same scenes as Ray tasks (one CPU each), results as they finish; `address`: a cluster's address,
    `auto` (the running cluster) or `local` (start a Ray instance on this machine). Every node needs this
    package installed (as the workers import it)."""
    try:
        import ray
    except ImportError:
        raise RuntimeError("--ray-address needs Ray: pip install 'harness-cell[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(
            address=None if address == "local" else address,
            include_dashboard=False,
            log_to_driver=False,
            configure_logging=False,
        )
    task = ray.remote(num_cpus=1)(generate_scene)
    job_ref = ray.put(job)
    in_flight_max = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
    pending, queue = [], list(todo)
    try:
        while queue or pending:
            while queue and len(pending) < in_flight_max:
                pending.append(task.remote(job_ref, queue.pop(0)))
            ready, pending = ray.wait(pending, num_returns=1)
            yield ray.get(ready[0])
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()
