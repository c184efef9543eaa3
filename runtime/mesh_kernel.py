"""The compiled twin of objects/mesh_lookup.py's MeshLookup (numba), for the service's check.

The numpy lookup costs 0.5–0.7 ms per call of a few points, numpy's cost per call rather
than the arithmetic; the check asks it at every contact and at the hand's points the grid
cannot vouch for. Here the candidate triangles come from a uniform grid of cells (each
triangle listed in every cell its bounding box meets), searched ring by ring about a
point's cell until the nearest found is nearer than any unsearched cell can be; the
point–triangle distance, the pseudo-normal side and the 3 mm mean normal over the point's
sheet (objects/mesh_sheet.py) are MeshLookup's formulas (tests/runtime/test_mesh_kernel.py
compares the two; the sheet's search costs about 7 µs per point, 55 against 27 µs for a
check's 4 contacts on the YCB soup can). Object frame, m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from graspdb.objects.mesh_lookup import NORMAL_RADIUS, MeshLookup

PAD_CELLS = 8  # cells beyond the mesh's bounds; a point outside them is searched exhaustively
MAX_CELLS = 2_000_000
MAX_LISTINGS = 20_000_000  # triangles listed in cells, over all cells


@dataclass(frozen=True, eq=False)
class MeshCells:
    """A MeshLookup as the kernel's arrays."""

    abc: np.ndarray  # (T, 3, 3) triangle vertices
    spheres: np.ndarray  # (T, 4) each triangle's bounding sphere: centroid, radius
    pseudo: np.ndarray  # (T, 7, 3): face normal, vertices A B C, edges AB AC BC
    centroids: np.ndarray  # (T, 3)
    weighted: np.ndarray  # (T, 3) area × face normal
    grid: np.ndarray  # (7,): origin (3), cell size, cells per axis (3)
    tri_start: np.ndarray  # (cells + 1,) CSR over cells of triangle ids
    tri_ids: np.ndarray
    cen_start: np.ndarray  # (cells + 1,) CSR over cells of centroid (face) ids
    cen_ids: np.ndarray
    # objects.mesh_sheet.vertex_faces: the faces at each (merged) vertex, and each face's
    # merged vertices (T, 3), for the mean normal's sheet
    vf_start: np.ndarray
    vf_ids: np.ndarray
    face_vertices: np.ndarray


def _csr(cells: np.ndarray, ids: np.ndarray, n_cells: int) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(cells, kind="stable")
    start = np.zeros(n_cells + 1, np.int64)
    np.add.at(start, cells + 1, 1)
    return np.cumsum(start), ids[order].astype(np.int64)


