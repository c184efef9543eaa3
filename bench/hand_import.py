"""Imported hands (URDF/MJCF + sidecar) on the paper's cylinder and the YCB mustard bottle.

    python bench/hand_import.py [--data ../shared/data] [--starts 126] [--hands ...]

Per hand: the time to import (parse, mesh loading, collision points, pad defaults) and to
build its grasp program (CasADi SX, and C compilation into a fresh cache, for the cylinder),
then per object the verified yield over the starts at μ = 0.5, weight ratio 0.22 (paper
§8.1), and the median solve time. The mustard bottle is the GP fitted to its mesh and every
grasp is verified against the mesh itself. One process per (hand, object) job.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

HANDS = {"barrett_bh280": "hands/barrett_bh280_urdf/bh280.urdf",
         "icub_right_hand": "hands/icub_right_hand_urdf/icub_right_hand.urdf",
         "allegro_right": "hands/wonik_allegro_mjcf/right_hand.xml"}
SIDECARS = Path(__file__).resolve().parents[1] / "hands" / "sidecars"
MUSTARD = "objects/ycb/006_mustard_bottle/decimated_3k.ply"


def _job(job):
    import torch

    torch.set_num_threads(1)
    from graspdb.builder.program import GraspProgram, ProgramOptions, TrialParams
    from graspdb.builder.starts import paper_starts
    from graspdb.builder.synth import program_for, run_trial
    from graspdb.hands.assemble import import_hand
    from graspdb.objects.registry import load_object

    name, data, obj_name, n_starts = job
    t0 = time.perf_counter()
    hand = import_hand(data / HANDS[name], SIDECARS / f"{name}.yaml").model
    t_import = time.perf_counter() - t0
    truth, row = None, {"hand": name, "object": obj_name, "import_s": t_import}
    if obj_name == "cylinder":
        obj = load_object("cylinder")
        t0 = time.perf_counter()
        GraspProgram(hand, type(obj), len(obj.params), ProgramOptions(compile=False))
        row["build_s"] = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as cache:  # a cold cache: the real compile time
            os.environ["GRASPDB_CACHE"] = cache
            t0 = time.perf_counter()
            program_for(hand, type(obj), len(obj.params), ProgramOptions())
            row["compile_s"] = time.perf_counter() - t0
            options = ProgramOptions()
            starts = paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal,
                                  n=n_starts)
            grasps = [run_trial(hand, obj, TrialParams(0.5, hand.weight_for_ratio(0.22)), s,
                                options) for s in starts]
    else:
        from graspdb.objects.mesh_truth import MeshTruth
        from graspdb.objects.models import gp_from_file

        obj, loaded = gp_from_file(data / MUSTARD)
        truth = MeshTruth(loaded.mesh, loaded.source)
        t0 = time.perf_counter()
        options = ProgramOptions(compile=False)  # GP programs stay in the VM (see README)
        program_for(hand, type(obj), len(obj.params), options)
        row["build_s"] = time.perf_counter() - t0
        starts = paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal, n=n_starts)
        grasps = [run_trial(hand, obj, TrialParams(0.5, hand.weight_for_ratio(0.22)), s,
                            options, truth=truth) for s in starts]
    row.update(n=len(grasps), verified=sum(g.verified for g in grasps),
               median_s=float(np.median([g.solution.solve_time for g in grasps])),
               failed=Counter(c for g in grasps for c in g.verdict.failed).most_common(4),
               dof=len(hand.dof_names), contacts=len(hand.contacts), spheres=len(hand.spheres))
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path(os.environ.get(
        "GRASPDB_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")))
    ap.add_argument("--starts", type=int, default=126)
    ap.add_argument("--hands", nargs="+", default=list(HANDS), choices=list(HANDS))
    ap.add_argument("--objects", nargs="+", default=["cylinder", "mustard"],
                    choices=["cylinder", "mustard"])
    ap.add_argument("--processes", type=int, default=os.cpu_count())
    args = ap.parse_args()
    jobs = [(h, args.data, o, args.starts) for o in args.objects for h in args.hands]
    t0 = time.perf_counter()
    print(f"{'hand':16s} {'object':9s} dof F spheres import s build s compile s "
          f"verified      median solve s  main rejections", flush=True)
    with mp.get_context("spawn").Pool(args.processes) as pool:
        # rows print as jobs finish: the GP jobs take many minutes each
        for r in pool.imap_unordered(_job, jobs, chunksize=1):
            _print_row(r)
    print(f"wall {time.perf_counter() - t0:.0f} s on {args.processes} processes")


def _print_row(r: dict) -> None:
    comp = f"{r['compile_s']:9.1f}" if "compile_s" in r else f"{'-':>9s}"
    print(f"{r['hand']:16s} {r['object']:9s} {r['dof']:3d} {r['contacts']} {r['spheres']:7d} "
          f"{r['import_s']:8.2f} {r['build_s']:7.2f} {comp} {r['verified']:4d}/{r['n']:<4d}"
          f" ({100 * r['verified'] / r['n']:3.0f}%) {r['median_s']:8.3f}        "
          + ", ".join(f"{k} {v}" for k, v in r["failed"]), flush=True)


if __name__ == "__main__":
    main()
