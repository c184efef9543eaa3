"""The independent verdict on a grasp: nothing here reads the program's constraint values.

From the palm pose, the joint coordinates and the contact forces alone, it recomputes the
kinematics in numpy, measures contacts and collision spheres against the true surface,
checks joint limits, tests force closure with qhull (Ferrari–Canny ε on the L1 grasp wrench
space) and an LP, and checks that the reported forces hold the weight within the exact
Coulomb cones, the force limit and the joint torque limits. A second LP (conservative force
bound) gives the minimal Σ|τ| independently of the solver.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from builder.quality import (ferrari_canny_epsilon, friction_cone_edges, gravity_balance,
                             positively_spans, primitive_wrenches)
from hands.kinematics import hand_points_in_object
from hands.model import HandModel
from objects.base import ImplicitSurface


@dataclass(frozen=True)
class Tolerances:
    contact_distance: float = 1e-3  # m, |distance of a contact to the surface|
    penetration: float = 5e-4  # m, a collision sphere may overlap the surface by this much
    joint_limit: float = 1e-6  # rad
    pad_angle_max_deg: float = 60.0 + 1.0
    force_residual: float = 1e-3  # relative to max(weight, f_max): Σf + W = 0, Σp×f = 0
    torque_limit: float = 1e-3  # relative excess over τ_max
    force_limit: float = 1e-3  # relative excess over f_max
    friction: float = 1e-3  # |f_t| ≤ μ f_n (1 + this)
    truth_contact_distance: float = 3e-3  # m, contact to the true surface (mesh), if known
    truth_penetration: float = 1e-3  # m, sphere overlap with the true surface, if known


CHECKS = ("contact_distance", "pad_angle", "penetration", "joint_limit", "force_closure",
          "balance", "torque_limit", "force_limit", "friction", "truth_contact_distance",
          "truth_penetration")


@dataclass(frozen=True)
class Verdict:
    """Every figure of the check, and whether the grasp passes (``ok``)."""

    ok: bool
    reasons: tuple[str, ...]  # human-readable, one per failed check
    failed: tuple[str, ...]  # the failed checks' codes (see CHECKS)
    contact_distance: tuple[float, ...]  # m, signed, to the true surface
    contact_g: tuple[float, ...]  # g at the contacts
    pad_angle_deg: tuple[float, ...]
    min_clearance: float  # m: min over spheres of (distance to surface − radius)
    joint_limit_excess: float  # rad, max violation (0 if within)
    epsilon: float  # Ferrari–Canny Q1 of the unit primitive wrenches (torque length L)
    positively_spans: bool
    balance_lp_feasible: bool  # the (conservative) LP finds forces within the limits
    balance_torque_sum: float  # N·m, the LP's minimal Σ|τ| (paper eq. 12), nan if infeasible
    force_residual: float  # N, ‖Σ f + W‖ (+ torque residual / L) of the reported forces
    max_torque_ratio: float  # max |τ_k| / τ_max,k of the reported forces
    max_force_ratio: float  # max ‖f_j‖ / f_max
    max_friction_ratio: float  # max |f_t| / (μ f_n), Coulomb (not linearised)
    truth_contact_distance: tuple[float, ...] = ()  # m, to the true surface (when given)
    truth_min_clearance: float = float("nan")  # m, spheres vs the true surface

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True, eq=False)
class Recomputed:
    """The verifier's own kinematics and statics of a grasp (object frame)."""

    contact_points: np.ndarray  # (F, 3) m
    contact_normals: np.ndarray  # (F, 3) outward surface normals
    joint_torques: np.ndarray  # (nθ,) N·m, τ = Σ Jᵀ f of the reported forces


def verify_grasp(hand: HandModel, surface: ImplicitSurface, position, quaternion_xyzw, q,
                 forces, mu: float, weight: float, gravity=(0.0, 0.0, -1.0),
                 torque_length: float = 0.05, cone_sides: int = 8,
                 tol: Tolerances = Tolerances(), truth=None) -> Verdict:
    """Check one grasp. ``forces`` (F, 3) N are applied by the fingers on the object.

    ``truth`` (anything with ``signed_distance``, e.g. objects.mesh_truth.MeshTruth) is the
    real surface when the model only approximates it (a GP fitted to a mesh): contacts and
    spheres are then also measured against it.
    """
    return check_grasp(hand, surface, position, quaternion_xyzw, q, forces, mu, weight,
                       gravity, torque_length, cone_sides, tol, truth)[0]


