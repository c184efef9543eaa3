"""Choose stored grasps for one query and express them in the query's frame; numpy only.

Frames: a library holds grasps in the object frame; the query gives the object pose
T = (R, t), object frame → query frame ("world"). A point x_o maps to R x_o + t, a direction
or force to R v, a palm orientation q_palm to q ⊗ q_palm (R R_palm). Constraints are tested
in the object frame instead, by moving the plane and the cone axis there (Rᵀ n, Rᵀ a): one
matrix-vector product per constraint over all N grasps, rather than transforming every hand
point of every grasp.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from graspdb.runtime.library_index import ORIGIN, LoadedLibrary
from graspdb.runtime.query import Query, QueryError

__all__ = ["ORIGIN", "RigidPose", "Selection", "grasp_json", "pose_matrix", "rigid_pose",
           "select"]
_TOL = 1e-9  # m or cos: rounding, not a physical margin


def _left_product(q) -> np.ndarray:
    """(4, 4) L with L @ p = q ⊗ p (Hamilton product, x y z w): R(q ⊗ p) = R(q) R(p)."""
    x, y, z, w = q
    return np.array([[w, -z, y, x], [z, w, -x, y], [-y, x, w, z], [-x, -y, -z, w]])


@dataclass(frozen=True, eq=False)
class RigidPose:
    """A pose, frame A → frame B: R (3, 3), t (3,) m, q (4,) the unit quaternion x y z w of R,
    and L (4, 4), the left product by q (so that orientations compose without matrices)."""

    R: np.ndarray
    t: np.ndarray
    q: tuple[float, float, float, float]
    L: np.ndarray


def rigid_pose(position, quaternion_xyzw) -> RigidPose:
    """The RigidPose of position (3,) m and a (near-)unit quaternion x y z w (normalised).

    Plain Python arithmetic for one pose: a batched numpy conversion costs more in call
    overhead than these 9 products (same formula as runtime.rotations.quat_to_matrix)."""
    x, y, z, w = (float(v) for v in quaternion_xyzw)
    n = (x * x + y * y + z * z + w * w) ** 0.5
    x, y, z, w = x / n, y / n, z / n, w / n
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    return RigidPose(R, np.array(position, dtype=float), (x, y, z, w), _left_product((x, y, z, w)))


def pose_matrix(position, quaternion_xyzw) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), t (3,)) of a pose given as position (3,) m and a unit quaternion x y z w."""
    p = rigid_pose(position, quaternion_xyzw)
    return p.R, p.t


@dataclass(frozen=True, eq=False)
class Selection:
    """The chosen rows (best first) and how they were chosen.

    removed: constraint name → grasps it rules out on its own (of n_stored); distance (N,)
    palm-pose score in m (None without a palm pose); clearance (N,) m lowest hand point above
    the plane (None without a plane); approach_angle (N,) rad palm normal to the cone axis.
    """

    rows: np.ndarray
    n_stored: int
    n_feasible: int
    removed: dict
    ranking: str
    distance: np.ndarray | None = None
    position_distance: np.ndarray | None = None
    angle_distance: np.ndarray | None = None
    clearance: np.ndarray | None = None
    approach_angle: np.ndarray | None = None


def _diverse(order: np.ndarray, cluster: np.ndarray, n: int) -> np.ndarray:
    """The first n of ``order`` visiting clusters round robin: the best of each cluster, then
    the second best of each, … (unclustered grasps, label −1, count as clusters of one)."""
    if n == 1 or len(order) <= 1:
        return order[:n]
    labels = cluster[order]
    labels = np.where(labels < 0, -1 - np.arange(len(order)), labels)  # −1: each its own
    by_label = np.argsort(labels, kind="stable")  # rank order kept inside each cluster
    sorted_labels = labels[by_label]
    starts = np.flatnonzero(np.r_[True, sorted_labels[1:] != sorted_labels[:-1]])
    within = np.arange(len(order)) - np.repeat(starts, np.diff(np.r_[starts, len(order)]))
    occurrence = np.empty(len(order), np.int64)
    occurrence[by_label] = within
    return order[np.lexsort((np.arange(len(order)), occurrence))[:n]]


