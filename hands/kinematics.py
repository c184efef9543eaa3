"""Forward kinematics and contact Jacobians, written once for numpy and CasADi.

The same functions build symbolic expressions for the grasp program (``CASADI``) and
evaluate numbers for the verifier (``NUMPY``); only the array backend differs. Everything is
returned in the palm frame; ``to_object_frame`` maps it through the palm pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from graspdb.hands.model import HandModel


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


class _NumpyOps:
    name = "numpy"

    def const(self, a):
        return np.asarray(a, dtype=float)

    def zeros3(self):
        return np.zeros(3)

    def rot(self, axis, th):
        K = _skew(axis)
        return np.eye(3) + np.sin(th) * K + (1.0 - np.cos(th)) * (K @ K)

    def mm(self, a, b):
        return a @ b

    def cross(self, a, b):
        return np.cross(a, b)


class _CasadiOps:
    name = "casadi"

    def __init__(self):
        import casadi  # deferred: the runtime never pays for CasADi

        self.ca = casadi

    def const(self, a):
        return self.ca.DM(np.asarray(a, dtype=float))

    def zeros3(self):
        return self.ca.DM.zeros(3, 1)

    def rot(self, axis, th):
        K = _skew(axis)
        return (self.ca.DM(np.eye(3)) + self.ca.sin(th) * self.ca.DM(K)
                + (1.0 - self.ca.cos(th)) * self.ca.DM(K @ K))

    def mm(self, a, b):
        return self.ca.mtimes(a, b)

    def cross(self, a, b):
        return self.ca.cross(a, b)


NUMPY = _NumpyOps()
_casadi_ops: _CasadiOps | None = None


def casadi_ops() -> _CasadiOps:
    global _casadi_ops
    if _casadi_ops is None:
        _casadi_ops = _CasadiOps()
    return _casadi_ops


@dataclass(frozen=True, eq=False)
class HandPoints:
    """Kinematic quantities of one configuration, all in one frame (palm or object).

    Lists hold one entry per contact / sphere: 3-vectors ((3,) numpy or (3,1) CasADi) and
    (3, nθ) position Jacobians with respect to all joint angles θ.
    """

    contact_points: list  # the pads' middles
    pad_normals: list  # the pads' axes
    tangent_hints: list
    contact_jacobians: list  # at the pads' middles
    sphere_centers: list
    link_frames: dict  # link -> (R (3,3), p (3,))
    joint_axes: dict = None  # joint name -> (unit axis (3,), a point on it (3,))

    def point_jacobian(self, hand: HandModel, link: str, p, ops=NUMPY):
        """(3, nθ) Jacobian of a point ``p`` (same frame) fixed on ``link``."""
        cols = [ops.zeros3() for _ in hand.joint_names]
        for k in hand.finger_joints(link):
            z, o = self.joint_axes[hand.joint_names[k]]
            cols[k] = ops.cross(z, p - o)  # revolute joint: v = ω × r
        return _hstack(cols, ops)


def ordered_joints(hand: HandModel):
    """Joints sorted so every parent frame is computed before its children."""
    done, out, pending = {hand.palm_link}, [], list(hand.joints)
    while pending:
        rest = [j for j in pending if j.parent not in done]
        for j in pending:
            if j.parent in done:
                out.append(j)
                done.add(j.child)
        if len(rest) == len(pending):
            raise RuntimeError("unreachable joints")  # excluded by HandModel validation
        pending = rest
    return out


def tangent_hint(normal: np.ndarray) -> np.ndarray:
    """A fixed unit vector orthogonal to a pad normal (link frame), to orient friction cones."""
    e = np.eye(3)[int(np.argmin(np.abs(normal)))]
    t = np.cross(normal, e)
    return t / np.linalg.norm(t)


def hand_points(hand: HandModel, theta: Any, ops=NUMPY) -> HandPoints:
    """Contacts, pad normals, Jacobians and sphere centres in the palm frame for angles θ."""
    index = {n: i for i, n in enumerate(hand.joint_names)}
    frames = {hand.palm_link: (ops.const(np.eye(3)), ops.zeros3())}
    axes = {}  # joint name -> (axis in palm frame, a point on the axis)
    for j in ordered_joints(hand):
        R0, p0 = frames[j.parent]
        R = ops.mm(R0, ops.const(j.origin[:3, :3]))
        p = p0 + ops.mm(R0, ops.const(j.origin[:3, 3]))
        if j.revolute:
            axes[j.name] = (ops.mm(R, ops.const(j.axis)), p)
            R = ops.mm(R, ops.rot(j.axis, theta[index[j.name]]))
        frames[j.child] = (R, p)

    def point(link, local):
        R, p = frames[link]
        return p + ops.mm(R, ops.const(local))

    pts, normals, hints = [], [], []
    for c in hand.contacts:
        R, _ = frames[c.link]
        pts.append(point(c.link, c.point))
        normals.append(ops.mm(R, ops.const(c.normal)))
        hints.append(ops.mm(R, ops.const(tangent_hint(c.normal))))
    centers = [point(s.link, s.center) for s in hand.spheres]
    hp = HandPoints(pts, normals, hints, [], centers, frames, axes)
    hp.contact_jacobians.extend(hp.point_jacobian(hand, c.link, p, ops)
                                for c, p in zip(hand.contacts, pts))
    return hp


def _hstack(cols, ops):
    if ops is NUMPY:
        return np.stack(cols, axis=1) if cols else np.zeros((3, 0))
    return ops.ca.horzcat(*cols)


def quat_to_matrix(q, ops=NUMPY):
    """Rotation matrix of a unit quaternion (x, y, z, w); polynomial, so smooth for the solver."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    if ops is NUMPY:
        return np.array(rows, dtype=float)
    ca = ops.ca
    return ca.vertcat(*[ca.horzcat(*r) for r in rows])


def to_object_frame(hp: HandPoints, R, d, ops=NUMPY) -> HandPoints:
    """Map palm-frame quantities through the palm pose (R, d) given in the object frame."""
    def P(v):
        return d + ops.mm(R, v)

    def V(v):
        return ops.mm(R, v)

    frames = {k: (ops.mm(R, Rl), P(pl)) for k, (Rl, pl) in hp.link_frames.items()}
    axes = {k: (V(z), P(o)) for k, (z, o) in hp.joint_axes.items()}
    return HandPoints([P(p) for p in hp.contact_points], [V(n) for n in hp.pad_normals],
                      [V(t) for t in hp.tangent_hints], [ops.mm(R, J) for J in hp.contact_jacobians],
                      [P(c) for c in hp.sphere_centers], frames, axes)


def hand_points_in_object(hand: HandModel, position, quaternion_xyzw, q) -> HandPoints:
    """Numpy convenience: everything in the object frame for a palm pose and coordinates q."""
    quat = np.asarray(quaternion_xyzw, dtype=float)
    R = quat_to_matrix(quat / np.linalg.norm(quat))
    return to_object_frame(hand_points(hand, hand.theta(q)), R, np.asarray(position, float))
