"""Sampled grasps in a reply: the query's constraints on a candidate, the grasp's JSON in the
query's frame, and the merge with the stored grasps by palm distance; numpy only.

The service (runtime/service.py) samples only for a query that gives a palm pose and a
sampling budget (``sample_budget_ms``, or ``graspdb serve --sample-budget-ms``), on a library
with a density, and never with ``require_sim`` (a sample was not simulated). Each library's
sampler is built on its first such query (runtime/sampler.py) and kept.
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np

from graspdb.runtime.query import Query
from graspdb.runtime.return_time import DEFAULT_MS
from graspdb.runtime.sampler import (ORIGIN, LibrarySampler, SampledGrasp, SampleStats,
                                     palm_gaps)
from graspdb.runtime.selection import RigidPose

_TOL = 1e-9


class Samplers:
    """Each library's sampler, built once on first use (thread-safe)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._built: dict[str, LibrarySampler] = {}

    def get(self, lib) -> LibrarySampler:
        """The sampler of ``lib`` (ModuleNotFoundError without the sample extra's scipy
        and highspy)."""
        import highspy  # noqa: F401 (the check's LPs: fail here, not mid-query)
        import scipy.spatial  # noqa: F401 (its ε: qhull)

        with self._lock:
            s = self._built.get(lib.path)
            if s is None:
                s = self._built[lib.path] = LibrarySampler.load(lib.path, lib.density)
            return s


def admissible(query: Query, pose: RigidPose, palm_normal):
    """The query's support plane and approach cone as a test of a candidate in the object
    frame: f(points (P, 3), radii (P,), palm quaternion (4,)) -> failing constraint or None
    (the same rules as runtime.selection.select applies to stored grasps)."""
    R, t = pose.R, pose.t
    plane, cone = query.support_plane, query.approach_cone
    normal = np.asarray(palm_normal, float) / np.linalg.norm(palm_normal)
    if plane is not None:
        n_o = R.T @ np.asarray(plane.normal)
        offset = float(np.asarray(plane.normal) @ (t - np.asarray(plane.point)))
    if cone is not None:
        axis_o = R.T @ np.asarray(cone.axis)
        cos_min = np.cos(cone.half_angle)

    def check(points, radii, quat) -> str | None:
        if plane is not None and float(np.min(points @ n_o - radii)) + offset \
                < plane.clearance - _TOL:
            return "support_plane"
        if cone is not None:
            from graspdb.runtime.rotations import quat_to_matrix

            a = quat_to_matrix(np.asarray(quat, float)[None])[0] @ normal
            if float(a @ axis_o) < cos_min - _TOL:
                return "approach_cone"
        return None

    return check


def _finite(v):
    v = float(v)
    return v if np.isfinite(v) else None


def sampled_json(lib, g: SampledGrasp, pose: RigidPose, query: Query) -> tuple[float, str]:
    """(palm distance m, the grasp's JSON object) in the query's frame."""
    R, t = pose.R, pose.t
    q_w = pose.L @ np.asarray(g.quaternion_xyzw)  # q_object ⊗ q_palm
    q_w = q_w if q_w[3] >= 0 else -q_w
    chk = g.check
    palm = query.palm_pose
    q_o = pose.L.T @ np.asarray(palm.quaternion_xyzw)
    dpos, dang = (float(v[0]) for v in palm_gaps(g.position[None],
                                                   np.asarray(g.quaternion_xyzw)[None],
                                                   R.T @ (np.asarray(palm.position) - t), q_o))
    distance = dpos + palm.rotation_weight * dang
    density = lib.density
    loglik = None if density is None else _finite(density.score_grasps(
        g.position[None], np.asarray(g.quaternion_xyzw)[None], g.theta[None])[0])
    contacts = [{"finger": f, "point_m": (R @ p + t).tolist(), "normal": (R @ n).tolist(),
                 "force_N": (R @ fo).tolist()}
                for f, p, n, fo in zip(lib.finger_names, chk.contact_points,
                                       chk.contact_normals, chk.forces)]
    doc = {"row": None, "origin": ORIGIN, "cluster": -1,
           "joint_positions_rad": dict(zip(lib.joint_names, g.theta.tolist())),
           "torque_objective_Nm": _finite(chk.torque_objective), "epsilon": _finite(chk.epsilon),
           "log_likelihood": loglik,
           "palm_position_m": (R @ g.position + t).tolist(),
           "palm_quaternion_xyzw": q_w.tolist(), "contacts": contacts,
           "palm_distance_m": distance, "palm_position_distance_m": dpos,
           "palm_angle_distance_rad": dang, "plane_clearance_m": None,
           "approach_angle_rad": None,
           "check": {"mu": chk.figures.get("mu"), "weight_N": chk.figures.get("weight_N"),
                     "contact_distance_m": _finite(chk.contact_distance_m),
                     "min_clearance_m": _finite(chk.min_clearance_m),
                     "real_penetration_m": chk.figures.get("real_penetration_m"),
                     "epsilon": _finite(chk.epsilon),
                     "epsilon_cone_sides": chk.figures.get("epsilon_cone_sides"),
                     # on the library's truth mesh (null without one): the contacts'
                     # largest distance to it, the grid's normal from its, the spheres'
                     "truth_contact_distance_m": chk.figures.get("truth_contact_distance_m"),
                     "truth_normal_angle_deg": chk.figures.get("truth_normal_angle_deg"),
                     "truth_min_clearance_m": chk.figures.get("truth_min_clearance_m"),
                     "start": g.kind,
                     "start_row": int(g.anchor_row),
                     "repair_iterations": int(g.repair_iterations)}}
    return distance, json.dumps(doc)


