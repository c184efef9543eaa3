"""Sampling in worker processes, so that the service's zenoh handler never waits for it.

A sampling query takes tens of milliseconds of numpy and scipy; run in the handler it holds
every other query behind it (measured, bench/sampler_clients.py, one library, 4 clients:
stored-only replies at 103 ms p50 instead of 1.2 ms). The service hands such a query to a
pool of spawned processes — each loads the library once and keeps its sampler — and
replies when the samples come back; stored-only queries are answered at once meanwhile.
A query that finds every worker full gets its stored grasps at once (``MAX_QUEUED``).
Workers end with the service (graspdb/processes.py).
"""

from __future__ import annotations

import os
from concurrent.futures import Future

from graspdb.runtime.pipe_workers import PipeWorkers, cpu_workers

#: sampling queries a worker may hold (the one it runs and those behind it): a query behind
#: four others of a few ms each has spent most of its budget waiting before it begins
MAX_QUEUED = 4
MAX_SAMPLE_WORKERS = 64  # a bound on what a command line or a caller may ask for

_STATE: dict = {}  # in a worker: library path -> (LoadedLibrary, Samplers)


def _init_worker(parent: int, warm: tuple[str, ...] = ()) -> None:
    import signal

    from graspdb.processes import die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the service handles Ctrl-C
    die_with_parent(parent)
    for path in warm:  # each library's sampler built and warmed before any query
        try:
            _loaded(path)
        except Exception:  # noqa: BLE001 (its first query reports what went wrong)
            import logging

            logging.getLogger("graspdb.service").warning(
                "could not warm the sampler of %s", path, exc_info=True)


def _loaded(path: str):
    """(LoadedLibrary, Samplers) of ``path`` in this worker, its sampler built (and so
    warmed up: LibrarySampler.load)."""
    from graspdb.runtime.library_index import load_library
    from graspdb.runtime.sampled_reply import Samplers

    got = _STATE.get(path)
    if got is None:
        lib = load_library(path)
        samplers = Samplers()
        if lib.density is not None:
            samplers.get(lib)
        got = _STATE[path] = (lib, samplers)
    return got


def _sample(path: str, pose, query, default_budget_ms: float, arrived: float | None = None,
            return_ms: float | None = None):
    """In a worker: runtime.sampled_reply.sample_for_query on the library at ``path``, its
    budget counted from ``arrived`` (time.monotonic() when the query reached the service),
    less ``return_ms`` for the answer's way back."""
    from graspdb.runtime.sampled_reply import sample_for_query

    lib, samplers = _loaded(path)
    return sample_for_query(samplers, lib, pose, query, default_budget_ms, arrived, return_ms)


class SamplingPool:
    """``workers`` spawned processes for sampling queries (created on first use), fed
    through one pipe each (runtime/pipe_workers.py)."""

    def __init__(self, workers: int | None = None, max_queued: int = MAX_QUEUED):
        from graspdb.errors import InvalidValueError

        if workers is not None and not (isinstance(workers, int)
                                        and 1 <= workers <= MAX_SAMPLE_WORKERS):
            raise InvalidValueError("sampling workers", workers,
                                    f"a whole number 1..{MAX_SAMPLE_WORKERS}, or None for "
                                    "the CPUs less one")
        self.workers = workers or cpu_workers()
        self.max_queued = max_queued
        self._warm: tuple[str, ...] = ()
        self._pool: PipeWorkers | None = None

    def start(self, warm=()) -> None:
        """Start the workers now, each building and warming the samplers of the libraries
        at the paths ``warm`` before its first query (instead of that query paying it:
        0.1–2.5 s, about 25 s more where numba has not compiled its kernels yet)."""
        self._warm = tuple(str(p) for p in warm)
        if self._pool is not None:  # workers started for other libraries, or closed
            self._pool.close()
            self._pool = None
        self._ensure().start()

    def wait_ready(self, timeout: float | None = None) -> bool:
        """Whether the workers ``start`` began have all warmed up (within ``timeout`` s)."""
        return self._pool is not None and self._pool.wait_ready(timeout)

    @property
    def pids(self) -> list[int]:
        """The live workers' process ids."""
        return [] if self._pool is None else self._pool.pids

    def _ensure(self) -> PipeWorkers:
        if self._pool is None:
            self._pool = PipeWorkers(_sample, self.workers, init=_init_worker,
                                     init_args=(os.getpid(), self._warm),
                                     max_queued=self.max_queued, name="graspdb-sampler")
        return self._pool

    def submit(self, lib, pose, query, default_budget_ms: float,
               arrived: float | None = None, return_ms: float | None = None) -> Future:
        """A Future of ([(palm distance, grasp JSON)], statistics); ``arrived``:
        time.monotonic() when the query reached the service (the budget counts from
        there); ``return_ms``: what the worker keeps back for its answer's way to the
        client (runtime/return_time.py). It fails at once with WorkersBusy where every
        worker holds ``max_queued`` queries: the last of those would wait out its budget
        before it began."""
        return self._ensure().submit(lib.path, pose, query, default_budget_ms, arrived,
                                     return_ms)

    def close(self) -> None:
        """End the workers now: queued queries fail, a running one is cut off (a sampling
        worker holds nothing that needs saving), and a query submitted after this fails
        at once (WorkerDied) until ``start``: a zenoh callback still running as the service
        stops must not start new workers."""
        if self._pool is not None:
            self._pool.close()
