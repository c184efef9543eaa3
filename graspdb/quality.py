"""Independent numerical checks of a multi-fingered grasp (numpy, scipy's qhull, HiGHS).

These functions deliberately avoid the optimisation stack used to *synthesise*
grasps, so they can serve as an external check of its results. They sit below every
layer: the offline verifier (builder/verify.py) and the service's check of the grasps it
samples (runtime/sample_check.py) use the same ones.
Units are SI throughout: metres, newtons, newton-metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import null_space
from scipy.spatial import ConvexHull, QhullError

from graspdb.lp import solve_lp, solve_lp_rows

_WRENCH_DIM = 6


def load_wrenches(weight: float, directions, centre_of_mass=None) -> np.ndarray:
    """The physical wrenches (K, 6) of an object's weight along each unit direction (K, 3):
    [force N; torque N·m about the object-frame origin]. The weight acts at the object's
    centre of mass ``centre_of_mass`` (3,) m, object frame (None: at the origin), so its
    torque about the origin is c × (w d): a mug whose centre of mass lies 8.5 mm off its
    frame's origin (the YCB scan) asks the fingers for that torque too."""
    d = np.atleast_2d(np.asarray(directions, float))
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"directions must be (K, 3), got {d.shape}")
    force = float(weight) * d
    c = np.zeros(3) if centre_of_mass is None else np.asarray(centre_of_mass, float)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise ValueError(f"centre_of_mass must be a finite 3-vector (m), got {centre_of_mass!r}")
    return np.hstack([force, np.cross(c, force)])


def friction_cone_edges(normal_in: np.ndarray, mu: float, m: int = 8,
                        hint: np.ndarray | None = None) -> np.ndarray:
    """Unit edges (m, 3) of the m-sided pyramid linearising a Coulomb cone.

    normal_in: (3,) inward contact normal (direction the finger pushes), any
    nonzero length. mu: Coulomb friction coefficient (> 0, finite). Each edge
    makes the angle atan(mu) with the normal; edges are spaced 2*pi/m about it.
    hint: (3,) a direction off the normal; the first edge leans towards it, as the
    grasp program turns its pyramids (builder/program_terms._tangents). Without it the
    turn is the normal's null space's.
    """
    n = np.asarray(normal_in, dtype=float)
    if n.shape != (3,) or not np.all(np.isfinite(n)):
        raise ValueError(f"normal_in must be a finite 3-vector, got {normal_in!r}")
    norm = float(np.linalg.norm(n))
    if norm <= 1e-12:
        raise ValueError(f"normal_in must be nonzero (norm > 1e-12), got norm {norm}")
    if not (np.isfinite(mu) and mu > 0):
        raise ValueError(f"mu must be finite and > 0, got {mu}")
    if int(m) != m or m < 3:
        raise ValueError(f"m must be an integer >= 3, got {m}")
    n = n / norm
    if hint is not None:
        t1 = np.asarray(hint, float) - np.dot(hint, n) * n
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
    else:
        # Null space gives an orthonormal tangent basis without a hint vector that
        # could be (nearly) parallel to the normal.
        t = null_space(n[None, :])
        t1, t2 = t[:, 0], t[:, 1]
        if np.dot(np.cross(t1, t2), n) < 0:  # right-handed (t1, t2, n) for determinism
            t2 = -t2
    phi = 2.0 * np.pi * np.arange(int(m)) / int(m)
    edges = n + mu * (np.cos(phi)[:, None] * t1 + np.sin(phi)[:, None] * t2)
    return edges / np.linalg.norm(edges, axis=1, keepdims=True)


