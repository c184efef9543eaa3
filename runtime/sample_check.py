"""The service's own check of a sampled, repaired grasp, before it is returned.

The offline verifier (builder/verify.py) is the reference; this check applies its rules
with the same functions (graspdb/quality.py) to what the service has in memory — the
library's hand model, its object surface (for a mesh, its distance grid) and, where the
library stores it, the mesh itself (runtime/truth_checks.py: what the verifier asks of the
mesh, asked of it here) — and is stricter where it can be, so that what passes here passes
there (tests/runtime/test_sample_check.py compares the two):

- each contact on the surface (|d| ≤ 0.5 mm, the verifier allows 1); on a library's truth
  mesh within 2.5 mm of it, the grid's normal within 19° of the mesh's (the verifier: 3 mm,
  20°); on a surface fitted to a mesh or cloud without its mesh, away from sharp features
  (the normal turns ≤ 10° within 3 mm: there the fit's normal is not the mesh's, which the
  verifier checks); and on its pad's
  touching side (the pad's support for the surface's normal there within 0.25 mm, its
  normal within 0.01° of the pad's angles and on its face; the verifier allows 0.5 mm,
  1° and 0.5 mm);
- every collision sphere outside the surface (the verifier allows 0.5 mm of overlap) and
  within 0.9 mm of the truth mesh (1 mm), and where the hand's real collision geometry
  can be loaded (its URDF/MJCF and the build extra's loaders) its samples, and its dense
  samples around those near the surface, within 0.9 mm of it (the verifier allows 1 mm;
  the mesh's depths where the grid's could be wrong by enough to matter);
- joints within limits;
- force closure with ε ≥ the library's ε_min, on the program's 8-sided pyramids (inside
  the verifier's 16-sided ones, whose every second edge they are, so a smaller ε), or on
  every second edge of those where that is enough (a smaller ε still: the figure says
  which, ``epsilon_cone_sides``), and on the truth mesh with its normals too
  (``truth_force_closure``), or on a fitted surface without one with every cone narrowed
  for its normal's error (runtime/closure_tests.py ``closure_with_normal_margin``);
- forces that balance the weight in the designed direction, inside cones of μ(1 − m_μ),
  within the torque and force limits, each finger pushing at least the least normal force
  (the minimal-Σ|τ| LP); with the library's ``all_loads`` margin, forces that hold the
  weight along each of ±x, ±y, ±z too (an LP each: the certificate the verifier checks).

In that order, stopping at the first that fails, except that the real links come last: they
reject seldom and cost as much as ε. Given a deadline, the check stops between its steps once
it has passed (the LP at it) and fails with "budget". Object frame, SI units. scipy (qhull)
and highspy (HiGHS) are imported on the first check only: a service that never samples
stays as light as before. Its parts: runtime/surface_calls.py (the surface's methods,
compiled where they can be), runtime/real_links.py (the hand's real links against the
surface), runtime/closure_tests.py (ε's upper bound, a load's reach, the normal margin).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from graspdb.hands.model import HandModel
from graspdb.runtime.check_forces import holding_forces
from graspdb.runtime.closure_tests import (DIRECTIONS, beyond_reach,
                                           closure_with_normal_margin, epsilon_bound)
from graspdb.runtime.hand_chain import chain_points, tangent_basis
from graspdb.runtime.real_links import late, real_penetration
from graspdb.runtime.surface_calls import estimate, near_distance, normal
from graspdb.runtime.truth_checks import (TRUTH_PENETRATION_TOL, truth_clearance,
                                          truth_closure, truth_contacts)

CONTACT_TOL = 5e-4  # m
# m: a contact to where its pad touches for the surface's normal there. The verifier's own
# test (builder/verify.py pad_distance, 0.5 mm) on the same surface, normal and support, so
# the margin is only for rounding, which the Barrett's flat pad (~0.49 m/rad) turns into
# well under a micrometre. At 0.25 mm it refused 69 of 673 converged candidates on the
# default Barrett library, the touch 0.27–0.43 mm off on half of them (d = g/‖∇g‖ has its
# minimum over the pad a little off where the normals oppose); at 0.45 mm, 35, and the
# verifier took all 248 accepted (60 held-out requests, bench/sampler_untimed's, 2026-12-25)
PAD_TOL = 4.5e-4
CLEARANCE_TOL = 1e-6  # m: no overlap beyond the solver's rounding (stored grasps touch at −1e-8)
JOINT_TOL = 1e-6  # rad, as the verifier (IPOPT keeps bounds to about that)
TILT_TOL = 0.01  # deg beyond the pad's touching part (the verifier allows 1°)
NORMAL_SPREAD_DEG = 10.0  # the surface's normal may turn this much within SPREAD_RADIUS
SPREAD_RADIUS = 3e-3  # m around a contact
FACE_TOL = 1e-5  # m beyond the pad's face (the verifier allows 0.5 mm)
FULL_HULL_FACTOR = 6.0  # the full pyramids' qhull against the half's, at most (measured 5)


@dataclass(frozen=True)
class CheckSettings:
    """What a library's grasps were built for (its spec), which a sample must meet too."""

    mu: float
    weight: float  # N
    gravity: tuple[float, float, float] = (0.0, 0.0, -1.0)  # object frame, unit
    friction_margin: float = 0.1
    epsilon_min: float = 0.002
    min_normal_force_ratio: float = 0.3  # the builder's default (builder/margins.py)
    all_loads: bool = False
    torque_length: float = 0.05  # m
    cone_sides: int = 8
    # m, object frame: where the weight acts (the library's /object centre_of_mass_m)
    centre_of_mass: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True, eq=False)
