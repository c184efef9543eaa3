"""Build a GridSDF (objects/sdf_grid.py) from a mesh or from another implicit surface.

Node distances: the exact point-to-triangle distance of every node (graspdb/mesh_distance.py:
0.9 s for the 110,592 nodes of a 16k-face scan on one core; until 2026-12-24 only the nodes
within two spacings of the surface were exact, by trimesh, and the others took the nearest
of dense surface samples, since trimesh needed 28 s per 20k nodes). The sign comes from the
mesh's own inside test when it is watertight, else from the nearest triangle's face normal.
Then the interpolating B-spline's coefficients. Finally its error
against the exact signed distance of the source, at points scattered within ``error_band``
of the surface on both sides (max and p99), which the build stores and the verifier reads.
"""

from __future__ import annotations

import time

import numpy as np

from graspdb.errors import InvalidValueError
from graspdb.objects.sdf_grid import MARGIN_NODES, GridSDF

#: what a file object's program surface may be (build spec objects[].surface, synth
#: --surface; objects.models.surface_from_file): the grid, the GP, or auto (grid for a mesh)
FILE_SURFACES = ("auto", "grid", "gp")
N = 48  # nodes per axis: 110,592 coefficients, 0.9 MiB
CAP = 0.03  # m: nodes nearer the surface than this get an accurate distance
ERROR_BAND = 0.01  # m each side of the surface where the error is measured
ERROR_SAMPLES = 4000
MAX_N = 128  # nodes per axis at most (2.1 M coefficients, 16 MiB)


def _axes(lo: np.ndarray, hi: np.ndarray, n: int, cap: float):
    """Origin and per-axis spacing of an n-node grid over [lo, hi] padded by ``cap`` (and
    the spline's margin nodes beyond that)."""
    if n < 8 or n > MAX_N:
        raise InvalidValueError("SDF grid size n", n, f"8 ≤ n ≤ {MAX_N} nodes per axis")
    span = (hi - lo) + 2 * cap
    h = span / (n - 1 - 2 * MARGIN_NODES)
    return lo - cap - MARGIN_NODES * h, h


def _nodes(origin, n, spacing) -> np.ndarray:
    axes = [origin[a] + spacing[a] * np.arange(n) for a in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def _coefficients(values: np.ndarray) -> np.ndarray:
    from scipy import ndimage

    return ndimage.spline_filter(values, order=3, mode="mirror")


def grid_from_mesh(mesh, name: str, n: int = N, cap: float = CAP,
                   source: dict | None = None, seed: int = 0) -> GridSDF:
    """The signed distance of ``mesh`` (object frame, m) as a GridSDF."""
    import trimesh

    from graspdb.mesh_distance import MeshDistance
    from graspdb.objects.mesh_truth import MeshTruth, inside_mesh

    t0 = time.perf_counter()
    origin, spacing = _axes(mesh.bounds[0], mesh.bounds[1], n, cap)
    X = _nodes(origin, n, spacing)
    # exact everywhere: a far node's error does not matter, but its slope does (the
    # program's normals at points still far from the surface). Barrett on the cylinder's
    # mesh grid, 12 starts: 8 verified with every 50th of 200k surface samples far out, 9
    # with every 4th, 10 with exact distances everywhere
    d, tri, closest = MeshDistance(mesh).closest(X)
    values = np.where(inside_mesh(mesh, X, closest, mesh.face_normals[tri]), -d, d)
    values = values.reshape(n, n, n)
    samples, face = trimesh.sample.sample_surface(mesh, ERROR_SAMPLES, seed=seed)
    radius = float(np.max(np.linalg.norm(mesh.vertices, axis=1)))
    grid = GridSDF(origin, spacing, _coefficients(values), radius, cap, name,
                   dict(source or {}, built_from="mesh", watertight=bool(mesh.is_watertight),
                        faces=int(len(mesh.faces))))
    pts = _band_points(samples, mesh.face_normals[face], seed)
    return _with_error(grid, MeshTruth(mesh).signed_distance, pts, time.perf_counter() - t0)


def grid_from_surface(surface, name: str, n: int = N, cap: float = CAP,
                      source: dict | None = None, seed: int = 0) -> GridSDF:
    """The signed distance of an implicit surface (e.g. a GP fitted to a point cloud)."""
    t0 = time.perf_counter()
    r = surface.bounding_radius
    c = np.asarray(getattr(surface, "centre", np.zeros(3)), float)
    origin, spacing = _axes(c - r, c + r, n, cap)
    X = _nodes(origin, n, spacing)
    g = np.concatenate([surface.g(X[i:i + 20000]) for i in range(0, len(X), 20000)])
    # a first-order distance, then the exact projection only near the surface
    grad = np.concatenate([surface.grad(X[i:i + 20000]) for i in range(0, len(X), 20000)])
    d = g / np.maximum(np.linalg.norm(grad, axis=1), 1e-9)
    near = np.flatnonzero(np.abs(d) < 3 * spacing.max())
    d[near] = np.concatenate([surface.signed_distance(X[near][i:i + 5000])
                              for i in range(0, len(near), 5000)])
    values = d.reshape(n, n, n)
    grid = GridSDF(origin, spacing, _coefficients(values), float(r + np.linalg.norm(c)), cap,
                   name, dict(source or {}, built_from=surface.kind))
    rng = np.random.default_rng(seed)
    on = surface.project(c + r * rng.normal(size=(ERROR_SAMPLES, 3)) / np.sqrt(3))
    return _with_error(grid, surface.signed_distance, _band_points(on, surface.normal(on), seed),
                       time.perf_counter() - t0)


def _band_points(points, normals, seed) -> np.ndarray:
    rng = np.random.default_rng(seed + 1)
    k = rng.choice(len(points), size=min(ERROR_SAMPLES, len(points)), replace=False)
    off = rng.uniform(-ERROR_BAND, ERROR_BAND, size=len(k))
    return points[k] + off[:, None] * normals[k]


def _with_error(grid: GridSDF, truth, pts: np.ndarray, build_s: float) -> GridSDF:
    err = np.abs(grid.g(pts) - truth(pts))
    error = {"max_m": float(err.max()), "p99_m": float(np.quantile(err, 0.99)),
             "median_m": float(np.median(err)), "band_m": ERROR_BAND, "points": int(len(pts)),
             "spacing_m": grid.spacing.tolist(), "n": grid.n,
             "build_s": float(build_s)}
    return GridSDF(grid.origin, grid.spacing, grid.coefficients, grid.radius, grid.cap,
                   grid.name, grid.source, error)
