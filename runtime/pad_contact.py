"""Where a fingertip pad touches the object, and how far inside its touching part, for the
service's repair of sampled grasps (runtime/repair.py); numpy only.

A pad (hands.pads.FingertipPad) touches where it is nearest the object: the point S(ν) of
the pad minimising the object's distance d(S(ν)) over the pad's normals ν, where the
normals of the two surfaces oppose. A fixed-point iteration (the surface's normal, then
the pad's point for it) diverges on a pad flatter than the object, as the Barrett's is, so
it is found by Newton steps on ν. Object frame, SI units.
"""

from __future__ import annotations

import numpy as np

from graspdb.hands.pads import SUPPORT_SMOOTHING as _SMOOTH
from graspdb.runtime.hand_chain import HandChain, cross, rotvec_matrix, tangent_basis

PAD_LEVER = 0.02  # m/rad: a pad angle's weight against the distances (a fingertip's size)
PAD_SLACK = 2e-4  # m (≈ 0.6° at PAD_LEVER): contacts are brought this far inside their pads


MAX_TURN = 0.2  # rad: the touch's step at most
# rad between the touch's stencil normals. Its central differences are biased by h² times
# d(S(ν))'s third derivative, large on a flat pad: at 5e-4 the touch stopped 0.06 mrad off
# its minimum on the Barrett's, and the check, for which a normal 0.5 mrad off moves the
# pad's point 0.25 mm, refused 44 of the candidates of 30 held-out requests (pad_contact);
# at 1e-4, 16, and 186 instead of 161 were accepted (YCB soup can, 2026-12-25)
STENCIL_STEP = 1e-4
CURVATURE_FLOOR = 1e-3  # m/rad²: the touch's curvatures at least (an 8 mm sphere's is 8e-3)
# fractions of the touch's step tried, in turn, until d falls (a backtracking line search)
LINE_FRACTIONS = (1.0, 0.5, 0.25, 0.125)

_STENCIL = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [-1, -1]], float)


def unit_rows(a: np.ndarray) -> np.ndarray:
    return a / np.sqrt(np.einsum("...i,...i->...", a, a))[..., None]


def _pad_points(pads, which: np.ndarray, Rk: np.ndarray, ok: np.ndarray):
    """points(dirs (B, m, 3) link frame) -> (B, m, 3) object frame: the support S(ν)
    (hands.pads.FingertipPad.support) of pad ``pads[which[b]]`` on a link at (Rk[b], ok[b])
    for each of its m normals, all B rows at once (the pads' frames, semi-axes, centres
    and radii stacked, and the link frames folded in)."""
    Rp = np.array([pads[i].rotation for i in which])  # (B, 3, 3) pad → link
    A = np.array([pads[i].semi_axes for i in which])[:, None, :]  # (B, 1, 3)
    c = np.array([pads[i].centre for i in which])
    rho = np.array([pads[i].radius for i in which])[:, None, None]
    to_obj = np.einsum("bij,bjk->bik", Rk, Rp)  # pad frame → object frame
    origin = np.einsum("bij,bj->bi", Rk, c) + ok

    def points(dirs):
        local = np.einsum("bmj,bjk->bmk", dirs, Rp)  # pad frame
        an = local * A
        ell = an * A / np.sqrt(np.einsum("bmk,bmk->bm", an, an) + _SMOOTH)[..., None]
        return np.einsum("bik,bmk->bmi", to_obj, ell + rho * local) + origin[:, None, :]

    return points


def _stencil_values(points, surface, nu: np.ndarray, h: float, idx) -> np.ndarray:
    """(B, len(idx)) the distance d(S(ν')) at the _STENCIL points ``idx`` around each of B
    pad normals ν (B, 3), h rad apart in ν's tangent plane (hand_chain.tangent_basis)."""
    e1, e2 = tangent_basis(nu)
    st = _STENCIL[list(idx)]
    dirs = unit_rows(nu[:, None, :] + h * (st[None, :, :1] * e1[:, None, :]
                                            + st[None, :, 1:] * e2[:, None, :]))
    return surface.distance_estimate(points(dirs).reshape(-1, 3)).reshape(len(nu), len(st))


