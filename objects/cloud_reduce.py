"""Reduce a dense point cloud to an evenly spread training cloud before a GP fit.

A depth camera's cloud of an object holds 10⁴–10⁶ points; the GP fit (objects/gp_fit.py)
evaluates the posterior variance at every cloud point each round, so its time grows with
the cloud (measured: 5,000 points 1.1 s, 50,000 12.7 s, 200,000 65 s on a 2-core machine).
The surface points it selects (≤ 380) need candidates spread over the surface, not every
return, so the cloud is first reduced on a voxel grid: one point per occupied voxel, the
mean of the returns in it (a camera's noise averages out rather than adding points), with
the voxel edge chosen so that at most ``target`` voxels are occupied.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Reduction:
    """What ``reduce_cloud`` did: point counts and the voxel edge (m; 0 when untouched)."""

    points_in: int
    points_out: int
    voxel: float

    def describe(self) -> str:
        return (f"reduced {self.points_in} points to {self.points_out} for the fit (the mean "
                f"of each {self.voxel * 1e3:.2f} mm voxel)")


def cube_keys(points: np.ndarray, h: float, border: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(key (N,), grid size (3,)): one integer per cube of edge ``h`` m over the points'
    box, the cube (i, j, k) as (i·ny + j)·nz + k, with ``border`` empty layers of cubes
    around the box (so that a neighbour offset never wraps to another row)."""
    cell = np.floor((points - points.min(axis=0)) / h).astype(np.int64) + border
    dims = cell.max(axis=0) + 1 + border
    return (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2], dims


def voxel_means(points: np.ndarray, h: float) -> np.ndarray:
    """The mean (M, 3) of the points (N, 3) in each occupied cube of edge ``h`` m."""
    key, _ = cube_keys(points, h)
    _, inverse, count = np.unique(key, return_inverse=True, return_counts=True)
    sums = np.stack([np.bincount(inverse, weights=points[:, k]) for k in range(3)], axis=1)
    return sums / count[:, None]


def reduce_cloud(points: np.ndarray, target: int = 4000,
                 tries: int = 12) -> tuple[np.ndarray, Reduction]:
    """``points`` (N, 3) m, or its voxel means (M ≤ target, 3) when N > target.

    The voxel edge starts from the bounding box's surface area over ``target`` (a surface
    of area A holds about A/h² voxels of edge h) and is rescaled by √(M/target) until
    0.85·target ≤ M ≤ target; the finest edge found with M ≤ target is kept."""
    points = np.asarray(points, float)
    n = len(points)
    if n <= target:
        return points, Reduction(n, n, 0.0)
    ext = np.maximum(np.ptp(points, axis=0), 1e-6)
    h = float(np.sqrt(2 * (ext[0] * ext[1] + ext[1] * ext[2] + ext[0] * ext[2]) / target))
    best = None
    for _ in range(tries):
        means = voxel_means(points, h)
        m = len(means)
        if m <= target and (best is None or m > len(best[1])):
            best = (h, means)
        if 0.85 * target <= m <= target:
            break
        h *= float(np.sqrt(m / target))
    while best is None:  # rescaling kept overshooting: grow until it fits
        h *= 1.1
        means = voxel_means(points, h)
        best = (h, means) if len(means) <= target else None
    return best[1], Reduction(n, len(best[1]), best[0])
