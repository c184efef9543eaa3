"""The stall rule (builder/iterate_watch.py) against none, paired on the same trials.

    python bench/stall_rule.py [--hands allegro barrett icub] [--objects 005_tomato_soup_can
                               006_mustard_bottle] [--starts 42] [--workers 2]
                               [--after 200 --violation 0.01]

Each unit (a paper start through the cell μ 0.5, weight ratio 0.22, on the object's mesh
grid, verified against the mesh and the hand's real geometry as a build does) is solved
twice in the same worker process, once without the rule and once with it, the order
alternating from unit to unit, so both see the same machine load. Printed per library and
in all: trials verified and the workers' CPU time in trials with each, and the ratio.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.nightly import hand_entries, object_entries  # noqa: E402
from graspdb.builder.iterate_watch import Stall  # noqa: E402
from graspdb.hands.real_geometry import shared_data_root  # noqa: E402


def _run(args):
    """Both variants of one unit: {name: (verified count, CPU s, stopped count)}."""
    unit, variants, flip = args
    from graspdb.builder.executor import solve_unit

    out = {}
    for name, stall in (variants[::-1] if flip else variants):
        options = dataclasses.replace(unit.task.options, stall=stall)
        task = dataclasses.replace(unit.task, options=options, ident=f"{unit.task.ident}:{name}")
        r = solve_unit(dataclasses.replace(unit, task=task))
        if r.error:
            raise RuntimeError(r.error)
        out[name] = (sum(g.verified for _, g in r.grasps), r.cpu_s,
                     sum(bool(g.solution.stopped) for _, g in r.grasps))
    return unit.task.library, out


def main() -> None:
    from graspdb.builder.jobs import (expand, input_hashes, make_task, resolve_hand,
                                      resolve_object, starts_for, work_units)
    from graspdb.builder.spec import parse_spec

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hands", nargs="+", default=["allegro", "barrett", "icub"])
    ap.add_argument("--objects", nargs="+", default=["005_tomato_soup_can", "006_mustard_bottle"])
    ap.add_argument("--starts", type=int, default=42)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--after", type=int, default=200)
    ap.add_argument("--violation", type=float, default=0.01)
    a = ap.parse_args()
    data = shared_data_root()
    doc = {"name": "stall-bench", "hands": hand_entries(data, a.hands),
           "objects": object_entries(data, a.objects), "mu": [0.5], "weight_ratios": [0.22],
           "starts": {"scheme": "paper", "count": a.starts}, "output": "unused"}
    spec = parse_spec(doc, Path.cwd(), "(bench/stall_rule.py)")
    units = []
    for job in expand(spec):
        hand, obj = resolve_hand(job.hand), resolve_object(job.obj)
        task = make_task(job, hand, obj, input_hashes(job, hand))
        units += work_units(task, starts_for(job, hand, obj.surface), set())
    variants = (("none", None), ("stall", Stall(a.after, a.violation)))
    t0 = time.perf_counter()
    totals: dict[str, dict[str, list[float]]] = {}
    with ProcessPoolExecutor(a.workers) as pool:
        jobs = [(u, variants, i % 2 == 1) for i, u in enumerate(units)]
        for library, out in pool.map(_run, jobs):
            for lib in (library, "all"):
                t = totals.setdefault(lib, {n: [0, 0.0, 0] for n, _ in variants})
                for n, (v, cpu, stopped) in out.items():
                    t[n][0] += v
                    t[n][1] += cpu
                    t[n][2] += stopped
    print(f"{len(units)} trials, each without and with Stall({a.after}, {a.violation:g}); "
          f"{a.workers} workers, wall {time.perf_counter() - t0:.0f} s")
    for lib, t in totals.items():
        (v0, c0, _), (v1, c1, s1) = t["none"], t["stall"]
        print(f"{lib}: verified {v0:.0f} → {v1:.0f}; CPU in trials {c0:.0f} → {c1:.0f} s "
              f"(× {c1 / max(c0, 1e-9):.2f}); {s1:.0f} solves stopped by the rule")


if __name__ == "__main__":
    main()