def check_grasp(hand: HandModel, surface: ImplicitSurface, position, quaternion_xyzw, q,
                forces, mu: float, weight: float, gravity=(0.0, 0.0, -1.0),
                torque_length: float = 0.05, cone_sides: int = 8,
                tol: Tolerances = Tolerances(), truth=None) -> tuple[Verdict, Recomputed]:
    """``verify_grasp`` that also returns what it recomputed, for reporting the grasp."""
    reasons, failed = [], []

    def fail(code: str, message: str) -> None:
        failed.append(code)
        reasons.append(message)

    hp = hand_points_in_object(hand, position, quaternion_xyzw, q)
    pts = np.array(hp.contact_points)
    jac = np.array(hp.contact_jacobians)  # (F, 3, nθ)
    theta = hand.theta(q)

    dist = surface.signed_distance(pts)
    if np.max(np.abs(dist)) > tol.contact_distance:
        fail("contact_distance", f"contact off the surface by {np.max(np.abs(dist)) * 1e3:.2f} mm")
    n_out = surface.normal(pts)
    pad = np.array(hp.pad_normals)
    pad_angle = np.degrees(np.arccos(np.clip(np.sum(-pad * n_out, axis=1), -1, 1)))
    if np.max(pad_angle) > tol.pad_angle_max_deg:
        fail("pad_angle", f"finger pad turned {np.max(pad_angle):.0f}° away from the surface")

    if hand.spheres:
        centers = np.array(hp.sphere_centers)
        radii = np.array([s.radius for s in hand.spheres])
        clearance = float(np.min(surface.signed_distance(centers) - radii))
    else:
        clearance = float("inf")
    if clearance < -tol.penetration:
        fail("penetration", f"hand penetrates the object by {-clearance * 1e3:.2f} mm")

    lo = np.array([j.lower for j in hand.revolute_joints])
    hi = np.array([j.upper for j in hand.revolute_joints])
    free = np.array([j.held_at is None for j in hand.revolute_joints])
    excess = float(np.max(np.where(free, np.maximum(lo - theta, theta - hi), 0.0), initial=0.0))
    if excess > tol.joint_limit:
        fail("joint_limit", f"joint limit exceeded by {excess:.2e} rad")

    # Force closure under the real Coulomb cones: a fine inscribed pyramid (4× the program's
    # sides, its own tangent basis) is inside the true cone, so passing here is conservative
    edges = np.stack([friction_cone_edges(-n, mu, 4 * cone_sides) for n in n_out])
    wrenches = primitive_wrenches(pts, edges, torque_length)
    eps = ferrari_canny_epsilon(wrenches)
    spans = positively_spans(wrenches)
    if not (eps > 0 and spans):
        fail("force_closure", f"not force closure (epsilon {eps:.3g})")

    w_ext = np.concatenate([weight * np.asarray(gravity, float), np.zeros(3)])
    lp = gravity_balance(pts, edges, jac, hand.tau_max, hand.max_contact_force, w_ext,
                         torque_length)
    # The LP's force bound (Σ cone coefficients ≤ f_max) is a conservative inner bound of
    # ‖f‖ ≤ f_max, so an infeasible LP does not reject a grasp whose reported forces pass
    # the exact checks below; those forces are themselves the certificate of balance.

    f = np.asarray(forces, dtype=float).reshape(len(hand.contacts), 3)
    res_f = np.sum(f, axis=0) + w_ext[:3]
    res_t = np.sum(np.cross(pts, f), axis=0)
    residual = float(np.linalg.norm(res_f) + np.linalg.norm(res_t) / torque_length)
    if residual > tol.force_residual * max(weight, hand.max_contact_force):
        fail("balance", f"reported forces leave {residual:.3g} N unbalanced")
    tau = np.einsum("fkn,fk->n", jac, f)
    torque_ratio = float(np.max(np.abs(tau) / hand.tau_max))
    if torque_ratio > 1 + tol.torque_limit:
        fail("torque_limit", f"joint torque at {torque_ratio:.2f} × its limit")
    force_ratio = float(np.max(np.linalg.norm(f, axis=1)) / hand.max_contact_force)
    if force_ratio > 1 + tol.force_limit:
        fail("force_limit", f"finger force at {force_ratio:.2f} × the limit")
    fn = np.sum(f * -n_out, axis=1)
    ft = np.linalg.norm(f + fn[:, None] * n_out, axis=1)
    # a finger that pushes with (numerically) nothing carries no friction to check
    loaded = np.linalg.norm(f, axis=1) > 1e-6 * hand.max_contact_force
    friction_ratio = float(np.max(np.where(loaded, ft / (mu * np.maximum(fn, 1e-300)), 0.0)))
    if np.any(loaded & (fn <= 0)):
        friction_ratio = float("inf")  # a loaded finger pulling on the object
    if friction_ratio > 1 + tol.friction:
        fail("friction", f"a reported force leaves its friction cone ({friction_ratio:.2f} × μ)")

    truth_dist, truth_clear = (), float("nan")
    if truth is not None:
        td = truth.signed_distance(pts)
        truth_dist = tuple(map(float, td))
        if np.max(np.abs(td)) > tol.truth_contact_distance:
            fail("truth_contact_distance",
                 f"contact {np.max(np.abs(td)) * 1e3:.2f} mm off the true surface")
        if hand.spheres:
            truth_clear = float(np.min(truth.signed_distance(centers) - radii))
            if truth_clear < -tol.truth_penetration:
                fail("truth_penetration",
                     f"hand penetrates the true surface by {-truth_clear * 1e3:.2f} mm")

    verdict = Verdict(
        ok=not reasons, reasons=tuple(reasons), failed=tuple(failed), contact_distance=tuple(map(float, dist)),
        contact_g=tuple(map(float, surface.g(pts))), pad_angle_deg=tuple(map(float, pad_angle)),
        min_clearance=clearance, joint_limit_excess=excess, epsilon=float(eps),
        positively_spans=bool(spans), balance_lp_feasible=lp.feasible,
        balance_torque_sum=float(lp.torque_sum), force_residual=residual,
        max_torque_ratio=torque_ratio, max_force_ratio=force_ratio,
        max_friction_ratio=friction_ratio, truth_contact_distance=truth_dist,
        truth_min_clearance=truth_clear)
    return verdict, Recomputed(pts, n_out, tau)