def pack_mesh(mesh: MeshLookup) -> MeshCells:
    """The kernel's arrays of ``mesh``: cells of twice its median triangle radius (at least
    1/100 of its size, so that a mesh of slivers keeps its cells few)."""
    abc = np.stack([mesh._a, mesh._b, mesh._c], axis=1)
    lo, hi = abc.reshape(-1, 3).min(axis=0), abc.reshape(-1, 3).max(axis=0)
    h = max(2.0 * float(np.median(mesh.radii)), float(np.max(hi - lo)) / 100.0, 1e-6)
    while True:
        origin = lo - PAD_CELLS * h
        dims = np.ceil((hi - lo) / h).astype(np.int64) + 2 * PAD_CELLS + 1
        # each triangle in every cell of its bounding box
        first = np.floor((abc.min(axis=1) - origin) / h).astype(np.int64)
        last = np.floor((abc.max(axis=1) - origin) / h).astype(np.int64)
        span = last - first + 1
        counts = np.prod(span, axis=1)
        # a file's mesh is untrusted: many tiny triangles far apart (too many cells), or
        # many large ones (too many listings), get larger cells instead of the memory
        if int(np.prod(dims)) <= MAX_CELLS and int(counts.sum()) <= MAX_LISTINGS:
            break
        h *= 1.5
    n_cells = int(np.prod(dims))
    tri = np.repeat(np.arange(len(abc)), counts)
    local = np.arange(len(tri)) - np.repeat(np.cumsum(counts) - counts, counts)
    sy, sz = span[tri, 1], span[tri, 2]
    ix = first[tri, 0] + local // (sy * sz)
    iy = first[tri, 1] + (local // sz) % sy
    iz = first[tri, 2] + local % sz
    tri_start, tri_ids = _csr((ix * dims[1] + iy) * dims[2] + iz, tri, n_cells)
    c = np.floor((mesh.centroids - origin) / h).astype(np.int64)
    cen_start, cen_ids = _csr((c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2],
                              np.arange(len(abc)), n_cells)
    vert, edge = mesh._pseudo_normals
    pseudo = np.concatenate([mesh.face_normals[:, None], vert, edge], axis=1)
    vf_start, vf_ids, face_vertices = mesh._sheet
    return MeshCells(np.ascontiguousarray(abc),
                     np.ascontiguousarray(np.c_[mesh.centroids, mesh.radii]),
                     np.ascontiguousarray(pseudo),
                     np.ascontiguousarray(mesh.centroids),
                     np.ascontiguousarray(mesh.weighted_normals),
                     np.r_[origin, h, dims].astype(float), tri_start, tri_ids,
                     cen_start, cen_ids, vf_start, vf_ids,
                     np.ascontiguousarray(face_vertices, np.int64))


@lru_cache(maxsize=16)
def packed(mesh: MeshLookup) -> MeshCells:
    return pack_mesh(mesh)


@njit(cache=True, fastmath=False)
def _closest_on_triangle(px, py, pz, T):
    """(nearest point x, y, z, pseudo-normal row of its feature) on triangle T (3, 3):
    Ericson's regions, in his order; the row indexes MeshCells.pseudo (0 face, 1–3
    vertices A B C, 4–6 edges AB AC BC)."""
    ax, ay, az = T[0, 0], T[0, 1], T[0, 2]
    abx, aby, abz = T[1, 0] - ax, T[1, 1] - ay, T[1, 2] - az
    acx, acy, acz = T[2, 0] - ax, T[2, 1] - ay, T[2, 2] - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0 and d2 <= 0:
        return ax, ay, az, 1
    bpx, bpy, bpz = px - T[1, 0], py - T[1, 1], pz - T[1, 2]
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0 and d4 <= d3:
        return T[1, 0], T[1, 1], T[1, 2], 2
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz, 4
    cpx, cpy, cpz = px - T[2, 0], py - T[2, 1], pz - T[2, 2]
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0 and d5 <= d6:
        return T[2, 0], T[2, 1], T[2, 2], 3
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz, 5
    va = d3 * d6 - d5 * d4
    if va <= 0 and d4 - d3 >= 0 and d5 - d6 >= 0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        bx, by, bz = T[1, 0], T[1, 1], T[1, 2]
        return bx + w * (T[2, 0] - bx), by + w * (T[2, 1] - by), bz + w * (T[2, 2] - bz), 6
    s = 1.0 / (va + vb + vc)
    v, w = vb * s, vc * s
    return ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w, 0


@njit(cache=True, fastmath=False)
def _try(px, py, pz, abc, t, best, spheres):
    """Triangle t against the best so far (dist, face, x, y, z, row), in place; skipped
    when its bounding sphere (``spheres`` (T, 4): centroid, radius) lies farther."""
    gap = math.sqrt((spheres[t, 0] - px) ** 2 + (spheres[t, 1] - py) ** 2
                    + (spheres[t, 2] - pz) ** 2) - spheres[t, 3]
    if gap >= best[0]:
        return
    qx, qy, qz, row = _closest_on_triangle(px, py, pz, abc[t])
    d = math.sqrt((qx - px) ** 2 + (qy - py) ** 2 + (qz - pz) ** 2)
    if d < best[0]:
        best[0], best[1], best[2], best[3], best[4], best[5] = d, t, qx, qy, qz, row


@njit(cache=True, fastmath=False)
def _closest_one(px, py, pz, abc, spheres, grid, tri_start, tri_ids, best):
    """The nearest point on the mesh to (px, py, pz) into ``best`` (closest_many's row):
    the cells ring by ring about its own, each skipped when its box lies farther than the
    nearest found (so are the triangles whose bounding spheres do)."""
    ox, oy, oz, h = grid[0], grid[1], grid[2], grid[3]
    nx, ny, nz = int(grid[4]), int(grid[5]), int(grid[6])
    best[0] = np.inf
    i, j, k = int(math.floor((px - ox) / h)), int(math.floor((py - oy) / h)), \
        int(math.floor((pz - oz) / h))
    if i < 0 or j < 0 or k < 0 or i >= nx or j >= ny or k >= nz:
        for t in range(abc.shape[0]):  # beyond the cells: every triangle
            _try(px, py, pz, abc, t, best, spheres)
        return
    # how far the point lies inside its own cell from the nearest of its walls: the cells
    # r rings out are at least r cells' width more than that away
    wall = min(px - (ox + i * h), ox + (i + 1) * h - px, py - (oy + j * h),
               oy + (j + 1) * h - py, pz - (oz + k * h), oz + (k + 1) * h - pz)
    r = 0
    while True:
        for a in range(max(i - r, 0), min(i + r, nx - 1) + 1):
            for b in range(max(j - r, 0), min(j + r, ny - 1) + 1):
                on_x = a == i - r or a == i + r
                on_y = b == j - r or b == j + r
                for c in range(max(k - r, 0), min(k + r, nz - 1) + 1):
                    if not (on_x or on_y or c == k - r or c == k + r):
                        continue
                    # the cell's box from the point
                    dx = max(ox + a * h - px, 0.0, px - (ox + (a + 1) * h))
                    dy = max(oy + b * h - py, 0.0, py - (oy + (b + 1) * h))
                    dz = max(oz + c * h - pz, 0.0, pz - (oz + (c + 1) * h))
                    if dx * dx + dy * dy + dz * dz >= best[0] * best[0]:
                        continue
                    cell = (a * ny + b) * nz + c
                    for m in range(tri_start[cell], tri_start[cell + 1]):
                        _try(px, py, pz, abc, tri_ids[m], best, spheres)
        if best[0] <= r * h + wall or (r > nx and r > ny and r > nz):
            return
        r += 1


@njit(cache=True, fastmath=False)
def closest_many(P, abc, spheres, grid, tri_start, tri_ids):
    """(N, 6): distance, face, nearest point x y z, pseudo-normal row, per point of P."""
    out = np.empty((P.shape[0], 6))
    best = np.empty(6)
    for n in range(P.shape[0]):
        _closest_one(P[n, 0], P[n, 1], P[n, 2], abc, spheres, grid, tri_start, tri_ids, best)
        out[n, :] = best
    return out


@njit(cache=True, fastmath=False)
def signs(P, found, pseudo):
    """(N,) signed distances from closest_many's rows: the side by the feature's
    pseudo-normal."""
    out = np.empty(P.shape[0])
    for n in range(P.shape[0]):
        t, row = int(found[n, 1]), int(found[n, 5])
        s = (P[n, 0] - found[n, 2]) * pseudo[t, row, 0] + \
            (P[n, 1] - found[n, 3]) * pseudo[t, row, 1] + \
            (P[n, 2] - found[n, 4]) * pseudo[t, row, 2]
        out[n] = -found[n, 0] if s < 0 else found[n, 0]
    return out


@njit(cache=True, fastmath=False)
def _side(px, py, pz, best, pseudo):
    """best[0] signed by the pseudo-normal of its feature."""
    t, row = int(best[1]), int(best[5])
    s = (px - best[2]) * pseudo[t, row, 0] + (py - best[3]) * pseudo[t, row, 1] + \
        (pz - best[4]) * pseudo[t, row, 2]
    return -best[0] if s < 0 else best[0]


@njit(cache=True, fastmath=False)
def signed_above(P, limits, abc, spheres, pseudo, grid, tri_start, tri_ids, recent):
    """(N,) per point of P either its signed distance or, where the mesh's distance is
    sure to be at least ``limits`` (N,) without asking, a lower bound of it that is: a
    signed distance is 1-Lipschitz, so a point within s − limit of a point whose distance
    s is known lies above its limit (checked against the ``recent`` last measured points;
    the hand's dense samples come in clusters). Whether any point lies below its limit,
    and the deepest of those, are as with every distance measured."""
    out = np.empty(P.shape[0])
    best = np.empty(6)
    known = np.empty((recent, 4))
    n_known, head = 0, 0
    for n in range(P.shape[0]):
        px, py, pz = P[n, 0], P[n, 1], P[n, 2]
        lower = -np.inf
        for m in range(n_known):
            d = math.sqrt((known[m, 0] - px) ** 2 + (known[m, 1] - py) ** 2
                          + (known[m, 2] - pz) ** 2)
            if known[m, 3] - d > lower:
                lower = known[m, 3] - d
        if lower >= limits[n]:
            out[n] = lower
            continue
        _closest_one(px, py, pz, abc, spheres, grid, tri_start, tri_ids, best)
        out[n] = _side(px, py, pz, best, pseudo)
        known[head, 0], known[head, 1], known[head, 2], known[head, 3] = px, py, pz, out[n]
        head = (head + 1) % recent
        n_known = min(n_known + 1, recent)
    return out


@njit(cache=True, fastmath=False)
def mean_normals(found, centroids, weighted, pseudo, grid, cen_start, cen_ids, radius,
                 vf_start, vf_ids, face_vertices):
    """(N, 3): the area-weighted mean face normal over each nearest point's sheet: the faces
    whose centroids lie within ``radius`` of it, reached from its nearest face through such
    faces sharing a vertex; the nearest face's own where none is (objects/mesh_sheet.py)."""
    ox, oy, oz, h = grid[0], grid[1], grid[2], grid[3]
    nx, ny, nz = int(grid[4]), int(grid[5]), int(grid[6])
    reach = int(math.ceil(radius / h))
    T = centroids.shape[0]
    # per face, the point (n + 1) whose ball holds it, and whose sheet has reached it:
    # stamps, so that nothing is cleared between points (allocated per call: measured, as
    # fast as arrays kept between calls)
    ball = np.zeros(T, np.int64)
    seen = np.zeros(T, np.int64)
    stack = np.empty(T, np.int64)
    out = np.empty((found.shape[0], 3))
    for n in range(found.shape[0]):
        stamp = n + 1
        qx, qy, qz = found[n, 2], found[n, 3], found[n, 4]
        i, j, k = int(math.floor((qx - ox) / h)), int(math.floor((qy - oy) / h)), \
            int(math.floor((qz - oz) / h))
        for a in range(max(i - reach, 0), min(i + reach, nx - 1) + 1):
            for b in range(max(j - reach, 0), min(j + reach, ny - 1) + 1):
                for c in range(max(k - reach, 0), min(k + reach, nz - 1) + 1):
                    cell = (a * ny + b) * nz + c
                    for m in range(cen_start[cell], cen_start[cell + 1]):
                        f = cen_ids[m]
                        d = math.sqrt((centroids[f, 0] - qx) ** 2 + (centroids[f, 1] - qy) ** 2
                                      + (centroids[f, 2] - qz) ** 2)
                        if d <= radius:
                            ball[f] = stamp
        t = int(found[n, 1])
        seen[t] = stamp
        stack[0] = t
        top = 1
        sx = sy = sz = 0.0
        while top > 0:
            top -= 1
            f = stack[top]
            if ball[f] == stamp:  # the nearest face counts only when in the ball
                sx += weighted[f, 0]
                sy += weighted[f, 1]
                sz += weighted[f, 2]
            for e in range(3):
                v = face_vertices[f, e]
                for m in range(vf_start[v], vf_start[v + 1]):
                    g = vf_ids[m]
                    if ball[g] == stamp and seen[g] != stamp:
                        seen[g] = stamp
                        stack[top] = g
                        top += 1
        norm = math.sqrt(sx * sx + sy * sy + sz * sz)
        if norm == 0.0:  # no face in the ball: the nearest face's own normal
            sx, sy, sz, norm = pseudo[t, 0, 0], pseudo[t, 0, 1], pseudo[t, 0, 2], 1.0
        out[n, 0], out[n, 1], out[n, 2] = sx / norm, sy / norm, sz / norm
    return out


def signed(mesh: MeshLookup, p) -> np.ndarray:
    """mesh.signed(p), compiled."""
    m = packed(mesh)
    P = np.ascontiguousarray(np.asarray(p, float).reshape(-1, 3))
    return signs(P, closest_many(P, m.abc, m.spheres, m.grid, m.tri_start, m.tri_ids), m.pseudo)


def signed_above_limits(mesh: MeshLookup, p, limits, recent: int = 32) -> np.ndarray:
    """signed_above: each point's signed distance, or a lower bound of it at least its
    limit (N,) m where the distances already measured vouch for that."""
    m = packed(mesh)
    P = np.ascontiguousarray(np.asarray(p, float).reshape(-1, 3))
    lim = np.ascontiguousarray(np.broadcast_to(np.asarray(limits, float), (len(P),)))
    return signed_above(P, lim, m.abc, m.spheres, m.pseudo, m.grid, m.tri_start, m.tri_ids,
                        int(recent))


def signed_and_normal(mesh: MeshLookup, p, radius: float = NORMAL_RADIUS
                      ) -> tuple[np.ndarray, np.ndarray]:
    """mesh.signed_and_normal(p, radius), compiled."""
    m = packed(mesh)
    P = np.ascontiguousarray(np.asarray(p, float).reshape(-1, 3))
    found = closest_many(P, m.abc, m.spheres, m.grid, m.tri_start, m.tri_ids)
    n = mean_normals(found, m.centroids, m.weighted, m.pseudo, m.grid, m.cen_start, m.cen_ids,
                     float(radius), m.vf_start, m.vf_ids, m.face_vertices)
    return signs(P, found, m.pseudo), n


@njit(cache=True)
def cell_values(table, origin, cell, P, outside):
    """(N,) the value of ``table`` (nx, ny, nz) in the cell of ``cell`` m (its corner at
    ``origin`` (3,)) holding each point P (N, 3), or ``outside`` beyond the table: the
    TruthMesh's local error bound (runtime/truth_checks.py), which numpy's floor, bounds
    test and fancy index cost 80–100 µs a call of a few hundred points."""
    nx, ny, nz = table.shape
    out = np.empty(len(P))
    for i in range(len(P)):
        ix = math.floor((P[i, 0] - origin[0]) / cell)
        iy = math.floor((P[i, 1] - origin[1]) / cell)
        iz = math.floor((P[i, 2] - origin[2]) / cell)
        if 0 <= ix < nx and 0 <= iy < ny and 0 <= iz < nz:
            out[i] = table[ix, iy, iz]
        else:
            out[i] = outside
    return out
