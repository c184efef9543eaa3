"""Labelled points just inside and just outside a mesh, along its normals.

Surface points (label 0) only say where g crosses zero, not which side is inside. One
inside point at the centre (the paper's choice) is enough for a convex object, but the
centre of a banana's or a mug's box lies outside the object; labelled −1 there, it grows a
phantom blob whose boundary the solver happily grasps (banana: a fifth of the level set more
than 3 mm off the mesh, up to 41 mm). Pairs of points at ±δ along the outward normal, labelled
±δ·‖∇m‖ (the prior mean's own slope, so the labels are on the scale of g), fix the sign of g
on both sides of the surface everywhere. δ starts at a fifth of the narrowest half-extent
and is halved, per point, until the point really is at least δ/2 inside (or outside) the
mesh: a thin wall or a handle would otherwise put an "inside" point into the air beyond.
"""

from __future__ import annotations

import numpy as np
import trimesh

from graspdb.objects.gp import ellipsoid_mean, ellipsoid_mean_gradient
from graspdb.objects.mesh_truth import MeshTruth, approximate_signed_distance
from graspdb.objects.sampling import farthest_points  # the same spreading as the GP fit


def mesh_off_surface_points(mesh: trimesh.Trimesh, centre: np.ndarray, axes: np.ndarray,
                            n: int = 40, delta_fraction: float = 0.2, halvings: int = 4,
                            seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Up to 2n points (k, 3) in the mesh's frame (m) and their labels (k,): inside < 0,
    outside > 0. ``centre`` and ``axes`` (3,) are the GP prior's ellipsoid."""
    pts, faces = trimesh.sample.sample_surface_even(mesh, max(8 * n, 500), seed=seed)
    pick = farthest_points(pts, min(n, len(pts)), np.random.default_rng(seed))
    p, normal = pts[pick], mesh.face_normals[faces[pick]]
    slope = np.linalg.norm(ellipsoid_mean_gradient(p, centre, axes), axis=1)
    truth = MeshTruth(mesh)
    delta0 = delta_fraction * float(np.min(axes))
    out_x, out_y = [], []
    for side in (-1.0, 1.0):  # inside, then outside
        delta = np.full(len(p), delta0)
        ok = np.zeros(len(p), bool)
        for _ in range(halvings + 1):
            todo = ~ok
            if not todo.any():
                break
            q = p[todo] + side * delta[todo, None] * normal[todo]
            # sd < 0 inside: side · sd ≥ δ/2 means deep enough on that side
            good = side * truth.signed_distance(q) >= 0.5 * delta[todo]
            ok[np.flatnonzero(todo)[good]] = True
            delta[todo & ~ok] *= 0.5
        out_x.append(p[ok] + side * delta[ok, None] * normal[ok])
        out_y.append(side * delta[ok] * slope[ok])
    return np.vstack(out_x), np.concatenate(out_y)


def mesh_carving_points(mesh: trimesh.Trimesh, centre: np.ndarray, axes: np.ndarray,
                        n: int = 30, min_distance_fraction: float = 0.2,
                        seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Up to n points (k, 3) outside the mesh where the prior mean says "inside" (m < 0),
    labelled with their distance to the mesh times the prior's slope there, (k,) > 0.

    Far from the data a GP returns to its prior mean, so wherever the prior ellipsoid holds
    empty space (a banana's hollow side, a mug's cavity, under a handle) and no surface
    point is within a length scale, g < 0 in the air: a phantom solid. These points carve it
    out. Candidates lie on a 24³ grid over the ellipsoid's box, at least
    ``min_distance_fraction`` × the narrowest half-extent outside the mesh."""
    axis = [np.linspace(c - a, c + a, 24) for c, a in zip(centre, axes)]
    grid = np.stack(np.meshgrid(*axis, indexing="ij"), -1).reshape(-1, 3)
    grid = grid[ellipsoid_mean(grid, centre, axes) < 0]
    if not len(grid):
        return np.zeros((0, 3)), np.zeros(0)
    # > 0 outside; a threshold and a label need no exact distance (the exact search was
    # 2.8 s of a 13 s GP fit of a 16k-face scan)
    dist = approximate_signed_distance(mesh, grid)
    far = dist >= min_distance_fraction * float(np.min(axes))
    cand, d = grid[far], dist[far]
    if not len(cand):
        return np.zeros((0, 3)), np.zeros(0)
    pick = farthest_points(cand, min(n, len(cand)), np.random.default_rng(seed))
    slope = np.linalg.norm(ellipsoid_mean_gradient(cand[pick], centre, axes), axis=1)
    return cand[pick], d[pick] * slope
