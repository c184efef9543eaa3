"""The hand-over of a sampling query to a worker process and back, without the sampling.

    python bench/sampling_handover.py [--jobs 300] [--job-ms 5] [--rounds 3]

A job that spins for ``--job-ms`` and answers with what a sampling worker returns (one
grasp's JSON, about 3 kB, and its statistics) is submitted from a thread other than the
main one, as zenoh's callback threads submit, with the payload the service sends (the
library's path, the object pose, the parsed query). Timed from the submit to the Future's
done callback, minus the job's own spin: the overhead of the transport. Side by side in one
run, alternated per round: the service's pool (runtime/pipe_workers.py, one pipe per
worker) and concurrent.futures.ProcessPoolExecutor (the pool before 2026-12-24), one
spawned worker each. Prints p50 / p90 / p99 of the overhead per round and transport.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from graspdb.runtime.pipe_workers import PipeWorkers
from graspdb.runtime.query import parse_query
from graspdb.runtime.selection import rigid_pose

ANSWER = json.dumps({"joint_positions_rad": {f"j{i}": 0.1 * i for i in range(16)},
                     "contacts": [{"point_m": [0.01, 0.02, 0.03], "normal": [0, 0, 1],
                                   "force_N": [0.5, 0.1, 2.0]}] * 4, "pad": "x" * 2000})


def job(path, pose, query, budget_ms, arrived, spin_s):
    """What a sampling worker answers, after ``spin_s`` s of CPU."""
    t = time.perf_counter()
    while time.perf_counter() - t < spin_s:
        pass
    return [(0.012, ANSWER)], {"budget_ms": budget_ms, "drawn": 3, "accepted": 1}


def _payload():
    query = parse_query(json.dumps({
        "schema": "graspdb.query/1", "n": 4, "sample_budget_ms": 10,
        "object_pose": {"position_m": [0.4, -0.1, 0.8], "quaternion_xyzw": [0, 0, 0, 1]},
        "palm_pose": {"position_m": [0.45, -0.1, 0.9], "quaternion_xyzw": [0, 0, 0, 1]}}))
    pose = rigid_pose([0.4, -0.1, 0.8], [0.0, 0.0, 0.0, 1.0])
    return "graspdb-build/barrett_cylinder.h5", pose, query, 10.0


def overheads(submit, n: int, spin_s: float) -> np.ndarray:
    """ms from submit (on a fresh thread) to the done callback, minus the spin, n jobs."""
    path, pose, query, budget = _payload()
    out = []
    for _ in range(n):
        done, stamps = threading.Event(), {}

        def finished(_f):
            stamps["done"] = time.perf_counter()
            done.set()

        def go():
            stamps["t0"] = time.perf_counter()
            submit(path, pose, query, budget, time.monotonic(), spin_s).add_done_callback(
                finished)

        t = threading.Thread(target=go)
        t.start()
        t.join()
        done.wait(10)
        out.append((stamps["done"] - stamps["t0"] - spin_s) * 1e3)
        time.sleep(0.003)  # the worker idle again, as between a client's queries
    return np.array(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=300)
    ap.add_argument("--job-ms", type=float, default=5.0)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    pipes = PipeWorkers(job, 1, name="bench-worker")
    pipes.start()
    pipes.wait_ready(60)
    executor = ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"))
    executor.submit(os.getpid).result()
    transports = {"pipe (runtime/pipe_workers.py)": pipes.submit,
                  "ProcessPoolExecutor": lambda *args: executor.submit(job, *args)}
    for submit in transports.values():  # both warm before the timings
        overheads(submit, 20, a.job_ms / 1e3)
    print(f"{a.jobs} jobs of {a.job_ms:g} ms per round, one worker each; overhead = submit "
          "to done callback minus the job's spin, ms")
    try:
        for r in range(a.rounds):
            for name, submit in transports.items():
                ms = overheads(submit, a.jobs, a.job_ms / 1e3)
                p50, p90, p99 = np.percentile(ms, [50, 90, 99])
                print(f"round {r + 1}  {name:32s} p50 {p50:.3f}  p90 {p90:.3f}  "
                      f"p99 {p99:.3f}", flush=True)
    finally:
        pipes.close()
        executor.shutdown()


if __name__ == "__main__":
    main()
