"""A hand's kinematics as arrays, for the service's repair of sampled grasps; numpy only.

hands.kinematics evaluates one point at a time (it is written once for numpy and CasADi);
the repair (runtime/repair.py) needs every link frame, joint axis and collision-sphere
centre of a configuration, and the Jacobian rows of many points, a few hundred times a
second. HandChain computes them as stacked arrays, built once per hand (``chain``).
Object frame, SI units; quaternions x y z w.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from graspdb.hands.kinematics import ordered_joints, tangent_hint
from graspdb.hands.model import HandModel


def rotvec_to_quat(w: np.ndarray) -> np.ndarray:
    """Unit quaternion (4,) x y z w of a rotation vector w (3,) rad."""
    return rotvec_to_quat_many(np.asarray(w, float)[None])[0]


def rotvec_to_quat_many(w: np.ndarray) -> np.ndarray:
    """Quaternions (B, 4) x y z w of rotation vectors w (B, 3) rad (first order below
    1e-12 rad)."""
    a = np.linalg.norm(w, axis=1)
    s = np.where(a < 1e-12, 0.5, np.sin(0.5 * a) / np.maximum(a, 1e-300))
    return np.concatenate([s[:, None] * w, np.where(a < 1e-12, 1.0, np.cos(0.5 * a))[:, None]],
                          axis=1)


def quat_mul(a, b) -> np.ndarray:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (…, 3), broadcast: np.cross without its axis handling,
    which costs more than the products for the small arrays of a repair step."""
    a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(e1, e2), each (N, 3): unit tangents with (n, e1, e2) right-handed for unit normals n
    (N, 3); e1 ⟂ n from the axis n is least along (hands.kinematics.tangent_hint, rowwise)."""
    e = np.eye(3)[np.argmin(np.abs(n), axis=1)]
    e1 = cross(n, e)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, cross(n, e1)


def skew(a) -> np.ndarray:
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def rotvec_matrix(w) -> np.ndarray:
    """Rotation matrix (3, 3) of a rotation vector w (3,) rad."""
    a = float(np.linalg.norm(w))
    K = skew(w / a) if a > 0 else np.zeros((3, 3))
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


class HandChain:
    """A hand's kinematics as arrays, for many points at once (built once per hand)."""

    def __init__(self, hand: HandModel):
        self.hand = hand
        self.links = list(hand.links)
        index = {k: i for i, k in enumerate(self.links)}
        # per joint: parent and child link, the origin's rotation and translation, and for a
        # revolute joint its axis with the axis' cross-product matrix K and K² (Rodrigues),
        # computed here once rather than at every frame evaluation
        self.order = []
        for j in ordered_joints(hand):
            T = np.asarray(j.origin, float)
            k = hand.joint_names.index(j.name) if j.revolute else -1
            axis = np.asarray(j.axis, float) if k >= 0 else np.zeros(3)
            K = skew(axis)
            self.order.append((index[j.parent], index[j.child], T[:3, :3].copy(),
                               T[:3, 3].copy(), axis, k, K, K @ K))
        self.revolute = {k for *_, k, _K, _K2 in self.order if k >= 0}  # θ indices
        self.moves = np.zeros((len(self.links), len(hand.joint_names)))  # link × θ: moves it
        for k, link in enumerate(self.links):
            self.moves[k, hand.finger_joints(link)] = 1.0
        self.sphere_link = np.array([index[s.link] for s in hand.spheres], int)
        self.sphere_local = np.array([s.center for s in hand.spheres], float).reshape(-1, 3)
        self.radii = np.array([s.radius for s in hand.spheres], float)
        self.contact_link = np.array([index[c.link] for c in hand.contacts], int)
        # each contact's point, normal and the program's tangent hint, link frame (fixed:
        # computed here, not at every check, where the hints alone cost 0.15 ms)
        self.contact_local = np.array([c.point for c in hand.contacts], float).reshape(-1, 3)
        self.normal_local = np.array([c.normal for c in hand.contacts], float).reshape(-1, 3)
        self.hint_local = np.array([tangent_hint(np.asarray(c.normal, float))
                                    for c in hand.contacts], float).reshape(-1, 3)
        # each pad's points for normals spread over its touching part (link frame): the
        # touch point starts at the one nearest the object, as a long flat pad's touch
        # point slides far for a small turn and a fixed-point start there need not converge
        self.pads = [c.pad for c in hand.contacts]
        samples = [pad_samples(c.pad) for c in hand.contacts]
        m = max(len(nu) for nu, _ in samples)
        # padded to one (F, m, 3) block so that every finger's samples are one evaluation
        self.pad_valid = np.array([[i < len(nu) for i in range(m)] for nu, _ in samples])
        self.pad_normal_grid = np.array([np.vstack([nu, np.repeat(nu[:1], m - len(nu), 0)])
                                         for nu, _ in samples])
        self.pad_grid = np.array([np.vstack([p, np.repeat(p[:1], m - len(p), 0)])
                                  for _, p in samples])

    def frames(self, R0: np.ndarray, t0: np.ndarray, theta: np.ndarray):
        """Link rotations (L, 3, 3), origins (L, 3), joint axes (nθ, 3) and points on them
        (nθ, 3), all in the object frame for the palm pose (R0, t0)."""
        R, o, Z, O = self.frames_many(R0[None], np.asarray(t0, float)[None],
                                      np.asarray(theta, float)[None])
        return R[0], o[0], Z[0], O[0]

    def frames_many(self, R0: np.ndarray, t0: np.ndarray, theta: np.ndarray):
        """``frames`` of B configurations at once: R0 (B, 3, 3), t0 (B, 3), θ (B, nθ) give
        (B, L, 3, 3), (B, L, 3), (B, nθ, 3), (B, nθ, 3). One pass over the joints serves
        the whole batch: the per-joint numpy overhead, most of a single evaluation's time,
        is paid once (iCub: 32 configurations in about twice the time of one)."""
        B, L = len(R0), len(self.links)
        R, o = np.empty((B, L, 3, 3)), np.empty((B, L, 3))
        R[:, 0], o[:, 0] = R0, t0
        Z, O = np.zeros((B, theta.shape[1], 3)), np.zeros((B, theta.shape[1], 3))
        for parent, child, T_rot, T_pos, axis, k, K, K2 in self.order:
            Rp = R[:, parent]
            Rc = Rp @ T_rot
            o[:, child] = o[:, parent] + Rp @ T_pos
            if k >= 0:
                Z[:, k], O[:, k] = Rc @ axis, o[:, child]
                s, c = np.sin(theta[:, k])[:, None, None], np.cos(theta[:, k])[:, None, None]
                Rc = Rc + s * (Rc @ K) + (1.0 - c) * (Rc @ K2)
            R[:, child] = Rc
        return R, o, Z, O

    def rows(self, link_idx, points, normals, t, Z, O, C) -> np.ndarray:
        """(k, 6 + nq): nᵀ ∂p/∂(δt, δω, δq) for points fixed on links ``link_idx``."""
        return self.rows_many(link_idx, points[None], normals[None], np.asarray(t)[None],
                              Z[None], O[None], C)[0]

    def rows_many(self, link_idx, points, normals, t, Z, O, C) -> np.ndarray:
        """``rows`` of B configurations: points, normals (B, k, 3), t (B, 3), Z, O
        (B, nθ, 3) give (B, k, 6 + nq)."""
        # revolute joint k moves p by δθ z_k × (p − o_k): nᵀ(z × r) = z · (r × n)
        rn = cross(points[:, :, None, :] - O[:, None], normals[:, :, None, :])  # (B, k, nθ, 3)
        dtheta = np.einsum("bkjc,bjc->bkj", rn, Z) * self.moves[link_idx]
        return np.concatenate([normals, cross(points - t[:, None, :], normals), dtheta @ C],
                              axis=2)