def _descent(v: np.ndarray, h: float) -> np.ndarray:
    """(B, 2) the saddle-free Newton step −|H|⁻¹ g in ν's tangent plane from the 7 stencil
    values v (B, 7): the finite-difference Hessian's eigenvalues taken by their magnitude,
    at least CURVATURE_FLOOR. Where H is indefinite (a flat pad rolling on a curved object:
    most steps on the Barrett's) this still goes downhill, scaled by the curvature, where
    the plain gradient −g (m/rad taken as rad) overshot by tenths of a radian."""
    g = _gradient(v, h)
    huu, hvv, huv = _hessian(v, h)
    mid, rad = 0.5 * (huu + hvv), np.sqrt(0.25 * (huu - hvv) ** 2 + huv ** 2)
    # the first eigenvector (c, s): along (huv, λ₁ − huu), or an axis where H is diagonal
    diag = np.abs(huv) <= 1e-12 * np.maximum(np.abs(huu) + np.abs(hvv), 1e-300)
    c = np.where(diag, np.where(huu >= hvv, 1.0, 0.0), huv)
    s = np.where(diag, np.where(huu >= hvv, 0.0, 1.0), mid + rad - huu)
    norm = np.sqrt(c * c + s * s)
    c, s = c / norm, s / norm
    a1 = np.maximum(np.abs(mid + rad), CURVATURE_FLOOR)
    a2 = np.maximum(np.abs(mid - rad), CURVATURE_FLOOR)
    k1 = -(c * g[:, 0] + s * g[:, 1]) / a1
    k2 = -(c * g[:, 1] - s * g[:, 0]) / a2
    return np.stack([c * k1 - s * k2, s * k1 + c * k2], axis=1)


def _gradient(v: np.ndarray, h: float, first: int = 1) -> np.ndarray:
    """(B, 2) d's gradient in ν's tangent plane by central differences from stencil values
    v, h rad apart, _STENCIL's points 1–4 in columns ``first`` … ``first`` + 3."""
    a = first
    return np.stack([v[:, a] - v[:, a + 1], v[:, a + 2] - v[:, a + 3]], axis=1) / (2 * h)


def _hessian(v: np.ndarray, h: float):
    huu = (v[:, 1] - 2 * v[:, 0] + v[:, 2]) / h ** 2
    hvv = (v[:, 3] - 2 * v[:, 0] + v[:, 4]) / h ** 2
    huv = (v[:, 5] - v[:, 1] - v[:, 3] + 2 * v[:, 0] - v[:, 2] - v[:, 4] + v[:, 6]) / (2 * h * h)
    return huu, hvv, huv


def _solve2(g: np.ndarray, huu, hvv, huv) -> np.ndarray:
    """(B, 2) −H⁻¹ g for the 2 × 2 Hessians (huu, huv; huv, hvv), or −g where one is not
    positive definite (a saddle or a ridge of d(S(ν)): no minimum to step to)."""
    det = huu * hvv - huv * huv
    convex = (det > 1e-12) & (huu + hvv > 0)
    safe = np.where(convex, det, 1.0)
    return np.where(convex[:, None],
                    -np.stack([hvv * g[:, 0] - huv * g[:, 1],
                               huu * g[:, 1] - huv * g[:, 0]], axis=1) / safe[:, None], -g)


