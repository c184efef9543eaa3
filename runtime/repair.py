"""Bring sampled grasps onto the object: a few Gauss–Newton steps on palm pose and joints.

A draw from the density (runtime/conditional.py) is near a grasp but not one: its fingertips
float above the surface or sink into it. Each step linearises, for every contact finger, the
signed distance d(p_i) (the surface's distance_estimate) of the point where its pad meets
the object's normal (rolling
contact: the pad's support point for ν = −n), and for every collision sphere that comes
within ``clearance`` of the surface, d(c_s) − r_s − clearance; then takes the smallest
weighted step (palm translation in m, palm rotation and joints weighted in m per rad) that
zeroes the first and lifts the second. For a convex pad n · ∂p/∂ν = 0 at the contact, so
the rows are nᵀ ∂p/∂x with the pad point held fixed on its link. Joints are clipped to
their limits after each step.

``repair_many`` takes B candidates in lockstep: each step evaluates the kinematics, touch
points and surface of every candidate still running in one pass (numpy's per-call cost,
most of a step's time for one candidate, is paid once per batch) and solves their normal
equations as one stacked system. A candidate's answer does not depend on the others in its
batch. Object frame, SI units; numpy only.

Where numba is installed (the ``sample`` extra) and the surface is one it evaluates,
``repair_many`` runs the same steps compiled, one candidate at a time
(runtime/repair_kernel.py: 12 candidates in 7–15 ms against 41–115 ms batched here,
2026-12-23); ``engine="numpy"`` keeps this module's, the reference the compiled one is
tested against.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from graspdb.hands.kinematics import quat_to_matrix
from graspdb.hands.model import HandModel
from graspdb.runtime.hand_chain import chain, quat_mul, rotvec_to_quat_many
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


def _matrices(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (B, 3, 3) of unit quaternions (B, 4) x y z w."""
    return np.moveaxis(quat_to_matrix(quat.T), -1, 0)


def _pull(t, quat, target, pull_step) -> np.ndarray:
    """(B, 6) palm motion towards the target pose, at most pull_step (B, 2) (m, rad)."""
    out = np.zeros((len(t), 6))
    out[:, :3] = np.asarray(target[0], float) - t
    rel = quat_mul(np.asarray(target[1], float)[:, None], (quat * [-1, -1, -1, 1.0]).T).T
    rel = np.where(rel[:, 3:] >= 0, rel, -rel)  # q_t ⊗ q⁻¹, the short way round
    s = np.linalg.norm(rel[:, :3], axis=1)
    out[:, 3:] = 2 * rel[:, :3] * (np.arcsin(np.minimum(s, 1.0)) / np.maximum(s, 1e-12))[:, None]
    for cols, cap in ((slice(0, 3), pull_step[:, 0]), (slice(3, 6), pull_step[:, 1])):
        size = np.linalg.norm(out[:, cols], axis=1)
        out[:, cols] *= np.minimum(1.0, cap / np.maximum(size, 1e-12))[:, None]
    return out


def _solve(H, g, W, pull) -> np.ndarray:
    """Damped least squares in the metric W, stacked: (JᵀJ + λW) δx = Jᵀr + λWΔ per
    candidate (H = JᵀJ (B, n, n), g = Jᵀr (B, n)), well posed however many rows (every
    lifted sphere is one) and whichever columns are zero; Δ (the pull towards a target, 0
    without) is followed where the constraints leave room."""
    rhs = g + DAMPING * W * pull
    return np.linalg.solve(H + DAMPING * np.diag(W), rhs[..., None])[..., 0]


def repair(hand: HandModel, surface, position, quaternion_xyzw, theta, iterations: int = 10,
           tol: float = 2e-4, clearance: float = 2e-4, target=None, slide: int = 0,
           deadline: float | None = None,
           pull_step: tuple[float, float] = (SLIDE, SLIDE_TURN), engine: str = "auto"
           ) -> Repaired:
    """``repair_many`` of one candidate: palm pose (3,) m, (4,) xyzw, angles θ (nθ,) rad."""
    return repair_many(hand, surface, np.asarray(position, float)[None],
                       np.asarray(quaternion_xyzw, float)[None], np.asarray(theta, float)[None],
                       iterations, tol, clearance, target, slide, deadline, pull_step,
                       engine)[0]


ENGINES = ("auto", "numpy", "compiled")


def compiled_engine(hand: HandModel, surface):
    """The compiled repair's arrays for ``hand`` on ``surface``, or None where numba is
    not installed or the surface's kind is not one it evaluates."""
    try:
        from graspdb.runtime.repair_kernel import compiled_model
    except ModuleNotFoundError:  # an installation without the sample extra's numba
        return None
    return compiled_model(hand, surface)


