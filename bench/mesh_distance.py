"""The verifier's mesh distance, libigl's tree (graspdb/mesh_distance.py) against trimesh's
``proximity.signed_distance``, side by side on the shared meshes.

    python bench/mesh_distance.py [--points 300] [--check 40] [--repeats 5]

Per mesh (the 8 YCB scans and the duck, loaded as a build loads them), two query sets:
*near* — surface samples moved by N(0, 4 mm) per axis, where the verifier asks (contacts,
collision spheres, link samples) — and *box* — uniform in the bounding box grown by 1 cm.
Printed: ms per query set for each (the tree's one-off build apart), their ratio, and the
largest error of each against a brute-force search over every triangle on ``--check``
points of each set.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.nightly import MESHES, object_entries  # noqa: E402
from graspdb.hands.real_geometry import shared_data_root  # noqa: E402
from graspdb.mesh_distance import MeshDistance  # noqa: E402
from graspdb.objects.loading import load_object_file  # noqa: E402


def _ms(f, repeats: int) -> tuple[float, np.ndarray]:
    out = f()  # warm
    t0 = time.perf_counter()
    for _ in range(repeats):
        out = f()
    return 1e3 * (time.perf_counter() - t0) / repeats, out


def _brute(mesh: trimesh.Trimesh, P: np.ndarray) -> np.ndarray:
    tri = mesh.triangles
    return np.array([np.linalg.norm(trimesh.triangles.closest_point(
        tri, np.repeat(p[None], len(tri), axis=0)) - p, axis=1).min() for p in P])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=300)
    ap.add_argument("--check", type=int, default=40, help="points per set checked by brute force")
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    data = shared_data_root()
    rng = np.random.default_rng(0)
    print("mesh | faces | tree build ms | set | trimesh ms | tree ms | ratio | "
          "max error µm: trimesh / tree")
    ratios = []
    for entry in object_entries(data, MESHES):
        mesh = load_object_file(entry["file"], scale=entry.get("scale", 1.0)).mesh
        t0 = time.perf_counter()
        tree = MeshDistance(mesh)
        build_ms = 1e3 * (time.perf_counter() - t0)
        s, _ = trimesh.sample.sample_surface(mesh, a.points, seed=1)
        lo, hi = mesh.bounds
        sets = {"near": s + rng.normal(0.0, 0.004, s.shape),
                "box": rng.uniform(lo - 0.01, hi + 0.01, (a.points, 3))}
        for name, P in sets.items():
            t_tm, d_tm = _ms(lambda: -trimesh.proximity.signed_distance(mesh, P), a.repeats)
            t_tree, d_tree = _ms(lambda: tree.signed(P), a.repeats)
            exact = _brute(mesh, P[:a.check])
            e_tm = 1e6 * np.max(np.abs(np.abs(d_tm[:a.check]) - exact))
            e_tree = 1e6 * np.max(np.abs(np.abs(d_tree[:a.check]) - exact))
            ratios.append(t_tm / t_tree)
            print(f"{entry['name']} | {len(mesh.faces)} | {build_ms:.1f} | {name} | "
                  f"{t_tm:.1f} | {t_tree:.2f} | {t_tm / t_tree:.1f} | {e_tm:.2f} / {e_tree:.4f}")
    print(f"trimesh / tree time, median over {len(ratios)} sets: {np.median(ratios):.1f}×")


if __name__ == "__main__":
    main()
