"""The gravity-balance LPs of a grasp (HiGHS through graspdb/lp.py): the minimal-joint-
torque contact forces that hold an object's weight, for one load or many at once, and the
least grip with which a grasp holds its weight along every axis.

The offline verifier (builder/verify.py) and the service's check of the grasps it samples
(runtime/sample_check.py) use the same ones. Object frame, SI units: m, N, N·m.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from graspdb.lp import ColumnMatrix, WarmStart, solve_lp, solve_lp_rows
from graspdb.quality import WRENCH_DIM, primitive_wrenches


@dataclass(frozen=True)
class GravityBalance:
    """Result of gravity_balance.

    feasible: an admissible balancing force set exists. forces: (F, 3) finger
    forces on the object [N] or None. joint_torques: (n,) [N m] or None.
    torque_sum: minimal sum_k |tau_k| [N m] (nan if infeasible).
    message: solver status text.
    """

    feasible: bool
    forces: np.ndarray | None
    joint_torques: np.ndarray | None
    torque_sum: float
    message: str
    timed_out: bool = False  # the LP ran out of its deadline: not feasible, not infeasible


def _validate_balance_inputs(p, e, jac, tau_max, f_max, w_ext) -> None:
    if p.ndim != 2 or tau_max.ndim != 1:
        raise ValueError(f"need points (F,3), tau_max (n,); got {p.shape}, {tau_max.shape}")
    f, n_joints = p.shape[0], tau_max.shape[0]
    if p.shape != (f, 3) or e.ndim != 3 or e.shape[::2] != (f, 3):
        raise ValueError(f"need points (F,3), edges (F,m,3); got {p.shape}, {e.shape}")
    if jac.shape != (f, 3, n_joints):
        raise ValueError(f"jacobians must be (F,3,n)=({f},3,{n_joints}), got {jac.shape}")
    if w_ext.shape != (WRENCH_DIM,):
        raise ValueError(f"wrench_ext must be (6,), got {w_ext.shape}")
    if not np.all(tau_max >= 0) or not np.all(np.isfinite(tau_max)):
        raise ValueError(f"tau_max must be finite and >= 0 N m, got {tau_max}")
    if not (np.isfinite(f_max) and f_max > 0):
        raise ValueError(f"f_max must be finite and > 0 N, got {f_max}")


def _balance_block(p, e, jac, tau_max, f_max, torque_length):
    """One load's LP rows over x = [a (F*m), u (n)], without the least normal force's
    (``_blocks`` appends them): (A_ub, b_ub, A_eq, tau map); the equalities' right-hand
    side is the load's (gravity_balance_loads)."""
    f, m, _ = e.shape
    n_joints = tau_max.shape[0]
    g = primitive_wrenches(p, e, torque_length).T  # (6, F*m), torque rows / L
    t_map = np.einsum("fkn,fik->nfi", jac, e).reshape(n_joints, f * m)  # tau = T a
    # u_k >= |tau_k| (and u_k <= tau_max_k by the bounds)
    eye_n = np.eye(n_joints)
    finger_sum = np.kron(np.eye(f), np.ones((1, m)))
    a_ub = np.vstack([np.hstack([t_map, -eye_n]), np.hstack([-t_map, -eye_n]),
                      np.hstack([finger_sum, np.zeros((f, n_joints))])])
    b_ub = np.concatenate([np.zeros(2 * n_joints), np.full(f, float(f_max))])
    a_eq = np.hstack([g, np.zeros((WRENCH_DIM, n_joints))])
    return a_ub, b_ub, a_eq, t_map


def _least_normal_rows(e, min_normal_force: float, n_joints: int) -> np.ndarray:
    """(F, F*m + n) rows −Σ_i a_ij (l_ij · axis_j) ≤ −f_min over x = [a, u]: each finger
    pushes at least f_min along its cone's axis (the mean of its edges e (F, m, 3))."""
    f, m, _ = e.shape
    axis = e.mean(axis=1)
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    normal_part = np.einsum("fik,fk->fi", e, axis)  # (F, m)
    rows = -np.einsum("fi,fg->gfi", normal_part, np.eye(f)).reshape(f, f * m)
    return np.hstack([rows, np.zeros((f, n_joints))])


