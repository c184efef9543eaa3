"""A triangle mesh's exact nearest points, signed distance and mean normal in numpy and
scipy alone, for the service: the library stores the mesh the verifier judged its grasps
against (databases/models.py ``/object/truth_mesh``), and the service's check asks it what
the verifier asks objects/mesh_truth.py (libigl and trimesh, which the service does not
load).

- Nearest points: candidate triangles from a k-d tree over their centroids — the nearest
  few give an upper bound u of the distance, and a triangle whose centroid lies farther
  than u plus its own radius (its farthest vertex from the centroid) cannot be nearer —
  then the exact point–triangle distance (Ericson, Real-Time Collision Detection §5.1.5)
  of the rest.
- The side: by the angle-weighted pseudo-normal of the nearest feature (face, edge or
  vertex; Bærentzen & Aanæs 2005), exact for a closed, consistently wound mesh; the
  verifier uses the mesh's ray test, which agrees there.
- The normal: the area-weighted mean of the face normals whose centroids lie within 3 mm of
  the nearest point, over the sheet it lies on (objects/mesh_sheet.py), as the verifier's
  ``MeshTruth.normal``.

Object frame, m.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from graspdb.errors import InvalidValueError
from graspdb.validation import as_points

NORMAL_RADIUS = 3e-3  # m: the verifier's mean-normal radius (objects/mesh_truth.py)
FIRST_CANDIDATES = 8  # nearest centroids whose triangles give the first upper bound
MAX_FACES = 1_000_000  # a library's truth mesh at most (the YCB scans have 16k)

# the nearest feature of a triangle (a, b, c): its inside, a vertex, or an edge
FACE, VERT_A, VERT_B, VERT_C, EDGE_AB, EDGE_AC, EDGE_BC = range(7)


def check_mesh(vertices, faces, where: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float, faces (T, 3) int64) if they are a mesh graspdb can use:
    finite vertices within 1 m of the object origin, 1 ≤ T ≤ MAX_FACES triangles whose
    indices lie in [0, V)."""
    V = np.asarray(vertices)
    F = np.asarray(faces)
    if V.ndim != 2 or V.shape[1] != 3 or len(V) < 3 or not np.issubdtype(V.dtype, np.number):
        raise InvalidValueError(f"{where} vertices", f"shape {V.shape}", "a (V, 3) array, V ≥ 3")
    V = V.astype(float)
    if not np.all(np.isfinite(V)) or float(np.abs(V).max()) > 1.0:
        raise InvalidValueError(f"{where} vertices", "non-finite or beyond 1 m",
                                "finite coordinates within 1 m of the object origin (m)")
    if F.ndim != 2 or F.shape[1] != 3 or not 1 <= len(F) <= MAX_FACES \
            or not np.issubdtype(F.dtype, np.integer):
        raise InvalidValueError(f"{where} faces", f"shape {F.shape}, dtype {F.dtype}",
                                f"a (T, 3) integer array, 1 ≤ T ≤ {MAX_FACES}")
    F = F.astype(np.int64)
    if F.min() < 0 or F.max() >= len(V):
        raise InvalidValueError(f"{where} faces", f"indices {F.min()}…{F.max()}",
                                f"vertex indices in [0, {len(V)})")
    return V, F


def closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Nearest points (M, 3) on triangles (a, b, c) (each (M, 3)) to points p (M, 3), and
    which feature of each triangle holds it (M,) (FACE, VERT_*, EDGE_*)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    vc, vb, va = d1 * d4 - d3 * d2, d5 * d2 - d1 * d6, d3 * d6 - d5 * d4
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        s = 1.0 / (va + vb + vc)
    # Ericson's tests in his order: the first region that holds p's projection wins
    regions = [
        (d1 <= 0) & (d2 <= 0),
        (d3 >= 0) & (d4 <= d3),
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),
        (d6 >= 0) & (d5 <= d6),
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),
        (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),
    ]
    codes = [VERT_A, VERT_B, EDGE_AB, VERT_C, EDGE_AC, EDGE_BC]
    feature = np.select(regions, codes, FACE)
    out = a + ab * (vb * s)[:, None] + ac * (vc * s)[:, None]
    for code, q in ((VERT_A, a), (VERT_B, b), (VERT_C, c),
                    (EDGE_AB, a + ab * t_ab[:, None]), (EDGE_AC, a + ac * t_ac[:, None]),
                    (EDGE_BC, b + (c - b) * t_bc[:, None])):
        at = feature == code
        out[at] = q[at]
    return out, feature


