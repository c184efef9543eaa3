"""GP surface fit time, old vs new hyperparameter schedule, on the real objects.

    python bench/gp_fit_speed.py [--data ../shared/data] [--threads 1 0] [--repeat 3]

Per object and torch thread count, the fit with each schedule in the same run:

* ``old``: λ, σ by L-BFGS every round, gradient by autograd (this repository's fit before
  the growth schedule, reproduced by options);
* ``old+an``: every round, analytic NLL gradient (optional, ``--modes``);
* ``new``: the defaults: L-BFGS when the surface set has grown ×1.5 and on the final set,
  incremental Cholesky / variance in between, analytic gradient.

All modes leave torch's thread count to the bench here (the fit's own default is one
thread, ``GPFitOptions.torch_threads``, i.e. the ``new`` row at 1 thread).

Columns: training points, rounds, L-BFGS runs, final max posterior variance on the cloud
relative to λ², λ, σ (mm), fit time (s, the least of ``--repeat`` fits), and the zero level
set's distance to the mesh (mean / max over 3000 even mesh samples, mm). ``--threads 0``
is torch's default thread count. Note the load average: the machine may be shared.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

OBJECTS = ["ycb/003_cracker_box/decimated_3k.ply", "ycb/005_tomato_soup_can/decimated_3k.ply",
           "ycb/006_mustard_bottle/decimated_3k.ply", "ycb/011_banana/decimated_3k.ply",
           "ycb/022_windex_bottle/decimated_3k.ply", "ycb/025_mug/decimated_3k.ply",
           "ycb/035_power_drill/decimated_3k.ply", "misc/duck/duck.obj"]
SCALES = {"misc/duck/duck.obj": 0.05}  # the duck's URDF scales its mesh by 0.05
# torch_threads=None: the fits run with the thread count the bench sets (--threads)
MODES = {"old": {"hyper_schedule": "every_round", "autograd_nll": True, "torch_threads": None},
         "old+an": {"hyper_schedule": "every_round", "torch_threads": None},
         "new": {"torch_threads": None}}
HEADER = (f"{'object':22s} thr {'mode':6s}  pts rnds opts  var/λ²    λ      σ mm   fit s  "
          f"err mean/max mm")


def surface_error_mm(gp, mesh) -> np.ndarray:
    """|distance| of 3000 even mesh samples to the zero level set, mm, (3000,)."""
    import trimesh

    q = trimesh.sample.sample_surface_even(mesh, 3000, seed=1)[0]
    return np.abs(gp.signed_distance(q)) * 1e3


def fit_row(obj, mode: str, repeat: int, errors: dict) -> dict:
    """Fit ``repeat`` times with one mode; the figures of the first, the least time.

    ``errors`` caches the surface error by model, so that a model a second thread count
    reproduces exactly is not projected again (the projection is the slow part)."""
    from graspdb.objects.gp_fit import GPFitOptions, fit_gp_surface

    fits = [fit_gp_surface(obj.points, GPFitOptions(**MODES[mode])) for _ in range(repeat)]
    gp = fits[0]
    key = (gp.points.tobytes(), gp.alpha.tobytes(), gp.lam, gp.sigma)
    if key not in errors:
        errors[key] = surface_error_mm(gp, obj.mesh)
    err = errors[key]
    s = gp.stats
    return {"pts": s["training_points"], "rounds": s["rounds"],
            "opts": s["hyper_optimisations"], "var": s["max_relative_variance"],
            "lam": gp.lam, "sigma_mm": gp.sigma * 1e3,
            "fit_s": min(f.stats["fit_time_s"] for f in fits),
            "err_mean": float(err.mean()), "err_max": float(err.max())}


def print_row(name: str, threads: str, mode: str, r: dict, base: dict | None) -> None:
    speed = f"  ×{base['fit_s'] / r['fit_s']:.1f}" if base is not None else ""
    print(f"{name:22s} {threads:>3s} {mode:6s} {r['pts']:4d} {r['rounds']:4d} {r['opts']:4d}  "
          f"{r['var']:.2e} {r['lam']:.4f} {r['sigma_mm']:6.2f} {r['fit_s']:6.2f}  "
          f"{r['err_mean']:5.2f} / {r['err_max']:5.2f}{speed}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path(os.environ.get(
        "GRASPDB_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")))
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 0],
                    help="torch thread counts to run with; 0: torch's default")
    ap.add_argument("--modes", nargs="+", default=["old", "new"], choices=list(MODES))
    ap.add_argument("--repeat", type=int, default=3, help="fits per row; the least time")
    ap.add_argument("--objects", nargs="+", default=OBJECTS)
    args = ap.parse_args()

    import torch

    from graspdb.objects.loading import load_object_file

    default_threads = torch.get_num_threads()
    print(f"torch {torch.__version__}, default threads {default_threads}, "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(HEADER, flush=True)
    for rel in args.objects:
        obj = load_object_file(args.data / "objects" / rel, scale=SCALES.get(rel, 1.0))
        name, errors = Path(rel).parent.name, {}
        for n in args.threads:
            torch.set_num_threads(n if n > 0 else default_threads)
            base = None
            for mode in args.modes:  # side by side, same object, same thread count
                r = fit_row(obj, mode, args.repeat, errors)
                print_row(name, str(torch.get_num_threads()), mode, r, base)
                base = base or r
    torch.set_num_threads(default_threads)
    print(f"load average at the end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
