"""Exact point-to-mesh distance over a bounding-volume tree built once per mesh (libigl).

trimesh's ``proximity.closest_point`` gathers candidate triangles from an r-tree of their
bounding boxes and is not exact: on the shared YCB scans and the duck it missed the nearest
triangle by up to 15 µm (against a search over every triangle), and it took 5–21× the time
of libigl's AABB tree on the same points (bench/mesh_distance.py). The verifier asks a mesh
for distances several times per grasp, so the tree is built once and kept.

The side of a point (inside or outside) stays the mesh's own test (``trimesh.Trimesh.contains``,
a ray test), as trimesh's ``signed_distance`` did: only the distance changes.
"""

from __future__ import annotations

import numpy as np

from graspdb.errors import InvalidValueError
from graspdb.validation import as_points


class MeshDistance:
    """Nearest points of a triangle mesh (vertices and faces in one frame, m).

    ``closest(p)`` → (distance (N,), face index (N,), nearest point (N, 3));
    ``signed(p)`` → signed distance (N,), < 0 inside (the mesh's ``contains``).
    Pickles as its mesh: the tree is rebuilt where it is unpickled.
    """

    def __init__(self, mesh):
        import igl

        self.mesh = mesh
        self._V = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
        self._F = np.ascontiguousarray(mesh.faces, dtype=np.int64)
        if len(self._F) == 0:
            raise InvalidValueError("mesh", "no triangles", "a mesh of at least one triangle")
        self._tree = igl.AABB()
        self._tree.init(self._V, self._F)

    def __reduce__(self):
        return (MeshDistance, (self.mesh,))

    def closest(self, p) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unsigned distance (N,) m, the nearest face (N,) and nearest point (N, 3)."""
        return self._closest(_points(p))

    def signed(self, p) -> np.ndarray:
        """Signed distance (N,) m: > 0 outside, < 0 inside by the mesh's own inside test."""
        P = _points(p)
        d = self._closest(P)[0]
        return np.where(self.mesh.contains(P), -d, d) if len(P) else d

    def _closest(self, P: np.ndarray):
        if len(P) == 0:
            return np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 3))
        sq, face, point = self._tree.squared_distance(self._V, self._F, P)
        return np.sqrt(np.maximum(sq, 0.0)), face, point


def _points(p) -> np.ndarray:
    """(N, 3) finite points, C-contiguous float64 as libigl takes them (checked once)."""
    return np.ascontiguousarray(as_points(p), dtype=np.float64)
