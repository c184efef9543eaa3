"""Start schemes side by side on the nightly's cells: the paper's starts against starts
that face the object (builder/facing_starts.py), or two standoffs.

    python bench/start_schemes.py [--hands barrett icub allegro]
        [--objects 005_tomato_soup_can 011_banana] [--starts 12] [--workers 2]
        [--scheme paper:0.06 --scheme facing:0.06 ...]

Each library is a hand × one of the shared meshes (its grid in the program, every trial
verified against the mesh and the hand's real geometry), through the nightly's cells (μ
{0.5, 0.9} × weight ratio {0.22, 0.44}, continuation and cold retries: bench/nightly.py's
spec). Start i of every scheme is solved in the same worker process, one after the other,
the order turning from start to start, so all see the same machine load. Printed per
library, per hand and in all: trials verified and the workers' CPU time in trials with each
scheme, the ratio to the first, and the median solve.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.nightly import hand_entries, object_entries  # noqa: E402
from graspdb.hands.real_geometry import shared_data_root  # noqa: E402


def _run(args):
    """Every scheme's unit of one start index: {scheme: (verified, CPU s, solve times)}."""
    units, turn = args
    from graspdb.builder.executor import solve_unit

    out = {}
    names = list(units)
    for name in names[turn % len(names):] + names[:turn % len(names)]:
        r = solve_unit(units[name])
        if r.error:
            raise RuntimeError(r.error)
        out[name] = (sum(g.verified for _, g in r.grasps), r.cpu_s,
                     [g.solution.solve_time + g.attempts_time for _, g in r.grasps])
    return units[names[0]].task.library, out


def main() -> None:
    from graspdb.builder.jobs import (expand, input_hashes, make_task, resolve_hand,
                                      resolve_object, starts_for, work_units)
    from graspdb.builder.spec import parse_spec

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hands", nargs="+", default=["barrett", "icub", "allegro"])
    ap.add_argument("--objects", nargs="+", default=["005_tomato_soup_can", "011_banana"])
    ap.add_argument("--starts", type=int, default=12)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheme", action="append", default=[],
                    help="SCHEME:STANDOFF, e.g. facing:0.04 (default paper:0.06 facing:0.06)")
    a = ap.parse_args()
    schemes = [(s, s.split(":")[0], float(s.split(":")[1])) for s in
               (a.scheme or ["paper:0.06", "facing:0.06"])]
    data = shared_data_root()
    pairs: dict[tuple[str, int], dict] = {}
    for label, scheme, standoff in schemes:
        doc = {"name": "start-schemes-bench", "hands": hand_entries(data, a.hands),
               "objects": object_entries(data, a.objects), "mu": [0.5, 0.9],
               "weight_ratios": [0.22, 0.44],
               "starts": {"scheme": scheme, "count": a.starts, "standoff": standoff},
               "solver": {"continuation": True, "retry_cold": True, "compile": "auto"},
               "output": "unused"}
        spec = parse_spec(doc, Path.cwd(), "(bench/start_schemes.py)")
        for job in expand(spec):
            hand, obj = resolve_hand(job.hand), resolve_object(job.obj)
            task = make_task(job, hand, obj, input_hashes(job, hand))
            for i, u in enumerate(work_units(task, starts_for(job, hand, obj.surface), set())):
                pairs.setdefault((task.library, i), {})[label] = u
    t0 = time.perf_counter()
    totals: dict[str, dict[str, list]] = {}
    with ProcessPoolExecutor(a.workers) as pool:
        jobs = [(units, i) for i, units in enumerate(pairs.values())]
        for library, out in pool.map(_run, jobs):
            hand = library.split("_", 1)[0]
            for key in (library, f"{hand} (all objects)", "all"):
                t = totals.setdefault(key, {n: [0, 0.0, [], 0] for n, _, _ in schemes})
                for n, (v, cpu, times) in out.items():
                    t[n][0] += v
                    t[n][1] += cpu
                    t[n][2] += times
                    t[n][3] += len(times)
    print(f"{len(pairs)} starts × {len(schemes)} schemes ({', '.join(n for n, _, _ in schemes)})"
          f", the nightly's 4 cells each; {a.workers} workers, wall "
          f"{time.perf_counter() - t0:.0f} s")
    ref = schemes[0][0]
    for key, t in totals.items():
        c0 = t[ref][1]
        print(f"{key}: " + "; ".join(
            f"{n}: verified {v}/{k}, CPU in trials {c:.0f} s (× {c / max(c0, 1e-9):.2f}), "
            f"median trial {np.median(ts):.2f} s" for n, (v, c, ts, k) in t.items()))


if __name__ == "__main__":
    main()
