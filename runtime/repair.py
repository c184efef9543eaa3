"""Bring a sampled grasp onto the object: a few Gauss–Newton steps on palm pose and joints.

A draw from the density (runtime/conditional.py) is near a grasp but not one: its fingertips
float above the surface or sink into it. Each step linearises, for every contact finger, the
signed distance d(p_i) (the surface's distance_estimate) of the point where its pad meets
the object's normal (rolling
contact: the pad's support point for ν = −n), and for every collision sphere that comes
within ``clearance`` of the surface, d(c_s) − r_s − clearance; then takes the smallest
weighted step (palm translation in m, palm rotation and joints weighted in m per rad) that
zeroes the first and lifts the second. For a convex pad n · ∂p/∂ν = 0 at the contact, so
the rows are nᵀ ∂p/∂x with the pad point held fixed on its link. Joints are clipped to
their limits after each step. Object frame, SI units; numpy only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from graspdb.hands.kinematics import quat_to_matrix
from graspdb.hands.model import HandModel
from graspdb.runtime.hand_chain import chain, quat_mul, rotvec_to_quat
from graspdb.runtime.pad_contact import PAD_SLACK, pad_rows, touch_points

ROTATION_WEIGHT = 0.05  # m/rad: a palm turn of 1 rad costs as much as 5 cm
JOINT_WEIGHT = 0.03  # m/rad: about a phalanx's length
BAND = 0.0  # m: spheres this close to the surface take part in a step
SLIDE = 0.005  # m of pull towards a target palm position per step
SLIDE_TURN = 0.05  # rad of pull towards a target palm orientation per step
MAX_STEP = 0.01  # m of palm travel per step
MAX_TURN = 0.3  # rad of palm turn or of any joint per step
DAMPING = 1e-4  # Levenberg–Marquardt's λ (m² per unit of W): small steps where J is flat


@dataclass(frozen=True)
class Repaired:
    """A grasp after the repair: palm pose (object frame), θ, where each finger touches."""

    position: np.ndarray  # (3,) m
    quaternion_xyzw: np.ndarray  # (4,) unit, w ≥ 0
    theta: np.ndarray  # (nθ,) rad, every revolute joint
    contact_points: np.ndarray  # (F, 3) m, on the pads, object frame
    contact_distance: np.ndarray  # (F,) m, the surface's distance_estimate of each
    min_clearance: float  # m, min over spheres of d(c) − r, by distance_estimate
    iterations: int
    converged: bool


def _solve(J, r, W, pull=None) -> np.ndarray:
    """Damped least squares in the metric W: (JᵀJ + λW) δx = Jᵀr + λWΔ, well posed however
    many rows (every lifted sphere is one) and whichever columns are zero; Δ (the pull
    towards a target, 0 without) is followed where the constraints leave room."""
    rhs = J.T @ r if pull is None else J.T @ r + DAMPING * W * pull
    return np.linalg.solve(J.T @ J + DAMPING * np.diag(W), rhs)


def repair(hand: HandModel, surface, position, quaternion_xyzw, theta, iterations: int = 10,
           tol: float = 2e-4, clearance: float = 2e-4, trace: list | None = None,
           target=None, slide: int = 0, deadline: float | None = None,
           pull_step: tuple[float, float] = (SLIDE, SLIDE_TURN)) -> Repaired:
    """Gauss–Newton from the palm pose (3,) m, (4,) xyzw and angles θ (nθ,) rad, object
    frame, until every contact is within ``tol`` m of the surface and no sphere inside it,
    or ``iterations`` steps are spent. A sphere that dips in is lifted to ``clearance``.
    ``trace``, a list, gets (max |d|, min sphere clearance, max pad excess) m per step.

    With a ``target`` palm pose ((3,) m, (4,) xyzw), the first ``slide`` steps also pull
    the palm towards it (at most ``pull_step`` = (m, rad) a step) along the grasps the
    constraints allow: each step minimises ‖δx − Δ‖²_W + ρ‖J δx − r‖² (Δ the pull), so
    the palm follows the target as far as the contacts can follow it, which a draw
    repaired in place does not. ``deadline`` (time.perf_counter() s): give up there, not
    converged."""
    ch = chain(hand)
    C = hand.coupling[0]
    lo, hi = hand.q_bounds
    q = np.clip(hand.q_of(theta), lo, hi)
    t = np.asarray(position, float).copy()
    quat = np.asarray(quaternion_xyzw, float) / np.linalg.norm(quaternion_xyzw)
    W = np.r_[np.ones(3), np.full(3, ROTATION_WEIGHT ** 2), np.full(C.shape[1], JOINT_WEIGHT ** 2)]
    R, o, Z, O = ch.frames(quat_to_matrix(quat), t, hand.theta(q))
    done = False
    for it in range(iterations + 1):
        pulling = target is not None and it < slide
        pts, nus = touch_points(ch, R, o, surface)
        d = surface.distance_estimate(pts)
        centres = np.einsum("sij,sj->si", R[ch.sphere_link], ch.sphere_local) + o[ch.sphere_link]
        ds = surface.distance_estimate(centres) - ch.radii if len(centres) else np.zeros(0)
        # the verifier's contact: where the pad's normal opposes the surface's at the touch
        # point (on a flat patch pressed on a flat face, the middle, not wherever it lay)
        n_t = surface.normal(pts)
        canon = np.array([R[k] @ c.pad.support(-(n_t[j] @ R[k]))[0] + o[k]
                          for j, (c, k) in enumerate(zip(hand.contacts, ch.contact_link))])
        d_canon = surface.distance_estimate(canon)
        pad_J, pad_r = pad_rows(ch, R, o, surface, nus, t, Z, O, C)
        # done within the service check's own tolerances (runtime/sample_check.py)
        done = bool(max(np.max(np.abs(d)), np.max(np.abs(d_canon))) <= tol
                    and np.all(ds >= -1e-6) and np.all(pad_r >= -PAD_SLACK - 1e-6))
        if trace is not None:
            trace.append((float(max(np.max(np.abs(d)), np.max(np.abs(d_canon)))),
                          float(np.min(ds, initial=np.inf)),
                          float(np.max(-PAD_SLACK - pad_r, initial=-np.inf))))
        late = deadline is not None and time.perf_counter() > deadline
        if (done and not pulling) or it == iterations or late:
            done = done and not pulling
            pts, d = canon, d_canon
            break
        J = ch.rows(ch.contact_link, pts, surface.normal(pts), t, Z, O, C)
        r = -d
        k = np.flatnonzero(ds < BAND) if np.any(ds < -1e-6) else np.zeros(0, int)
        if len(k):  # spheres that dip in are lifted to ``clearance``; those in the band
            # just above are held where they are (target: no change), so that the step
            # cannot push them in and the active set does not flip from step to step
            J = np.vstack([J, ch.rows(ch.sphere_link[k], centres[k],
                                      surface.normal(centres[k]), t, Z, O, C)])
            r = np.r_[r, np.maximum(clearance - ds[k], 0.0)]
        if len(pad_r):
            J, r = np.vstack([J, pad_J]), np.r_[r, pad_r]
        pull = np.zeros(len(W))
        if pulling:
            pull[:3] = np.asarray(target[0], float) - t
            qt = np.asarray(target[1], float)
            rel = quat_mul(qt, quat * np.array([-1, -1, -1, 1.0]))  # q_t ⊗ q⁻¹
            rel = rel if rel[3] >= 0 else -rel
            pull[3:6] = 2 * rel[:3] * np.arcsin(min(np.linalg.norm(rel[:3]), 1.0)) / max(
                np.linalg.norm(rel[:3]), 1e-12)
            pull[:3] *= min(1.0, pull_step[0] / max(np.linalg.norm(pull[:3]), 1e-12))
            pull[3:6] *= min(1.0, pull_step[1] / max(np.linalg.norm(pull[3:6]), 1e-12))
        step = _solve(J, r, W, pull)
        # a joint at its limit that the step pushes further is frozen and the step solved
        # again: clipping it afterwards would leave the others waiting for it for ever
        stuck = np.flatnonzero(((q <= lo + 1e-12) & (step[6:] < 0))
                               | ((q >= hi - 1e-12) & (step[6:] > 0)))
        if len(stuck):
            J[:, 6 + stuck] = 0.0
            step = _solve(J, r, W, pull)
            step[6 + stuck] = 0.0
        # a trust region: the linearisation holds for centimetres and tenths of radians
        step *= min(1.0, MAX_STEP / max(np.linalg.norm(step[:3]), 1e-12),
                    MAX_TURN / max(np.linalg.norm(step[3:6]), np.abs(step[6:]).max(initial=0),
                                   1e-12))
        t = t + step[:3]
        quat = quat_mul(rotvec_to_quat(step[3:6]), quat)
        quat /= np.linalg.norm(quat)
        q = np.clip(q + step[6:], lo, hi)
        R, o, Z, O = ch.frames(quat_to_matrix(quat), t, hand.theta(q))
    quat = quat if quat[3] >= 0 else -quat
    return Repaired(t, quat, hand.theta(q), pts, np.asarray(d, float),
                    float(np.min(ds)) if len(ds) else float("inf"), it, done)
