"""The service check's forces: one LP (graspdb/balance.py) for the minimal-Σ|τ| contact
forces that hold the designed load inside the friction cones and the torque and force
limits, each finger pushing at least the least normal force, and, with the all_loads
margin, forces that hold the weight along ±x, ±y, ±z (the certificates the verifier
checks). Object frame, SI units; highspy (HiGHS) on the first call."""

from __future__ import annotations

import numpy as np

from graspdb.hands.model import HandModel
from graspdb.lp import FAST_OPTIONS
from graspdb.runtime.hand_chain import point_jacobians

CUT_ROUNDS = 6  # LPs at most per check: forces beyond f_max cut off by tangent planes


def holding_forces(hand: HandModel, hp, pts: np.ndarray, n: np.ndarray, s, loads,
                   deadline: float | None = None, warm=None):
    """(the designed load's LP result (graspdb.balance), the axis loads' forces (6, F, 3) N
    or None, the failure ("balance", "all_loads") or None) for contacts ``pts`` (F, 3) m
    with outward normals ``n`` (F, 3) of the hand at ``hp``'s frames, under the check's
    settings ``s`` (runtime.sample_check.CheckSettings) and load wrenches ``loads`` (the
    designed one first). The result's ``timed_out`` says the deadline stopped it."""
    from graspdb.balance import gravity_balance_loads_cut
    from graspdb.quality import friction_cone_edges_many

    f_max = hand.max_contact_force
    # a 32-sided pyramid inside the cone of μ(1 − m_μ), turned as the program turns its 8
    # sides, every fourth of its edges being one of them: within 0.5 % of the cone, and the
    # forces of a grasp the program found stay inside it, wherever they lie on its cones
    cones = friction_cone_edges_many(-n, s.mu * (1 - s.friction_margin), 4 * s.cone_sides,
                                     np.asarray(hp.tangent_hints, float).reshape(-1, 3))
    jac = point_jacobians(hand, hp, [c.link for c in hand.contacts], pts)
    f_min = s.min_normal_force_ratio * f_max
    # The LP bounds Σ of a finger's edge coefficients, which is ‖f‖ only for a force along
    # one edge; bounding it by f_max / cos(cone half angle) lets every force with ‖f‖ ≤
    # f_max in, and ‖f‖ ≤ f_max is then checked exactly, as the verifier does
    f_lp = f_max * np.sqrt(1 + (s.mu * (1 - s.friction_margin)) ** 2)

    def within(forces) -> bool:
        return bool(np.max(np.linalg.norm(forces, axis=-1)) <= f_max * (1 + 1e-3))

    # the minimal-torque forces may go beyond f_max, where other forces may not: each such
    # force is cut off by the tangent plane of ‖f‖ ≤ f_max in its direction and its load
    # solved again (that load's block alone). Without the cuts, 57 of 107 stored grasps of
    # the default Barrett library (planned for all six loads, near f_max) failed here; with
    # them 0 do. Every answer is still checked exactly (``within``). The axis loads are
    # certificates: any forces that hold them, the least total grip, not the least torques
    res, _ = gravity_balance_loads_cut(pts, cones, jac, hand.tau_max, f_lp, np.array(loads),
                                       s.torque_length, f_max, CUT_ROUNDS,
                                       min_normal_force=f_min, lp_options=FAST_OPTIONS,
                                       deadline=deadline, warm=warm, certificates=True)
    lp, axis = res[0], res[1:]
    if lp.timed_out:
        return lp, None, None
    if not lp.feasible or not within(lp.forces):
        # with the axis loads in the same LP, infeasible means "not all of them"
        return lp, None, "all_loads" if axis and not lp.feasible else "balance"
    if axis:
        if not all(within(a.forces) for a in axis):
            return lp, None, "all_loads"
        return lp, np.array([a.forces for a in axis]), None
    return lp, None, None
