"""Reply latency of the grasp service over zenoh with sampling on and off, at 1 and 4 clients.

One server process (GraspService on one library, 127.0.0.1), N client processes started
together; each sends ``--queries`` queries with a palm pose near a stored grasp (moved by
2 cm), alternating a stored-only query (``sample_budget_ms`` 0) and a sampling one
(``--budget-ms``; ``--spread`` m moves the palm, 2 cm by default). Prints p50 / p99 / max
of the round trip per kind and client count, the
share of sampling replies that held a sampled grasp and of those that came late (the
service's deadline, runtime/reply_deadline.py), and the server's own p50 / p99. The server
samples by default (``--budget-ms``), so its workers warm up before the clients start.

    python bench/sampler_clients.py graspdb-build/barrett_cylinder.h5 --queries 60
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import shutil
import signal
import tempfile
import time
from pathlib import Path

import numpy as np

OBJECT = ([0.4, -0.1, 0.82], [0.0, 0.0, 0.0, 1.0])


def _serve(folder: str, ep: str, budget: float, workers, ready, stop) -> None:
    from graspdb.runtime.library_index import load_folder
    from graspdb.runtime.service import GraspService

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # a sampling service: its workers build and warm the sampler at start
    svc = GraspService(load_folder(folder), listen=[ep], summary_interval_s=0,
                       sample_budget_ms=budget, sample_workers=workers).start()
    svc._pool.wait_ready(600)
    ready.set()
    stop.wait()
    print(json.dumps({"server": svc.stats.summary()}), flush=True)
    svc.stop()


def _client(ep: str, hand: str, obj: str, palms: list, budget: float, count: int,
            start_at: float, out) -> None:
    from graspdb.runtime.client import GraspClient

    with GraspClient(connect=[ep]) as c:
        for _ in range(20):  # the route, and the server's sampler built
            c.request(hand, obj, OBJECT, palm_pose=palms[0], timeout=5.0, sample_budget_ms=budget)
        while time.time() < start_at:
            time.sleep(0.001)
        times = {"stored": [], "sampled": []}
        parts = []  # (round trip, waited for the worker, sampling in it) s, sampling replies
        hits = late = 0
        for i in range(count):
            for kind, b in (("stored", 0.0), ("sampled", budget)):
                t0 = time.perf_counter()
                r = c.request(hand, obj, OBJECT, palm_pose=palms[i % len(palms)], timeout=5.0,
                              sample_budget_ms=b)
                times[kind].append(time.perf_counter() - t0)
                if kind == "sampled":
                    hits += any(g.origin == "sampled-verified" for g in r.grasps)
                    late += bool(r.sampling and r.sampling.get("late"))
                    sm = r.sampling or {}
                    if "elapsed_ms" in sm:
                        parts.append((times[kind][-1], sm.get("waited_ms", 0.0) / 1e3,
                                      sm["elapsed_ms"] / 1e3))
    out.put({"times": times, "hits": hits, "late": late, "parts": parts})


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pct(x) -> str:
    x = np.asarray(x) * 1e3
    return (f"p50 {np.percentile(x, 50):7.1f}  p99 {np.percentile(x, 99):7.1f}  "
            f"max {x.max():7.1f} ms")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("library")
    ap.add_argument("--queries", type=int, default=60, help="per kind and client")
    ap.add_argument("--budget-ms", type=float, default=50.0)
    ap.add_argument("--clients", type=int, nargs="+", default=[1, 4])
    ap.add_argument("--sample-workers", type=int, default=None,
                    help="the service's sampling workers (default: the CPUs less one)")
    ap.add_argument("--spread", type=float, default=0.02,
                    help="m (per axis) the requests' palm positions are moved off stored "
                         "grasps: at 0.02 most admit no grasp, at 0.003 most do")
    a = ap.parse_args()
    from graspdb.runtime.library_index import load_library
    from graspdb.runtime.selection import rigid_pose

    lib = load_library(a.library)
    pose = rigid_pose(*OBJECT)
    rng = np.random.default_rng(0)
    palms = []
    for k in rng.integers(lib.n_grasps, size=50):  # near stored grasps, in the world
        p = pose.R @ (lib.palm_position[k] + rng.normal(size=3) * a.spread) + pose.t
        palms.append((p.tolist(), (pose.L @ lib.palm_quaternion[k]).tolist()))
    folder = Path(tempfile.mkdtemp())
    shutil.copy(a.library, folder / Path(a.library).name)
    ctx = mp.get_context("spawn")
    print(f"{a.library}: {lib.n_grasps} grasps, budget {a.budget_ms:g} ms, {a.queries} "
          f"queries per kind and client")
    for n in a.clients:
        ep = f"tcp/127.0.0.1:{_free_port()}"
        ready, stop, out = ctx.Event(), ctx.Event(), ctx.Queue()
        server = ctx.Process(target=_serve, args=(str(folder), ep, a.budget_ms,
                                                  a.sample_workers, ready, stop))
        server.start()
        ready.wait(600)
        start_at = time.time() + 15.0  # after every client's warm-up
        clients = [ctx.Process(target=_client, args=(ep, lib.hand, lib.object, palms,
                                                     a.budget_ms, a.queries, start_at, out))
                   for _ in range(n)]
        for c in clients:
            c.start()
        got = [out.get(timeout=3600) for _ in clients]
        for c in clients:
            c.join()
        stop.set()
        server.join(30)
        stored = sum((g["times"]["stored"] for g in got), [])
        sampled = sum((g["times"]["sampled"] for g in got), [])
        hits = sum(g["hits"] for g in got)
        late = sum(g["late"] for g in got)
        print(f"  {n} client(s): stored-only (palm pose) {_pct(stored)}")
        print(f"  {n} client(s): sampling            {_pct(sampled)}; "
              f"{hits}/{len(sampled)} replies held a sampled grasp, {late} came late "
              f"(stored grasps past the budget and its grace)")
        parts = np.array(sum((g["parts"] for g in got), []))
        if len(parts):  # where a sampling reply's time went
            rest = parts[:, 0] - parts[:, 1] - parts[:, 2]
            print(f"  {n} client(s): of a sampling reply, waiting for the worker "
                  f"{_pct(parts[:, 1])}; sampling in it {_pct(parts[:, 2])}; the rest (the "
                  f"hand-overs, the reply, zenoh both ways) {_pct(rest)}")
    shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
