"""Build a GridSDF (objects/sdf_grid.py) from a mesh or from another implicit surface.

Node distances: exact point-to-triangle distances (trimesh) for nodes within two spacings
of the surface, where the program's contacts and tight clearances live; a nearest-sample
estimate (scipy cKDTree over dense surface samples) further out, capped at ``cap``. The
sign comes from the mesh's own inside test when it is watertight, else from the nearest
sample's face normal. Then the interpolating B-spline's coefficients. Finally its error
against the exact signed distance of the source, at points scattered within ``error_band``
of the surface on both sides (max and p99), which the build stores and the verifier reads.
A mesh's grid (``grid_for_mesh``) is made finer where the coarse one gets too many of the
surface's normals wrong (a thin wall).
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
FAR_STEP = 4  # far nodes: the nearest of every 4th sample (50,000; ≈ 1 mm apart on a can)
MAX_N = 128  # nodes per axis at most (2.1 M coefficients, 16 MiB)
# A grid of N nodes (3-4 mm on the YCB scans) cannot hold a wall thinner than its spacing:
# on the YCB mug 46 % of the surface gets a grid normal more than 20° (the verifier's
# truth_normal) from the mesh's own (objects/mesh_sheet.py), 12.8 % at 96 nodes; on the other
# shared meshes 0-11 % at 48 and as much or more at 96 (a finer grid follows the facets the
# mesh's 3 mm mean smooths over). So a mesh whose grid gets more than NORMAL_FAULT_SHARE of
# its surface wrong is gridded again at FINE_N, kept where that halves the share.
# Measured on the mug (paper starts, mu 0.5, ratio 0.22, both grids alternated, 2026-12-24):
# Barrett 7 -> 20 verified of 64, iCub 1 -> 1 of 24, for the same CPU (README)
FINE_N = 96  # 884,736 coefficients, 6.75 MiB
NORMAL_FAULT_DEG = 20.0
NORMAL_FAULT_SHARE = 0.15
NORMAL_SAMPLES = 2000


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
    from scipy.spatial import cKDTree

    from graspdb.objects.mesh_truth import MeshTruth, inside_mesh

    t0 = time.perf_counter()
    origin, spacing = _axes(mesh.bounds[0], mesh.bounds[1], n, cap)
    X = _nodes(origin, n, spacing)
    samples, face = trimesh.sample.sample_surface(mesh, 200_000, seed=seed)
    d, k = cKDTree(samples).query(X, distance_upper_bound=cap, workers=-1)
    # far nodes (the dense tree is slow for them): the nearest of a sparser sample. Its
    # error does not matter there, but its slope does (the program's normals at points
    # still far from the surface). Barrett on the cylinder's mesh grid, 12 starts: 8
    # verified with every 50th sample, 9 with every 4th, 10 with exact distances
    # everywhere (too slow on a 16k-face mesh: 28 s per 20k nodes). Exact everywhere by
    # libigl (0.9 s) was tried on the YCB scans on 2026-12-24: the nightly bench verified
    # 106 / 49 / 26 trials against 132 / 67 / 28, but refitting these very node values
    # (0.12 mm in the field) moves a library's count as much (README "The grid
    # surrogate"), so it stays as it was. The near nodes stay trimesh's too (within 15 µm
    # of exact, graspdb/mesh_distance.py): the grids stay bit-identical to those built
    far = np.flatnonzero(~np.isfinite(d))
    d[far], k[far] = cKDTree(samples[::FAR_STEP]).query(X[far], workers=-1)
    k[far] *= FAR_STEP
    near = np.flatnonzero(d < 2 * spacing.max())
    closest, exact, tri = trimesh.proximity.closest_point(mesh, X[near])
    d[near] = exact
    # the side: the nearest sample's face, or the nearest triangle's for near nodes
    kk = np.minimum(k, len(samples) - 1)
    anchors, normals = samples[kk], mesh.face_normals[face[kk]]
    anchors[near], normals[near] = closest, mesh.face_normals[tri]
    values = np.where(inside_mesh(mesh, X, anchors, normals), -d, d).reshape(n, n, n)
    radius = float(np.max(np.linalg.norm(mesh.vertices, axis=1)))
    grid = GridSDF(origin, spacing, _coefficients(values), radius, cap, name,
                   dict(source or {}, built_from="mesh", watertight=bool(mesh.is_watertight),
                        faces=int(len(mesh.faces))))
    pts = _band_points(samples, mesh.face_normals[face], seed)
    return _with_error(grid, MeshTruth(mesh).signed_distance, pts, time.perf_counter() - t0)


def grid_for_mesh(mesh, name: str, cap: float = CAP, source: dict | None = None,
                  seed: int = 0) -> GridSDF:
    """``grid_from_mesh`` at N nodes per axis, or at FINE_N where the coarse grid gets more
    than NORMAL_FAULT_SHARE of the surface's normals wrong and the fine one halves that
    share; ``error["normal_fault"]`` records both figures and the choice."""
    from graspdb.objects.mesh_truth import MeshTruth

    truth = MeshTruth(mesh)
    grid = grid_from_mesh(mesh, name, N, cap, source, seed)
    share = normal_fault_share(grid, mesh, truth, seed)
    figures = {"deg": NORMAL_FAULT_DEG, "samples": NORMAL_SAMPLES, f"share_n{N}": share}
    if share > NORMAL_FAULT_SHARE:
        fine = grid_from_mesh(mesh, name, FINE_N, cap, source, seed)
        figures[f"share_n{FINE_N}"] = fine_share = normal_fault_share(fine, mesh, truth, seed)
        if fine_share < share / 2:
            grid = fine
    figures["n"] = grid.n
    return GridSDF(grid.origin, grid.spacing, grid.coefficients, grid.radius, grid.cap,
                   grid.name, grid.source, dict(grid.error, normal_fault=figures))


def normal_fault_share(grid: GridSDF, mesh, truth=None, seed: int = 0) -> float:
    """The share of NORMAL_SAMPLES random samples of the mesh's surface, moved onto the grid's
    zero level set, where the grid's normal is more than NORMAL_FAULT_DEG from the mesh's
    (objects.mesh_truth.MeshTruth.normal, the verifier's truth_normal test)."""
    import trimesh

    from graspdb.objects.mesh_truth import MeshTruth

    truth = truth or MeshTruth(mesh)
    q, _ = trimesh.sample.sample_surface(mesh, NORMAL_SAMPLES, seed=seed + 2)
    for _ in range(4):  # Newton steps onto g = 0 (|∇g| ≈ 1: a distance)
        q = q - grid.g(q)[:, None] * grid.normal(q)
    cos = np.sum(grid.normal(q) * truth.normal(q), axis=1)
    return float(np.mean(cos < np.cos(np.radians(NORMAL_FAULT_DEG))))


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