def primitive_wrenches(
    points: np.ndarray, edges: np.ndarray, torque_length: float
) -> np.ndarray:
    """Primitive contact wrenches (F*m, 6): rows [l, (p x l) / torque_length].

    points: (F, 3) contact positions in the object frame [m]. edges: (F, m, 3)
    unit cone edges [N per unit coefficient]. torque_length [m] > 0 makes
    torques commensurate with forces. Positive spanning and the sign of the
    Ferrari-Canny epsilon are invariant to it (it is an invertible linear map
    of wrench space); only epsilon's magnitude depends on it.
    """
    p = np.asarray(points, dtype=float)
    e = np.asarray(edges, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or e.ndim != 3 or e.shape[::2] != (p.shape[0], 3):
        raise ValueError(f"need points (F,3), edges (F,m,3); got {p.shape}, {e.shape}")
    if not (np.isfinite(torque_length) and torque_length > 0):
        raise ValueError(f"torque_length must be finite and > 0 m, got {torque_length}")
    torques = np.cross(p[:, None, :], e) / torque_length
    return np.concatenate([e, torques], axis=2).reshape(-1, _WRENCH_DIM)


def _check_wrenches(wrenches: np.ndarray) -> np.ndarray:
    w = np.asarray(wrenches, dtype=float)
    if w.ndim != 2 or w.shape[1] != _WRENCH_DIM or not np.all(np.isfinite(w)):
        raise ValueError(f"wrenches must be a finite (K, 6) array, got shape {w.shape}")
    return w


def ferrari_canny_epsilon(wrenches: np.ndarray) -> float:
    """Ferrari-Canny Q1 (L1) epsilon of primitive wrenches (K, 6).

    Radius of the largest origin-centred ball inside conv(wrenches), via qhull
    (default options). Returns min over facets of -offset (qhull facet normals
    are unit and outward), i.e. the signed origin-to-facet distance: > 0 iff
    the origin is strictly inside, <= 0 if it is on the boundary or outside.
    Returns 0.0 if the wrenches do not span R^6 (rank < 6 or qhull reports a
    degenerate, flat input), since then no ball fits.
    """
    w = _check_wrenches(wrenches)
    if w.shape[0] <= _WRENCH_DIM or np.linalg.matrix_rank(w) < _WRENCH_DIM:
        return 0.0
    try:
        hull = ConvexHull(w)
    except QhullError:
        # Linear rank 6 but affinely flat: the origin cannot be interior.
        return 0.0
    normals, offsets = hull.equations[:, :-1], hull.equations[:, -1]
    # Normals are unit already; renormalising guards against merged facets.
    return float(np.min(-offsets / np.linalg.norm(normals, axis=1)))


def positively_spans(wrenches: np.ndarray, tol: float = 1e-9) -> bool:
    """True iff the wrenches (K, 6) positively span R^6 (force closure).

    Test: rank 6 and some strictly positive combination sum_i c_i w_i = 0
    (equivalent to c_i >= 1 after scaling). Solved with HiGHS as
    max s s.t. sum c = 1, c_i >= s, W^T c = 0; positive spanning iff s > tol.
    Independent of qhull, so it cross-checks ferrari_canny_epsilon.
    """
    w = _check_wrenches(wrenches)
    lengths = np.linalg.norm(w, axis=1)
    if np.any(lengths == 0.0):
        w = w[lengths > 0.0]
        lengths = lengths[lengths > 0.0]
    if w.shape[0] <= _WRENCH_DIM:
        return False
    # Positive row scaling preserves positive spanning and fixes LP conditioning.
    w = w / lengths[:, None]
    sv = np.linalg.svd(w, compute_uv=False)
    if sv[_WRENCH_DIM - 1] <= tol * sv[0]:
        return False
    k = w.shape[0]
    # Variables x = [c (K), s]; minimise -s.
    cost = np.zeros(k + 1)
    cost[-1] = -1.0
    a_eq = np.vstack([np.hstack([w.T, np.zeros((_WRENCH_DIM, 1))]),
                      np.hstack([np.ones((1, k)), np.zeros((1, 1))])])
    b_eq = np.concatenate([np.zeros(_WRENCH_DIM), [1.0]])
    a_ub = np.hstack([-np.eye(k), np.ones((k, 1))])  # s - c_i <= 0
    res = solve_lp(cost, a_ub, np.zeros(k), a_eq, b_eq)
    return bool(res.ok and -res.objective > tol)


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


def _validate_balance_inputs(p, e, jac, tau_max, f_max, w_ext) -> None:
    if p.ndim != 2 or tau_max.ndim != 1:
        raise ValueError(f"need points (F,3), tau_max (n,); got {p.shape}, {tau_max.shape}")
    f, n_joints = p.shape[0], tau_max.shape[0]
    if p.shape != (f, 3) or e.ndim != 3 or e.shape[::2] != (f, 3):
        raise ValueError(f"need points (F,3), edges (F,m,3); got {p.shape}, {e.shape}")
    if jac.shape != (f, 3, n_joints):
        raise ValueError(f"jacobians must be (F,3,n)=({f},3,{n_joints}), got {jac.shape}")
    if w_ext.shape != (_WRENCH_DIM,):
        raise ValueError(f"wrench_ext must be (6,), got {w_ext.shape}")
    if not np.all(tau_max >= 0) or not np.all(np.isfinite(tau_max)):
        raise ValueError(f"tau_max must be finite and >= 0 N m, got {tau_max}")
    if not (np.isfinite(f_max) and f_max > 0):
        raise ValueError(f"f_max must be finite and > 0 N, got {f_max}")


def _balance_block(p, e, jac, tau_max, f_max, torque_length, min_normal_force):
    """One load's LP rows over x = [a (F*m), u (n)]: (A_ub, b_ub, A_eq, tau map); the
    equalities' right-hand side is the load's (gravity_balance_loads)."""
    f, m, _ = e.shape
    n_joints = tau_max.shape[0]
    g = primitive_wrenches(p, e, torque_length).T  # (6, F*m), torque rows / L
    t_map = np.einsum("fkn,fik->nfi", jac, e).reshape(n_joints, f * m)  # tau = T a
    n_a = f * m
    # u_k >= |tau_k| (and u_k <= tau_max_k by the bounds)
    eye_n = np.eye(n_joints)
    finger_sum = np.kron(np.eye(f), np.ones((1, m)))
    a_ub = np.vstack([np.hstack([t_map, -eye_n]), np.hstack([-t_map, -eye_n]),
                      np.hstack([finger_sum, np.zeros((f, n_joints))])])
    b_ub = np.concatenate([np.zeros(2 * n_joints), np.full(f, float(f_max))])
    if min_normal_force > 0:  # −Σ_i a_ij (l_ij · axis_j) ≤ −f_min
        axis = e.mean(axis=1)
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        normal_part = np.einsum("fik,fk->fi", e, axis)  # (F, m)
        rows = -np.einsum("fi,fg->gfi", normal_part, np.eye(f)).reshape(f, n_a)
        a_ub = np.vstack([a_ub, np.hstack([rows, np.zeros((f, n_joints))])])
        b_ub = np.concatenate([b_ub, np.full(f, -float(min_normal_force))])
    a_eq = np.hstack([g, np.zeros((_WRENCH_DIM, n_joints))])
    return a_ub, b_ub, a_eq, t_map


@dataclass(frozen=True, eq=False)
class _BlockNonzeros:
    """One load's LP block (``_balance_block``) as row, column, value triplets."""

    ub_rows: np.ndarray
    ub_cols: np.ndarray
    ub_vals: np.ndarray
    b_ub: np.ndarray
    eq_rows: np.ndarray
    eq_cols: np.ndarray
    eq_vals: np.ndarray
    t_map: np.ndarray  # (n_joints, F*m): tau = T a


def _block_nonzeros(p, e, jac, tau_max, f_max, torque_length, min_normal_force):
    a_ub, b_ub, a_eq, t_map = _balance_block(p, e, jac, tau_max, f_max, torque_length,
                                             min_normal_force)
    ur, uc = np.nonzero(a_ub)
    er, ec = np.nonzero(a_eq)
    return _BlockNonzeros(ur, uc, a_ub[ur, uc], b_ub, er, ec, a_eq[er, ec], t_map)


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
    load only unless
    ``min_normal_first_only`` is False. Infeasible for one load: all are reported
    infeasible (the caller asks whether the grasp holds them all).

    ``force_cuts``: (load k, finger j, unit direction d (3,), bound N) rows d · f_j ≤ bound
    in load k's block — tangent planes of ‖f_j‖ ≤ f_max where an answer went beyond it
    (runtime/sample_check.py cuts until none does). ``lp_options``: HiGHS options for the
    LP (graspdb/lp.py)."""
    p, e = np.asarray(points, float), np.asarray(edges, float)
    jac, tau_max = np.asarray(jacobians, float), np.asarray(tau_max, float)
    W = np.atleast_2d(np.asarray(wrenches, float))
    for w in W:
        _validate_balance_inputs(p, e, jac, tau_max, f_max, w)
    f, m, _ = e.shape
    n_a, n_joints = f * m, tau_max.shape[0]
    # the blocks differ only in their right-hand sides and in the least normal force rows,
    # so each distinct block's nonzeros are found once and laid out along the diagonal by
    # index arithmetic: scipy's block_diag and vstack, or a dense matrix's nonzero(), cost
    # these LPs more than HiGHS' solve does (the service's check, graspdb/lp.py)
    from scipy.sparse import coo_matrix

    mins = [min_normal_force if (i == 0 or not min_normal_first_only) else 0.0
            for i in range(len(W))]
    made = {v: _block_nonzeros(p, e, jac, tau_max, f_max, torque_length, v) for v in set(mins)}
    width = n_a + n_joints
    n_ub = sum(len(made[v].b_ub) for v in mins)
    rows, cols, vals = [], [], []
    r_ub, r_eq = 0, n_ub + len(force_cuts)  # rows: every block's ≤, the cuts, the equalities
    for k, v in enumerate(mins):
        b = made[v]
        rows += [b.ub_rows + r_ub, b.eq_rows + r_eq]
        cols += [b.ub_cols + k * width, b.eq_cols + k * width]
        vals += [b.ub_vals, b.eq_vals]
        r_ub, r_eq = r_ub + len(b.b_ub), r_eq + _WRENCH_DIM
    for c, (k, j, d, bound) in enumerate(force_cuts):  # d · Σ_i a_kji l_ji ≤ bound
        rows.append(np.full(m, n_ub + c))
        cols.append(k * width + j * m + np.arange(m))
        vals.append(e[j] @ np.asarray(d, float))
    b_eq = -W.copy()
    b_eq[:, 3:] /= torque_length  # same scaling on both sides keeps physical meaning
    b_eq = b_eq.ravel()
    row_lower = np.concatenate([np.full(n_ub + len(force_cuts), -np.inf), b_eq])
    row_upper = np.concatenate([made[v].b_ub for v in mins]
                               + [np.array([float(c[3]) for c in force_cuts]), b_eq])
    A = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                   shape=(len(row_lower), len(W) * width)).tocsc()
    t_maps = [made[v].t_map for v in mins]
    cost = np.tile(np.r_[np.zeros(n_a), np.ones(n_joints)], len(W))  # every load's Σ|τ|
    res = solve_lp_rows(cost, A, row_lower, row_upper,
                        upper=np.tile(np.r_[np.full(n_a, np.inf), tau_max], len(W)),
                        options=lp_options)
    if not res.ok:
        return [GravityBalance(False, None, None, float("nan"), res.message)] * len(W)
    out = []
    for i, t_map in enumerate(t_maps):
        x = res.x[i * width:(i + 1) * width]
        a = x[:n_a].reshape(f, m)
        tau = t_map @ x[:n_a]
        out.append(GravityBalance(True, np.einsum("fi,fik->fk", a, e), tau,
                                  float(x[n_a:].sum()), res.message))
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