@dataclass(frozen=True, eq=False)
class _Block:
    """One load's LP block column by column: each column's entries, the ≤ rows (local rows
    < len(b_ub), between b_lo and b_ub) and then the 6 equalities, local rows ascending.
    A minimal-torque block (``_balance_block``) is over x = [a (F*m), u (n)] and costs
    Σ u = Σ|τ|; a certificate block only over a, its torques as rows −τ_max ≤ T a ≤ τ_max,
    and costs Σ a (the least total grip: no u columns nor their 2n rows)."""

    rows: np.ndarray  # (nnz,) local row indices
    vals: np.ndarray  # (nnz,)
    counts: np.ndarray  # (width,) entries per column
    b_lo: np.ndarray
    b_ub: np.ndarray
    cost: np.ndarray  # (width,)
    upper: np.ndarray  # (width,) column bounds (the lower ones are 0)
    t_map: np.ndarray  # (n_joints, F*m): tau = T a

    @property
    def width(self) -> int:
        return len(self.counts)


def _block(full, b_lo, b_ub, cost, upper, t_map) -> _Block:
    c, r = np.nonzero(full.T)  # column-major: rows ascending within each column
    return _Block(r, full[r, c], np.bincount(c, minlength=full.shape[1]), b_lo, b_ub, cost,
                  upper, t_map)


def _blocks(p, e, jac, tau_max, f_max, torque_length, kinds) -> dict:
    """A ``_Block`` for each (least normal force N, certificate) in ``kinds``: the
    minimal-torque block without the least normal force's rows is built once and those rows
    appended (the same matrix as building each in full)."""
    a_ub, b_ub, a_eq, t_map = _balance_block(p, e, jac, tau_max, f_max, torque_length)
    n_a, n_joints = t_map.shape[1], len(tau_max)
    torque_cost = np.r_[np.zeros(n_a), np.ones(n_joints)]
    torque_upper = np.r_[np.full(n_a, np.inf), tau_max]
    out = {}
    for v, certificate in kinds:
        if certificate:  # −τ_max ≤ T a ≤ τ_max, Σ_i a_ij ≤ f_max, the equalities: over a
            f = len(e)
            full = np.vstack([t_map, a_ub[2 * n_joints:, :n_a], a_eq[:, :n_a]])
            out[v, certificate] = _block(full, np.r_[-tau_max, np.full(f, -np.inf)],
                                         np.r_[tau_max, np.full(f, float(f_max))],
                                         np.ones(n_a), np.full(n_a, np.inf), t_map)
            continue
        ub, b = a_ub, b_ub
        if v > 0:
            ub = np.vstack([a_ub, _least_normal_rows(e, v, n_joints)])
            b = np.concatenate([b_ub, np.full(len(e), -float(v))])
        out[v, certificate] = _block(np.vstack([ub, a_eq]), np.full(len(b), -np.inf), b,
                                     torque_cost, torque_upper, t_map)
    return out


def gravity_balance(
    points: np.ndarray,
    edges: np.ndarray,
    jacobians: np.ndarray,
    tau_max: np.ndarray,
    f_max: float,
    wrench_ext: np.ndarray,
    torque_length: float,
    min_normal_force: float = 0.0,
) -> GravityBalance:
    """Minimal-joint-torque contact forces balancing an external wrench (LP).

    points (F, 3) [m] and edges (F, m, 3) unit cone edges in the object frame;
    jacobians (F, 3, n): position Jacobian of each contact w.r.t. all n hand
    joints (zero columns for joints a finger does not move); tau_max (n,)
    [N m]; f_max [N] per finger; wrench_ext (6,) physical external wrench
    [force N; torque N m about the object-frame origin]; torque_length [m]
    only rescales the torque rows for conditioning.
    Over cone coefficients a_ij >= 0: sum_ij a_ij [l_ij; p_j x l_ij] = -wrench_ext,
    f_j = sum_i a_ij l_ij, sum_i a_ij <= f_max (a conservative inner bound of
    |f_j| <= f_max since the edges are unit), tau = sum_j J_j^T f_j with
    |tau_k| <= tau_max_k; minimises sum_k |tau_k| (paper eq. 12) via slacks.
    min_normal_force [N]: each finger pushes at least this hard along its cone's axis (the
    mean of its edges), so that no contact of the grasp pushes on nothing.
    """
    out = gravity_balance_loads(points, edges, jacobians, tau_max, f_max,
                                np.asarray(wrench_ext, float)[None], torque_length,
                                min_normal_force)
    return out[0]


