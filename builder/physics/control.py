"""Finger control during the hold test: the compliance controller of the paper (eq. 17) or a
fixed squeeze.

Both work on the independent coordinates q (θ = C q + c, hands/model.py), so that coupled
joints (the Barrett's distal = 0.3443 × proximal) get consistent servo targets, and both
move only a finger's *own* coordinates: those that move this contact finger and no other
(the Barrett's spread, shared by fingers 1 and 2, stays at its grasp angle).

Compliance (eq. 17, δθ = K (f_d − f)): every ``period`` the normal force f_i that finger i's
tip link exerts on the object (mj_contactForce over its geoms' contacts with the object) is
compared with the planned one, f_d,i = −f_i·n_i (the stored force on its outward normal),
and the finger's targets move along its closing direction v_i = Cᵀ Jᵢᵀ (−n_i): the
Jacobian of the grasp's own contact point, pushing along the object's inward normal there,
both fixed on the tip link as they were at t = 0: δq = K v_i (f_d − f) period. The grasp's
contact, not the pad's middle and axis: a rolling pad touches anywhere on its surface, and
with the middle's normal a finger of the Allegro's YCB banana and drill grasps turned its
proximal joint open, slid away and settled at 0 N. Measured on last stop's 53 Allegro
grasps (7 YCB meshes, m_μ 0.3), before / after, one run after the other: 45 / 50 held the
designed load, 12 / 13 all six; the default Barrett cylinder library's 107: 107 / 107 and
79 / 84 (README "Where the fingers push"). With a blocked finger f ≈ kp vᵀδq / |v|², so
K = 1 / (kp τ) makes the force error decay with time constant τ.
A finger that touches nothing yet (f = 0 < f_d) closes at least at ``approach_speed``, as
eq. 17 with a small f_d would take seconds to cover the gap left by the real geometry.
Targets stay within the joint limits and ``max_closure`` of the grasp angles (no wind-up
while a finger has lost its contact).

Squeeze: the targets are set once to the grasp angles plus ``squeeze`` rad on each finger's
most effective closing coordinate (its others in proportion to their share of v_i).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco as mj
import numpy as np

from graspdb.builder.physics.scene import Scene
from graspdb.errors import InvalidValueError

MODES = ("compliance", "squeeze")
SENSING = ("tip", "finger")


@dataclass(frozen=True)
class ControlSettings:
    mode: str = "compliance"
    time_constant: float = 0.03  # s: the force loop's τ
    period: float = 0.002  # s between controller updates
    max_closure: float = 0.35  # rad: targets stay this close to the grasp angles
    squeeze: float = 0.1  # rad, the squeeze mode's closure
    approach_speed: float = 2.0  # rad/s: a finger without contact closes at least this fast
    seat_tolerance: float = 0.0005  # m: fingers are backed off until no deeper than this
    seat_step: float = 0.005  # rad per backing-off step
    # what the force loop measures: the tip link's normal force on the object ("tip": the
    # paper's fingertip sensors), or that of every link the finger's own joints move
    # ("finger": joint-torque sensing, which also feels a phalanx touching before the tip)
    sensing: str = "tip"

    def __post_init__(self):
        if self.mode not in MODES:
            raise InvalidValueError("control mode", self.mode, ", ".join(MODES))
        if self.sensing not in SENSING:
            raise InvalidValueError("control sensing", self.sensing, ", ".join(SENSING))


def finger_dofs(hand) -> np.ndarray:
    """(F, nq) bool: coordinate k moves contact finger i and no other contact finger."""
    C, _ = hand.coupling
    by_child = {j.child: j for j in hand.joints}
    index = {n: i for i, n in enumerate(hand.joint_names)}
    moves = np.zeros((len(hand.contacts), C.shape[1]), bool)
    for i, c in enumerate(hand.contacts):
        link = c.link
        while link in by_child:
            j = by_child[link]
            if j.revolute:
                moves[i] |= np.abs(C[index[j.name]]) > 1e-12
            link = j.parent
    return moves & (moves.sum(axis=0) == 1)


class FingerController:
    """Servo targets for one grasp; ``update`` once per ``settings.period`` of sim time."""

    def __init__(self, scene: Scene, theta, contact_normals, contact_forces,
                 settings: ControlSettings = ControlSettings(), contact_points=None):
        """``contact_points`` (F, 3) m, object frame (= world at t = 0): where the grasp
        touches; None pushes at each pad's middle along its axis (a point pad's contact)."""
        self.scene, self.st = scene, settings
        self.contact_points = None if contact_points is None else \
            np.asarray(contact_points, float).reshape(len(contact_normals), 3)
        # (points (F, 3), inward normals (F, 3)) in the tip links' frames: fix_contacts
        self.link_contacts = None
        hand = scene.hand
        self.C, self.c = hand.coupling
        idx = [hand.joint_names.index(n) for n in hand.dof_names]
        self.q0 = np.asarray(theta, float)[idx]
        self.q = self.q0.copy()
        lo, hi = hand.q_bounds
        self.lo = np.maximum(lo, self.q0 - settings.max_closure)
        self.hi = np.minimum(hi, self.q0 + settings.max_closure)
        n, F = np.asarray(contact_normals, float), np.asarray(contact_forces, float)
        self.normals = n
        self.f_d = np.maximum(0.0, -np.sum(n * F, axis=1))  # planned normal force, N
        self.own = finger_dofs(hand)
        kp = scene.model.actuator_gainprm[scene.actuators, 0]
        kp_q = np.einsum("jk,j,jk->k", self.C, kp, self.C)
        self.K = 1.0 / (float(np.mean(kp_q)) * settings.time_constant)
        m = scene.model
        self._jac = np.zeros((3, m.nv))
        self._f6 = np.zeros(6)
        self._finger_of_geom = np.full(m.ngeom, -1)
        for i, geoms in enumerate(scene.finger_geoms):
            self._finger_of_geom[geoms] = i
        self._chain_of_geom = self._moved_geoms()
        self._is_object = np.zeros(m.ngeom, bool)
        self._is_object[scene.object_geoms] = True

    def _moved_geoms(self) -> np.ndarray:
        """(ngeom,) the contact finger whose own coordinates move each hand geom, or -1."""
        sc, m = self.scene, self.scene.model
        theta_of_joint = {int(sc.joint_qpos[t]): t for t in range(len(sc.joint_qpos))}
        own_theta = [np.abs(self.C[:, self.own[i]]).sum(1) > 0 for i in range(len(self.own))]
        finger_of_body = np.full(m.nbody, -1)
        for b in range(m.nbody):
            k = b
            while k > 0 and finger_of_body[b] < 0:
                for j in range(m.body_jntadr[k], m.body_jntadr[k] + m.body_jntnum[k]):
                    t = theta_of_joint.get(int(m.jnt_qposadr[j]))
                    hit = [i for i, own in enumerate(own_theta) if t is not None and own[t]]
                    if hit:
                        finger_of_body[b] = hit[0]
                k = int(m.body_parentid[k])
        out = np.full(m.ngeom, -1)
        out[sc.hand_geoms] = finger_of_body[m.geom_bodyid[sc.hand_geoms]]
        return out

    def state(self) -> np.ndarray:
        return self.q.copy()

    def set_state(self, q) -> None:
        self.q = np.array(q, float)

    def normal_forces(self, d: mj.MjData) -> np.ndarray:
        """(F,) N: normal force of each contact finger's tip link (``sensing`` "finger":
        of every link its own joints move) on the object, now."""
        f = np.zeros(len(self.f_d))
        sensed = self._chain_of_geom if self.st.sensing == "finger" else self._finger_of_geom
        for k, i in self._object_contacts(d, sensed):
            mj.mj_contactForce(self.scene.model, d, k, self._f6)
            f[i] += self._f6[0]
        return f

    def _object_contacts(self, d: mj.MjData, finger_of_geom: np.ndarray):
        """(contact index, finger) of each contact between the object and a hand geom that
        ``finger_of_geom`` assigns to a finger (≥ 0)."""
        for k in range(d.ncon):
            g1, g2 = d.contact[k].geom
            i = finger_of_geom[g1] if self._is_object[g2] else (
                finger_of_geom[g2] if self._is_object[g1] else -1)
            if i >= 0:
                yield k, i

    def fix_contacts(self, d: mj.MjData) -> None:
        """The grasp's contact points and inward normals in their tip links' frames, from
        the configuration in ``d`` (t = 0), so that they move with the fingers."""
        sc, hand = self.scene, self.scene.hand
        pts, nrm = [], []
        for i, (c, b) in enumerate(zip(hand.contacts, sc.finger_bodies)):
            if self.contact_points is None:
                pts.append(c.point)
                nrm.append(c.normal)
                continue
            R = d.xmat[b].reshape(3, 3)
            pts.append(R.T @ (self.contact_points[i] - d.xpos[b]))
            nrm.append(R.T @ -self.normals[i])
        self.link_contacts = (np.array(pts), np.array(nrm))

    def closing_directions(self, d: mj.MjData) -> np.ndarray:
        """(F, nq): v_i = Cᵀ Jᵢᵀ n (the contact point's Jacobian on the inward normal, both
        fixed on the tip link), restricted to each finger's own coordinates."""
        sc, hand = self.scene, self.scene.hand
        if self.link_contacts is None:
            self.fix_contacts(d)
        V = np.zeros((len(hand.contacts), self.C.shape[1]))
        for i, (point, normal, b) in enumerate(zip(*self.link_contacts, sc.finger_bodies)):
            R = d.xmat[b].reshape(3, 3)
            p, n = d.xpos[b] + R @ point, R @ normal
            mj.mj_jac(sc.model, d, self._jac, None, p, b)
            V[i] = self.C.T @ (self._jac[:, sc.joint_dof].T @ n)
        return np.where(self.own, V, 0.0)

    def finger_penetration(self, d: mj.MjData) -> np.ndarray:
        """(F,) m: deepest contact of any geom of each finger's chain with the object."""
        depth = np.zeros(len(self.f_d))
        for k, i in self._object_contacts(d, self._chain_of_geom):
            depth[i] = max(depth[i], -float(d.contact[k].dist))
        return depth

    def seat(self, d: mj.MjData) -> np.ndarray:
        """Back each finger off along its own closing direction (kinematically, object
        still) until its chain is no deeper than ``seat_tolerance`` in the object, or its
        coordinates reach their limits / ``max_closure``: the real hand geometry is not
        the grasp model's, and a finger started millimetres deep would be shot out by the
        contact solver rather than close on the object. Returns the backing-off (F,) rad."""
        sc = self.scene
        backed = np.zeros(len(self.f_d))
        V = self.closing_directions(d)
        unit = np.divide(V, np.abs(V).max(1, keepdims=True), out=np.zeros_like(V),
                         where=np.abs(V).max(1, keepdims=True) > 0)
        for _ in range(int(self.st.max_closure / self.st.seat_step)):
            deep = self.finger_penetration(d) > self.st.seat_tolerance
            if not deep.any():
                break
            q = np.clip(self.q - self.st.seat_step * unit[deep].sum(0), self.lo, self.hi)
            if np.allclose(q, self.q):
                break
            self.q = q
            backed[deep] += self.st.seat_step
            d.qpos[sc.joint_qpos] = self.C @ self.q + self.c
            mj.mj_forward(sc.model, d)
        return backed

    def start(self, d: mj.MjData) -> None:
        """Seat the fingers, then set the targets at t = 0 (the squeeze here, once)."""
        self.fix_contacts(d)
        self.backed_off = self.seat(d)
        self.q_seated = self.q.copy()
        if self.st.mode == "squeeze":
            V = self.closing_directions(d)
            scale = np.max(np.abs(V), axis=1, keepdims=True)
            step = np.sum(np.divide(V, scale, out=np.zeros_like(V), where=scale > 0), axis=0)
            self.q = np.clip(self.q + self.st.squeeze * step, self.lo, self.hi)
        self._apply(d)

    def update(self, d: mj.MjData) -> None:
        if self.st.mode == "compliance":
            f = self.normal_forces(d)
            V = self.closing_directions(d)
            rate = self.K * (self.f_d - f)[:, None] * V  # eq. 17, per finger
            free = (f <= 0.0) & (self.f_d > 0.0)  # not touching yet: close at approach speed
            unit = V / np.maximum(np.abs(V).max(1, keepdims=True), 1e-12)
            rate[free] = np.where(np.abs(rate[free]) > self.st.approach_speed * np.abs(unit[free]),
                                  rate[free], self.st.approach_speed * unit[free])
            dq = self.st.period * rate.sum(0)
            self.q = np.clip(self.q + dq, self.lo, self.hi)
        self._apply(d)

    def _apply(self, d: mj.MjData) -> None:
        d.ctrl[self.scene.actuators] = self.C @ self.q + self.c
