"""Sampling queries over real zenoh run in worker processes (runtime/sampling_pool.py): a
stored-only query sent while one samples is answered first, the sampling reply still comes
with its samples, and the workers end with the service."""

from __future__ import annotations

import json
import threading
import time

from service_fixtures import endpoint

from graspdb.runtime.client import GraspClient
from graspdb.runtime.service import GraspService

OBJECT = ([0.4, -0.1, 0.82], [0.0, 0.0, 0.0, 1.0])


def _palm(lib, row):
    """A stored grasp's own palm pose in the world (the object at OBJECT, unrotated)."""
    import numpy as np

    return (list(np.asarray(OBJECT[0]) + lib.palm_position[row]),
            list(lib.palm_quaternion[row]))


def _request(client, palm, budget, out, name):
    t0 = time.perf_counter()
    reply = client.request("barrett", "cylinder", OBJECT, palm_pose=palm, n=64, timeout=10.0,
                           sample_budget_ms=budget)
    out[name] = (time.perf_counter(), time.perf_counter() - t0, reply)


def _beside_a_slow_query(a, b, lib, budget, out, name) -> None:
    """A sampling query with a 600 ms budget from client ``a`` ("slow" in ``out``), and
    while it samples, one with ``budget`` from ``b`` (``name``)."""
    slow = threading.Thread(target=_request, args=(a, _palm(lib, 1), 600, out, "slow"))
    slow.start()
    time.sleep(0.15)  # the slow one in its worker first
    _request(b, _palm(lib, 2), budget, out, name)
    slow.join(30)


def _workers(pid: int) -> list[int]:
    from pathlib import Path

    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(stat.parent.name))
        except (OSError, ValueError, IndexError):
            continue
    return out


def test_a_sampling_query_does_not_hold_up_the_next(index):
    import os

    lib = index.libraries[("barrett", "cylinder")]
    ep = endpoint()
    # a service that samples by default warms its workers' samplers at start
    svc = GraspService(index, listen=[ep], summary_interval_s=0, sample_budget_ms=50).start()
    try:
        assert svc._pool.wait_ready(300)
        with GraspClient(connect=[ep]) as a, GraspClient(connect=[ep]) as b:
            out: dict = {}
            # the first sampling query finds the sampler built: it samples, on time
            _request(a, _palm(lib, 0), 200, out, "warm")
            warm = out["warm"][2].sampling
            assert "late" not in warm and warm["drawn"] >= 1
            # no reply timed before the first: its worker kept back the default; then the
            # service timed how late that reply left, and the next query's worker keeps
            # back what the timing says (runtime/return_time.py)
            from graspdb.runtime import return_time

            assert warm["return_ms"] == return_time.DEFAULT_MS
            # timed just after the reply was handed to zenoh, in the service's thread: the
            # client may have it first
            deadline = time.monotonic() + 5.0
            while not svc._way_back._ms and time.monotonic() < deadline:
                time.sleep(0.01)
            assert len(svc._way_back._ms) == 1 and svc._way_back._ms[0] >= 0
            _beside_a_slow_query(a, b, lib, 0, out, "fast")
        fast_done, fast_s, fast = out["fast"]
        slow_done, slow_s, sampled = out["slow"]
        assert fast.sampling is None and fast_done < slow_done and fast_s < 0.3
        assert sampled.sampling["budget_ms"] == 600 and sampled.sampling["drawn"] >= 1
        assert return_time.MIN_MS <= sampled.sampling["return_ms"] <= return_time.MAX_MS
        assert all(g.origin in ("stored-verified", "sampled-verified") for g in sampled.grasps)
        workers = set(svc._pool.pids)  # the pool's own worker processes
        assert workers and workers <= set(_workers(os.getpid()))
    finally:
        svc.stop()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and workers & set(_workers(os.getpid())):
        time.sleep(0.1)
    assert not workers & set(_workers(os.getpid())), "sampling workers outlived stop()"


def test_handle_still_samples_in_process(index):
    """GraspService.handle (no zenoh) samples in its own thread, as benches and tests use it."""
    lib = index.libraries[("barrett", "cylinder")]
    svc = GraspService(index, summary_interval_s=0)
    p, q = _palm(lib, 0)
    ok, text = svc.handle("graspdb/grasp/barrett/cylinder", json.dumps(
        {"schema": "graspdb.query/1", "object_pose": {"position_m": OBJECT[0],
                                                      "quaternion_xyzw": OBJECT[1]},
         "palm_pose": {"position_m": p, "quaternion_xyzw": q}, "sample_budget_ms": 100}))
    assert ok and json.loads(text)["sampling"]["drawn"] >= 1


def test_a_query_that_finds_every_worker_full_gets_its_stored_grasps_at_once(index):
    from graspdb.runtime.sampling_pool import SamplingPool

    lib = index.libraries[("barrett", "cylinder")]
    ep = endpoint()
    svc = GraspService(index, listen=[ep], summary_interval_s=0, sample_budget_ms=50)
    svc._pool = SamplingPool(workers=1, max_queued=1)  # one query at a time, none queued
    svc.start()
    try:
        assert svc._pool.wait_ready(300)
        with GraspClient(connect=[ep]) as a, GraspClient(connect=[ep]) as b:
            out: dict = {}
            _request(b, _palm(lib, 0), 0, out, "route")  # both routes up before timing
            _request(a, _palm(lib, 0), 0, out, "route")
            _beside_a_slow_query(a, b, lib, 400, out, "full")
        _, full_s, full = out["full"]
        assert full.sampling["busy"] is True and full.sampling["budget_ms"] == 400
        assert full.sampling["note"] == ("all 1 worker(s) of graspdb-sampler are full (1 job(s) "
                                         "each); the stored grasps instead")
        assert full.grasps and all(g.origin == "stored-verified" for g in full.grasps)
        assert full_s < 0.3  # not its 400 ms budget
        assert out["slow"][2].sampling["drawn"] >= 1  # the running query was not disturbed
        assert svc.stats.summary()["busy_sampling_replies"] == 1
    finally:
        svc.stop()