def pad_samples(pad, n: int = 96) -> tuple[np.ndarray, np.ndarray]:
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


def chain_points(hand: HandModel, position, quaternion_xyzw, theta, jacobians: bool = True):
    """hands.kinematics.hand_points_in_object of the palm pose (3,) m, (4,) xyzw and the
    angles θ (nθ,) rad (θ projected onto the couplings, as there), from the chain's one pass
    over the joints: the sample check's kinematics at a tenth of the generic evaluator's
    time (which is written once for numpy and CasADi, one point at a time). Without
    ``jacobians`` the pads' middles' Jacobians are left out (``contact_jacobians`` empty):
    the check takes them at its own contacts (``point_jacobians``), and they were 40 % of
    this call."""
    from graspdb.hands.kinematics import HandPoints, quat_to_matrix

    ch = chain(hand)
    q = np.asarray(quaternion_xyzw, float)
    args = (quat_to_matrix(q / np.linalg.norm(q)), np.asarray(position, float),
            hand.theta(hand.q_of(theta)))
    try:  # compiled where numba is installed (runtime/repair_kernel.py)
        from graspdb.runtime.repair_kernel import chain_frames
    except ModuleNotFoundError:
        R, o, Z, O = ch.frames(*args)
    else:
        R, o, Z, O = chain_frames(hand, *args)
    frames = {link: (R[i], o[i]) for i, link in enumerate(ch.links)}
    axes = {hand.joint_names[k]: (Z[k], O[k]) for k in range(len(hand.joint_names))
            if k in ch.revolute}
    k = ch.contact_link
    pts = list(np.einsum("fij,fj->fi", R[k], ch.contact_local) + o[k])
    normals = list(np.einsum("fij,fj->fi", R[k], ch.normal_local))
    hints = list(np.einsum("fij,fj->fi", R[k], ch.hint_local))
    centres = list(np.einsum("sij,sj->si", R[ch.sphere_link], ch.sphere_local)
                   + o[ch.sphere_link]) if len(ch.sphere_link) else []
    hp = HandPoints(pts, normals, hints, [], centres, frames, axes)
    if jacobians:
        hp.contact_jacobians.extend(point_jacobians(hand, hp, [c.link for c in hand.contacts],
                                                    np.array(pts)))
    return hp


def point_jacobians(hand: HandModel, hp, links, points) -> np.ndarray:
    """(P, 3, nθ) position Jacobians of points (P, 3) fixed on ``links`` (P names), in
    ``hp``'s frame: HandPoints.point_jacobian for all of them in one product (the generic
    one takes a cross product per joint and point: 1.8 ms of a Barrett check)."""
    ch = chain(hand)
    names = hand.joint_names
    Z = np.array([hp.joint_axes[n][0] if n in hp.joint_axes else np.zeros(3) for n in names],
                 float).reshape(-1, 3)
    O = np.array([hp.joint_axes[n][1] if n in hp.joint_axes else np.zeros(3) for n in names],
                 float).reshape(-1, 3)
    index = {k: i for i, k in enumerate(ch.links)}
    moves = ch.moves[[index[k] for k in links]]  # (P, nθ)
    P = np.asarray(points, float).reshape(-1, 3)
    cols = cross(Z[None], P[:, None, :] - O[None]) * moves[:, :, None]  # (P, nθ, 3)
    return np.moveaxis(cols, 2, 1)


@lru_cache(maxsize=32)
def chain(hand: HandModel) -> HandChain:
    """The HandChain of ``hand``, built once."""
    return HandChain(hand)
