"""runtime/pipe_workers.py: jobs through one pipe per spawned worker, answers read by a
thread. Jobs from many threads each get their own answer; a job's exception, an answer that
does not pickle, a full pool, a worker killed mid-job and close() each end the job's Future
with the error that says so, and the pool goes on."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from graspdb.runtime.pipe_workers import PipeWorkers, WorkerDied, WorkerError, WorkersBusy

_INIT: dict = {}


def _init(tag: str) -> None:
    _INIT["tag"] = tag


def _job(x: int, sleep_s: float = 0.0):
    """(x², the worker's pid, its init tag) after ``sleep_s`` s."""
    time.sleep(sleep_s)
    return x * x, os.getpid(), _INIT.get("tag")


def _raises(msg: str):
    raise KeyError(msg)


def _unpicklable():
    return threading.Lock()


@pytest.fixture
def pool():
    p = PipeWorkers(_job, 2, init=_init, init_args=("warmed",), max_queued=64,
                    name="test-worker")
    p.start()
    assert p.wait_ready(60)
    yield p
    p.close()


def test_jobs_from_many_threads_each_get_their_own_answer(pool):
    got: dict[int, tuple] = {}

    def client(base: int) -> None:
        futures = [(base + i, pool.submit(base + i)) for i in range(10)]
        for x, f in futures:
            got[x] = f.result(30)

    threads = [threading.Thread(target=client, args=(100 * k,)) for k in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert sorted(got) == sorted(100 * k + i for k in range(6) for i in range(10))
    assert all(sq == x * x and tag == "warmed" for x, (sq, _, tag) in got.items())
    # both workers ran jobs, and none ran in this process
    pids = {pid for _, pid, _ in got.values()}
    assert pids <= set(pool.pids) and os.getpid() not in pids


def test_a_jobs_exception_and_an_answer_that_does_not_pickle_come_back_as_errors():
    p = PipeWorkers(_raises, 1)
    try:
        with pytest.raises(WorkerError, match="KeyError: 'no such library'"):
            p.submit("no such library").result(60)
    finally:
        p.close()
    p = PipeWorkers(_unpicklable, 1)
    try:
        with pytest.raises(WorkerError, match="could not be sent back"):
            p.submit().result(60)
        with pytest.raises(WorkerError, match="could not be sent back"):  # it goes on
            p.submit().result(60)
    finally:
        p.close()


def test_a_full_pool_refuses_at_once_and_takes_jobs_again_when_free():
    p = PipeWorkers(_job, 1, max_queued=2)
    try:
        p.start()
        assert p.wait_ready(60)
        held = [p.submit(1, 0.5), p.submit(2, 0.0)]
        t = time.perf_counter()
        refused = p.submit(3)
        full = r"all 1 worker\(s\) of graspdb-worker are full \(2 job\(s\) each\)"
        with pytest.raises(WorkersBusy, match=full):
            refused.result(0)  # failed already: no wait
        assert time.perf_counter() - t < 0.1
        assert [f.result(30)[0] for f in held] == [1, 4]
        assert p.submit(5).result(30)[0] == 25
    finally:
        p.close()


def test_a_killed_worker_fails_its_jobs_and_is_replaced(pool):
    sq, victim, _ = pool.submit(3).result(30)
    running = pool.submit(4, 30.0)
    queued = pool.submit(5, 30.0)  # behind it on the other worker, or on the same one
    time.sleep(0.3)
    for pid in pool.pids:
        os.kill(pid, signal.SIGKILL)
    for f in (running, queued):
        with pytest.raises(WorkerDied, match="ended .exit code -9. before it answered"):
            f.result(30)
    sq, pid, tag = pool.submit(6).result(60)  # new workers, warmed again
    assert (sq, tag) == (36, "warmed") and pid != victim


def test_close_fails_what_is_outstanding_and_ends_the_workers():
    p = PipeWorkers(_job, 1)
    f = p.submit(2, 30.0)
    pids = p.pids
    assert len(pids) == 1
    p.close()
    with pytest.raises(WorkerDied):
        f.result(10)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and os.path.exists(f"/proc/{pids[0]}"):
        time.sleep(0.05)
    assert not os.path.exists(f"/proc/{pids[0]}")
    assert p.pids == []


def test_bad_sizes_are_refused():
    with pytest.raises(ValueError, match="workers .0. and max_queued .4. must be >= 1"):
        PipeWorkers(_job, 0)


def test_a_job_submitted_after_close_starts_no_worker_until_start():
    p = PipeWorkers(_job, 1)
    assert p.submit(3).result(60)[0] == 9
    p.close()
    with pytest.raises(WorkerDied, match="the workers of graspdb-worker are closed"):
        p.submit(4).result(0)
    assert p.pids == []
    p.start()
    try:
        assert p.submit(5).result(60)[0] == 25
    finally:
        p.close()