def gravity_balance_loads(points, edges, jacobians, tau_max, f_max, wrenches,
                          torque_length: float, min_normal_force: float = 0.0,
                          min_normal_first_only: bool = True,
                          force_cuts=(), lp_options: dict | None = None
                          ) -> list[GravityBalance]:
    """``gravity_balance`` for each of L external wrenches (L, 6) in one LP (one solver
    call: HiGHS' setup, not the problem, is most of a small LP's time). The blocks share
    no variable, so minimising the sum of every load's Σ|τ| gives each load its own
    minimal-torque forces, as L calls would. ``min_normal_force`` applies to the first
    load only unless ``min_normal_first_only`` is False. Infeasible for one load: all are
    reported infeasible (the caller asks whether the grasp holds them all).

    ``force_cuts``: (load k, finger j, unit direction d (3,), bound N) rows d · f_j ≤ bound
    in load k's block — tangent planes of ‖f_j‖ ≤ f_max where an answer went beyond it
    (``gravity_balance_loads_cut``). ``lp_options``: HiGHS options for the LP
    (graspdb/lp.py)."""
    lp = _LoadsLP(points, edges, jacobians, tau_max, f_max, wrenches, torque_length,
                  min_normal_force, min_normal_first_only)
    return lp.solve(range(len(lp.W)), force_cuts, lp_options)


def gravity_balance_loads_cut(points, edges, jacobians, tau_max, f_max, wrenches,
                              torque_length: float, force_limit: float, rounds: int,
                              min_normal_force: float = 0.0, lp_options: dict | None = None,
                              slack: float = 1e-3, deadline: float | None = None,
                              warm: WarmStart | None = None, certificates: bool = False
                              ) -> tuple[list[GravityBalance], int]:
    """``gravity_balance_loads`` whose forces keep ‖f_j‖ ≤ ``force_limit`` (N) where the
    LP's bound on Σ of a finger's edge coefficients (``f_max``) lets larger ones in: a
    force of a load's answer beyond ``force_limit`` × (1 + ``slack``) is cut off by the
    tangent plane of that ball in its direction and the loads so cut are solved again
    (their blocks alone: the others' answers stand, since no block shares a variable),
    ``rounds`` LPs at most. Returns the answers (a load's may still go beyond the limit
    when the rounds run out: the caller checks) and the LPs solved. ``deadline``
    (time.perf_counter() s): no LP runs past it; one that would is stopped and every
    answer says ``timed_out``. ``warm``: the first LP (all the loads, no cuts) starts from
    its basis and keeps its own (graspdb/lp.py WarmStart).

    ``certificates``: the loads after the first only need some forces that hold them (a
    certificate: the service's check of the weight along each axis), not their minimal
    torques: their blocks have no Σ|τ| columns and cost the total grip Σ a instead, and a
    load equal to the first is answered with the first's forces (its block, with the least
    normal force, holds it under more rows). Their ``torque_sum`` is then the answer's Σ|τ|,
    not the least. Measured on the service's 7-load Barrett LPs: 0.68 × HiGHS' time, the
    same feasibility on 196 of 196."""
    lp = _LoadsLP(points, edges, jacobians, tau_max, f_max, wrenches, torque_length,
                  min_normal_force, True, certificates)
    W = lp.W
    same = [k for k in range(1, len(W)) if certificates and np.array_equal(W[k], W[0])]
    solve = [k for k in range(len(W)) if k not in same]
    got = lp.solve(solve, (), lp_options, deadline, warm)
    if not got[0].feasible:
        return [got[0]] * len(W), 1
    out = [None] * len(W)
    for k, r in zip(solve, got):
        out[k] = r
    out, solved = _cut_rounds(lp, out, solve, force_limit, rounds, slack, lp_options,
                              deadline)
    for k in same:
        out[k] = out[0]
    return out, solved


