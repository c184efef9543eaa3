"""Where work units run: a local process pool (default) or a Dask cluster, one interface.

    executor = make_executor(workers=2)                    # spawn-context process pool
    executor = make_executor(2, scheduler="local-dask")    # distributed.LocalCluster
    executor = make_executor(scheduler="tcp://host:8786")  # an existing Dask scheduler
    executor.submit(unit); unit, result = executor.next_result()

Units go out as they are submitted; results come back in the order they complete, to the
one caller (the build's single writer): workers never touch a library file. ``solve_unit``
is the worker side: it rebuilds the hand and surface of a library once per process (cached
by the library's identity), so ``program_for`` — cached per hand *object* — compiles or
loads the program once per process, not once per unit. Solver and BLAS threads are held to
one per worker: the workers are the parallelism.

A Dask worker must have graspdb installed (the units carry the hand and surface themselves,
not file paths) and should run one thread (``--nthreads 1``): units in one process are
serialised anyway, the solver's state is per process.
"""

from __future__ import annotations

import os
import queue
import socket
import threading
import time
import traceback
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

from graspdb.builder.jobs import WorkUnit
from graspdb.processes import die_with_parent
from graspdb.errors import GraspdbError

THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class ExecutorError(GraspdbError):
    """The workers could not be started or reached."""


@dataclass(frozen=True, eq=False)
class UnitResult:
    library: str
    start_index: int
    grasps: tuple = ()  # ((key, builder.synth.TrialResult), ...) in the order of unit.keys
    error: str | None = None  # the traceback, when the unit failed
    seconds: float = 0.0  # wall time in the worker
    worker: str = ""
    cpu_s: float = 0.0  # CPU time the worker process got for it


# --- worker side ------------------------------------------------------------------------
_CACHE: OrderedDict = OrderedDict()  # task.ident -> (hand, surface, truth), this process
_CACHE_SIZE = 8
_LOCK = threading.Lock()
_LIMITS = []


def _init_process(parent: int | None = None) -> None:
    """One BLAS/OpenMP/torch thread in this worker process (idempotent); with ``parent``,
    the worker ends with that process."""
    if parent is not None:
        die_with_parent(parent)
    if _LIMITS:
        return
    import sys

    from threadpoolctl import threadpool_limits

    # libigl's tree queries spread large batches over every core; read at its first call
    os.environ.setdefault("IGL_NUM_THREADS", "1")
    # CasADi's own OpenBLAS (MUMPS's BLAS, libcasadi-tp-openblas) is not one threadpoolctl
    # finds, and it reads its thread count once, when IPOPT is first loaded: in a worker not
    # started by LocalPool (a Dask worker, a bench's pool) only the variable set here, before
    # that, keeps it to one thread. With two, one Allegro start (solves and checks) took 1.19x
    # the CPU, and the sums ran in another order: other solver paths.
    for k in THREAD_ENV:
        os.environ.setdefault(k, "1")

    _LIMITS.append(threadpool_limits(limits=1))  # held: the limits stay while it lives
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def _context(task):
    ctx = _CACHE.get(task.ident)
    if ctx is None:
        from graspdb.hands.model import HandModel
        from graspdb.objects.documents import surface_from_dict

        truth = None
        if task.truth is not None:
            import trimesh

            from graspdb.objects.mesh_truth import MeshTruth

            truth = MeshTruth(trimesh.Trimesh(*task.truth, process=False), task.library)
        ctx = (HandModel.from_dict(task.hand), surface_from_dict(task.surface), truth)
        _CACHE[task.ident] = ctx
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    _CACHE.move_to_end(task.ident)
    return ctx


def solve_unit(unit: WorkUnit) -> UnitResult:
    """Run one start through its library's cells; an exception becomes ``error``."""
    t0, c0 = time.perf_counter(), time.process_time()
    who = f"{os.getpid()}@{socket.gethostname()}"
    task = unit.task
    try:
        with _LOCK:
            _init_process()
            from graspdb.builder.synth import sweep_cells

            hand, surface, truth = _context(task)
            grasps = sweep_cells(hand, surface, list(task.trials), unit.start,
                                 task.continuation, task.retry_cold, task.options,
                                 truth=truth, geometry=task.geometry,
                                 skip_dominated=task.skip_dominated)
        return UnitResult(task.library, unit.start.index, tuple(zip(unit.keys, grasps)),
                          None, time.perf_counter() - t0, who, time.process_time() - c0)
    except Exception:  # noqa: BLE001 - reported to the writer, which fails the library
        return UnitResult(task.library, unit.start.index, (), traceback.format_exc(),
                          time.perf_counter() - t0, who)


