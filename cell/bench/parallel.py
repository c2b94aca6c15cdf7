"""Run the bench's jobs one after another, or over a pool of worker processes, results as they finish."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed


def run_all(work: Callable, jobs: list, workers: int) -> Iterator:
    """`work(job)` for every job; in parallel `work` must be a module-level function (it is pickled)."""
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            yield work(job)
        return
    # spawn: a fresh interpreter per worker, no forked torch or MuJoCo state
    with ProcessPoolExecutor(
        max_workers=min(workers, len(jobs)), mp_context=multiprocessing.get_context("spawn")
    ) as pool:
        futures = [pool.submit(work, job) for job in jobs]
        for future in as_completed(futures):
            yield future.result()
