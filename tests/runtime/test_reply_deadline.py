"""A sampled reply keeps its budget even when no worker answers (runtime/reply_deadline.py):
past the budget and a grace the stored grasps go out, once, and a late answer is dropped."""

from __future__ import annotations

import threading
import time
from concurrent.futures import Future

from service_fixtures import endpoint

from graspdb.runtime.client import GraspClient
from graspdb.runtime.reply_deadline import Deadlines, grace_ms
from graspdb.runtime.service import GraspService

OBJECT = ([0.4, -0.1, 0.82], [0.0, 0.0, 0.0, 1.0])


def test_an_entry_runs_once_at_its_time_unless_claimed_first():
    d = Deadlines()
    try:
        ran = []
        t0 = time.monotonic()
        a = d.add(t0 + 0.05, lambda: ran.append(("a", time.monotonic() - t0)))
        b = d.add(t0 + 0.02, lambda: ran.append(("b", time.monotonic() - t0)))
        c = d.add(t0 + 0.03, lambda: ran.append(("c", time.monotonic() - t0)))
        assert d.claim(c)  # answered in time: its deadline does nothing
        time.sleep(0.2)
        assert [n for n, _ in ran] == ["b", "a"]
        assert ran[0][1] >= 0.02 and ran[1][1] >= 0.05
        assert not d.claim(a) and not d.claim(b)  # the deadline answered: a late one loses
        assert d.pending() == 0 and d._claimed == set()  # nothing kept once both have seen it
    finally:
        d.close()
    assert grace_ms(0) == 3.0 and grace_ms(10) == 5.0


def test_an_entry_added_without_waking_runs_once_the_thread_is_woken():
    d = Deadlines()
    try:
        time.sleep(0.05)  # the thread waits on an empty heap, for as long as it takes
        ran = []
        t0 = time.monotonic()
        d.add(t0 + 0.01, lambda: ran.append(time.monotonic() - t0), wake=False)
        time.sleep(0.1)
        assert ran == []  # due 90 ms ago, but the thread has not been told
        d.wake()
        deadline = time.monotonic() + 2.0
        while not ran and time.monotonic() < deadline:
            time.sleep(0.005)
        assert len(ran) == 1 and ran[0] >= 0.1
        # a later entry added the same way waits for its own time once woken
        t1 = time.monotonic()
        d.add(t1 + 0.05, lambda: ran.append(time.monotonic() - t1), wake=False)
        d.wake()
        time.sleep(0.2)
        assert len(ran) == 2 and ran[1] >= 0.05
    finally:
        d.close()


class _StuckPool:
    """A sampling pool whose worker never answers until told to (a worker busy elsewhere)."""

    def __init__(self):
        self.futures: list[Future] = []

    def submit(self, *args) -> Future:
        f = Future()
        self.futures.append(f)
        return f

    def start(self, warm=()):
        pass

    def close(self):
        pass


def test_a_query_whose_worker_does_not_answer_gets_its_stored_grasps_on_time(index):
    lib = index.libraries[("barrett", "cylinder")]
    ep = endpoint()
    svc = GraspService(index, listen=[ep], summary_interval_s=0)
    svc._pool = _StuckPool()
    svc.start()
    try:
        palm = ([float(x) for x in lib.palm_position[0] + OBJECT[0]],
                [float(x) for x in lib.palm_quaternion[0]])
        with GraspClient(connect=[ep]) as client:
            client.request("barrett", "cylinder", OBJECT, timeout=10.0)  # the route
            t0 = time.perf_counter()
            reply = client.request("barrett", "cylinder", OBJECT, palm_pose=palm, n=4,
                                   timeout=10.0, sample_budget_ms=20)
            took = time.perf_counter() - t0
            assert reply.sampling["late"] is True and reply.sampling["budget_ms"] == 20
            assert reply.sampling["waited_ms"] >= 20 + grace_ms(20) - 1
            assert reply.grasps and all(g.origin == "stored-verified" for g in reply.grasps)
            assert took < 1.0  # not the client's timeout
            # the worker's answer, when it comes, is dropped: no second reply, no error
            done = threading.Event()
            svc._pool.futures[0].add_done_callback(lambda _: done.set())
            svc._pool.futures[0].set_result(([], {"budget_ms": 20}))
            assert done.wait(1.0)
            assert svc.stats.summary()["late_sampling_replies"] == 1
            # and the service goes on answering
            assert client.request("barrett", "cylinder", OBJECT, timeout=10.0).grasps
    finally:
        svc.stop()
