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

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from graspdb.hands.kinematics import ordered_joints, quat_to_matrix
from graspdb.hands.model import HandModel

ROTATION_WEIGHT = 0.05  # m/rad: a palm turn of 1 rad costs as much as 5 cm
JOINT_WEIGHT = 0.03  # m/rad: about a phalanx's length
BAND = 1e-3  # m: spheres this close to the surface take part in a step
MAX_STEP = 0.01  # m of palm travel per step
MAX_TURN = 0.1  # rad of palm turn or of any joint per step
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


def _rotvec_to_quat(w: np.ndarray) -> np.ndarray:
    a = float(np.linalg.norm(w))
    if a < 1e-12:
        return np.array([0.5 * w[0], 0.5 * w[1], 0.5 * w[2], 1.0])
    s = np.sin(0.5 * a) / a
    return np.array([s * w[0], s * w[1], s * w[2], np.cos(0.5 * a)])


def _quat_mul(a, b) -> np.ndarray:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


class _Chain:
    """A hand's kinematics as arrays, for many points at once (built once per hand)."""

    def __init__(self, hand: HandModel):
        self.hand = hand
        self.links = list(hand.links)
        index = {k: i for i, k in enumerate(self.links)}
        self.order = [(index[j.parent], index[j.child], j.origin, j.axis,
                       hand.joint_names.index(j.name) if j.revolute else -1)
                      for j in ordered_joints(hand)]
        self.moves = np.zeros((len(self.links), len(hand.joint_names)))  # link × θ: moves it
        for k, link in enumerate(self.links):
            self.moves[k, hand.finger_joints(link)] = 1.0
        self.sphere_link = np.array([index[s.link] for s in hand.spheres], int)
        self.sphere_local = np.array([s.center for s in hand.spheres], float).reshape(-1, 3)
        self.radii = np.array([s.radius for s in hand.spheres], float)
        self.contact_link = np.array([index[c.link] for c in hand.contacts], int)
        # each pad's points for normals spread over its touching part (link frame): the
        # touch point starts at the one nearest the object, as a long flat pad's touch
        # point slides far for a small turn and a fixed-point start there need not converge
        samples = [_pad_samples(c.pad) for c in hand.contacts]
        self.pad_normals = [nu for nu, _ in samples]
        self.pad_points = [pts for _, pts in samples]

    def frames(self, R0: np.ndarray, t0: np.ndarray, theta: np.ndarray):
        """Link rotations (L, 3, 3), origins (L, 3), joint axes (nθ, 3) and points on them
        (nθ, 3), all in the object frame for the palm pose (R0, t0)."""
        L = len(self.links)
        R, o = np.empty((L, 3, 3)), np.empty((L, 3))
        R[0], o[0] = R0, t0
        Z, O = np.zeros((len(theta), 3)), np.zeros((len(theta), 3))
        for parent, child, T, axis, k in self.order:
            Rc = R[parent] @ T[:3, :3]
            o[child] = o[parent] + R[parent] @ T[:3, 3]
            if k >= 0:
                Z[k], O[k] = Rc @ axis, o[child]
                K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]],
                              [-axis[1], axis[0], 0]])
                Rc = Rc @ (np.eye(3) + np.sin(theta[k]) * K + (1 - np.cos(theta[k])) * K @ K)
            R[child] = Rc
        return R, o, Z, O

    def rows(self, link_idx, points, normals, t, Z, O, C) -> np.ndarray:
        """(k, 6 + nq): nᵀ ∂p/∂(δt, δω, δq) for points fixed on links ``link_idx``."""
        # revolute joint k moves p by δθ z_k × (p − o_k): nᵀ(z × r) = z · (r × n)
        rn = np.cross(points[:, None, :] - O[None], normals[:, None, :])  # (k, nθ, 3)
        dtheta = np.einsum("kjc,jc->kj", rn, Z) * self.moves[link_idx]
        return np.hstack([normals, np.cross(points - t, normals), dtheta @ C])


def _pad_samples(pad, n: int = 96) -> tuple[np.ndarray, np.ndarray]:
    """(normals (≤ n, 3), points (≤ n, 3)), link frame, over ``pad``'s touching part."""
    k = np.arange(n) + 0.5
    z = 1 - k / n * (1 - np.cos(np.radians(pad.half_angle_deg)))  # a cap about the axis
    phi = k * np.pi * (3 - np.sqrt(5))  # golden angle: evenly spread
    local = np.stack([z, np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi)], 1)
    nu = local @ pad.rotation.T  # pad frame (axis = x) to link frame
    nu = nu[pad.allows(nu)]
    pts = pad.support(nu)
    keep = pad.on_face(pts)
    return (nu[keep], pts[keep]) if np.any(keep) else (pad.axis[None], pad.middle[None])


@lru_cache(maxsize=32)
def _chain(hand: HandModel) -> _Chain:
    return _Chain(hand)


