"""Worker processes fed through one pipe each: a job is pickled and written by the thread
that submits it, and its answer read by one thread per worker. The standard library only.

Why not concurrent.futures.ProcessPoolExecutor: its job goes through two more threads in
the service's process (its manager thread, then its queue's feeder) before it is written,
and comes back through the manager thread again. Each is a thread wake-up under the GIL, on
a machine where the zenoh threads, the client and the worker share two cores. Measured with
a 5 ms job submitted from a non-main thread (bench/sampling_handover.py), that made the
round trip's overhead about twice a pipe's.

A worker runs its jobs one after another, in the order they came. A job goes to the worker
with the fewest outstanding; with ``max_queued`` outstanding on every worker it is refused
at once (``WorkersBusy``) rather than queued behind work it cannot outlast. A worker that dies
fails its outstanding jobs (``WorkerDied``) and is started again on the next submit.
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
import os
import threading
from concurrent.futures import Future
from typing import Callable, Sequence

from graspdb.errors import GraspdbError


class WorkersBusy(GraspdbError):
    """Every worker already holds ``max_queued`` jobs."""


class WorkerDied(GraspdbError):
    """A worker ended (killed, crashed, or closed) before it answered."""


class WorkerError(GraspdbError):
    """A job raised in its worker: the exception's type name and message (not the object
    itself: an exception with its own constructor need not unpickle in this process)."""


_READY = "ready"


def _serve(conn, fn: Callable, init: Callable | None, init_args: tuple) -> None:
    """A worker's loop: ``init(*init_args)``, then (id, args) jobs until None or EOF."""
    if init is not None:
        init(*init_args)
    conn.send((_READY, True, None))
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):  # the service's end closed: nothing more to do
            return
        if job is None:
            return
        jid, args = job
        try:
            out = (jid, True, fn(*args))
        except Exception as exc:  # noqa: BLE001 (the job's fault goes back with it)
            out = (jid, False, f"{type(exc).__name__}: {exc}"[:1000])
        try:
            conn.send(out)
        except Exception as exc:  # noqa: BLE001 (an answer that does not pickle)
            conn.send((jid, False, f"the answer could not be sent back ({type(exc).__name__}:"
                                   f" {exc})"))


