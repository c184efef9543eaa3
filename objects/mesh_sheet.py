"""A mesh's normal at a point: the mean over the sheet of surface the point lies on.

A scan's facets are noisy, so the true normal at a contact is the area-weighted mean of
the face normals near it (within ``NORMAL_RADIUS`` = 3 mm), not one facet's. But a ball of
3 mm also holds the other side of a thin wall or of a can's rolled rim, whose normals point
the other way: their mean is no normal of either side (on the YCB mug, 11 % of surface
samples got a "normal" more than 90° from their own facet's). So the mean is taken over
the faces within the ball that are connected to the nearest face through faces within
the ball (sharing a vertex): the sheet the point is on. A convex edge's or a concave
corner's two faces are one sheet and stay in the mean; the far side of a wall thinner than
the ball is not, unless the wall's edge lies within the ball too.

Measured on the full nightly's 24 libraries (4105 stored grasps, all verified with the
ball's mean): 161 fail the sheet's `truth_normal` or `truth_force_closure`, all on the
Barrett's YCB soup can (80 of 331, at its lid's recessed rim) and mug (52 of 174) and the
iCub's mug (29 of 117). In MuJoCo (``graspdb validate``, 2026-12-24) the Barrett's refused
ones held the designed load in 78 % and 63 %, the rest in 92 % and 91 %.

numpy only: the verifier's MeshTruth (objects/mesh_truth.py) and the service's
MeshLookup (objects/mesh_lookup.py) both call ``sheet_normals``; runtime/mesh_kernel.py is
its compiled twin. Object frame, m.
"""

from __future__ import annotations

import numpy as np


def vertex_faces(vertices: np.ndarray, faces: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSR (start (V' + 1,), face ids) of the faces at each vertex, vertices at the same
    position merged first (a scan's seams repeat vertices), and the faces' merged vertex
    ids (T, 3)."""
    _, merged = np.unique(np.asarray(vertices, float), axis=0, return_inverse=True)
    F = merged.ravel()[np.asarray(faces, np.int64)]
    order = np.argsort(F.ravel(), kind="stable")
    start = np.zeros(int(merged.max(initial=-1)) + 2, np.int64)
    np.add.at(start, F.ravel() + 1, 1)
    return np.cumsum(start), (order // 3).astype(np.int64), F


def sheet_normals(roots: np.ndarray, balls, faces_merged: np.ndarray, vf_start: np.ndarray,
                  vf_ids: np.ndarray, weighted: np.ndarray) -> np.ndarray:
    """(N, 3) unit normals: per point, the area-weighted mean face normal (``weighted``
    (T, 3) = area × normal) over the faces of its ``balls`` (N lists of face ids whose
    centroids lie within the radius) reached from its nearest face ``roots`` (N,) through
    faces of the ball that share a vertex; the nearest face's own where none is. The root
    counts only when it is in the ball, so that which of two faces meeting at the nearest
    point is called nearest does not matter."""
    out = np.empty((len(roots), 3))
    for i, (root, ball) in enumerate(zip(roots, balls)):
        inside = set(int(f) for f in ball)
        root = int(root)
        seen, stack, kept = {root}, [root], [root] if root in inside else []
        while stack:
            f = stack.pop()
            for v in faces_merged[f]:
                for g in vf_ids[vf_start[v]:vf_start[v + 1]]:
                    g = int(g)
                    if g in inside and g not in seen:
                        seen.add(g)
                        stack.append(g)
                        kept.append(g)
        s = weighted[np.asarray(kept, np.int64)].sum(axis=0) if kept else weighted[root]
        out[i] = s / np.linalg.norm(s)
    return out
