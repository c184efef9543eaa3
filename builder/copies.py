"""Copies among a library's verified grasps: one start that holds in several (μ, weight)
cells is stored once per cell, and the continuation from the easier cell often returns the
very same grasp (the full nightly bench of 2026-12-24: 3067 distinct palm poses among 4105
rows; the iCub's banana 105 among 283). The verified count is of trials; this counts
grasps."""

from __future__ import annotations

import numpy as np

#: grasps this close are one: palm position (m), 0.1 m per unit of quaternion, 0.01 m/rad
#: of every joint, Euclidean. The solver's copies agree to far below this; two grasps a
#: solver found apart differ by far more
COPY_TOL = 1e-6


def copy_groups(palm_position, palm_quaternion_xyzw, joint_positions,
                tol: float = COPY_TOL) -> np.ndarray:
    """(N,) int: the group of each grasp, grasps within ``tol`` of each other (transitively)
    in one group, groups numbered from 0 by their first row. Position (N, 3) m, quaternion
    (N, 4) x y z w (q and −q alike), joints (N, J) rad."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    p = np.asarray(palm_position, float).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(0, int)
    q = np.asarray(palm_quaternion_xyzw, float).reshape(len(p), 4)
    th = np.asarray(joint_positions, float).reshape(len(p), -1)
    q = q * np.where(q[:, 3:] < 0, -1.0, 1.0)  # one sign per rotation (w ≥ 0)
    pairs = cKDTree(np.hstack([p, 0.1 * q, 0.01 * th])).query_pairs(tol, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), (len(p), len(p)))
    _, labels = connected_components(graph, directed=False)
    # renumber by first row, so that the numbering does not depend on scipy's
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    return np.argsort(np.argsort(first))[inverse]


def distinct_count(palm_position, palm_quaternion_xyzw, joint_positions,
                   tol: float = COPY_TOL) -> int:
    """How many distinct grasps the rows hold (``copy_groups``)."""
    groups = copy_groups(palm_position, palm_quaternion_xyzw, joint_positions, tol)
    return int(groups.max() + 1) if len(groups) else 0


def first_of_groups(groups) -> np.ndarray:
    """(G,) int: the first row of each copy group (``copy_groups``' numbering, in order) —
    the rows a fit over distinct grasps uses."""
    groups = np.asarray(groups, int)
    _, first = np.unique(groups, return_index=True)
    return first


def table_groups(table, tol: float = COPY_TOL) -> np.ndarray:
    """``copy_groups`` of a GraspTable's rows."""
    J = len(table.joint_names)
    return copy_groups(table.palm_position.reshape(-1, 3),
                       table.palm_quaternion_xyzw.reshape(-1, 4),
                       table.joint_positions.reshape(-1, J), tol)
