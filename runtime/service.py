"""GraspService: verified grasps from memory, on a zenoh queryable, for tracked objects.

One wildcard queryable on ``graspdb/grasp/**`` dispatches on the key's last two chunks
(hand, object), so that a query for a library this service does not hold still gets an
error reply naming the ones it does (per-library queryables would leave it to time out).
A subscriber on ``graspdb/pose/*`` keeps each object's latest pose message. ``handle`` is
the whole computation without zenoh (tests and benches call it directly); zenoh callbacks
may run on several threads, so shared state (poses, statistics) sits behind one lock and
the loaded libraries are read-only. A query that samples new grasps is handed to worker
processes (runtime/sampling_pool.py) and answered when they return, so that it holds up no
other query; ``handle`` samples in the calling thread.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from pathlib import Path

from graspdb.errors import GraspdbError, InvalidValueError
from graspdb.runtime.library_index import LibraryIndex, load_folder
from graspdb.runtime.pipe_workers import WorkersBusy
from graspdb.runtime.pose_message import PoseMessage, parse_pose
from graspdb.runtime.query import MAX_SAMPLE_BUDGET_MS, Query, QueryError, parse_query
from graspdb.runtime.reply_body import reply_body
from graspdb.runtime.reply_deadline import Deadlines, grace_ms
from graspdb.runtime.return_time import WayBack
from graspdb.runtime.sampled_reply import Samplers, sample_for_query, sampling_budget_ms
from graspdb.runtime.sampling_pool import SamplingPool
from graspdb.runtime.selection import RigidPose, rigid_pose, select
from graspdb.runtime.service_stats import ServiceStats
from graspdb.runtime.session import GRASP_PREFIX, POSE_PREFIX, open_session, pose_key

log = logging.getLogger("graspdb.service")
DEFAULT_MAX_POSE_AGE_S = 0.5
MAX_WARNED_KEYS = 1024  # pose keys warned about per summary interval; beyond: debug lines


class GraspService:
    """Serve ``libraries`` (a LibraryIndex, or a folder of ``*.h5`` to load) over zenoh.

    Session: ``session`` if given (not closed by stop), else one opened from listen/connect/
    config_file (runtime.session), with ``tls`` (runtime.session.Tls) and ``access``
    (runtime.session.Access: who may query, who may publish poses). max_pose_age_s: oldest
    tracked pose accepted (a query may set its own limit). summary_interval_s: INFO summary
    period (0: none). sample_workers: processes that sample (None: the CPUs less one).
    """

    def __init__(self, libraries, *, listen=(), connect=(), config_file=None, mode="peer",
                 multicast=False, session=None, max_pose_age_s: float = DEFAULT_MAX_POSE_AGE_S,
                 summary_interval_s: float = 60.0, require_sim: bool = False,
                 sample_budget_ms: float = 0.0, sample_workers: int | None = None,
                 tls=None, access=None):
        if not max_pose_age_s > 0:
            raise InvalidValueError("max pose age", max_pose_age_s, "> 0 s")
        if not 0 <= sample_budget_ms <= MAX_SAMPLE_BUDGET_MS:
            raise InvalidValueError("sample budget", sample_budget_ms,
                                    f"0..{MAX_SAMPLE_BUDGET_MS:g} ms")
        # ms per query to sample new grasps near a query's palm pose (0: stored only)
        self.sample_budget_ms = float(sample_budget_ms)
        self._samplers = Samplers()  # handle()'s, in this process
        # a sampler's running costs and kept LP bases are one query's at a time: handle()
        # called from several threads samples one query after another
        self._sampling = threading.Lock()
        # the zenoh handler's, in worker processes (None: the CPUs less one)
        self._pool = SamplingPool(sample_workers)
        self._way_back = WayBack()  # what a worker keeps back for its answer's way back
        # every query as if it said "require_sim": true (only grasps held in physics)
        self.require_sim = bool(require_sim)
        self.index = libraries if isinstance(libraries, LibraryIndex) else load_folder(
            Path(libraries))
        self.max_pose_age_s = float(max_pose_age_s)
        self.summary_interval_s = float(summary_interval_s)
        self._zenoh_args = (tuple(listen), tuple(connect), config_file, mode, multicast, (),
                            tls, access)
        self._session, self._owns_session = session, session is None
        self._declared: list = []
        self._deadlines: Deadlines | None = None  # the sampled replies' (while started)
        self._poses: dict[str, PoseMessage] = {}  # only served objects (_on_pose)
        self._served = frozenset(obj for _, obj in self.index.libraries)
        self._warned: set[str] = set()  # pose keys warned about in this summary interval
        self._lock = threading.Lock()
        self.stats = ServiceStats()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # --- lifecycle -----------------------------------------------------------------------
    def start(self) -> GraspService:
        if self._declared:
            return self
        if self._session is None:
            self._session = open_session(*self._zenoh_args)
        self._deadlines = Deadlines()  # before the queryable: its handler uses them
        self._declared = [self._session.declare_queryable(f"{GRASP_PREFIX}/**", self._on_query),
                          self._session.declare_subscriber(f"{POSE_PREFIX}/*", self._on_pose)]
        self._stop.clear()
        if self.sample_budget_ms > 0:  # a sampling service: its workers warm up now
            self._pool.start(warm=[lib.path for lib in self.index.libraries.values()
                                   if lib.density is not None])
        if self.summary_interval_s > 0:
            self._thread = threading.Thread(target=self._summaries, name="graspdb-summary",
                                            daemon=True)
            self._thread.start()
        log.info("serving %d libraries on %s/** (%s); tracked poses from %s/*",
                 len(self.index), GRASP_PREFIX, ", ".join(self.index.known()) or "none",
                 POSE_PREFIX)
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        for d in self._declared:
            d.undeclare()
        if self._declared:
            self._log_summary()
        self._declared = []
        if self._deadlines is not None:
            self._deadlines.close()
            self._deadlines = None
        if self._owns_session and self._session is not None:
            self._session.close()
            self._session = None
        self._pool.close()

    def __enter__(self) -> GraspService:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _summaries(self) -> None:
        while not self._stop.wait(self.summary_interval_s):
            self._log_summary()

    def _log_summary(self) -> None:
        s = self.stats.summary(reset=True)
        with self._lock:
            self._warned.clear()
        p = "" if s["p50_us"] is None else \
            f"; server time p50 {s['p50_us']:.0f} µs, p99 {s['p99_us']:.0f} µs"
        late = f", {s['late_sampling_replies']} sampled replies late" \
            if s["late_sampling_replies"] else ""
        if s["busy_sampling_replies"]:
            late += f", {s['busy_sampling_replies']} found every sampling worker full"
        log.info("%d queries (%d errors%s%s) in %.0f s%s; %d pose messages (%d ignored); "
                 "%d queries since start", s["queries"], sum(s["errors"].values()),
                 "".join(f", {k} {v}" for k, v in sorted(s["errors"].items())), late,
                 s["interval_s"], p, s["pose_messages"], s["bad_pose_messages"],
                 s["total_queries"])

    # --- poses ---------------------------------------------------------------------------
    def set_pose(self, msg: PoseMessage) -> None:
        """Record ``msg`` as the object's latest tracked pose (what the subscriber does)."""
        with self._lock:
            self._poses[msg.object] = msg

    def _on_pose(self, sample) -> None:
        key = str(sample.key_expr)
        try:
            msg = parse_pose(sample.payload.to_bytes())
            if key != pose_key(msg.object):
                raise InvalidValueError("pose message object", msg.object,
                                        f"the object named by its key {key}")
            if msg.object not in self._served:  # keeps the table as small as the index
                raise InvalidValueError("pose message object", msg.object, "an object this "
                                        f"service serves ({len(self._served)}; see the "
                                        "wildcard query)")
        except GraspdbError as exc:
            with self.stats.lock:
                self.stats.bad_poses += 1
            with self._lock:  # bounded too: a flood of names must not grow it
                first = key not in self._warned and len(self._warned) < MAX_WARNED_KEYS
                if first:
                    self._warned.add(key)
            # a broken tracker may publish at 100 Hz: warn once per key and summary interval
            log.log(logging.WARNING if first else logging.DEBUG,
                    "ignored pose message on %s: %s", key, exc)
            return
        with self.stats.lock:
            self.stats.poses += 1
        self.set_pose(msg)

    def _object_pose(self, obj: str, query: Query) -> tuple[RigidPose, dict]:
        if query.object_pose is not None:
            p = query.object_pose
            age = None if p.stamp is None else time.time() - p.stamp
            return rigid_pose(p.position, p.quaternion_xyzw), {
                "source": "query", "age_s": age, "frame": query.frame, **p.to_dict()}
        with self._lock:
            msg = self._poses.get(obj)
        key = pose_key(obj)
        if msg is None:
            raise QueryError("no_pose", f"the query gives no object_pose and no tracked pose of "
                             f"{obj!r} has been received on {key}")
        if msg.frame != query.frame:
            raise QueryError("no_pose", f"the tracked pose of {obj!r} is in frame "
                             f"{msg.frame!r}, the query asks for {query.frame!r}")
        age, limit = msg.age(), query.max_pose_age_s or self.max_pose_age_s
        if not -limit <= age <= limit:  # a stamp from the future is a clock problem, too
            raise QueryError("stale_pose", f"the tracked pose of {obj!r} on {key} is "
                             f"{age:.3f} s old; the limit is {limit:g} s (--max-pose-age, or "
                             "the query's max_pose_age_s); send object_pose in the query or "
                             "check the tracker", age_s=age, max_pose_age_s=limit)
        return rigid_pose(msg.position, msg.quaternion_xyzw), {
            "source": "tracked", "age_s": age, "frame": msg.frame,
            "position_m": list(msg.position), "quaternion_xyzw": list(msg.quaternion_xyzw),
            "stamp": msg.stamp, "tracker": msg.source}

    # --- queries -------------------------------------------------------------------------
    def _library(self, key: str):
        chunks = key.split("/")
        prefix = GRASP_PREFIX.split("/")
        known = self.index.known()
        if len(chunks) == len(prefix) + 2 and chunks[:len(prefix)] == prefix:
            lib = self.index.libraries.get((chunks[-2], chunks[-1]))
            if lib is not None:
                return lib
            what = f"unknown hand/object '{chunks[-2]}/{chunks[-1]}'"
        else:
            what = f"key {key!r} names no single library"
        raise QueryError("unknown_library", f"{what}; this service serves "
                         f"{', '.join(known) or 'nothing'} (query {GRASP_PREFIX}/<hand>/"
                         "<object>)", known=known)

    def _select(self, key: str, payload):
        """(library, query, pose, pose source, selection) of a query; QueryError if refused."""
        lib = self._library(key)
        query = parse_query(payload)
        if self.require_sim and not query.require_sim:
            query = dataclasses.replace(query, require_sim=True)
        pose, source = self._object_pose(lib.object, query)
        return lib, query, pose, source, select(lib, pose, query)

    def _budget_ms(self, ctx) -> float:
        """The ms the prepared query ``ctx`` may spend sampling (0: it does not sample)."""
        return sampling_budget_ms(ctx[0], ctx[1], self.sample_budget_ms)

    def _reply(self, key: str, ctx, sampled, sampling, err, t0: float) -> tuple[bool, str]:
        """The reply text of a selection (and its samples), or of ``err``; counted."""
        if err is None:
            try:
                head, grasps = reply_body(*ctx, sampled, sampling)
            except QueryError as exc:
                err = exc
            except Exception as exc:  # noqa: BLE001 (a bug must not stop the service)
                log.exception("query on %s failed", key)
                err = QueryError("internal", f"internal error ({type(exc).__name__}: {exc})")
        us = (time.perf_counter() - t0) * 1e6
        if err is None:  # the grasps' JSON is spliced in: it is encoded per grasp already
            text = f'{head[:-1]}, "grasps": [{grasps}], "server_time_us": {us!r}}}'
        else:
            err.details["server_time_us"] = us
            text = err.to_json()
        with self.stats.lock:
            self.stats.times_us.append(us)
            self.stats.total += 1
            if err is not None:
                self.stats.errors[err.code] += 1
                self.stats.total_errors += 1
        if log.isEnabledFor(logging.DEBUG):
            log.debug("query %s: %s, %.0f µs", key, "ok" if err is None else
                      f"error {err.code}: {err.message}", us)
        return err is None, text

    def _prepare(self, key: str, payload):
        """(context or None, QueryError or None) of a query; never raises."""
        try:
            return self._select(key, payload), None
        except QueryError as exc:
            return None, exc
        except Exception as exc:  # noqa: BLE001 (a bug must not stop the service)
            log.exception("query on %s failed", key)
            return None, QueryError("internal", f"internal error ({type(exc).__name__}: "
                                                f"{exc})")

    def handle(self, key: str, payload, t0: float | None = None) -> tuple[bool, str]:
        """(ok, reply JSON) for a query on ``key`` with ``payload``, sampling (if the query
        asks) in this thread; never raises.

        t0: perf_counter() when the query arrived (server_time_us counts from there)."""
        t0 = time.perf_counter() if t0 is None else t0
        ctx, err = self._prepare(key, payload)
        sampled, sampling = [], None
        if err is None and self._budget_ms(ctx) > 0:
            try:
                lib, query, pose = ctx[:3]
                with self._sampling:
                    sampled, sampling = sample_for_query(self._samplers, lib, pose, query,
                                                         self.sample_budget_ms)
            except Exception as exc:  # noqa: BLE001
                log.exception("sampling for %s failed", key)
                sampling = {"error": f"{type(exc).__name__}: {exc}"}
        return self._reply(key, ctx, sampled, sampling, err, t0)

    def _on_query(self, query) -> None:
        t0, arrived = time.perf_counter(), time.monotonic()
        payload = query.payload
        key = str(query.key_expr)
        ctx, err = self._prepare(key, "" if payload is None else payload.to_bytes())
        budget = self._budget_ms(ctx) if err is None else 0.0
        if budget > 0:
            # the samples are made in a worker process; this handler returns at once, so
            # the queries behind this one are not held up (runtime/sampling_pool.py)
            lib, q, pose = ctx[:3]
            # the budget counts from the query's arrival: a query that waits for a busy
            # worker spends its budget waiting, and gets its stored grasps on time; and a
            # worker that cannot answer in time (busy loading, compiling, stalled) does
            # not hold the reply: past the budget and a grace the stored grasps go
            deadlines = self._deadlines
            entry = deadlines.add(arrived + (budget + grace_ms(budget)) / 1e3,
                                  lambda: self._late(query, key, ctx, t0, budget, arrived),
                                  wake=False)  # woken below, once the worker has the query
            kept = self._way_back.allowance_ms()
            try:
                future = self._pool.submit(lib, pose, q, self.sample_budget_ms, arrived, kept)
            finally:  # woken whatever submit does: a raise still gets its late reply
                deadlines.wake()
            future.add_done_callback(lambda f: self._sampled(query, key, ctx, f, t0, entry,
                                                             arrived, budget - kept))
            return
        self._send(query, *self._reply(key, ctx, [], None, err, t0))

    def _sampled(self, query, key, ctx, future, t0: float, entry: int, arrived: float,
                 deadline_ms: float) -> None:
        """The reply of a sampling query whose worker answered; ``deadline_ms``: when (ms
        after ``arrived``) the worker was to stop, from which the reply's overshoot is
        timed (runtime/return_time.py)."""
        deadlines = self._deadlines  # None once stopped: then no late reply will come
        if deadlines is not None and not deadlines.claim(entry):
            return  # answered already, late (_late); these samples come too late
        timed = True  # a worker that sampled: its reply's overshoot is timed
        try:
            sampled, sampling = future.result()
        except WorkersBusy as exc:  # every worker full: the stored grasps now, not late
            timed = False
            self.stats.count_busy()
            sampled, sampling = [], {"budget_ms": self._budget_ms(ctx), "busy": True,
                                     "note": f"{exc}; the stored grasps instead"}
        except Exception as exc:  # noqa: BLE001 (a worker that died: stored grasps only)
            timed = False
            log.warning("sampling for %s failed: %s", key, exc)
            sampled, sampling = [], {"error": str(exc) if isinstance(exc, GraspdbError)
                                     else f"{type(exc).__name__}: {exc}"}
        self._send(query, *self._reply(key, ctx, sampled, sampling, None, t0))
        if timed:
            self._way_back.record((time.monotonic() - arrived) * 1e3 - deadline_ms)

    def _late(self, query, key, ctx, t0: float, budget: float, arrived: float) -> None:
        """The stored grasps of a sampling query whose worker has not answered within its
        budget and the grace (runtime/reply_deadline.py)."""
        self.stats.count_late()
        waited = round((time.monotonic() - arrived) * 1e3, 3)
        sampling = {"budget_ms": budget, "late": True, "waited_ms": waited,
                    "note": f"no answer from the sampling worker within the budget and "
                            f"{grace_ms(budget):.1f} ms; the stored grasps instead"}
        self._send(query, *self._reply(key, ctx, [], sampling, None, t0))

    def _send(self, query, ok: bool, text: str) -> None:
        try:
            if ok:
                query.reply(query.key_expr, text)
            else:
                query.reply_err(text)
        except Exception:  # noqa: BLE001 (the querier may be gone; keep serving)
            log.exception("could not reply to a query on %s", query.key_expr)
        finally:
            # zenoh-python sends the final reply only when the query is dropped; Python's
            # garbage collection does not promise when, and the querier would wait for it
            # until its timeout
            query.drop()