def _cut_rounds(lp, out, loads, force_limit, rounds, slack, lp_options, deadline):
    """``gravity_balance_loads_cut``'s rounds after its first LP over ``loads``."""
    cuts, solved = [], 1
    while solved < rounds and out[0].feasible:
        over = [k for k in loads
                if np.max(np.linalg.norm(out[k].forces, axis=1)) > force_limit * (1 + slack)]
        if not over:
            break
        for k in over:
            for j, f in enumerate(out[k].forces):
                size = float(np.linalg.norm(f))
                if size > force_limit:
                    cuts.append((k, j, f / size, force_limit))
        again = lp.solve(over, [c for c in cuts if c[0] in over], lp_options, deadline)
        solved += 1
        if not again[0].feasible:
            return [again[0]] * len(out), solved
        for k, r in zip(over, again):
            out[k] = r
    return out, solved


def reach_directions(wrenches, torque_length: float, directions):
    """(what the forces must make (L, 6), torque rows / ``torque_length``; the directions
    (6, L + D) ``load_beyond_reach`` looks along: each load's own, then ``directions``)."""
    need = -np.atleast_2d(np.asarray(wrenches, float)).copy()
    need[:, 3:] /= torque_length
    size = np.linalg.norm(need, axis=1, keepdims=True)
    return need, np.hstack([(need / np.where(size > 0, size, 1.0)).T, directions])


def load_beyond_reach(points, inward_normals, mu: float, f_max: float, wrenches,
                      torque_length: float, directions) -> int | None:
    """The first of L external wrenches (L, 6) that no finger forces within Coulomb cones
    of friction ``mu`` and ‖f_j‖ ≤ ``f_max`` (N) can balance, found without an LP; None
    when none is found (which proves nothing).

    Finger j at p_j pushing f_j makes the wrench [f_j; p_j × f_j / torque_length], whose
    reach along a unit direction u = (u_f, u_τ) is g_j · f_j with g_j = u_f + (u_τ × p_j) /
    torque_length. Over the cone of half angle atan μ about the inward normal n_j and the
    ball of radius f_max, g_j · f_j is at most f_max ‖g_j‖ where g_j lies in the cone,
    f_max ‖g_j‖ cos(∠(g_j, n_j) − atan μ) within 90° beyond it, and 0 past that. A load
    needing more along u than the fingers' sum of those is held by no such forces. The
    LPs above keep forces inside pyramids inscribed in these cones, within f_max once cut,
    under torque limits and least normal forces too: so their every answer lies in this
    set, and a load found here makes them infeasible. Measured on the service's checks of
    the default Barrett library's samples: 99 of the 152 infeasible 7-load LPs found, in a
    tenth of the LP's time (directions: each load's own and 524 fixed ones).

    points (F, 3) m, inward_normals (F, 3) unit, object frame; directions (6, D) unit
    columns (each load's own direction is added)."""
    p = np.asarray(points, float)
    n_in = np.asarray(inward_normals, float)
    need, D = reach_directions(wrenches, torque_length, directions)
    g = D[:3].T[None] + np.cross(D[3:].T[None], p[:, None, :]) / torque_length  # (F, D, 3)
    g_size = np.linalg.norm(g, axis=2)
    cos = np.einsum("fdk,fk->fd", g, n_in) / np.maximum(g_size, 1e-300)
    off = np.arccos(np.clip(cos, -1.0, 1.0)) - np.arctan(float(mu))  # beyond the cone, rad
    reach = float(f_max) * (g_size * np.cos(np.clip(off, 0.0, np.pi / 2))).sum(axis=0)
    # beyond the LP's own feasibility tolerance (1e-9 per row), so that no answer HiGHS
    # would give is ruled out here
    beyond = np.any(need @ D > reach * (1 + 1e-9) + 1e-8, axis=1)
    return int(np.argmax(beyond)) if beyond.any() else None


