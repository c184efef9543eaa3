"""Where an IPOPT solve spends its time, and what compiling the program buys.

    python bench/solver_speed.py [--hand barrett] [--starts 30]

Solves the same starts with the program in CasADi's SX virtual machine and as generated,
compiled C (builder/compiled.py), interleaved so machine noise hits both alike, and prints
per-iteration times, their ratio, and the split between IPOPT's own work and function
evaluations (objective, constraints, Jacobian, Lagrangian Hessian).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from graspdb.builder.program import GraspProgram, ProgramOptions, TrialParams
from graspdb.builder.starts import paper_starts
from graspdb.hands import load_hand
from graspdb.objects.registry import load_object

PARTS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hand", default="barrett")
    ap.add_argument("--starts", type=int, default=30)
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--ratio", type=float, default=0.44)
    args = ap.parse_args()
    hand, obj = load_hand(args.hand), load_object("cylinder")
    trial = TrialParams(args.mu, hand.weight_for_ratio(args.ratio))
    programs = {}
    for name, compile_ in (("sx", False), ("compiled", True)):
        t0 = time.perf_counter()
        programs[name] = GraspProgram(hand, type(obj), len(obj.params),
                                      ProgramOptions(compile=compile_))
        print(f"{name:9s} build {time.perf_counter() - t0:.2f} s "
              f"(compiled library cached on disk: {programs[name].library})")
    acc = {n: {"wall": 0.0, "iters": 0, **{p: 0.0 for p in PARTS}} for n in programs}
    objectives = {n: [] for n in programs}
    for start in paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal,
                              n=args.starts):
        for name, prog in programs.items():
            sol = prog.solve(prog.initial_guess(start.position, start.quaternion), trial, obj)
            stats = prog._solver.stats()
            a = acc[name]
            a["wall"] += sol.solve_time
            a["iters"] += sol.iterations
            for p in PARTS:
                a[p] += stats.get(f"t_wall_{p}", 0.0)
            objectives[name].append(sol.objective)
    same = np.allclose(objectives["sx"], objectives["compiled"], rtol=1e-6, atol=1e-9)
    print(f"\n{args.hand}, {args.starts} starts, mu {args.mu}, ratio {args.ratio}; "
          f"identical optima in both: {same}")
    for name, a in acc.items():
        evals = sum(a[p] for p in PARTS)
        split = ", ".join(f"{p[4:]} {1e3 * a[p] / a['iters']:.3f}" for p in PARTS)
        print(f"{name:9s} {1e3 * a['wall'] / a['iters']:.3f} ms/iteration over {a['iters']} "
              f"iterations; functions {1e3 * evals / a['iters']:.3f} ({split}); IPOPT + "
              f"linear algebra {1e3 * (a['wall'] - evals) / a['iters']:.3f}")
    ratio = (acc["sx"]["wall"] / acc["sx"]["iters"]) / (
        acc["compiled"]["wall"] / acc["compiled"]["iters"])
    print(f"speed-up per iteration, compiled vs SX: {ratio:.2f}x")


if __name__ == "__main__":
    main()
