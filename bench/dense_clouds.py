"""Load + GP fit of dense point clouds, reduced (the default) against taken whole.

    python bench/dense_clouds.py [--data ../shared/data] [--sizes 5000 50000 200000]
                                 [--whole-up-to 50000] [--noise-mm 0.5]

Each shared YCB scan (google_16k) is sampled into clouds of the given sizes (uniform over
its area, Gaussian noise of --noise-mm along each axis, as a depth camera adds), written as
.xyz files, and fitted by ``objects.models.gp_from_file`` as `graspdb object fit` does:
once with the loader's default reduction to ≤ 4000 voxel means, once whole (clouds up to
--whole-up-to points; a 200,000-point cloud took 65 s whole). Torch and trimesh are
imported before the clock starts. Columns: cloud points, training points given to the fit,
wall time of load + fit (s), and the mesh → zero-level-set distance of 3000 even mesh
samples (mean / max, mm). Rows of one object run back to back: compare within a run.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

OBJECTS = ("003_cracker_box", "005_tomato_soup_can", "006_mustard_bottle", "011_banana",
           "025_mug")


def fit(path: Path, cloud_points: int, mesh, file_to_mesh) -> dict:
    import trimesh

    from graspdb.objects.models import gp_from_file

    t0 = time.perf_counter()
    gp, loaded = gp_from_file(path) if cloud_points is None else \
        gp_from_file(path, cloud_points=cloud_points)
    wall = time.perf_counter() - t0
    # the mesh into the cloud's object frame: p_object = T p_file
    q = trimesh.sample.sample_surface_even(mesh, 3000, seed=1)[0]
    T = loaded.file_to_object @ file_to_mesh
    err = np.abs(gp.signed_distance(q @ T[:3, :3].T + T[:3, 3])) * 1e3
    return {"train": len(loaded.points), "wall": wall, "mean": float(err.mean()),
            "max": float(err.max())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path(os.environ.get(
        "GRASPDB_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")))
    ap.add_argument("--objects", nargs="+", default=list(OBJECTS))
    ap.add_argument("--sizes", type=int, nargs="+", default=[5000, 50000, 200000])
    ap.add_argument("--whole-up-to", type=int, default=50000)
    ap.add_argument("--noise-mm", type=float, default=0.5)
    args = ap.parse_args()

    import torch  # noqa: F401  (imported before any clock starts)
    import trimesh

    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{'object':20s} {'cloud':>7s} {'mode':7s} {'train':>5s} {'wall s':>7s} "
          f"{'err mean/max mm':>16s}")
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.objects:
            mesh = trimesh.load(args.data / "objects/ycb" / name / "google_16k_nontextured.ply")
            for n in args.sizes:
                pts = trimesh.sample.sample_surface(mesh, n, seed=int(rng.integers(1 << 30)))[0]
                pts = pts + rng.normal(scale=args.noise_mm * 1e-3, size=pts.shape)
                path = Path(tmp) / f"{name}_{n}.xyz"
                np.savetxt(path, pts, fmt="%.6f")
                rows = [("reduced", None)] + ([("whole", n)] if n <= args.whole_up_to else [])
                base = None
                for mode, cp in rows:
                    r = fit(path, cp, mesh, np.eye(4))
                    ratio = "" if base is None else f"  whole/reduced ×{r['wall'] / base:.1f}"
                    base = base or r["wall"]
                    print(f"{name:20s} {n:7d} {mode:7s} {r['train']:5d} {r['wall']:7.2f} "
                          f"{r['mean']:7.2f} / {r['max']:5.2f}{ratio}", flush=True)
    print(f"load average at the end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