def touch(pads, which: np.ndarray, Rk: np.ndarray, ok: np.ndarray, surface, n0: np.ndarray,
          newton: int = 6, h: float = STENCIL_STEP):
    """(points (B, 3) object frame, pad normals ν (B, 3) link frame) where each of B pads
    (``pads[which[b]]`` on a link at (Rk[b], ok[b])) is nearest the object: from ``n0``
    (B, 3), saddle-free Newton steps on ν in its tangent plane (``_descent``: a
    finite-difference gradient and Hessian of d(S(ν)), step h rad), each the first of
    LINE_FRACTIONS of it that lowers d; a pad stops where none does. All B problems take
    one surface evaluation per step, and one for the line search's trials.

    Why: on the Barrett's flat pads d(S(ν)) is seldom convex, and plain Newton steps (the
    gradient where H was indefinite, no line search) oscillated. Repairing each stored
    grasp in place (6 steps), the repair converged on 371 instead of 194 of the 383 of its
    YCB banana library and 259 instead of 189 of the soup can's 262 (2026-12-25, the
    nightly of f1d090d; with STENCIL_STEP). A line search alone (Armijo, stop 43) had
    reached 291 of the stop-41 soup can's 331, where this reaches 319."""
    B = len(which)
    nu = unit_rows(np.array(n0, float))
    points = _pad_points(pads, which, Rk, ok)
    frac = np.array(LINE_FRACTIONS)
    active = np.ones(B, bool)
    for _ in range(newton):
        e1, e2 = tangent_basis(nu)
        v = _stencil_values(points, surface, nu, h, range(7))
        step = _descent(v, h)
        size = np.sqrt(np.sum(step * step, axis=1))
        step *= np.minimum(1.0, MAX_TURN / np.maximum(size, 1e-12))[:, None]
        move = step[:, :1] * e1 + step[:, 1:] * e2  # (B, 3)
        trial = unit_rows(nu[:, None, :] + frac[None, :, None] * move[:, None, :])
        d = surface.distance_estimate(points(trial).reshape(-1, 3)).reshape(B, len(frac))
        lower = d < v[:, :1]
        took = active & lower.any(axis=1) & (size >= 1e-7)
        nu[took] = trial[took, np.argmax(lower[took], axis=1)]
        active = took
        if not active.any():
            break
    return points(nu[:, None, :])[:, 0], nu


def touch_points(chain: HandChain, R, o, surface, start=None):
    """(points (B, F, 3), pad normals (B, F, 3) link frame) where each pad of B
    configurations (link frames R (B, L, 3, 3), o (B, L, 3)) is nearest the object (deepest,
    when it dips in): the pad point S(ν) minimising the distance d(S(ν)) over its normals
    ν, where the two surfaces' normals oppose — by ``touch``, all B × F pads in one, from
    the pad normals ``start`` (B, F, 3) or, without them, from the pad's sample nearest the
    object. The repair starts each step from the last step's touch (a step moves a link by
    millimetres): the samples' scan was 40 % of its surface evaluations, and measured on
    the default and YCB libraries' 10 ms queries no fewer repairs converge (more samples
    were accepted). A fixed-point iteration (the surface's normal, then the pad's point for
    it) diverges on a pad flatter than the object, as the Barrett's is."""
    k = chain.contact_link
    B, F = len(R), len(k)
    if start is None:
        cand = np.einsum("bfij,fmj->bfmi", R[:, k], chain.pad_grid) + o[:, k][:, :, None, :]
        d = surface.distance_estimate(cand.reshape(-1, 3)).reshape(cand.shape[:3])
        d = np.where(chain.pad_valid[None], d, np.inf)
        n0 = chain.pad_normal_grid[np.arange(F)[None, :], np.argmin(d, axis=2)]  # (B, F, 3)
    else:
        n0 = np.asarray(start, float)
    pts, nu = touch(chain.pads, np.tile(np.arange(F), B), R[:, k].reshape(-1, 3, 3),
                    o[:, k].reshape(-1, 3), surface, n0.reshape(-1, 3))
    return pts.reshape(B, F, 3), nu.reshape(B, F, 3)


def pad_excess(pad, nu: np.ndarray) -> np.ndarray:
    """(N,) m by which pad normals ν (N, 3), link frame, fall outside the pad's touching
    part: the angle beyond its half and side angles (× PAD_LEVER m/rad) or its touch point
    beyond the face's extent, whichever is more; ≤ 0 inside."""
    out = np.radians(pad.tilt_excess_deg(nu)) * PAD_LEVER
    if pad.extent is not None:
        y0, y1, z0, z1 = pad.extent
        local = (pad.support(nu) - pad.centre) @ pad.rotation
        face = np.max(np.stack([y0 - local[:, 1], local[:, 1] - y1, z0 - local[:, 2],
                                local[:, 2] - z1]), axis=0)
        out = np.maximum(out, face)
    return out


