"""The paper's cylinder experiment (§8.1): 126 starts × 5 μ × 3 weight ratios per hand.

    python bench/cylinder_experiment.py [--hands icub barrett] [--starts 126] [--processes 2]
                                        [--friction-margin 0.1]

Prints verified grasps per (μ, ratio), solve-time median / p90, iterations, IPOPT statuses
and why rejected trials were rejected; writes every trial to --out as JSON lines. The weight
is ratio × (number of fingers × max fingertip force), the paper's definition.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import time
from collections import Counter
from pathlib import Path

import numpy as np

MUS = (0.1, 0.3, 0.5, 0.7, 0.9)
RATIOS = (0.22, 0.44, 0.66)


def _start_job(job):
    """All 15 cells of one start (one worker keeps its compiled program across jobs)."""
    from graspdb.builder.program import ProgramOptions, TrialParams
    from graspdb.builder.synth import sweep_cells
    from graspdb.hands import load_hand
    from graspdb.objects.registry import load_object

    from graspdb.builder.margins import Margins
    from graspdb.hands.real_geometry import hand_geometry

    hand_name, start, max_iter, continuation, retry, all_loads, friction = job
    hand, obj = load_hand(hand_name), load_object("cylinder")
    cells = [(mu, r) for mu in MUS for r in RATIOS]
    trials = [TrialParams(mu=mu, weight=hand.weight_for_ratio(r))
              for mu, r in cells]
    # "default" as the default build spec: every axis load for the Barrett, not for the
    # iCub (whose 0.3 N fingertips rarely hold them); the Barrett's real geometry checked
    # (the iCub has no description file that matches its iKin model)
    margins = Margins(friction=friction,
                      all_loads=hand_name != "icub" if all_loads == "default"
                      else all_loads == "on")
    grasps = sweep_cells(hand, obj, trials, start, continuation, retry,
                         ProgramOptions(max_iter=max_iter, margins=margins),
                         geometry=hand_geometry(hand))
    return [{"hand": hand_name, "mu": mu, "ratio": r, "start": start.index,
             "verified": g.verified, "failed": list(g.verdict.failed),
             "status": g.solution.status,
             "iterations": g.solution.iterations + g.attempts_iterations,
             "solve_time": g.solution.solve_time + g.attempts_time,
             "epsilon": g.verdict.epsilon,
             "torque_objective": g.torque_objective} for (mu, r), g in zip(cells, grasps)]


def main() -> None:
    from graspdb.builder.margins import Margins

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hands", nargs="+", default=["icub", "barrett"])
    ap.add_argument("--starts", type=int, default=126)
    ap.add_argument("--processes", type=int, default=os.cpu_count())
    ap.add_argument("--max-iter", type=int, default=600)
    ap.add_argument("--continuation", action="store_true",
                    help="warm-start each cell from the start's last verified grasp "
                         "(default: independent trials, as in the paper)")
    ap.add_argument("--retry-cold", action="store_true",
                    help="with --continuation: repeat a failed warm solve from the start pose")
    ap.add_argument("--all-loads", choices=("default", "on", "off"), default="default",
                    help="margins.all_loads: default = as the default build spec (Barrett "
                         "on, iCub off)")
    ap.add_argument("--friction-margin", type=float, default=Margins().friction,
                    help="margins.friction m_mu: forces within cones of mu (1 - m_mu) "
                         "(default: the build spec's default)")
    ap.add_argument("--out", type=Path, default=Path("out/bench/cylinder_trials.jsonl"))
    args = ap.parse_args()

    from graspdb.builder.starts import paper_starts
    from graspdb.hands import load_hand
    from graspdb.objects.registry import load_object

    obj = load_object("cylinder")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    scheme = "continuation across cells" if args.continuation else "independent trials"
    print(f"cylinder {obj.to_dict()}, {args.processes} processes, {scheme}, "
          f"all_loads {args.all_loads}, friction margin {args.friction_margin}")
    with mp.get_context("spawn").Pool(args.processes) as pool, open(args.out, "w") as fh:
        for hand_name in args.hands:
            hand = load_hand(hand_name)
            starts = paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal,
                                  n=args.starts)
            jobs = [(hand_name, s, args.max_iter, args.continuation, args.retry_cold,
                     args.all_loads, args.friction_margin) for s in starts]
            t0 = time.perf_counter()
            rows = [row for rows in pool.map(_start_job, jobs, chunksize=2) for row in rows]
            wall = time.perf_counter() - t0
            for r in rows:
                fh.write(json.dumps(r) + "\n")
            report(hand_name, rows, wall, len(starts))


def report(hand: str, rows: list[dict], wall: float, n_starts: int) -> None:
    n = len(rows)
    ok = sum(r["verified"] for r in rows)
    print(f"\n== {hand}: {ok} of {n} trials verified ({100 * ok / n:.1f}%), "
          f"wall {wall:.0f} s")
    print("verified per cell (of %d starts):" % n_starts)
    print("  mu \\ ratio " + "".join(f"{r:>8}" for r in RATIOS))
    for mu in MUS:
        cells = [sum(x["verified"] for x in rows if x["mu"] == mu and x["ratio"] == r)
                 for r in RATIOS]
        print(f"  {mu:10.1f} " + "".join(f"{c:8d}" for c in cells))
    t = np.array([r["solve_time"] for r in rows]) * 1e3
    it = np.array([r["iterations"] for r in rows])
    tv = np.array([r["solve_time"] for r in rows if r["verified"]]) * 1e3
    print(f"solve time ms: median {np.median(t):.1f}, p90 {np.percentile(t, 90):.1f}, "
          f"mean {t.mean():.1f}; verified only: median {np.median(tv) if len(tv) else 0:.1f}")
    print(f"iterations: median {np.median(it):.0f}, p90 {np.percentile(it, 90):.0f}; "
          f"ms per iteration {np.sum(t) / np.sum(it):.2f}")
    print("IPOPT status: " + ", ".join(f"{k} {v}" for k, v in
                                       Counter(r["status"] for r in rows).most_common()))
    why = Counter(code for r in rows if not r["verified"] for code in r["failed"])
    print("rejections (a trial may have several): "
          + ", ".join(f"{k}: {v}" for k, v in why.most_common()))
    conv = [r for r in rows if r["status"] == "Solve_Succeeded"]
    print(f"IPOPT converged on {len(conv)}; of those {sum(r['verified'] for r in conv)} "
          f"verified; verified without convergence: "
          f"{sum(r['verified'] for r in rows if r['status'] != 'Solve_Succeeded')}")



if __name__ == "__main__":
    main()