def sampling_budget_ms(lib, query: Query, default_budget_ms: float) -> float:
    """The ms a query may spend sampling on ``lib``; 0 where it does not sample (no palm
    pose, no budget, a library without a density, or require_sim: a sample was not
    simulated)."""
    budget = default_budget_ms if query.sample_budget_ms is None else query.sample_budget_ms
    if query.palm_pose is None or lib.density is None or query.require_sim:
        return 0.0
    return max(float(budget), 0.0)


def sample_for_query(samplers: Samplers, lib, pose: RigidPose, query: Query,
                     default_budget_ms: float, arrived: float | None = None,
                     return_ms: float | None = None):
    """([(palm distance, grasp JSON)], statistics) of new grasps near the query's palm
    pose, or ([], None) where the query does not sample (``sampling_budget_ms``).

    ``arrived``: time.monotonic() when the query reached the service (another process's:
    the clock is the machine's). The budget then counts from there, so the time a query
    waited for a sampling worker, or for its library's sampler to be built, is spent
    from it (``waited_ms``): queued queries get their stored grasps on time instead of
    late, and the answer's way back to the client (``return_ms``, the service's measure:
    runtime/return_time.py; its default before any) too. Without it the budget counts
    from here."""
    budget = sampling_budget_ms(lib, query, default_budget_ms)
    if budget <= 0:
        return [], None
    try:
        sampler = samplers.get(lib)
    except ModuleNotFoundError as exc:  # an installation without the sample extra
        return [], {"budget_ms": budget, "unavailable": f"sampling needs {exc.name}, which "
                    "this installation lacks: pip install 'graspdb[sample]'"}
    waited = 0.0 if arrived is None else max(0.0, (time.monotonic() - arrived) * 1e3)
    # in a worker, the answer's way back to the client comes out of the budget too
    back = (DEFAULT_MS if return_ms is None else float(return_ms)) if arrived is not None \
        else 0.0
    left = budget - waited - back
    kept = {"return_ms": round(back, 3)} if arrived is not None else {}
    if left <= 0:
        return [], {"budget_ms": budget, "waited_ms": round(waited, 3), **kept,
                    **SampleStats().to_dict(),
                    "real_geometry": sampler.geometry_note or "checked",
                    "truth_mesh": sampler.truth is not None}
    palm = query.palm_pose
    p_o = pose.R.T @ (np.asarray(palm.position) - pose.t)
    q_o = pose.L.T @ np.asarray(palm.quaternion_xyzw)  # q_object⁻¹ ⊗ q_palm
    found, stats = sampler.sample(p_o, q_o, query.n, left / 1e3,
                                  np.random.default_rng(query.seed),
                                  admissible(query, pose, sampler.hand.palm_normal),
                                  palm.rotation_weight)
    return [sampled_json(lib, g, pose, query) for g in found], \
        {"budget_ms": budget, "waited_ms": round(waited, 3), **kept, **stats.to_dict(),
         "real_geometry": sampler.geometry_note or "checked",
         # whether samples were checked on the library's mesh (runtime/truth_checks.py)
         "truth_mesh": sampler.truth is not None}