class SampleCheck:
    """The check's verdict and figures; forces (F, 3) N on the object when it passed."""

    ok: bool
    failed: tuple[str, ...]
    contact_points: np.ndarray  # (F, 3) m
    contact_normals: np.ndarray  # (F, 3) outward
    contact_distance_m: float  # max |d| over contacts
    min_clearance_m: float
    epsilon: float
    forces: np.ndarray | None = None
    joint_torques: np.ndarray | None = None
    torque_objective: float = float("nan")
    figures: dict = field(default_factory=dict)
    axis_forces: np.ndarray | None = None  # (6, F, 3) N for the weight along ±x, ±y, ±z


def _normal_spread_deg(surface, pts: np.ndarray, n: np.ndarray, engine: str = "auto") -> float:
    """The largest angle (deg) between a contact's normal and the surface's normals at four
    points SPREAD_RADIUS away on its tangent plane (projected onto the surface)."""
    t1, t2 = tangent_basis(n)
    around = np.concatenate([pts + SPREAD_RADIUS * s * t for t in (t1, t2) for s in (1, -1)])
    around = around - estimate(surface, around, engine)[:, None] * normal(surface, around,
                                                                           engine)
    cos = np.sum(normal(surface, around, engine) * np.tile(n, (4, 1)), axis=1)
    return float(np.degrees(np.arccos(np.clip(cos.min(), -1.0, 1.0))))


