"""Sampling in worker processes, so that the service's zenoh handler never waits for it.

A sampling query takes tens of milliseconds of numpy and scipy; run in the handler it holds
every other query behind it (measured, bench/sampler_clients.py, one library, 4 clients:
stored-only replies at 103 ms p50 instead of 1.2 ms). The service hands such a query to a
pool of spawned processes — each loads the library once and keeps its sampler — and
replies when the samples come back; stored-only queries are answered at once meanwhile.
Workers end with the service (graspdb/processes.py).
"""

from __future__ import annotations

import multiprocessing as mp
import os
from concurrent.futures import Future, ProcessPoolExecutor

_STATE: dict = {}  # in a worker: library path -> (LoadedLibrary, Samplers)


def _init_worker(parent: int) -> None:
    import signal

    from graspdb.processes import die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the service handles Ctrl-C
    die_with_parent(parent)


def _sample(path: str, pose, query, default_budget_ms: float, arrived: float | None = None):
    """In a worker: runtime.sampled_reply.sample_for_query on the library at ``path``, its
    budget counted from ``arrived`` (time.monotonic() when the query reached the service)."""
    from graspdb.runtime.library_index import load_library
    from graspdb.runtime.sampled_reply import Samplers, sample_for_query

    got = _STATE.get(path)
    if got is None:
        got = _STATE[path] = (load_library(path), Samplers())
    lib, samplers = got
    return sample_for_query(samplers, lib, pose, query, default_budget_ms, arrived)


class SamplingPool:
    """``workers`` spawned processes for sampling queries (created on first use)."""

    def __init__(self, workers: int | None = None):
        self.workers = workers or max(1, (os.cpu_count() or 2) - 1)
        self._pool: ProcessPoolExecutor | None = None

    def submit(self, lib, pose, query, default_budget_ms: float,
               arrived: float | None = None) -> Future:
        """A Future of ([(palm distance, grasp JSON)], statistics); ``arrived``:
        time.monotonic() when the query reached the service (the budget counts from
        there)."""
        if self._pool is None:
            self._pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"),
                                             initializer=_init_worker,
                                             initargs=(os.getpid(),))
        return self._pool.submit(_sample, lib.path, pose, query, default_budget_ms, arrived)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
