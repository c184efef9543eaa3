"""Independent solves vs a continuation across (μ, weight) cells, side by side.

    python bench/warm_start.py [--hand barrett] [--starts 42]

For each start the cold scheme solves every cell from the start pose (the paper's trials).
The continuation visits the cells from easy to hard (μ descending, weight ascending) and
initialises each solve with the last verified solution of the same start, falling back to
the start pose. Same program, same verifier; prints yield, iterations and solve times.
"""

from __future__ import annotations

import argparse

import numpy as np

from graspdb.builder.program import ProgramOptions, TrialParams
from graspdb.builder.starts import paper_starts
from graspdb.builder.synth import program_for
from graspdb.builder.verify import verify_grasp
from graspdb.hands import load_hand
from graspdb.objects.registry import load_object

MUS = (0.9, 0.7, 0.5, 0.3, 0.1)
RATIOS = (0.22, 0.44, 0.66)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hand", default="barrett")
    ap.add_argument("--starts", type=int, default=42)
    args = ap.parse_args()
    hand, obj = load_hand(args.hand), load_object("cylinder")
    prog = program_for(hand, type(obj), len(obj.params), ProgramOptions())
    starts = paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal, n=args.starts)
    stats = {"cold": [], "continuation": []}
    for start in starts:
        x_cold = prog.initial_guess(start.position, start.quaternion)
        x_warm = x_cold
        for ratio in RATIOS:
            for mu in MUS:
                trial = TrialParams(mu, hand.weight_for_ratio(ratio))
                for scheme, x0 in (("cold", x_cold), ("continuation", x_warm)):
                    sol = prog.solve(x0, trial, obj)
                    ok = verify_grasp(hand, obj, sol.position, sol.quaternion, sol.q,
                                      sol.forces, mu, trial.weight).ok
                    stats[scheme].append((ok, sol.iterations, sol.solve_time))
                    if scheme == "continuation" and ok:
                        x_warm = sol.x
    for scheme, rows in stats.items():
        a = np.array(rows, dtype=float)
        print(f"{scheme:13s} verified {int(a[:, 0].sum())} of {len(a)} "
              f"({100 * a[:, 0].mean():.1f}%), iterations median {np.median(a[:, 1]):.0f}, "
              f"solve ms median {1e3 * np.median(a[:, 2]):.1f} p90 "
              f"{1e3 * np.percentile(a[:, 2], 90):.1f}")


if __name__ == "__main__":
    main()