# --- main side ----------------------------------------------------------------------------
class Executor:
    """Submit units; take results as they complete. Subclasses provide ``_submit``."""

    description = ""

    def __init__(self):
        self._done: queue.Queue = queue.Queue()
        self._futures: dict[int, object] = {}  # held until taken (Dask releases orphans)
        self._n = 0

    def submit(self, unit: WorkUnit) -> None:
        self._n += 1
        n = self._n
        fut = self._submit(unit)
        self._futures[n] = fut
        fut.add_done_callback(lambda f, n=n, u=unit: self._done.put((n, u, f)))

    @property
    def pending(self) -> int:
        """Units submitted whose result has not been taken yet."""
        return len(self._futures)

    def next_result(self, timeout: float | None = None) -> tuple[WorkUnit, UnitResult] | None:
        """The next completed unit and its result (None after ``timeout`` s without one)."""
        if not self._futures:
            return None
        try:
            n, unit, fut = self._done.get(timeout=timeout)
        except queue.Empty:
            return None
        self._futures.pop(n, None)
        try:
            result = fut.result()
        except Exception as exc:  # noqa: BLE001 - a dead worker, a lost task, a cancel
            result = UnitResult(unit.task.library, unit.start.index, (),
                                f"the worker running this unit failed: {exc!r}")
        return unit, result

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class LocalPool(Executor):
    """A ``ProcessPoolExecutor`` with the spawn start method (no fork of a process that
    holds open HDF5 files, locks and threads)."""

    def __init__(self, workers: int):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        super().__init__()
        self.workers = workers
        self.description = f"local process pool, {workers} worker(s)"
        # workers are spawned on demand and inherit the environment then: keep it set
        self._saved = {k: os.environ.get(k) for k in THREAD_ENV}
        for k in THREAD_ENV:
            os.environ.setdefault(k, "1")
        self._pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                                         initializer=_init_process, initargs=(os.getpid(),))

    def _submit(self, unit):
        return self._pool.submit(solve_unit, unit)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        for k, v in self._saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@dataclass(frozen=True)
class DaskTls:
    """TLS to a Dask scheduler (``tls://host:port``): the CA that signed the cluster's
    certificates, and this client's certificate and key (PEM files)."""

    ca: str
    cert: str
    key: str

    def __post_init__(self) -> None:
        from graspdb.errors import InvalidValueError

        for name in ("ca", "cert", "key"):
            if not Path(getattr(self, name)).is_file():
                raise InvalidValueError(f"--dask-{name}", getattr(self, name),
                                        "an existing PEM file")

    def security(self):
        """The ``distributed.Security`` of these files (encryption required)."""
        from distributed.security import Security

        return Security(tls_ca_file=self.ca, tls_client_cert=self.cert,
                        tls_client_key=self.key, require_encryption=True)


class DaskExecutor(Executor):
    """A ``distributed.Client`` on ``scheduler`` (``tcp://`` or ``tls://host:port``), or on
    a ``LocalCluster`` of ``workers`` single-threaded processes for ``"local-dask"``.

    ``security``: a ``distributed.Security`` (or DaskTls) for the scheduler connection;
    None: Dask's own configuration (``distributed.comm.tls`` in a Dask config file). The
    LocalCluster always speaks TLS with certificates made for it (Security.temporary()):
    its scheduler listens on loopback only, and only its own workers hold the keys."""

    def __init__(self, scheduler: str, workers: int, security=None):
        import logging

        from distributed import Client, LocalCluster

        super().__init__()
        self._cluster = None
        if isinstance(security, DaskTls):
            security = security.security()
        try:
            if scheduler == "local-dask":
                from distributed.security import Security

                self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                             processes=True, dashboard_address=None,
                                             host="127.0.0.1", security=Security.temporary(),
                                             silence_logs=logging.ERROR)
                self._client = Client(self._cluster)
                self.description = (f"Dask LocalCluster, {workers} worker process(es), TLS "
                                    "on 127.0.0.1")
            else:
                self._client = Client(scheduler, timeout="30s", security=security)
                n = len(self._client.scheduler_info().get("workers", {}))
                self.description = f"Dask scheduler {scheduler} ({n} worker(s) now)"
        except (OSError, TimeoutError, TypeError, ValueError) as exc:
            if self._cluster is not None:
                self._cluster.close()
            hint = (" (a tls:// scheduler needs --dask-ca, --dask-cert and --dask-key, or "
                    "distributed.comm.tls in a Dask config)" if scheduler.startswith("tls://")
                    else "")
            raise ExecutorError(f"cannot start or reach Dask ({scheduler}): {exc}{hint}; "
                                "valid: the address of a running scheduler (tcp:// or "
                                "tls://host:port) or local-dask") from exc

    def _submit(self, unit):
        return self._client.submit(solve_unit, unit, pure=False)

    def close(self) -> None:
        for f in list(self._futures.values()):
            f.cancel()
        self._futures.clear()
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def check_options(workers: int | None, scheduler: str | None) -> int:
    """The number of workers (default: the CPUs); InvalidValueError for bad options."""
    from graspdb.errors import InvalidValueError

    workers = (os.cpu_count() or 1) if workers is None else workers
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidValueError("--workers", workers, "an integer >= 1")
    if scheduler is not None and scheduler != "local-dask" and "://" not in scheduler:
        raise InvalidValueError("--scheduler", scheduler,
                                "tcp:// or tls://host:port of a Dask scheduler, or local-dask")
    return workers


def make_executor(workers: int | None = None, scheduler: str | None = None,
                  dask_security=None) -> Executor:
    """The local pool (default), or Dask for ``scheduler`` ("local-dask" or an address),
    with ``dask_security`` (DaskTls or distributed.Security) for a remote scheduler."""
    workers = check_options(workers, scheduler)
    if scheduler is None:
        return LocalPool(workers)
    return DaskExecutor(scheduler, workers, dask_security)
