"""Solver options side by side, paired on the same trials: e.g. the stall rule
(builder/iterate_watch.py) against none, or a cap on the grid's first stage.

    python bench/solver_options.py [--hands allegro barrett icub]
        [--objects 005_tomato_soup_can 006_mustard_bottle] [--starts 42] [--workers 2]
        [--variant none='{"stall": null}' --variant stall='{}' ...]

``--scheme facing`` takes the starts of builder/facing_starts.py; ``--nightly-cells`` takes
each unit through the nightly's four cells as a build does (bench/nightly.py).

A variant is a name and the solver options it changes (JSON: ``stall`` as null, "auto" or
{"after": N, "violation": v}; ``presolve_max_iter``; ``max_iter``; ``ipopt_extra`` as
[[IPOPT option, value], ...]; ``retry_cold``, ``continuation`` and ``skip_dominated``, the
unit's policy, with ``--nightly-cells``); the first is the reference. Each unit (a paper start through the cell μ 0.5, weight ratio 0.22, on the
object's mesh grid, verified against the mesh and the hand's real geometry as a build
does) is solved once per variant in the same worker process, the order turning from unit
to unit, so all see the same machine load. Printed per library and in all: trials
verified and the workers' CPU time in trials with each, and the ratio to the first.
Default: the stall rule against none.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.frogger_compare import TASK_LOADS, TASKS, task_hand  # noqa: E402
from bench.nightly import hand_entries, object_entries  # noqa: E402
from graspdb.builder.iterate_watch import Stall  # noqa: E402
from graspdb.hands.real_geometry import shared_data_root  # noqa: E402


# the unit's policy, not the program's options
TASK_FIELDS = ("retry_cold", "continuation", "skip_dominated")


def _options(changes: dict) -> dict:
    out = dict(changes)
    if isinstance(out.get("stall"), dict):
        out["stall"] = Stall(**out["stall"])
    for key in ("ipopt_extra", "presolve_ipopt"):  # [[name, value], ...] → hashable pairs
        if key in out:
            out[key] = tuple((str(k), v) for k, v in out[key])
    return out


def _run(args):
    """Every variant of one unit: {name: (verified count, CPU s, stopped count)}."""
    unit, variants, turn = args
    from graspdb.builder.executor import solve_unit

    out = {}
    order = variants[turn % len(variants):] + variants[:turn % len(variants)]
    for name, changes in order:
        per_task = {k: changes[k] for k in TASK_FIELDS if k in changes}
        options = dataclasses.replace(unit.task.options, **_options(
            {k: v for k, v in changes.items() if k not in TASK_FIELDS}))
        task = dataclasses.replace(unit.task, options=options, **per_task,
                                   ident=f"{unit.task.ident}:{name}")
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
    ap.add_argument("--scheme", default="paper", help="the start scheme (paper or facing)")
    ap.add_argument("--nightly-cells", action="store_true",
                    help="each unit through the nightly's 4 cells (μ 0.5, 0.9 × ratio 0.22, "
                         "0.44, continuation and cold retries) instead of μ 0.5, ratio 0.22")
    ap.add_argument("--task", choices=TASKS, default="payload",
                    help="payload (weight ratio 0.22, the hands' own all-loads setting) or "
                         "closure (FRoGGeR's task: no payload, no all-loads margin)")
    ap.add_argument("--mu", type=float, nargs="+", default=[0.5],
                    help="the cells' friction coefficients (without --nightly-cells)")
    ap.add_argument("--variant", action="append", default=[],
                    help='NAME=JSON, e.g. cap=\'{"presolve_max_iter": 300}\'')
    a = ap.parse_args()
    variants = [(v.split("=", 1)[0], json.loads(v.split("=", 1)[1])) for v in a.variant] or \
        [("none", {"stall": None}), ("stall", {})]
    if a.nightly_cells and a.task == "closure":
        ap.error("--nightly-cells are payload cells; --task closure has one weight (0)")
    data = shared_data_root()
    doc = {"name": "solver-options-bench",
           "hands": [task_hand(h, a.task) for h in hand_entries(data, a.hands)],
           "objects": object_entries(data, a.objects), "mu": a.mu, **TASK_LOADS[a.task],
           "starts": {"scheme": a.scheme, "count": a.starts}, "output": "unused"}
    if a.nightly_cells:
        doc.update({"mu": [0.5, 0.9], "weight_ratios": [0.22, 0.44],
                    "solver": {"continuation": True, "retry_cold": True}})
    spec = parse_spec(doc, Path.cwd(), "(bench/solver_options.py)")
    units = []
    for job in expand(spec):
        hand, obj = resolve_hand(job.hand), resolve_object(job.obj)
        task = make_task(job, hand, obj, input_hashes(job, hand))
        units += work_units(task, starts_for(job, hand, obj.surface), set())
    t0 = time.perf_counter()
    totals: dict[str, dict[str, list[float]]] = {}
    with ProcessPoolExecutor(a.workers) as pool:
        jobs = [(u, variants, i) for i, u in enumerate(units)]
        for library, out in pool.map(_run, jobs):
            for lib in (library, "all"):
                t = totals.setdefault(lib, {n: [0, 0.0, 0] for n, _ in variants})
                for n, (v, cpu, stopped) in out.items():
                    t[n][0] += v
                    t[n][1] += cpu
                    t[n][2] += stopped
    print(f"{len(units)} units (a start through its cells), each with "
          + ", ".join(f"{n} {json.dumps(c)}" for n, c in variants)
          + f"; {a.workers} workers, wall {time.perf_counter() - t0:.0f} s")
    ref = variants[0][0]
    for lib, t in totals.items():
        c0 = t[ref][1]
        print(f"{lib}: " + "; ".join(
            f"{n}: verified {v:.0f}, CPU in trials {c:.0f} s (× {c / max(c0, 1e-9):.2f}), "
            f"{s:.0f} stopped by the watch" for n, (v, c, s) in t.items()))


if __name__ == "__main__":
    main()