def pad_rows(ch: HandChain, R, o, surface, nus, t, Z, O, C):
    """(owner (P,), rows (P, 6 + nq), residuals (P,)) that bring each finger of B
    configurations (R (B, L, 3, 3), o (B, L, 3), pad normals nus (B, F, 3), palm t (B, 3),
    joint axes Z, O (B, nθ, 3)) whose contact is within PAD_SLACK of its pad's edge
    (``pad_excess``) back inside by PAD_SLACK; ``owner`` says each row's configuration. The
    excess depends on the configuration only through its link's rigid motion (turn ω,
    velocity v of its origin, object frame), and through it on where the pad rolls to on
    the object: ∂e/∂(v, ω) by differences over the link's 6 motions of the touch moved by
    one Newton step from its pad normal, then chained to ∂(v, ω)/∂(δt, δω, δq)."""
    n_x = 6 + C.shape[1]
    e0 = np.stack([pad_excess(c.pad, nus[:, j]) for j, c in enumerate(ch.hand.contacts)],
                  axis=1)  # (B, F)
    owner, finger = np.nonzero(e0 >= -PAD_SLACK)
    P = len(owner)
    if not P:
        return owner, np.zeros((0, n_x)), np.zeros(0)
    h, hs = 1e-5, STENCIL_STEP  # m or rad of link motion; rad between the stencil's normals
    links = ch.contact_link[finger]
    Rl, ol = R[owner, links], o[owner, links]  # (P, 3, 3), (P, 3)
    nu0 = nus[owner, finger]
    # the touch's Hessian at its normal, on the link as it is: one Newton step from ν₀ on
    # each moved link then gives the touch's motion, −H⁻¹ (g_moved − g₀), to first order
    # (the touch solved again, as before, cost 2 Newton steps of 7 evaluations for each of
    # the 6 motions: 45 % of a compiled repair step on the Barrett); g₀ is subtracted so
    # that a ν₀ not quite at its minimum does not count as motion
    v0 = _stencil_values(_pad_points(ch.pads, finger, Rl, ol), surface, nu0, hs, range(7))
    g0 = _gradient(v0, hs)
    huu, hvv, huv = _hessian(v0, hs)
    turns = np.stack([rotvec_matrix(h * e) for e in np.eye(3)])  # (3, 3, 3)
    Rk = np.concatenate([np.repeat(Rl, 3, axis=0),
                         np.einsum("mij,pjk->pmik", turns, Rl).reshape(-1, 3, 3)])
    ok = np.concatenate([(ol[:, None, :] + h * np.eye(3)[None]).reshape(-1, 3),
                         np.repeat(ol, 3, axis=0)])
    which = np.tile(np.repeat(finger, 3), 2)
    start = np.tile(np.repeat(nu0, 3, axis=0), (2, 1))
    vm = _stencil_values(_pad_points(ch.pads, which, Rk, ok), surface, start, hs, range(1, 5))
    gm = _gradient(vm, hs, first=0)  # vm holds the stencil's points 1–4 only
    each = np.tile(np.repeat(np.arange(P), 3), 2)  # the pad row of each moved link
    step = _solve2(gm - g0[each], huu[each], hvv[each], huv[each])
    e1, e2 = tangent_basis(start)
    nu = unit_rows(start + step[:, :1] * e1 + step[:, 1:] * e2)
    e = np.empty(len(which))
    for i in np.unique(which):
        rows = which == i
        e[rows] = pad_excess(ch.pads[i], nu[rows])
    de = np.concatenate([e[:3 * P].reshape(-1, 3), e[3 * P:].reshape(-1, 3)],
                        axis=1) - e0[owner, finger][:, None]
    de /= h  # (P, 6): ∂e/∂v, ∂e/∂ω
    # link origin velocity and turn per unit of (δt, δω, δθ): v = δt + δω × (o − t) +
    # Σ z × (o − O) δθ, ω = δω + Σ z δθ (the joints that move the link); the row is
    # ∂e/∂v · ∂v/∂x + ∂e/∂ω · ∂ω/∂x, with ∂e/∂v · (δω × r) = (r × ∂e/∂v) · δω
    mv = ch.moves[links]  # (P, nθ)
    Zp = Z[owner] * mv[:, :, None]  # (P, nθ, 3)
    lever = cross(Zp, ol[:, None, :] - O[owner])  # z × (o − O), zero for joints not moving it
    dv, dw = de[:, :3], de[:, 3:]
    joint = (np.einsum("pc,pjc->pj", dv, lever) + np.einsum("pc,pjc->pj", dw, Zp)) @ C
    rows = np.hstack([dv, cross(ol - t[owner], dv) + dw, joint])
    return owner, rows, -PAD_SLACK - e0[owner, finger]
