"""Latency of the grasp service end to end, next to a bare zenoh round trip; memory use.

    python bench/service_latency.py [--library FILE] [--queries 10000] [--copies 50]

Without --library it first builds one (real solves: Barrett on the cylinder, μ 0.5, weight
ratios 0.22 and 0.44, 42 starts each). The library is copied under 50 object names into a
temporary folder; a server process loads all of them into a GraspService and, on the same
zenoh session, an empty queryable ``bench/empty`` that replies "{}". Client processes (1,
then 4 at once) each run their share of --queries per mode, interleaved in blocks of 100 so
that every mode sees the same machine load:

  empty        session.get on bench/empty (the zenoh round trip itself)
  raw          GraspClient.request_text: an object pose, n = 1, no reply parsing
  plain        GraspClient.request: the same, reply parsed into dataclasses
  constrained  request with a support plane, an approach cone and a palm pose

Queries rotate over the 50 libraries. The service's overhead is a mode's latency minus the
empty queryable's. Resident memory (VmRSS) of the server is read from /proc before loading,
after loading and at the end.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
MODES = ("empty", "raw", "plain", "constrained")
POSE = ([0.4, -0.1, 0.81], [0.0, 0.0, 0.3826834324, 0.9238795325])
# a table under the cylinder, a generous cone around "from above", the palm above it
CONSTRAINTS = {"support_plane": ([0, 0, 0.70], [0, 0, 1]), "approach_cone": ([0, 0, -1], 2.0),
               "palm_pose": ([0.4, -0.1, 1.0], [1.0, 0.0, 0.0, 0.0])}


def rss_mib() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def build_library(path: Path, starts: int) -> None:
    from graspdb.builder.density_fit import fit_grasp_density
    from graspdb.builder.program import TrialParams
    from graspdb.builder.starts import paper_starts
    from graspdb.builder.synth import run_trial
    from graspdb.databases import GraspLibrary
    from graspdb.hands import load_hand
    from graspdb.objects.registry import load_object
    from graspdb.runtime.density import JSON_KEY
    from graspdb.runtime.features import encode
    from graspdb.runtime.library_index import DENSITY_SCHEMA

    hand, obj = load_hand("barrett"), load_object("cylinder")
    lib = GraspLibrary.create(path, hand, obj, {"bench": "service_latency"}, {}, fsync=False)
    for ratio in (0.22, 0.44):
        trial = TrialParams(0.5, hand.weight_for_ratio(ratio))
        for s in paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal, n=starts):
            lib.append_trial(run_trial(hand, obj, trial, s).to_record(), f"r={ratio}|start={s.index}")
    G = lib.grasps()
    labels = np.arange(len(G)) % 4  # stand-in clusters: the bench needs labels, not meaning
    lib.write_clusters(labels, np.arange(4), {"size": np.bincount(labels)})
    d = fit_grasp_density(encode(G.palm_position, G.palm_quaternion_xyzw, G.joint_positions),
                          joint_names=G.joint_names)
    arrays = d.to_arrays()
    text = arrays.pop(JSON_KEY).item().decode()
    lib.write_group("density", arrays, {"schema": DENSITY_SCHEMA, JSON_KEY: text})
    lib.finalise()


def make_copies(src: Path, folder: Path, n: int) -> list[str]:
    import h5py

    names = []
    for i in range(n):
        name = f"cylinder_{i:02d}"
        shutil.copyfile(src, folder / f"barrett_{name}.h5")
        with h5py.File(folder / f"barrett_{name}.h5", "r+") as f:
            f.attrs["object"] = name
        names.append(name)
    return names


def serve(folder: str, ep: str) -> None:
    """Server process: GraspService + an empty queryable on one session, until SIGTERM."""
    before = rss_mib()
    import graspdb.databases  # noqa: F401 (imported by load_folder; counted apart from the data)
    import graspdb.hands.kinematics  # noqa: F401
    from graspdb.runtime.library_index import load_folder
    from graspdb.runtime.service import GraspService
    from graspdb.runtime.session import open_session

    imported = rss_mib()
    index = load_folder(folder)
    loaded = rss_mib()
    session = open_session(listen=[ep])

    def empty(query):
        query.reply(query.key_expr, "{}")
        query.drop()

    q = session.declare_queryable("bench/empty", empty)
    service = GraspService(index, session=session, summary_interval_s=0).start()
    done = []
    signal.signal(signal.SIGTERM, lambda *_: done.append(1))
    print(json.dumps({"ready": True, "rss_start_mib": before, "rss_imported_mib": imported,
                      "rss_loaded_mib": loaded, "libraries": len(index),
                      "grasps": sum(lib.n_grasps for lib in index.libraries.values())}),
          flush=True)
    while not done:
        time.sleep(0.1)
    stats = service.stats.summary()
    service.stop()
    q.undeclare()
    session.close()
    print(json.dumps({"rss_end_mib": rss_mib(), "server_p50_us": stats["p50_us"],
                      "server_p99_us": stats["p99_us"], "queries": stats["total_queries"],
                      "errors": stats["total_errors"]}), flush=True)


def client(ep: str, count: int, names: list[str], start_at: float, out: str) -> None:
    """Client process: `count` queries per mode, interleaved in blocks of 100."""
    from graspdb.runtime.client import GraspClient

    c = GraspClient(connect=[ep])
    raw = json.dumps({"schema": "graspdb.query/1", "object_pose": {
        "position_m": POSE[0], "quaternion_xyzw": POSE[1]}})
    calls = {
        "empty": lambda i: next(iter(c.session.get("bench/empty", payload=raw, timeout=2.0))),
        "raw": lambda i: c.request_text("barrett", names[i % len(names)], raw, timeout=2.0),
        "plain": lambda i: c.request("barrett", names[i % len(names)], POSE, timeout=2.0),
        "constrained": lambda i: c.request("barrett", names[i % len(names)], POSE,
                                           timeout=2.0, **CONSTRAINTS),
    }
    for mode in MODES:  # warm-up, and the route to the service
        for i in range(200):
            calls[mode](i)
    while time.time() < start_at:
        time.sleep(0.001)
    times = {m: [] for m in MODES}
    for block in range(0, count, 100):
        for mode in MODES:
            call, t = calls[mode], times[mode]
            for i in range(block, min(block + 100, count)):
                t0 = time.perf_counter()
                call(i)
                t.append(time.perf_counter() - t0)
    c.close()
    Path(out).write_text(json.dumps(times))


def in_process(folder: Path, names: list[str], count: int) -> dict:
    """GraspService.handle called directly (no zenoh): wall and thread-CPU time per query.

    On a loaded machine the CPU time is the service's own cost; wall minus CPU is time the
    process was not running."""
    from graspdb.runtime.client import query_document
    from graspdb.runtime.service import GraspService

    service = GraspService(folder, summary_interval_s=0)
    payloads = {"plain": json.dumps(query_document(POSE)),
                "constrained": json.dumps(query_document(POSE, **CONSTRAINTS))}
    out = {}
    for mode, payload in payloads.items():
        keys = [f"graspdb/grasp/barrett/{names[i % len(names)]}" for i in range(count)]
        wall, cpu = np.empty(count), np.empty(count)
        for i, key in enumerate(keys):
            c0, t0 = time.thread_time(), time.perf_counter()
            ok, _ = service.handle(key, payload)
            wall[i], cpu[i] = time.perf_counter() - t0, time.thread_time() - c0
            assert ok
        out[mode] = {"wall_p50_us": float(np.percentile(wall, 50) * 1e6),
                     "wall_p99_us": float(np.percentile(wall, 99) * 1e6),
                     "cpu_mean_us": float(cpu.mean() * 1e6)}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--library", help="a final library file (else one is built)")
    ap.add_argument("--starts", type=int, default=42, help="starts per ratio when building")
    ap.add_argument("--queries", type=int, default=10000, help="queries per mode and run")
    ap.add_argument("--copies", type=int, default=50, help="libraries the server loads")
    ap.add_argument("--clients", type=int, nargs="+", default=[1, 4])
    ap.add_argument("--out", help="write the figures as JSON here too")
    ap.add_argument("--serve", nargs=2, metavar=("FOLDER", "ENDPOINT"), help=argparse.SUPPRESS)
    ap.add_argument("--client", nargs=5, metavar=("EP", "COUNT", "NAMES", "START", "OUT"),
                    help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.serve:
        serve(*args.serve)
        return 0
    if args.client:
        ep, count, names, start, out = args.client
        client(ep, int(count), names.split(","), float(start), out)
        return 0
    import socket

    tmp = Path(tempfile.mkdtemp(prefix="graspdb-bench-"))
    try:
        src = Path(args.library) if args.library else tmp / "barrett_cylinder.h5"
        if not args.library:
            t = time.time()
            build_library(src, args.starts)
            print(f"built {src} in {time.time() - t:.0f} s")
        folder = tmp / "libraries"
        folder.mkdir()
        names = make_copies(src, folder, args.copies)
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            ep = f"tcp/127.0.0.1:{s.getsockname()[1]}"
        me = [sys.executable, str(Path(__file__).resolve())]
        server = subprocess.Popen(me + ["--serve", str(folder), ep], stdout=subprocess.PIPE,
                                  text=True, cwd=REPO)
        info = json.loads(server.stdout.readline())
        report = {"machine": {"cpus": os.cpu_count(), "loadavg_start": os.getloadavg()},
                  "server": info, "runs": {}}
        for k in args.clients:
            share = args.queries // k
            start_at = time.time() + 8.0  # after every client's imports and warm-up
            outs = [tmp / f"c{k}_{j}.json" for j in range(k)]
            procs = [subprocess.Popen(me + ["--client", ep, str(share), ",".join(names),
                                            str(start_at), str(o)], cwd=REPO) for o in outs]
            for p in procs:
                if p.wait() != 0:
                    raise SystemExit(f"a client failed (exit {p.returncode})")
            merged = {m: np.concatenate([json.loads(o.read_text())[m] for o in outs]) * 1e6
                      for m in MODES}
            report["runs"][k] = {m: {"n": int(v.size), "p50_us": float(np.percentile(v, 50)),
                                     "p99_us": float(np.percentile(v, 99)),
                                     "max_us": float(v.max())} for m, v in merged.items()}
        server.send_signal(signal.SIGTERM)
        report["server"].update(json.loads(server.stdout.readline()))
        server.wait(timeout=30)
        report["in_process"] = in_process(folder, names, min(args.queries, 5000))
        report["machine"]["loadavg_end"] = os.getloadavg()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    show(report)
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=1))
    return 0


def show(r: dict) -> None:
    m, s = r["machine"], r["server"]
    print(f"\n{m['cpus']} CPUs, load average at start {m['loadavg_start'][0]:.2f} "
          f"(1 min) / {m['loadavg_start'][1]:.2f} (5 min), at end {m['loadavg_end'][0]:.2f}")
    print(f"server: {s['libraries']} libraries, {s['grasps']} grasps; RSS {s['rss_start_mib']:.0f}"
          f" MiB bare, {s['rss_imported_mib']:.0f} MiB after imports, {s['rss_loaded_mib']:.0f} "
          f"MiB loaded, {s['rss_end_mib']:.0f} MiB at the end; server time p50 "
          f"{s['server_p50_us']:.0f} µs, p99 {s['server_p99_us']:.0f} µs over {s['queries']} "
          f"queries ({s['errors']} errors)")
    for mode, v in r.get("in_process", {}).items():
        print(f"in-process handle(), {mode}: wall p50 {v['wall_p50_us']:.0f} µs, p99 "
              f"{v['wall_p99_us']:.0f} µs; CPU {v['cpu_mean_us']:.0f} µs per query")
    print(f"\n{'clients':>7} {'mode':>12} {'n':>6} {'p50 µs':>8} {'p99 µs':>8} {'max µs':>8} "
          f"{'p50 − empty':>12} {'p99 − empty':>12}")
    for k, run_ in r["runs"].items():
        e = run_["empty"]
        for mode, v in run_.items():
            print(f"{k:>7} {mode:>12} {v['n']:>6} {v['p50_us']:>8.0f} {v['p99_us']:>8.0f} "
                  f"{v['max_us']:>8.0f} {v['p50_us'] - e['p50_us']:>12.0f} "
                  f"{v['p99_us'] - e['p99_us']:>12.0f}")


if __name__ == "__main__":
    sys.exit(main())
