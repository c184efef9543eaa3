"""GP surfaces on the real objects: fit figures, surface error against the mesh, and grasp
synthesis verified against the mesh (paper §5, Tables 1, 4, 5).

    python bench/gp_objects.py [--data ../shared/data] [--starts 126] [--hands icub barrett]

Per object: training points, final max posterior variance (relative to λ²), fit time, the
zero level set's error in both directions (objects/surface_error.py): mesh → GP over 3000
mesh surface samples (mean / max), and GP → mesh over samples of the GP's own level set
(mean / 95th percentile / max, and the share beyond 3 mm: phantom surface), in mm; then per
hand the verified yield over the starts at μ = 0.5 (weight ratio 0.22) and the median solve
time. Programs run in CasADi's VM with the limited-memory Hessian (bench/gp_solver.py): a
GP's expression is too large to compile.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
from pathlib import Path

import numpy as np

OBJECTS = ["ycb/003_cracker_box/decimated_3k.ply", "ycb/005_tomato_soup_can/decimated_3k.ply",
           "ycb/006_mustard_bottle/decimated_3k.ply", "ycb/011_banana/decimated_3k.ply",
           "ycb/022_windex_bottle/decimated_3k.ply", "ycb/025_mug/decimated_3k.ply",
           "ycb/035_power_drill/decimated_3k.ply", "misc/duck/duck.obj"]
CLOUDS = ["pointclouds/find-superquadric/cylinder.xyzrgb.txt",  # real single views: no mesh,
          "pointclouds/find-superquadric/box.xyzrgb.txt",  # so verified against the GP only
          "pointclouds/superquadric-lib/example-bottle.xyzrgb.txt"]
SCALES = {"misc/duck/duck.obj": 0.05}  # the duck's URDF scales its mesh by 0.05


def _fit(path_scale):
    import trimesh

    from graspdb.objects.mesh_truth import MeshTruth
    from graspdb.objects.models import gp_from_file
    from graspdb.objects.surface_error import surface_error

    path, scale = path_scale
    gp, obj = gp_from_file(path, scale=scale)
    if obj.mesh is None:
        return obj, gp, None
    q = trimesh.sample.sample_surface_even(obj.mesh, 3000, seed=1)[0]
    err = surface_error(gp, q, MeshTruth(obj.mesh).signed_distance, gp.centre, gp.axes)
    return obj, gp, err


def _job(job):
    import torch

    torch.set_num_threads(1)  # one process per core: torch's own threads only oversubscribe
    from graspdb.builder.program import ProgramOptions, TrialParams
    from graspdb.builder.starts import paper_starts
    from graspdb.builder.synth import run_trial
    from graspdb.hands import load_hand
    from graspdb.objects.mesh_truth import MeshTruth

    rel, path, scale, hand_name, n_starts = job
    obj, gp, err = _fit((path, scale))
    hand = load_hand(hand_name)
    trial = TrialParams(0.5, hand.weight_for_ratio(0.22))
    starts = paper_starts(gp.bounding_radius, palm_normal=hand.palm_normal, n=n_starts)
    truth = None if obj.mesh is None else MeshTruth(obj.mesh)
    grasps = [run_trial(hand, gp, trial, s, ProgramOptions(compile=False), truth=truth)
              for s in starts]
    return {"object": rel, "hand": hand_name, "stats": gp.stats, "err": err,
            "verified": sum(g.verified for g in grasps),
            "n": len(grasps), "median_s": float(np.median([g.solution.solve_time
                                                          for g in grasps])),
            "repairs": obj.repairs}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path(os.environ.get(
        "GRASPDB_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")))
    ap.add_argument("--starts", type=int, default=126)
    ap.add_argument("--hands", nargs="+", default=["barrett", "icub"])
    ap.add_argument("--objects", nargs="+", default=None,
                    help="substrings of the object paths to run (default: all)")
    ap.add_argument("--processes", type=int, default=os.cpu_count())
    args = ap.parse_args()
    chosen = [r for r in OBJECTS + CLOUDS
              if args.objects is None or any(k in r for k in args.objects)]
    jobs = [(rel, str(args.data / "objects" / rel), SCALES.get(rel, 1.0), h, args.starts)
            for rel in chosen for h in args.hands]
    print(f"{'object':42s} {'hand':8s} pts  var/λ²   fit s  mesh→GP mean/max mm  "
          f"GP→mesh mean/p95/max mm  >3mm  verified  median solve s", flush=True)
    with mp.get_context("spawn").Pool(args.processes) as pool:
        for r in pool.imap_unordered(_job, jobs, chunksize=1):  # rows as jobs finish
            _print_row(r)


def _print_row(r: dict) -> None:
    s, e = r["stats"], r["err"]
    print(f"{r['object']:42s} {r['hand']:8s} {s['training_points']:4d} "
          f"{s['max_relative_variance']:.1e} {s['fit_time_s']:6.2f}  "
          + (f"{'(no mesh: verified against the GP only)':50s}" if e is None else
             f"{1e3 * e.truth_to_model_mean:5.2f} / {1e3 * e.truth_to_model_max:5.1f}      "
             f"{1e3 * e.model_to_truth_mean:5.2f} / {1e3 * e.model_to_truth_p95:4.1f} / "
             f"{1e3 * e.model_to_truth_max:5.1f}  {100 * e.model_far_fraction:4.1f}%  ") +
          f"{r['verified']:3d}/{r['n']:<3d}  "
          f"{r['median_s']:.2f}" + (f"  repairs: {'; '.join(r['repairs'])}"
                                    if r["repairs"] else ""), flush=True)


if __name__ == "__main__":
    main()