def _repair_compiled(model, hand, positions, quaternions, q0, iters, slides, pulls, target,
                     tol, clearance, deadline) -> list[Repaired]:
    from graspdb.runtime.repair_kernel import run

    out = []
    for b in range(len(positions)):
        if deadline is not None and time.perf_counter() > deadline:
            # not started: the budget ran out on the candidates before it
            F = len(hand.contacts)
            out.append(Repaired(np.array(positions[b], float), quaternions[b], hand.theta(q0[b]),
                                np.full((F, 3), np.nan), np.full(F, np.nan), float("nan"), 0,
                                False))
            continue
        t, quat, q, canon, d_canon, it, ok, min_ds = run(
            model, positions[b], quaternions[b], q0[b], iters[b], slides[b], pulls[b], target,
            tol, clearance)
        out.append(Repaired(t, quat if quat[3] >= 0 else -quat, hand.theta(q), canon, d_canon,
                            min_ds, it, ok))
    return out


def repair_many(hand: HandModel, surface, positions, quaternions_xyzw, thetas,
                iterations=10, tol: float = 2e-4, clearance: float = 2e-4, target=None,
                slide=0, deadline: float | None = None,
                pull_step=(SLIDE, SLIDE_TURN), engine: str = "auto") -> list[Repaired]:
    """Gauss–Newton from B palm poses (B, 3) m, (B, 4) xyzw and angles θ (B, nθ) rad, object
    frame, until every contact of a candidate is within ``tol`` m of the surface and none
    of its spheres inside it, or its ``iterations`` steps (an int or (B,)) are spent. A
    sphere that dips in is lifted to ``clearance``.

    With a ``target`` palm pose ((3,) m, (4,) xyzw), a candidate's first ``slide`` steps
    (an int or (B,)) also pull the palm towards it (at most ``pull_step`` = (m, rad) a
    step, or (B, 2)) along the grasps the constraints allow: each step minimises
    ‖δx − Δ‖²_W + ρ‖J δx − r‖² (Δ the pull), so the palm follows the target as far as the
    contacts can follow it, which a draw repaired in place does not. ``deadline``
    (time.perf_counter() s): every candidate still running gives up there, not converged
    (compiled: a candidate runs to its end, and those not started by then are not
    converged, with NaN contacts). ``engine``: one of ENGINES ("auto": compiled where
    ``compiled_engine`` allows)."""
    if engine not in ENGINES:
        from graspdb.errors import UnknownNameError

        raise UnknownNameError("repair engine", engine, ENGINES)
    C, c0 = hand.coupling
    lo, hi = hand.q_bounds
    B = len(positions)
    iters = np.broadcast_to(np.asarray(iterations, int), (B,))
    slides = np.broadcast_to(np.asarray(slide, int), (B,)) if target is not None \
        else np.zeros(B, int)
    pulls = np.broadcast_to(np.asarray(pull_step, float), (B, 2))
    q = np.clip(np.array([hand.q_of(th) for th in thetas], float).reshape(B, -1), lo, hi)
    t = np.array(positions, float)
    quat = np.asarray(quaternions_xyzw, float)
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    model = None if engine == "numpy" else compiled_engine(hand, surface)
    if model is not None:
        return _repair_compiled(model, hand, t, quat, q, iters, slides, pulls, target, tol,
                                clearance, deadline)
    if engine == "compiled":
        raise ModuleNotFoundError("the compiled repair needs numba (pip install "
                                  "'graspdb[sample]') and a superquadric, sdf_grid or gp "
                                  f"surface, not {getattr(surface, 'kind', surface)!r}",
                                  name="numba")
    ch = chain(hand)
    n_x = 6 + C.shape[1]
    W = np.r_[np.ones(3), np.full(3, ROTATION_WEIGHT ** 2), np.full(C.shape[1], JOINT_WEIGHT ** 2)]
    out: list[Repaired | None] = [None] * B
    run = np.arange(B)  # the candidates still running
    # each pad's touch normal at the last step, where the next step's touch starts
    # (pad_contact.touch_points; the first scans the pad's samples)
    last = np.zeros((B, len(hand.contacts), 3))
    for it in range(int(iters.max(initial=0)) + 1):
        tr, qr = t[run], quat[run]
        R, o, Z, O = ch.frames_many(_matrices(qr), tr, q[run] @ C.T + c0)
        pts, nus = touch_points(ch, R, o, surface, None if it == 0 else last[run])  # (A, F, 3)
        last[run] = nus
        A, F = pts.shape[:2]
        d = surface.distance_estimate(pts.reshape(-1, 3)).reshape(A, F)
        centres = np.einsum("asij,sj->asi", R[:, ch.sphere_link], ch.sphere_local) \
            + o[:, ch.sphere_link]
        S = centres.shape[1]
        ds = surface.distance_estimate(centres.reshape(-1, 3)).reshape(A, S) - ch.radii \
            if S else np.zeros((A, 0))
        # the verifier's contact: where the pad's normal opposes the surface's at the touch
        # point (on a flat patch pressed on a flat face, the middle, not wherever it lay)
        n_t = surface.normal(pts.reshape(-1, 3)).reshape(A, F, 3)
        canon = np.empty((A, F, 3))
        for j, (c, k) in enumerate(zip(hand.contacts, ch.contact_link)):
            nu = -np.einsum("ai,aij->aj", n_t[:, j], R[:, k])
            canon[:, j] = np.einsum("aij,aj->ai", R[:, k], c.pad.support(nu)) + o[:, k]
        d_canon = surface.distance_estimate(canon.reshape(-1, 3)).reshape(A, F)
        owner, pad_J, pad_r = pad_rows(ch, R, o, surface, nus, tr, Z, O, C)
        worst_pad = np.full(A, -np.inf)
        np.maximum.at(worst_pad, owner, -PAD_SLACK - pad_r)
        # done within the service check's own tolerances (runtime/sample_check.py)
        done = (np.maximum(np.abs(d).max(axis=1), np.abs(d_canon).max(axis=1)) <= tol) \
            & np.all(ds >= -1e-6, axis=1) & (worst_pad <= 1e-6)
        pulling = slides[run] > it
        late = deadline is not None and time.perf_counter() > deadline
        stop = (done & ~pulling) | (iters[run] == it) | late
        for a in np.flatnonzero(stop):
            b = run[a]
            qq = quat[b] if quat[b, 3] >= 0 else -quat[b]
            out[b] = Repaired(t[b].copy(), qq, hand.theta(q[b]), canon[a], d_canon[a].copy(),
                              float(ds[a].min()) if S else float("inf"), it,
                              bool(done[a] and not pulling[a]))
        keep = ~stop
        if not keep.any():
            break
        # the steps of the candidates that go on, as one stacked system
        run, tr, qr = run[keep], tr[keep], qr[keep]
        R, o, Z, O = R[keep], o[keep], Z[keep], O[keep]
        pts, d, centres, ds, n_t = pts[keep], d[keep], centres[keep], ds[keep], n_t[keep]
        A = len(run)
        J = ch.rows_many(ch.contact_link, pts, n_t, tr, Z, O, C)
        H = np.einsum("afi,afj->aij", J, J)
        g = np.einsum("afi,af->ai", J, -d)
        if S:
            # spheres that dip in are lifted to ``clearance``; those in the band just above
            # are held where they are (target: no change), so that the step cannot push
            # them in and the active set does not flip from step to step
            act = (ds < BAND) & np.any(ds < -1e-6, axis=1, keepdims=True)
            if act.any():
                ns = surface.normal(centres.reshape(-1, 3)).reshape(A, S, 3)
                Js = ch.rows_many(ch.sphere_link, centres, ns, tr, Z, O, C) * act[..., None]
                H += np.einsum("asi,asj->aij", Js, Js)
                g += np.einsum("asi,as->ai", Js, np.where(act, np.maximum(clearance - ds, 0), 0))
        # the pad rows of the candidates that go on, each added to its own system
        sel = keep[owner]
        a_new = (np.cumsum(keep) - 1)[owner[sel]]
        np.add.at(H, a_new, np.einsum("pi,pj->pij", pad_J[sel], pad_J[sel]))
        np.add.at(g, a_new, pad_J[sel] * pad_r[sel][:, None])
        pull = np.zeros((A, n_x))
        on = pulling[keep]
        if target is not None and on.any():
            pull[on, :6] = _pull(tr[on], qr[on], target, pulls[run[on]])
        step = _solve(H, g, W, pull)
        # a joint at its limit that the step pushes further is frozen and the step solved
        # again: clipping it afterwards would leave the others waiting for it for ever
        qa = q[run]
        stuck = ((qa <= lo + 1e-12) & (step[:, 6:] < 0)) | ((qa >= hi - 1e-12) & (step[:, 6:] > 0))
        again = np.flatnonzero(stuck.any(axis=1))
        if len(again):
            free = np.ones((len(again), n_x))
            free[:, 6:] = ~stuck[again]
            H2 = H[again] * free[:, :, None] * free[:, None, :]
            step[again] = _solve(H2, g[again] * free, W, pull[again]) * free
        # a trust region: the linearisation holds for centimetres and tenths of radians
        scale = np.minimum(1.0, np.minimum(
            MAX_STEP / np.maximum(np.linalg.norm(step[:, :3], axis=1), 1e-12),
            MAX_TURN / np.maximum(np.maximum(np.linalg.norm(step[:, 3:6], axis=1),
                                             np.abs(step[:, 6:]).max(axis=1, initial=0)), 1e-12)))
        step *= scale[:, None]
        t[run] = tr + step[:, :3]
        nq = quat_mul(rotvec_to_quat_many(step[:, 3:6]).T, qr.T).T
        quat[run] = nq / np.linalg.norm(nq, axis=1, keepdims=True)
        q[run] = np.clip(qa + step[:, 6:], lo, hi)
    return out