class _Worker:
    """One process, its pipe, its outstanding jobs and the thread that reads its answers."""

    def __init__(self, ctx, fn, init, init_args, name: str):
        mine, theirs = ctx.Pipe(duplex=True)
        self.process = ctx.Process(target=_serve, args=(theirs, fn, init, init_args),
                                   name=name, daemon=True)
        self.process.start()
        theirs.close()  # its end lives in the worker now: EOF here when the worker ends
        self.conn = mine
        self.lock = threading.Lock()  # the pipe's writes and ``pending``
        self.pending: dict[int, Future] = {}
        self.alive = True
        self.ready: Future = Future()
        self._reader = threading.Thread(target=self._read, name=f"{name}-answers",
                                        daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while True:
            try:
                jid, ok, value = self.conn.recv()
            except (EOFError, OSError):
                break
            except Exception:  # noqa: BLE001 (an answer that does not unpickle here)
                continue  # its job stays outstanding until the worker ends or is closed
            if jid == _READY:
                self.ready.set_result(True)
                continue
            with self.lock:
                future = self.pending.pop(jid, None)
            if future is not None:
                future.set_result(value) if ok else future.set_exception(WorkerError(value))
        with self.lock:
            self.alive = False
            left, self.pending = list(self.pending.values()), {}
        self.process.join(1.0)  # it has closed its end: it is ending, if not reaped yet
        code = self.process.exitcode
        for future in left:
            future.set_exception(WorkerDied(f"worker {self.process.name} (pid "
                                            f"{self.process.pid}) ended (exit code {code}) "
                                            "before it answered"))
        if not self.ready.done():
            self.ready.set_result(False)

    def send(self, jid: int, args: tuple, future: Future) -> bool:
        """Write job ``jid``; False if this worker is gone."""
        with self.lock:
            if not self.alive:
                return False
            self.pending[jid] = future
            try:
                self.conn.send((jid, args))
            except (OSError, ValueError):
                self.pending.pop(jid, None)
                return False
        return True

    def close(self) -> None:
        self.process.terminate()
        self.process.join(5.0)  # its end of the pipe closes: the reader wakes with EOF
        self._reader.join(5.0)  # and fails what is outstanding
        self.conn.close()


class PipeWorkers:
    """``workers`` spawned processes that run ``fn(*args)`` jobs (``fn``, ``init`` and the
    arguments must pickle: module-level functions). ``init(*init_args)`` runs once in each
    worker before its first job. Started on ``start`` or the first ``submit``."""

    def __init__(self, fn: Callable, workers: int, *, init: Callable | None = None,
                 init_args: Sequence = (), max_queued: int = 4, name: str = "graspdb-worker"):
        if workers < 1 or max_queued < 1:
            raise ValueError(f"workers ({workers}) and max_queued ({max_queued}) must be >= 1")
        self.fn, self.init, self.init_args = fn, init, tuple(init_args)
        self.workers, self.max_queued, self.name = int(workers), int(max_queued), name
        self._ctx = mp.get_context("spawn")  # no fork of a process that runs zenoh threads
        self._lock = threading.Lock()
        self._procs: list[_Worker] = []
        self._ids = itertools.count()
        self._closed = False

    @property
    def pids(self) -> list[int]:
        """The live workers' process ids."""
        with self._lock:
            return [w.process.pid for w in self._procs if w.alive]

    def start(self) -> None:
        """Start every worker now (each runs ``init`` at once); after ``close``, again."""
        with self._lock:
            self._closed = False
            self._fill()

    def _fill(self) -> None:  # under self._lock: the dead replaced, up to ``workers``
        self._procs = [w for w in self._procs if w.alive]
        while len(self._procs) < self.workers:
            self._procs.append(_Worker(self._ctx, self.fn, self.init, self.init_args,
                                       f"{self.name}-{len(self._procs)}"))

    def wait_ready(self, timeout: float | None = None) -> bool:
        """Whether every worker has finished ``init`` (within ``timeout`` s)."""
        from concurrent.futures import wait

        with self._lock:
            ready = [w.ready for w in self._procs]
        done, pending = wait(ready, timeout)
        return bool(ready) and not pending and all(f.result() for f in done)

    def submit(self, *args) -> Future:
        """A Future of ``fn(*args)`` run in a worker; it fails with WorkersBusy at once if
        every worker holds ``max_queued`` jobs, WorkerError if the job raised, WorkerDied
        if its worker ended first."""
        future: Future = Future()
        future.set_running_or_notify_cancel()  # it cannot be cancelled once it is sent
        jid = next(self._ids)
        for _ in range(2):  # a worker found dead while sending is replaced once
            with self._lock:
                if self._closed:  # a job that arrives while the pool ends starts nothing
                    future.set_exception(WorkerDied(f"the workers of {self.name} are closed"))
                    return future
                self._fill()
                worker = min(self._procs, key=lambda w: len(w.pending))
                queued = len(worker.pending)
            if queued >= self.max_queued:
                future.set_exception(WorkersBusy(
                    f"all {self.workers} worker(s) of {self.name} are full "
                    f"({self.max_queued} job(s) each)"))
                return future
            if worker.send(jid, args, future):
                return future
        future.set_exception(WorkerDied(f"no worker of {self.name} could be started"))
        return future

    def close(self) -> None:
        """End every worker now; their outstanding jobs fail with WorkerDied, and so does
        every job submitted until ``start``."""
        with self._lock:
            self._closed = True
            procs, self._procs = self._procs, []
        for w in procs:
            w.close()


def cpu_workers() -> int:
    """One worker per core but one (the service's own threads take the rest), at least 1."""
    return max(1, (os.cpu_count() or 2) - 1)