class _LoadsLP:
    """The blocks of ``gravity_balance_loads``' LP, built once (their nonzeros found once
    and laid out along the diagonal by index arithmetic, into HiGHS' column-wise arrays
    directly: scipy's block_diag and vstack, a dense matrix's nonzero() or a COO → CSC
    conversion cost these LPs more than HiGHS' solve does), solved for any of its loads
    with any cuts."""

    def __init__(self, points, edges, jacobians, tau_max, f_max, wrenches, torque_length,
                 min_normal_force, min_normal_first_only, certificates: bool = False):
        p, e = np.asarray(points, float), np.asarray(edges, float)
        jac, tau_max = np.asarray(jacobians, float), np.asarray(tau_max, float)
        W = np.atleast_2d(np.asarray(wrenches, float))
        if W.ndim != 2 or W.shape[1] != WRENCH_DIM or not len(W):
            raise ValueError(f"wrenches must be (L, 6) with L >= 1, got {W.shape}")
        _validate_balance_inputs(p, e, jac, tau_max, f_max, W[0])  # the rest share shapes
        self.e, self.tau_max, self.W = e, tau_max, W
        f, m, _ = e.shape
        self.n_a, self.n_joints = f * m, tau_max.shape[0]
        # the blocks differ only in their right-hand sides, the least normal force rows and
        # whether they are certificates (gravity_balance_loads_cut)
        self.kinds = [(min_normal_force if (i == 0 or not min_normal_first_only) else 0.0,
                       certificates and i > 0) for i in range(len(W))]
        self.made = _blocks(p, e, jac, tau_max, f_max, torque_length, set(self.kinds))
        b_eq = -W.copy()
        b_eq[:, 3:] /= torque_length  # same scaling on both sides keeps physical meaning
        self.b_eq = b_eq

    def solve(self, loads, force_cuts, lp_options, deadline: float | None = None,
              warm: WarmStart | None = None) -> list[GravityBalance]:
        """The answers for ``loads`` (indices into the wrenches), in that order, with the
        ``force_cuts`` of those loads (gravity_balance_loads' form), in one LP, stopped at
        ``deadline`` (time.perf_counter() s) if it has one, from ``warm``'s basis."""
        loads = list(loads)
        e, m = self.e, self.e.shape[1]
        blocks = [self.made[self.kinds[k]] for k in loads]
        n_ub = sum(len(b.b_ub) for b in blocks)
        at = {k: i for i, k in enumerate(loads)}
        cuts: dict = {}  # block → [(row, its m columns in the block, their values)]
        for c, (k, j, d, bound) in enumerate(force_cuts):  # d · Σ_i a_kji l_ji ≤ bound
            cuts.setdefault(at[k], []).append((n_ub + c, j * m + np.arange(m),
                                               e[j] @ np.asarray(d, float)))
        rows, vals, counts = [], [], []
        r_ub, r_eq = 0, n_ub + len(force_cuts)  # rows: the ≤ rows, the cuts, the equalities
        for i, b in enumerate(blocks):
            r = np.where(b.rows < len(b.b_ub), b.rows + r_ub, b.rows - len(b.b_ub) + r_eq)
            x, count, width = b.vals, b.counts, b.width
            if i in cuts:  # the cut rows lie between the block's ≤ rows and its equalities
                col = np.concatenate([np.repeat(np.arange(width), count)]
                                     + [cc for _, cc, _ in cuts[i]])
                r = np.concatenate([r] + [np.full(m, row) for row, _, _ in cuts[i]])
                x = np.concatenate([x] + [cv for _, _, cv in cuts[i]])
                order = np.lexsort((r, col))
                r, x, count = r[order], x[order], np.bincount(col, minlength=width)
            rows.append(r)
            vals.append(x)
            counts.append(count)
            r_ub, r_eq = r_ub + len(b.b_ub), r_eq + WRENCH_DIM
        b_eq = self.b_eq[loads].ravel()
        row_lower = np.concatenate([b.b_lo for b in blocks]
                                   + [np.full(len(force_cuts), -np.inf), b_eq])
        row_upper = np.concatenate([b.b_ub for b in blocks]
                                   + [np.array([float(c[3]) for c in force_cuts]), b_eq])
        n_cols = sum(b.width for b in blocks)
        indptr = np.zeros(n_cols + 1, np.int32)
        np.cumsum(np.concatenate(counts), out=indptr[1:])
        A = ColumnMatrix(indptr, np.concatenate(rows).astype(np.int32), np.concatenate(vals),
                         (len(row_lower), n_cols))
        n_a = self.n_a
        # each minimal-torque block's Σ|τ| and each certificate's Σ a
        res = solve_lp_rows(np.concatenate([b.cost for b in blocks]), A, row_lower, row_upper,
                            upper=np.concatenate([b.upper for b in blocks]),
                            options=lp_options,
                            time_limit=None if deadline is None
                            else deadline - time.perf_counter(), warm=warm)
        if not res.ok:
            return [GravityBalance(False, None, None, float("nan"), res.message,
                                   res.timed_out)] * len(loads)
        out, start = [], 0
        for b in blocks:
            x = res.x[start:start + b.width]
            start += b.width
            a = x[:n_a].reshape(len(e), m)
            tau = b.t_map @ x[:n_a]
            out.append(GravityBalance(True, np.einsum("fi,fik->fk", a, e), tau,
                                      float(x[n_a:].sum() if b.width > n_a
                                            else np.abs(tau).sum()), res.message))
        return out


