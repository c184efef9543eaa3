"""The grasp program's constraint groups (builder/program.py has the whole formulation), each
a step that appends its named rows to one ``Rows``, in the program's fixed order: contacts
and their cones, closure and balance with the torque limits, the axis loads, collisions.

CasADi SX throughout; each step reads the symbols it needs from ``Symbols``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from graspdb.builder.margins import AXIS_LOADS


@dataclass
class Rows:
    """g(x) row by row, with bounds and a name per row, in the order added."""

    g: list = field(default_factory=list)
    names: list = field(default_factory=list)
    lbg: list = field(default_factory=list)
    ubg: list = field(default_factory=list)

    def add(self, expr, name: str, lo, hi) -> None:
        for k in range(expr.shape[0]):
            self.g.append(expr[k])
            self.names.append(name if expr.shape[0] == 1 else f"{name}[{k}]")
            self.lbg.append(lo)
            self.ubg.append(hi)


@dataclass
class Symbols:
    """The program's symbols and the expressions every step shares."""

    ca: object  # the casadi module
    hand: object  # HandModel
    m: int  # cone sides
    pts: object  # (3, F) contact points
    phi: object  # (m, F) force-closure coefficients
    alpha: object  # (m, F) gravity-balance coefficients
    mu_in: object  # μ less the friction margin
    L: object  # torque length (m)
    hp: object  # the hand's points and frames in the object frame (SX)
    ops: object  # hands.kinematics casadi_ops


@dataclass
class Fingers:
    """What the contact step leaves for the later ones, per finger j."""

    wrenches: list = field(default_factory=list)  # (m) primitive wrenches w_ij
    edges: list = field(default_factory=list)  # (m) cone edges l_ij
    jacobians: list = field(default_factory=list)  # J_j at the rolling contact
    forces: list = field(default_factory=list)  # f_j (N)
    edge_rows: list = field(default_factory=list)  # every l_ijᵀ, for ``cone_edges``
    closure: object = None  # Σ φ_ij w_ij
    balance: object = None  # Σ ᾱ_ij w_ij
    tau: object = None  # Σ J_jᵀ f_j


def _on_pad(rows: Rows, s: Symbols, j: int, contact, n_out) -> None:
    """Rolling contact: the pad touches where its outward normal is −n, on its real face,
    on its touching side and within its side angle."""
    ca = s.ca
    R_l, o_l = s.hp.link_frames[contact.link]
    pad = contact.pad
    touch = pad.casadi_support(-ca.mtimes(R_l.T, n_out), ca)  # link frame
    rows.add(s.pts[:, j] - (o_l + ca.mtimes(R_l, touch)), f"contact_on_pad[{contact.finger}]",
             0.0, 0.0)
    if pad.extent is not None:
        local = ca.mtimes(ca.DM(pad.rotation).T, touch - ca.DM(pad.centre))
        y0, y1, z0, z1 = pad.extent
        rows.add(local[1], f"pad_extent_y[{contact.finger}]", y0, y1)
        rows.add(local[2], f"pad_extent_z[{contact.finger}]", z0, z1)
    rows.add(ca.dot(s.hp.pad_normals[j], n_out), f"pad_patch[{contact.finger}]", -ca.inf,
             -pad.cos_half_angle)
    if pad.side_half_angle_deg < 90.0:  # not tilted across the pad beyond its side
        side = ca.dot(ca.mtimes(R_l, ca.DM(pad.rotation[:, 2])), n_out)
        rows.add(side ** 2, f"pad_side[{contact.finger}]", -ca.inf, pad.sin_side_angle ** 2)


def _tangents(s: Symbols, j: int, n_in):
    ca = s.ca
    hint = s.hp.tangent_hints[j]
    t1 = hint - ca.dot(hint, n_in) * n_in
    # smooth even where an infeasible iterate turns the hint onto the normal; at feasible
    # points the hint is ≥ 30° off the normal, so 1e-3 changes nothing
    t1 = t1 / ca.sqrt(ca.sumsqr(t1) + 1e-6)
    return t1, ca.cross(n_in, t1)