class MeshLookup:
    """Nearest points, signed distance (< 0 inside) and mean normals of a triangle mesh
    (vertices (V, 3) m, faces (T, 3), object frame, wound outward)."""

    def __init__(self, vertices, faces):
        self.vertices, faces = check_mesh(vertices, faces)
        # triangles of no area hold no point their edges' neighbours do not (on a closed
        # mesh), and would divide by zero below: left out (``faces`` is the rest)
        tri = self.vertices[faces]
        self.faces = faces[np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]),
                                          axis=1) > 0]
        if len(self.faces) == 0:
            raise InvalidValueError("mesh faces", "no triangle of any area",
                                    "a mesh with at least one non-degenerate triangle")
        tri = self.vertices[self.faces]  # (T, 3, 3)
        self._a, self._b, self._c = (np.ascontiguousarray(tri[:, k]) for k in range(3))
        self.centroids = tri.mean(axis=1)
        self.radii = np.linalg.norm(tri - self.centroids[:, None], axis=2).max(axis=1)
        cross = np.cross(self._b - self._a, self._c - self._a)
        self.areas = 0.5 * np.linalg.norm(cross, axis=1)
        self.face_normals = cross / (2 * self.areas[:, None])

    @cached_property
    def _tree(self):
        """The centroids' k-d tree, built on the first search here (the compiled twin,
        runtime/mesh_kernel.py, has cells of its own and never asks for it)."""
        from scipy.spatial import cKDTree

        return cKDTree(self.centroids)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @cached_property
    def _pseudo_normals(self) -> tuple[np.ndarray, np.ndarray]:
        """Per face, the pseudo-normals of its three vertices and three edges, (T, 3, 3)
        each: a vertex's the angle-weighted sum of its faces' normals, an edge's the sum of
        its two faces' (built on the first signed distance)."""
        F, n = self.faces, self.face_normals
        tri = self.vertices[F]
        vert = np.zeros_like(self.vertices)
        for k in range(3):
            e1 = tri[:, (k + 1) % 3] - tri[:, k]
            e2 = tri[:, (k + 2) % 3] - tri[:, k]
            cos = np.einsum("ij,ij->i", e1, e2) / np.maximum(
                np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1), 1e-300)
            np.add.at(vert, F[:, k], np.arccos(np.clip(cos, -1, 1))[:, None] * n)
        edges = np.sort(np.stack([F[:, [0, 1]], F[:, [0, 2]], F[:, [1, 2]]], axis=1), axis=2)
        _, inverse = np.unique(edges.reshape(-1, 2), axis=0, return_inverse=True)
        inverse = inverse.ravel()
        summed = np.zeros((inverse.max() + 1, 3))
        np.add.at(summed, inverse, np.repeat(n, 3, axis=0))
        return vert[F], summed[inverse].reshape(-1, 3, 3)  # edges AB, AC, BC

    def closest(self, p) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Distance (N,) m, nearest face (N,), nearest point (N, 3) and its feature (N,)."""
        P = as_points(p)
        if len(P) == 0:
            return np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0, np.int64)
        k = min(FIRST_CANDIDATES, self.n_faces)
        _, first = self._tree.query(P, k=k)
        first = first.reshape(len(P), k)
        owner = np.repeat(np.arange(len(P)), k)
        q, _ = closest_on_triangles(P[owner], self._a[first.ravel()], self._b[first.ravel()],
                                    self._c[first.ravel()])
        upper = np.linalg.norm(q - P[owner], axis=1).reshape(len(P), k).min(axis=1)
        # every triangle that can be nearer than ``upper``: its centroid within upper + its
        # radius (the largest radius first, a triangle's own below)
        lists = self._tree.query_ball_point(P, upper + self.radii.max() + 1e-12)
        sizes = np.array([len(x) for x in lists])
        owner = np.repeat(np.arange(len(P)), sizes)
        cand = np.concatenate([np.asarray(x, np.int64) for x in lists])
        keep = np.linalg.norm(self.centroids[cand] - P[owner], axis=1) \
            <= upper[owner] + self.radii[cand] + 1e-12
        owner, cand = owner[keep], cand[keep]
        q, feature = closest_on_triangles(P[owner], self._a[cand], self._b[cand],
                                          self._c[cand])
        dist = np.linalg.norm(q - P[owner], axis=1)
        # per point, its nearest candidate: sort by (point, distance), take each first
        order = np.lexsort((dist, owner))
        first_of = order[np.r_[0, np.flatnonzero(np.diff(owner[order])) + 1]]
        return dist[first_of], cand[first_of], q[first_of], feature[first_of]

    def signed(self, p) -> np.ndarray:
        """Signed distance (N,) m, < 0 inside: the side by the nearest feature's
        pseudo-normal."""
        P = as_points(p)
        return self._signed(P, *self.closest(P))

    def _signed(self, P, dist, face, q, feature) -> np.ndarray:
        vert, edge = self._pseudo_normals
        n = self.face_normals[face].copy()
        for code, col, table in ((VERT_A, 0, vert), (VERT_B, 1, vert), (VERT_C, 2, vert),
                                 (EDGE_AB, 0, edge), (EDGE_AC, 1, edge), (EDGE_BC, 2, edge)):
            at = feature == code
            n[at] = table[face[at], col]
        side = np.einsum("ij,ij->i", P - q, n)
        return np.where(side < 0, -dist, dist)

    def normal(self, p, radius: float = NORMAL_RADIUS) -> np.ndarray:
        """Outward unit normals (N, 3) at points near the mesh: the area-weighted mean of
        the face normals whose centroids lie within ``radius`` m of each nearest point, over
        the nearest face and those connected to it within that ball (one sheet:
        objects/mesh_sheet.py)."""
        _, face, q, _ = self.closest(p)
        return self._normal(face, q, radius)

    def signed_and_normal(self, p, radius: float = NORMAL_RADIUS
                          ) -> tuple[np.ndarray, np.ndarray]:
        """``signed(p)`` and ``normal(p, radius)`` from one nearest-point search."""
        P = as_points(p)
        found = self.closest(P)
        return self._signed(P, *found), self._normal(found[1], found[2], radius)

    def _normal(self, face, q, radius) -> np.ndarray:
        from graspdb.objects.mesh_sheet import sheet_normals

        start, ids, merged = self._sheet
        return sheet_normals(face, self._tree.query_ball_point(q, radius), merged, start, ids,
                             self.weighted_normals)

    @cached_property
    def weighted_normals(self) -> np.ndarray:
        """(T, 3) area × face normal: the terms of every mean normal."""
        return self.face_normals * self.areas[:, None]

    @cached_property
    def _sheet(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """objects.mesh_sheet.vertex_faces of the faces kept: which faces share a vertex."""
        from graspdb.objects.mesh_sheet import vertex_faces

        return vertex_faces(self.vertices, self.faces)