def check_sample(hand: HandModel, surface, position, quaternion_xyzw, theta, contact_points,
                 settings: CheckSettings, stop_early: bool = True,
                 geometry=None, engine: str = "auto",
                 deadline: float | None = None, warm=None, truth=None) -> SampleCheck:
    """Check a grasp: palm pose (3,) m, (4,) xyzw and angles θ (nθ,) rad, object frame,
    touching at ``contact_points`` (F, 3) m (runtime.repair.Repaired's). ``geometry``: the
    hand's real collision geometry (hands.real_geometry.HandGeometry), whose samples must
    stay within REAL_TOL of the surface's outside. ``engine``: "numpy" keeps the exact
    distances in numpy, else compiled where it can (runtime.repair.ENGINES).
    ``deadline`` (time.perf_counter() s): the check stops once it has passed — between
    its steps, and the LP at it — and fails with "budget": neither accepted nor refused
    (a query's budget is kept to within one step, the longest about 1 ms). ``warm``: a
    graspdb.lp.WarmStart the force LP starts from and keeps its basis in (the sampler's,
    one per stored grasp). ``truth``: the library's truth mesh (runtime.truth_checks.TruthMesh),
    on which the contacts, spheres and real links are checked as the verifier checks them,
    in place of the rules that distrust a fitted surface (``sharp_contact``,
    ``normal_margin``)."""
    from graspdb.quality import (epsilon_and_facets, ferrari_canny_epsilon,
                                 friction_cone_edges_many, load_wrenches, positively_spans,
                                 primitive_wrenches)

    failed: list[str] = []
    theta = np.asarray(theta, float)
    pts = np.asarray(contact_points, float).reshape(len(hand.contacts), 3)
    d = near_distance(surface, pts, engine)
    d_max = float(np.max(np.abs(d)))
    n = normal(surface, pts, engine)
    truth_figures, n_true = {}, None
    if d_max > CONTACT_TOL:
        failed.append("contact_distance")
    elif truth is not None:
        # the mesh's own distance and normals at the contacts, as the verifier asks them
        code, truth_figures, n_true = truth_contacts(truth, pts, n, engine)
        if code:
            failed.append(code)
    elif getattr(surface, "approximates_truth", False) and \
            _normal_spread_deg(surface, pts, n, engine) > NORMAL_SPREAD_DEG:
        # a contact on a sharp feature (a can's rim): the surrogate's normal there is not
        # the mesh's, which the verifier checks (measured: 6 of 78 Allegro samples on the
        # YCB soup can and mustard bottle failed truth_normal or truth_force_closure)
        failed.append("sharp_contact")
    if failed and stop_early:
        # refused on its contacts alone, before the hand's points and spheres: 30 % of the
        # candidates on the YCB soup can end here (its rim), at 0.09 ms instead of 0.57
        # (the iCub and the Barrett, 60 held-out requests, 2026-12-24)
        return SampleCheck(False, tuple(failed), pts, n, d_max, float("inf"), float("nan"))
    hp = chain_points(hand, position, quaternion_xyzw, theta, jacobians=False)
    for j, c in enumerate(hand.contacts):
        R, o = (np.asarray(v, float) for v in hp.link_frames[c.link])
        nu = -(n[j] @ R)
        touch = R @ c.pad.support(nu)[0] + np.ravel(o)
        if np.linalg.norm(touch - pts[j]) > PAD_TOL or c.pad.tilt_excess_deg(nu)[0] > TILT_TOL \
                or not c.pad.on_face(c.pad.support(nu), FACE_TOL)[0]:
            failed.append("pad_contact")
            break
    centres = np.array(hp.sphere_centers, float).reshape(-1, 3)
    radii = np.array([s.radius for s in hand.spheres])
    est = estimate(surface, centres, engine) if len(centres) else np.zeros(0)
    near = est - radii < 0.01
    clear = float("inf")
    if np.any(near):  # far spheres cannot touch; the exact distance only for the near ones
        clear = float(np.min(near_distance(surface, centres[near], engine) - radii[near]))
    if clear < -CLEARANCE_TOL:
        failed.append("penetration")
    if truth is not None and len(centres):
        # the verifier's truth_penetration; the grid's clearance above stays the program's
        truth_figures["truth_min_clearance_m"] = gap = truth_clearance(
            truth, centres, est, radii, engine)
        if gap < -TRUTH_PENETRATION_TOL:
            failed.append("truth_penetration")
    lo = np.array([j.lower for j in hand.revolute_joints])
    hi = np.array([j.upper for j in hand.revolute_joints])
    free = np.array([j.held_at is None for j in hand.revolute_joints])
    if np.any(free & ((theta < lo - JOINT_TOL) | (theta > hi + JOINT_TOL))):
        failed.append("joint_limit")

    def stopped(eps_now: float) -> SampleCheck:
        """Past the deadline: neither accepted nor refused ("budget", after any failure)."""
        return SampleCheck(False, (*failed, "budget"), pts, n, d_max, clear, eps_now)

    if late(deadline) and not (failed and stop_early):
        return stopped(float("nan"))
    s = settings
    # the designed load and, with the all_loads margin, the weight along each of ±x, ±y,
    # ±z: one LP below (blocks per load), the axis forces being the certificate the
    # verifier checks (builder/verify.py _axis_certificate)
    dirs = [np.asarray(s.gravity, float)]
    if s.all_loads and s.weight > 0:
        dirs += list(np.vstack([np.eye(3), -np.eye(3)]))
    loads = load_wrenches(s.weight, np.array(dirs), s.centre_of_mass)
    f_max = hand.max_contact_force
    # a load beyond what forces within the cones and f_max can reach along some direction
    # makes the LP infeasible: found first, in a tenth of its time and before ε (the LP
    # refused 152 of 243 Barrett samples, this finds 99 of them; ε refused 26)
    if not failed and stop_early and beyond_reach(engine)(
            pts, -n, s.mu * (1 - s.friction_margin), f_max * (1 + 1e-3), loads,
            s.torque_length, DIRECTIONS) is not None:
        failed.append("all_loads" if len(loads) > 1 else "balance")
        return SampleCheck(False, tuple(failed), pts, n, d_max, clear, float("nan"))
    # ε on the program's 8-sided pyramids, inside the verifier's 16-sided ones: its hull is
    # inside theirs, so ε ≥ ε_min here means ε ≥ ε_min there, at a tenth of qhull's time
    # (Barrett: 2.6 against 31 ms). Both hulls below are joggled (qhull's QJ): half the
    # time of the exact merging, ε within 6e-9 of it (graspdb/quality.py), against an
    # ε_min of 2e-3
    edges = friction_cone_edges_many(-n, s.mu, s.cone_sides)
    w = primitive_wrenches(pts, edges, s.torque_length)
    eps, sides = float("nan"), s.cone_sides
    if not failed and stop_early and epsilon_bound(w) < s.epsilon_min:
        # the hull reaches less than ε_min along some direction, so ε < ε_min: no qhull
        failed.append("force_closure")
    elif not (failed and stop_early):
        if late(deadline):  # the reach test above takes up to a millisecond (4 fingers)
            return stopped(float("nan"))
        # first on every second edge (a pyramid inside these: its hull inside theirs, so a
        # smaller ε) at a fifth of qhull's time in 6-D (0.5 against 2.5 ms, 3 fingers); the
        # full pyramids only where that falls short of ε_min (measured on the default
        # libraries' samples: enough for 94 % (Barrett) and 50 % (iCub) of those that pass)
        half_s, facets = 0.0, None
        if s.cone_sides % 2 == 0 and s.cone_sides >= 6:
            sides, t = s.cone_sides // 2, time.perf_counter()
            eps, facets = epsilon_and_facets(w.reshape(len(pts), s.cone_sides, 6)[:, ::2]
                                             .reshape(-1, 6), joggle=True)
            half_s = time.perf_counter() - t
        if not eps >= s.epsilon_min and facets is not None and \
                (reach := epsilon_bound(w, facets.T)) < s.epsilon_min:
            # the full pyramids reach less than ε_min along one of the half's facet normals,
            # so their ε is less (a ball of radius ε fits under every support): refused
            # without their hull, five times the half's (``eps`` is that upper bound)
            eps, sides = reach, s.cone_sides
            failed.append("force_closure")
        elif not eps >= s.epsilon_min:
            # the full pyramids' hull cannot be stopped once begun, and takes about five
            # times the half's (iCub: 3.4 against 0.7 ms): begun only if that fits
            if late(None if deadline is None else deadline - FULL_HULL_FACTOR * half_s):
                return stopped(eps)
            eps, sides = ferrari_canny_epsilon(w, joggle=True), s.cone_sides
    # ε > 0 is the origin's distance inside the hull of the wrenches, so they span it
    # positively: the verifier's second test (an LP) adds nothing once ε ≥ ε_min > 0
    if not failed and not (eps >= s.epsilon_min > 0 or (eps > 0 and positively_spans(w)
                                                        and eps >= s.epsilon_min)):
        failed.append("force_closure")
    if not failed and truth is not None:
        if late(deadline):  # its hull or LP: 0.3–1.4 ms
            return stopped(eps)
        if not truth_closure(pts, n_true, s.mu, s.cone_sides, s.torque_length):
            failed.append("truth_force_closure")
    elif not failed and getattr(surface, "approximates_truth", False) and \
            not closure_with_normal_margin(pts, n, s.mu, s.cone_sides, s.torque_length):
        # closure that a normal a few degrees off would lose: the verifier checks it with
        # the mesh's normals, which the service does not hold
        failed.append("normal_margin")
    base = SampleCheck(not failed, tuple(failed), pts, n, d_max, clear, eps)
    if failed and stop_early:
        return base
    if late(deadline):
        return stopped(eps)
    lp, axis_forces, failure = holding_forces(hand, hp, pts, n, s, loads, deadline, warm)
    if lp.timed_out:
        return stopped(eps)
    if failure:
        failed.append(failure)
    # the real links last: they reject a sample seldom (1 of 137 Barrett samples, against 104
    # for the LP above) and cost as much as ε (2.6 ms), so checking them after the LP spares
    # the rejected ones
    real = float("nan")
    if geometry is not None and not (failed and stop_early):
        real, clear_links = real_penetration(hand, surface, geometry, hp, engine, deadline,
                                             truth)
        if clear_links is None:  # stopped at the deadline
            return stopped(eps)
        if not clear_links:
            failed.append("real_penetration")
    return SampleCheck(not failed, tuple(failed), pts, n, base.contact_distance_m, clear, eps,
                       lp.forces, lp.joint_torques, lp.torque_sum,
                       {"mu": s.mu, "weight_N": s.weight, "epsilon_cone_sides": sides,
                        "real_penetration_m": None if np.isnan(real) else real,
                        **truth_figures},
                       None if axis_forces is None else np.array(axis_forces))