def add_contacts(rows: Rows, s: Symbols, surf, shape, alpha_min) -> Fingers:
    """Per contact finger: on the surface (8), on its pad, its friction cone's edges and
    primitive wrenches, its bounded force and least normal force, its torque share."""
    ca, hand, m = s.ca, s.hand, s.m
    out = Fingers(closure=ca.DM.zeros(6, 1), balance=ca.DM.zeros(6, 1),
                  tau=ca.DM.zeros(len(hand.joint_names), 1))
    for j, contact in enumerate(hand.contacts):
        p = s.pts[:, j]
        g_p, grad = surf(p, shape)
        rows.add(g_p, f"contact_surface[{contact.finger}]", 0.0, 0.0)
        n_out = grad / ca.norm_2(grad)
        _on_pad(rows, s, j, contact, n_out)
        n_in = -n_out
        t1, t2 = _tangents(s, j, n_in)
        f_j = ca.DM.zeros(3, 1)
        out.wrenches.append([])
        out.edges.append([])
        for i in range(m):
            ang = 2 * np.pi * i / m
            # cos on one tangent, sin on the other: an actual cone, not a fan
            l_ij = ((n_in + s.mu_in * (np.cos(ang) * t1 + np.sin(ang) * t2))
                    / ca.sqrt(1 + s.mu_in ** 2))
            out.edge_rows.append(l_ij.T)
            w_ij = ca.vertcat(l_ij, ca.cross(p, l_ij) / s.L)
            out.wrenches[j].append(w_ij)
            out.edges[j].append(l_ij)
            out.closure = out.closure + s.phi[i, j] * w_ij
            out.balance = out.balance + s.alpha[i, j] * w_ij
            f_j = f_j + s.alpha[i, j] * l_ij
        rows.add(ca.dot(f_j, f_j), f"finger_force[{contact.finger}]", -ca.inf, 1.0)
        rows.add(ca.sum1(s.alpha[:, j]) - alpha_min, f"normal_force_min[{contact.finger}]",
                 0.0, ca.inf)
        force = hand.max_contact_force * f_j
        out.forces.append(force)
        J = s.hp.point_jacobian(hand, contact.link, p, s.ops)  # at the rolling contact
        out.jacobians.append(J)
        out.tau = out.tau + ca.mtimes(J.T, force)
    return out


def _load(s: Symbols, direction, com):
    """The weight's unit wrench along ``direction`` acting at the centre of mass ``com``,
    scaled as the primitive wrenches are: [d; com × d / L]."""
    return s.ca.vertcat(direction, s.ca.cross(com, direction) / s.L)


def add_closure_balance_torques(rows: Rows, s: Symbols, fingers: Fingers, weight, grav, com):
    """Force closure (11), gravity balance (15) for the weight acting at the centre of mass
    ``com``, joint torque limits (13, 14); returns the scaled torques of the loaded joints
    (the objective's terms) and those joints."""
    ca, hand = s.ca, s.hand
    rows.add(fingers.closure, "force_closure", 0.0, 0.0)
    rows.add(ca.sum1(ca.vec(s.phi)), "force_closure_sum", 1.0, 1.0)
    target = -(weight / hand.max_contact_force) * _load(s, grav, com)
    rows.add(fingers.balance - target, "gravity_balance", 0.0, 0.0)
    loaded = sorted({k for ct in hand.contacts for k in hand.finger_joints(ct.link)})
    tau_scaled = ca.vertcat(*[fingers.tau[k] / hand.tau_max[k] for k in loaded])
    for row, k in enumerate(loaded):
        rows.add(tau_scaled[row], f"joint_torque[{hand.joint_names[k]}]", -1.0, 1.0)
    return tau_scaled, loaded


def add_axis_loads(rows: Rows, s: Symbols, fingers: Fingers, beta, weight, loaded, com) -> list:
    """The weight along ±x, ±y, ±z too, each with forces of its own within the same cones
    and limits (the grasp then can hold a load from any axis direction); returns the
    forces (N), axis-major."""
    ca, hand, m, F = s.ca, s.hand, s.m, len(s.hand.contacts)
    forces = []
    for k, axis in enumerate(AXIS_LOADS):
        wrench, tau_k = ca.DM.zeros(6, 1), ca.DM.zeros(len(hand.joint_names), 1)
        for j, contact in enumerate(hand.contacts):
            b = beta[:, k * F + j]
            f_kj = sum((b[i] * fingers.edges[j][i] for i in range(m)), ca.DM.zeros(3, 1))
            wrench = wrench + sum((b[i] * fingers.wrenches[j][i] for i in range(m)),
                                  ca.DM.zeros(6, 1))
            rows.add(ca.dot(f_kj, f_kj), f"axis_force[{k}:{contact.finger}]", -ca.inf, 1.0)
            forces.append(hand.max_contact_force * f_kj)
            tau_k = tau_k + ca.mtimes(fingers.jacobians[j].T, hand.max_contact_force * f_kj)
        target = -(weight / hand.max_contact_force) * _load(s, ca.DM(axis), com)
        rows.add(wrench - target, f"axis_balance[{k}]", 0.0, 0.0)
        for kk in loaded:
            rows.add(tau_k[kk] / hand.tau_max[kk], f"axis_torque[{k}:{hand.joint_names[kk]}]",
                     -1.0, 1.0)
    return forces


def add_collisions(rows: Rows, s: Symbols, clearance, shape, radius_scale,
                   link_clearance: float = 0.0) -> None:
    """Every collision sphere (or point) outside the object (16); those of links that carry
    no contact ``link_clearance`` m beyond it (the real link between the points must stay
    out too: builder/margins.py)."""
    for k, (sphere, center) in enumerate(zip(s.hand.spheres, s.hp.sphere_centers)):
        rows.add(clearance(center, shape) - radius_scale * sphere.radius,
                 f"collision[{k}:{sphere.link}]",
                 0.0 if sphere.link in s.hand.contact_links else link_clearance, s.ca.inf)