@dataclass(frozen=True)
class Squeeze:
    """Result of ``squeeze_for_all_loads``: feasible, the least normal force bound (F,) N,
    the forces (K, F, 3) N balancing each load, solver status text."""

    feasible: bool
    normal_forces: np.ndarray | None
    forces: np.ndarray | None
    message: str


def squeeze_for_all_loads(points: np.ndarray, edges: np.ndarray, jacobians: np.ndarray,
                          tau_max: np.ndarray, f_max: float, loads: np.ndarray,
                          torque_length: float) -> Squeeze:
    """The least per-finger normal forces with which every load can be held (LP).

    Over cone coefficients a^k_ij ≥ 0 per load k and N ≥ 0: Σ_ij a^k_ij [l_ij; p_j × l_ij]
    = −load_k (force N, torque N·m about the object origin, torque rows / torque_length),
    the normal component of finger j's force Σ_i a^k_ij l_ij·n_j ≤ N_j for every k,
    Σ_i a^k_ij ≤ f_max, |Σ_j J_jᵀ f^k_j| ≤ τ_max; minimises Σ N_j. Feasible iff each load
    can be balanced within the cones and limits; N is the grip a hand must be able to
    reach at each finger to hold them all (not a model of how a real hand's forces share
    a load, which depends on its stiffness).
    points (F, 3) m, edges (F, m, 3) unit cone edges (their mean direction is the inward
    normal n_j), jacobians (F, 3, n), loads (K, 6).
    """
    p, e = np.asarray(points, float), np.asarray(edges, float)
    jac, tau_max = np.asarray(jacobians, float), np.asarray(tau_max, float)
    loads = np.atleast_2d(np.asarray(loads, float))
    f, m, _ = e.shape
    K, n_joints, n_a = len(loads), tau_max.shape[0], f * m
    normals = e.mean(axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    g = primitive_wrenches(p, e, torque_length).T  # (6, F*m)
    t_map = np.einsum("fkn,fik->nfi", jac, e).reshape(n_joints, n_a)  # tau = T a
    comp = np.einsum("fik,fk->fi", e, normals)  # (F, m) normal component of each edge
    normal_rows = np.zeros((f, n_a))
    for j in range(f):
        normal_rows[j, j * m:(j + 1) * m] = comp[j]
    finger_sum = np.kron(np.eye(f), np.ones((1, m)))
    nv = K * n_a + f  # variables: a^1 … a^K, then N
    rows_eq, rhs_eq, rows_ub, rhs_ub = [], [], [], []
    for k, load in enumerate(loads):
        block = np.zeros((6, nv))
        block[:, k * n_a:(k + 1) * n_a] = g
        rhs = -load.copy()
        rhs[3:] /= torque_length
        rows_eq.append(block)
        rhs_eq.append(rhs)
        nrm = np.zeros((f, nv))
        nrm[:, k * n_a:(k + 1) * n_a] = normal_rows
        nrm[:, K * n_a:] = -np.eye(f)
        rows_ub.append(nrm)
        rhs_ub.append(np.zeros(f))
        for sign in (1.0, -1.0):
            tq = np.zeros((n_joints, nv))
            tq[:, k * n_a:(k + 1) * n_a] = sign * t_map
            rows_ub.append(tq)
            rhs_ub.append(tau_max)
        lim = np.zeros((f, nv))
        lim[:, k * n_a:(k + 1) * n_a] = finger_sum
        rows_ub.append(lim)
        rhs_ub.append(np.full(f, float(f_max)))
    cost = np.zeros(nv)
    cost[K * n_a:] = 1.0
    res = solve_lp(cost, np.vstack(rows_ub), np.concatenate(rhs_ub), np.vstack(rows_eq),
                   np.concatenate(rhs_eq))
    if not res.ok:
        return Squeeze(False, None, None, res.message)
    a = res.x[:K * n_a].reshape(K, f, m)
    return Squeeze(True, res.x[K * n_a:].copy(), np.einsum("kfi,fid->kfd", a, e), res.message)
