"""Exact vs limited-memory Hessian for grasp programs on GP surfaces, side by side.

    python bench/gp_solver.py [--objects soup cracker] [--hands barrett icub] [--starts 24]

A GP's g is an m-term kernel sum (m ≈ 300–400); the exact Lagrangian Hessian needs its
third derivatives at every contact and collision sphere. Each job fits the object's GP once
and solves every start with both programs, interleaved so machine noise hits both alike,
then prints verified grasps (against the mesh), the median solve time and iterations, the
time per iteration, and where an iteration goes (Jacobian, Hessian, the rest).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time
from pathlib import Path

import numpy as np

OBJECTS = {"cracker": "ycb/003_cracker_box/decimated_3k.ply",
           "soup": "ycb/005_tomato_soup_can/decimated_3k.ply",
           "mustard": "ycb/006_mustard_bottle/decimated_3k.ply",
           "banana": "ycb/011_banana/decimated_3k.ply",
           "windex": "ycb/022_windex_bottle/decimated_3k.ply",
           "mug": "ycb/025_mug/decimated_3k.ply",
           "drill": "ycb/035_power_drill/decimated_3k.ply",
           "duck": "misc/duck/duck.obj"}
SCALES = {"duck": 0.05}  # the duck's URDF scales its mesh by 0.05
MODES = ("exact", "limited-memory")


def _job(job):
    import torch

    torch.set_num_threads(1)  # one process per core
    from graspdb.builder.program import ProgramOptions, TrialParams
    from graspdb.builder.starts import paper_starts
    from graspdb.builder.synth import program_for, run_trial
    from graspdb.hands import load_hand
    from graspdb.objects.mesh_truth import MeshTruth
    from graspdb.objects.models import gp_from_file

    name, path, hand_name, n_starts = job
    gp, loaded = gp_from_file(path, scale=SCALES.get(name, 1.0))
    truth = MeshTruth(loaded.mesh)
    hand = load_hand(hand_name)
    trial = TrialParams(0.5, hand.weight_for_ratio(0.22))
    options = {m: ProgramOptions(compile=False, hessian=m) for m in MODES}
    rows = {m: {"verified": 0, "times": [], "iters": [], "jac": 0.0, "hess": 0.0}
            for m in MODES}
    build = {}
    for m in MODES:
        t0 = time.perf_counter()
        program_for(hand, type(gp), len(gp.params), options[m])
        build[m] = time.perf_counter() - t0
    for start in paper_starts(gp.bounding_radius, palm_normal=hand.palm_normal, n=n_starts):
        for m in MODES:
            g = run_trial(hand, gp, trial, start, options[m], truth=truth)
            stats = program_for(hand, type(gp), len(gp.params), options[m])._solver.stats()
            r = rows[m]
            r["verified"] += g.verified
            r["times"].append(g.solution.solve_time)
            r["iters"].append(g.solution.iterations)
            r["jac"] += stats.get("t_wall_nlp_jac_g", 0.0)
            r["hess"] += stats.get("t_wall_nlp_hess_l", 0.0)
    return name, hand_name, len(gp.points), build, rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path(os.environ.get(
        "GRASPDB_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")))
    ap.add_argument("--objects", nargs="+", default=["soup", "cracker"], choices=OBJECTS)
    ap.add_argument("--hands", nargs="+", default=["barrett", "icub"])
    ap.add_argument("--starts", type=int, default=24)
    ap.add_argument("--processes", type=int, default=os.cpu_count())
    args = ap.parse_args()
    jobs = [(o, str(args.data / "objects" / OBJECTS[o]), h, args.starts)
            for o in args.objects for h in args.hands]
    print(f"{'object':8s} {'hand':8s} {'m':>4s} {'hessian':15s} build s  verified  "
          f"median s  median it  ms/it  (jac  hess  rest)", flush=True)
    with mp.get_context("spawn").Pool(args.processes) as pool:
        for name, hand, m_pts, build, rows in pool.imap_unordered(_job, jobs, chunksize=1):
            per_it = {}
            for mode, r in rows.items():
                it = max(sum(r["iters"]), 1)
                wall = sum(r["times"])
                per_it[mode] = 1e3 * wall / it
                print(f"{name:8s} {hand:8s} {m_pts:4d} {mode:15s} {build[mode]:6.2f}  "
                      f"{r['verified']:3d}/{len(r['times']):<4d} {np.median(r['times']):8.2f}  "
                      f"{np.median(r['iters']):9.0f}  {per_it[mode]:5.2f}  "
                      f"({1e3 * r['jac'] / it:.2f}  {1e3 * r['hess'] / it:.2f}  "
                      f"{1e3 * (wall - r['jac'] - r['hess']) / it:.2f})", flush=True)
            total = {m: sum(r["times"]) for m, r in rows.items()}
            print(f"{name:8s} {hand:8s} total solve time exact / limited-memory: "
                  f"{total['exact'] / max(total['limited-memory'], 1e-9):.2f}×", flush=True)


if __name__ == "__main__":
    main()