def _touch_points(chain: _Chain, R, o, surface, newton: int = 6, h: float = 5e-4):
    """(F, 3) where each pad is nearest the object (deepest, when it dips in): the pad
    point S(ν) minimising the distance d(S(ν)) over the pad's normals ν, where the two
    surfaces' normals oppose. The pad's sample nearest the object, then Newton steps on ν
    in its tangent plane with a finite-difference gradient and Hessian (step h rad). A
    fixed-point iteration (the surface's normal, then the pad's point for it) diverges on
    a pad flatter than the object, as the Barrett's is."""
    F = len(chain.contact_link)
    out = np.empty((F, 3))
    stencil = h * np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [-1, -1]], float)
    for j, (c, k) in enumerate(zip(chain.hand.contacts, chain.contact_link)):
        cand = chain.pad_points[j] @ R[k].T + o[k]
        d = surface.distance_estimate(cand)
        i = int(np.argmin(d))
        nu = c.pad.support  # link-frame normal → link-frame point
        n0 = chain.pad_normals[j][i]
        for _ in range(newton):
            e1 = np.cross(n0, np.eye(3)[int(np.argmin(np.abs(n0)))])
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(n0, e1)
            dirs = n0 + stencil[:, :1] * e1 + stencil[:, 1:] * e2
            dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
            v = surface.distance_estimate(nu(dirs) @ R[k].T + o[k])
            g = np.array([v[1] - v[2], v[3] - v[4]]) / (2 * h)
            huu, hvv = (v[1] - 2 * v[0] + v[2]) / h ** 2, (v[3] - 2 * v[0] + v[4]) / h ** 2
            huv = (v[5] - v[1] - v[3] + 2 * v[0] - v[2] - v[4] + v[6]) / (2 * h ** 2)
            H = np.array([[huu, huv], [huv, hvv]])
            try:
                step = -np.linalg.solve(H, g) if np.all(np.linalg.eigvalsh(H) > 0) else -g
            except np.linalg.LinAlgError:
                step = -g
            step *= min(1.0, 0.2 / max(np.linalg.norm(step), 1e-12))  # ≤ 0.2 rad a step
            n1 = n0 + step[0] * e1 + step[1] * e2
            n0 = n1 / np.linalg.norm(n1)
            if np.linalg.norm(step) < 1e-7:
                break
        out[j] = R[k] @ nu(n0[None])[0] + o[k]
    return out


def repair(hand: HandModel, surface, position, quaternion_xyzw, theta, iterations: int = 10,
           tol: float = 2e-4, clearance: float = 2e-4) -> Repaired:
    """Gauss–Newton from the palm pose (3,) m, (4,) xyzw and angles θ (nθ,) rad, object
    frame, until every contact is within ``tol`` m of the surface and no sphere inside it,
    or ``iterations`` steps are spent. A sphere that dips in is lifted to ``clearance``."""
    ch = _chain(hand)
    C, c0 = hand.coupling
    lo, hi = hand.q_bounds
    q = np.clip(np.linalg.lstsq(C, np.asarray(theta, float) - c0, rcond=None)[0], lo, hi)
    t = np.asarray(position, float).copy()
    quat = np.asarray(quaternion_xyzw, float) / np.linalg.norm(quaternion_xyzw)
    W = np.r_[np.ones(3), np.full(3, ROTATION_WEIGHT ** 2), np.full(C.shape[1], JOINT_WEIGHT ** 2)]
    R, o, Z, O = ch.frames(quat_to_matrix(quat), t, hand.theta(q))
    done = False
    for it in range(iterations + 1):
        pts = _touch_points(ch, R, o, surface)
        d = surface.distance_estimate(pts)
        centres = np.einsum("sij,sj->si", R[ch.sphere_link], ch.sphere_local) + o[ch.sphere_link]
        ds = surface.distance_estimate(centres) - ch.radii if len(centres) else np.zeros(0)
        # the verifier's contact: where the pad's normal opposes the surface's at the touch
        # point (on a flat patch pressed on a flat face, the middle, not wherever it lay)
        n_t = surface.normal(pts)
        canon = np.array([R[k] @ c.pad.support(-(n_t[j] @ R[k]))[0] + o[k]
                          for j, (c, k) in enumerate(zip(hand.contacts, ch.contact_link))])
        d_canon = surface.distance_estimate(canon)
        done = bool(max(np.max(np.abs(d)), np.max(np.abs(d_canon))) <= tol
                    and np.all(ds >= 0.0))
        if done or it == iterations:
            pts, d = canon, d_canon
            break
        J = ch.rows(ch.contact_link, pts, surface.normal(pts), t, Z, O, C)
        r = -d
        k = np.flatnonzero(ds < BAND)
        if len(k):  # spheres that dip in are lifted to ``clearance``; those in the band
            # just above are held where they are (target: no change), so that the step
            # cannot push them in and the active set does not flip from step to step
            J = np.vstack([J, ch.rows(ch.sphere_link[k], centres[k],
                                      surface.normal(centres[k]), t, Z, O, C)])
            r = np.r_[r, np.maximum(clearance - ds[k], 0.0)]
        # damped least squares in the metric W: (JᵀJ + λW) δx = Jᵀr, well posed however
        # many rows (every lifted sphere is one)
        step = np.linalg.solve(J.T @ J + DAMPING * np.diag(W), J.T @ r)
        # a trust region: the linearisation holds for centimetres and tenths of radians
        step *= min(1.0, MAX_STEP / max(np.linalg.norm(step[:3]), 1e-12),
                    MAX_TURN / max(np.linalg.norm(step[3:6]), np.abs(step[6:]).max(initial=0),
                                   1e-12))
        t = t + step[:3]
        quat = _quat_mul(_rotvec_to_quat(step[3:6]), quat)
        quat /= np.linalg.norm(quat)
        q = np.clip(q + step[6:], lo, hi)
        R, o, Z, O = ch.frames(quat_to_matrix(quat), t, hand.theta(q))
    quat = quat if quat[3] >= 0 else -quat
    return Repaired(t, quat, hand.theta(q), pts, np.asarray(d, float),
                    float(np.min(ds)) if len(ds) else float("inf"), it, done)
