"""A mesh as ground truth for the verifier: signed distance positive outside, exact nearest
triangles from a tree built once per mesh (graspdb/mesh_distance.py)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import trimesh

from graspdb.mesh_distance import MeshDistance
from graspdb.validation import as_points


@dataclass(frozen=True, eq=False)
class MeshTruth:
    """Signed distance (m) to a watertight mesh in the object frame: < 0 inside."""

    mesh: trimesh.Trimesh
    source: str = ""

    @cached_property
    def distance(self) -> MeshDistance:
        """The mesh's nearest-triangle tree, built on first use (about 15 ms for 16k faces)."""
        return MeshDistance(self.mesh)

    def signed_distance(self, p) -> np.ndarray:
        return self.distance.signed(p)

    def normal(self, p, radius: float = 0.003) -> np.ndarray:
        """Outward unit normals (N, 3) of the mesh at points p near it: the area-weighted
        mean of the face normals within ``radius`` m of the nearest surface point, over the
        sheet the point lies on (objects/mesh_sheet.py: a scan's facets are noisy, one
        facet's normal is not the surface's, and the far side of a thin wall is not this
        side's)."""
        from graspdb.objects.mesh_sheet import sheet_normals

        p = as_points(p)
        _, tri, closest = self.distance.closest(p)
        tree, (start, ids, merged), weighted = self._sheets
        return sheet_normals(tri, tree.query_ball_point(closest, radius), merged, start, ids,
                             weighted)

    @cached_property
    def _sheets(self):
        """The face centroids' k-d tree, the faces at each vertex, area × face normal."""
        from scipy.spatial import cKDTree

        from graspdb.objects.mesh_sheet import vertex_faces

        m = self.mesh
        return (cKDTree(m.triangles_center), vertex_faces(m.vertices, m.faces),
                m.face_normals * m.area_faces[:, None])


def approximate_signed_distance(mesh: trimesh.Trimesh, p, samples: int = 50_000,
                                seed: int = 0) -> np.ndarray:
    """Signed distance (N,) (m, > 0 outside) to the nearest of ``samples`` surface samples,
    the sign from the mesh's inside test (watertight) or the sample's face normal. Within
    about half the samples' spacing (≈ 0.5 mm on a can) of the exact one and some 10× faster
    than trimesh's point-to-triangle search: for labels that need a side and a rough
    distance, not the verifier's truth."""
    from scipy.spatial import cKDTree

    p = as_points(p)
    pts, face = trimesh.sample.sample_surface(mesh, samples, seed=seed)
    d, k = cKDTree(pts).query(p, workers=-1)
    return np.where(inside_mesh(mesh, p, pts[k], mesh.face_normals[face[k]]), -d, d)


def inside_mesh(mesh: trimesh.Trimesh, p: np.ndarray, anchors: np.ndarray,
                normals: np.ndarray) -> np.ndarray:
    """Which of the points p (N, 3) are inside ``mesh``: its own inside test when it is
    watertight, else the side of each point's nearest surface point ``anchors`` (N, 3)
    that its face normal ``normals`` (N, 3) says."""
    if mesh.is_watertight:
        return mesh.contains(p)
    return np.einsum("ij,ij->i", p - anchors, normals) < 0