def select(lib: LoadedLibrary, pose: RigidPose, query: Query) -> Selection:
    """Rows of ``lib`` satisfying the query's constraints for the object ``pose``, ranked."""
    R, t = pose.R, pose.t
    N = lib.n_grasps
    feasible = np.ones(N, bool)
    removed: dict = {}
    extra: dict = {}
    plane, cone, palm = query.support_plane, query.approach_cone, query.palm_pose
    if query.require_sim:
        if lib.sim_held is None:
            raise QueryError("not_validated", f"{lib.hand}/{lib.object} has no physics "
                             "validation (/physics); run `graspdb validate` on "
                             f"{lib.path}, or query without require_sim")
        removed["require_sim"] = int(N - lib.sim_held.sum())
        feasible &= lib.sim_held
    if plane is not None:
        n_w = np.asarray(plane.normal)
        offset = float(n_w @ (t - np.asarray(plane.point)))  # height of the object origin
        # n·x − r of every hand point and sphere: one product of (Rᵀn, 1) with the columns
        heights = np.append(R.T @ n_w, 1.0) @ lib.hand_columns.reshape(4, -1)
        clearance = heights.reshape(-1, N).min(axis=0) + offset
        ok = clearance >= plane.clearance - _TOL
        removed["support_plane"] = int(N - ok.sum())
        feasible &= ok
        extra["clearance"] = clearance
    if cone is not None:
        cos = lib.approach @ (R.T @ np.asarray(cone.axis))
        ok = cos >= np.cos(cone.half_angle) - _TOL
        removed["approach_cone"] = int(N - ok.sum())
        feasible &= ok
        extra["approach_angle"] = np.arccos(np.clip(cos, -1.0, 1.0))
    idx = np.flatnonzero(feasible)
    if palm is not None:
        # the target palm pose in the object frame (q⁻¹ ⊗ q_palm); distances are
        # frame-invariant
        q_o = pose.L.T @ np.asarray(palm.quaternion_xyzw)  # L(q)ᵀ = L(q⁻¹) for a unit q
        d = lib.palm_columns - (R.T @ (np.asarray(palm.position) - t))[:, None]
        dpos = np.sqrt((d * d).sum(axis=0))
        dang = 2.0 * np.arccos(np.clip(np.abs(lib.palm_quaternion @ q_o), 0.0, 1.0))
        distance = dpos + palm.rotation_weight * dang
        # n = 1 needs the nearest only: argmin is linear, a sort is not
        order = idx[[int(np.argmin(distance[idx]))]] if query.n == 1 and len(idx) else \
            idx[np.argsort(distance[idx], kind="stable")]
        ranking = "palm_distance"
        extra.update(distance=distance, position_distance=dpos, angle_distance=dang)
    elif query.seed is not None:
        # a reproducible draw from the library's own grasps: another seed, another grasp
        order = np.random.default_rng(query.seed).permutation(idx)
        ranking = "seeded_random"
    else:
        order = lib.order if len(idx) == N else lib.order[feasible[lib.order]]
        ranking = lib.ranking
    rows = _diverse(order, lib.cluster, query.n)
    return Selection(rows, N, len(idx), removed, ranking, **extra)


def _opt(a: np.ndarray | None, i: int):
    """A float for JSON; None for a missing array or a non-finite value (JSON has no NaN)."""
    if a is None:
        return None
    v = float(a[i])
    return v if np.isfinite(v) else None


@lru_cache(maxsize=64)
def _template(fingers: tuple[str, ...]) -> str:
    """printf template of a grasp's pose-dependent JSON fields for these fingers.

    %.12g (12 significant digits: 1 pm at 1 m) instead of json's shortest round-trip repr,
    which costs twice as much per float; the values are finite by construction (verified
    grasps, a validated pose), so no NaN or inf can reach it."""
    v = "[%.12g, %.12g, %.12g]"
    contacts = ", ".join(f'{{"finger": {json.dumps(f).replace("%", "%%")}, "point_m": {v}, '
                         f'"normal": {v}, "force_N": {v}}}' for f in fingers)
    return (f'"palm_position_m": {v}, "palm_quaternion_xyzw": [%.12g, %.12g, %.12g, %.12g], '
            f'"contacts": [{contacts}]')


def grasp_json(lib: LoadedLibrary, sel: Selection, pose: RigidPose) -> list[str]:
    """The reply's grasp objects for ``sel.rows`` as JSON texts, in the query frame: the
    pose-dependent fields formatted here, joined to the grasp's precomputed static_json."""
    rows = sel.rows
    k = len(rows)
    if k == 0:
        return []
    R, t = pose.R, pose.t
    qw = lib.palm_quaternion[rows] @ pose.L.T  # (k, 4): q_object ⊗ q_palm
    qw *= np.where(qw[:, 3:] < 0, -1.0, 1.0)  # one sign per rotation: w ≥ 0
    contacts = np.stack([lib.contact_points[rows] @ R.T + t, lib.contact_normals[rows] @ R.T,
                         lib.contact_forces[rows] @ R.T], axis=2)  # (k, F, 3, 3)
    values = np.concatenate([lib.palm_position[rows] @ R.T + t, qw,
                             contacts.reshape(k, -1)], axis=1).tolist()
    template = _template(lib.finger_names)
    out = []
    for j, i in enumerate(rows.tolist()):
        metrics = json.dumps({
            "palm_distance_m": _opt(sel.distance, i),
            "palm_position_distance_m": _opt(sel.position_distance, i),
            "palm_angle_distance_rad": _opt(sel.angle_distance, i),
            "plane_clearance_m": _opt(sel.clearance, i),
            "approach_angle_rad": _opt(sel.approach_angle, i)})
        out.append("{" + lib.static_json[i] + ", " + template % tuple(values[j]) + ", "
                   + metrics[1:])
    return out
