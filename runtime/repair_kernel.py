"""The service's repair (runtime/repair.py) compiled with numba: one candidate at a time.

The numpy repair spends most of a step on numpy's cost per call, not on arithmetic: a step
of 6 candidates is some 400 small array operations (6–7 ms here, 64 % of a sampled query;
bench/sampler.py profiled). This module runs the same step — the same kinematics, pad
touch points (runtime/pad_contact.py), surface (runtime/surface_kernel.py), rows, damped
normal equations, joint freezing and trust region, with the same constants — as compiled
loops over one candidate's links, pads and spheres. What it returns agrees with the numpy
repair's to rounding (tests/runtime/test_repair_kernel.py); the numpy repair stays the
reference and the fallback where numba is not installed or the surface kind is not packed.

Arrays are built once per (hand, surface) (``compiled_model``); the first call compiles the
kernels (about 25 s; cached on disk by numba, so a later process loads them in about 0.5 s;
a read-only input array would compile them again, so inputs are copied). Measured, 12
perturbed stored grasps: 7.4 against 64.6 ms (Barrett, cylinder), 15.2 against 114.7 ms
(Barrett, a YCB grid). Object frame, SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from graspdb.hands.pads import SUPPORT_SMOOTHING
from graspdb.runtime.hand_chain import chain
from graspdb.runtime.pad_contact import (_STENCIL, CURVATURE_FLOOR, LINE_FRACTIONS,
                                         PAD_LEVER, PAD_SLACK, STENCIL_STEP)
from graspdb.runtime.pad_contact import MAX_TURN as TOUCH_TURN
from graspdb.runtime.surface_kernel import evaluate, pack, value


@dataclass(frozen=True, eq=False)
class CompiledModel:
    """One hand on one surface, as the kernel's arrays (HandChain's, the pads', the
    surface's); ``consts`` holds the repair's weights and limits in the order the kernel
    reads them."""

    joints: tuple  # parent, child (J,) int; rot (J, 3, 3); pos, axis (J, 3); k (J,); K, K2
    moves: np.ndarray  # (L, nθ)
    C: np.ndarray  # (nθ, nq)
    c0: np.ndarray  # (nθ,)
    lo: np.ndarray  # (nq,)
    hi: np.ndarray
    spheres: tuple  # link (S,) int, local (S, 3), radii (S,)
    contact_link: np.ndarray  # (F,) int
    grids: tuple  # pad_grid (F, M, 3), pad_normal_grid (F, M, 3), pad_valid (F, M)
    pads: tuple  # rot (F, 3, 3), semi-axes (F, 3), centre (F, 3), radius, half, side (F,),
    # has_extent (F,) bool, extent (F, 4)
    surface: tuple  # kind, params, a1, a2, a3
    consts: np.ndarray


def _consts():
    from graspdb.runtime import repair as r

    return np.array([r.ROTATION_WEIGHT, r.JOINT_WEIGHT, r.BAND, r.MAX_STEP, r.MAX_TURN,
                     r.DAMPING, PAD_SLACK, PAD_LEVER, SUPPORT_SMOOTHING, TOUCH_TURN,
                     CURVATURE_FLOOR, STENCIL_STEP, *LINE_FRACTIONS])


@lru_cache(maxsize=32)
def _hand_arrays(hand):
    ch = chain(hand)
    o = ch.order
    joints = (np.array([j[0] for j in o], np.int64), np.array([j[1] for j in o], np.int64),
              np.array([j[2] for j in o]).reshape(-1, 3, 3),
              np.array([j[3] for j in o]).reshape(-1, 3), np.array([j[4] for j in o]).reshape(-1, 3),
              np.array([j[5] for j in o], np.int64), np.array([j[6] for j in o]).reshape(-1, 3, 3),
              np.array([j[7] for j in o]).reshape(-1, 3, 3))
    C, c0 = hand.coupling
    lo, hi = hand.q_bounds
    pads = ch.pads
    ext = np.array([p.extent if p.extent is not None else (0.0, 0.0, 0.0, 0.0) for p in pads])
    return dict(
        joints=joints, moves=np.ascontiguousarray(ch.moves, float),
        C=np.ascontiguousarray(C, float), c0=np.asarray(c0, float),
        lo=np.asarray(lo, float), hi=np.asarray(hi, float),
        spheres=(np.asarray(ch.sphere_link, np.int64),
                 np.ascontiguousarray(ch.sphere_local, float).reshape(-1, 3),
                 np.asarray(ch.radii, float)),
        contact_link=np.asarray(ch.contact_link, np.int64),
        grids=(np.ascontiguousarray(ch.pad_grid, float),
               np.ascontiguousarray(ch.pad_normal_grid, float), np.asarray(ch.pad_valid, bool)),
        pads=(np.array([p.rotation for p in pads]), np.array([p.semi_axes for p in pads]),
              np.array([p.centre for p in pads]), np.array([p.radius for p in pads], float),
              np.array([p.half_angle_deg for p in pads], float),
              np.array([p.side_half_angle_deg for p in pads], float),
              np.array([p.extent is not None for p in pads]), ext.reshape(-1, 4)))


@lru_cache(maxsize=32)
def compiled_model(hand, surface) -> CompiledModel | None:
    """The kernel's arrays for ``hand`` on ``surface``, or None where the surface's kind
    is not packed (runtime/surface_kernel.py)."""
    ps = pack(surface)
    if ps is None:
        return None
    return CompiledModel(**_hand_arrays(hand),
                         surface=(ps.kind, ps.params, ps.a1, ps.a2, ps.a3), consts=_consts())


def chain_frames(hand, R0, t0, theta):
    """HandChain.frames compiled: link rotations (L, 3, 3), origins (L, 3), joint axes and
    points on them (nθ, 3) for the palm pose (R0 (3, 3), t0 (3,)) and angles θ (nθ,)."""
    a = _hand_arrays(hand)
    L, n_theta = a["moves"].shape
    # copies: numba compiles again for a read-only array (a library's are)
    return _frames(a["joints"], L, n_theta, np.array(R0, float), np.array(t0, float),
                   np.array(theta, float))


# --- small vector helpers ------------------------------------------------------------------
@njit(cache=True)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def _unit(v):
    return v / math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


@njit(cache=True)
def _quat_matrix(q):
    x, y, z, w = q[0], q[1], q[2], q[3]
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@njit(cache=True)
def _quat_mul(a, b):
    ax, ay, az, aw = a[0], a[1], a[2], a[3]
    bx, by, bz, bw = b[0], b[1], b[2], b[3]
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


@njit(cache=True)
def _rotvec_matrix(w):
    a = math.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
    K = np.zeros((3, 3))
    if a > 0:
        u = w / a
        K[0, 1], K[0, 2], K[1, 0] = -u[2], u[1], u[2]
        K[1, 2], K[2, 0], K[2, 1] = -u[0], -u[1], u[0]
    return np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * (K @ K)


@njit(cache=True)
def _dist(surface, p):
    kind, sp, a1, a2, a3 = surface
    return evaluate(kind, sp, a1, a2, a3, p[0], p[1], p[2])


@njit(cache=True)
def _value(surface, p):
    """The distance estimate alone (m): surface_kernel.value."""
    kind, sp, a1, a2, a3 = surface
    return value(kind, sp, a1, a2, a3, p[0], p[1], p[2])


@njit(cache=True)
def _normal(surface, p):
    _, gx, gy, gz = _dist(surface, p)
    return _unit(np.array([gx, gy, gz]))


# --- the hand ------------------------------------------------------------------------------
@njit(cache=True)
def _mm3(A, B, out):
    """out = A B for 3 × 3 matrices, in a loop: numba's @ calls BLAS, whose cost per call is
    most of a 3 × 3 product's time."""
    for i in range(3):
        a0, a1, a2 = A[i, 0], A[i, 1], A[i, 2]
        for j in range(3):
            out[i, j] = a0 * B[0, j] + a1 * B[1, j] + a2 * B[2, j]


@njit(cache=True)
def _frames(joints, L, n_theta, R0, t0, theta):
    parent, child, rot, pos, axis, kk, K, K2 = joints
    R = np.zeros((L, 3, 3))
    o = np.zeros((L, 3))
    Z = np.zeros((n_theta, 3))
    O = np.zeros((n_theta, 3))
    R[0], o[0] = R0, t0
    Rc, RK, RK2 = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    for j in range(len(parent)):
        Rp = R[parent[j]]
        _mm3(Rp, rot[j], Rc)
        x, y, z = _mv(Rp, pos[j, 0], pos[j, 1], pos[j, 2])
        op = o[parent[j]]
        o[child[j], 0], o[child[j], 1], o[child[j], 2] = op[0] + x, op[1] + y, op[2] + z
        k = kk[j]
        if k >= 0:
            Z[k, 0], Z[k, 1], Z[k, 2] = _mv(Rc, axis[j, 0], axis[j, 1], axis[j, 2])
            O[k] = o[child[j]]
            s, c = math.sin(theta[k]), math.cos(theta[k])
            _mm3(Rc, K[j], RK)
            _mm3(Rc, K2[j], RK2)
            R[child[j]] = Rc + s * RK + (1.0 - c) * RK2
        else:
            R[child[j]] = Rc
    return R, o, Z, O


@njit(cache=True)
def _mv(R, x, y, z):
    """R (3, 3) times (x, y, z), as three floats (no array: the hot loops allocate none)."""
    return (R[0, 0] * x + R[0, 1] * y + R[0, 2] * z, R[1, 0] * x + R[1, 1] * y + R[1, 2] * z,
            R[2, 0] * x + R[2, 1] * y + R[2, 2] * z)


@njit(cache=True)
def _mtv(R, x, y, z):
    """Rᵀ (x, y, z)."""
    return (R[0, 0] * x + R[1, 0] * y + R[2, 0] * z, R[0, 1] * x + R[1, 1] * y + R[2, 1] * z,
            R[0, 2] * x + R[1, 2] * y + R[2, 2] * z)


@njit(cache=True)
def _support(pads, f, nx, ny, nz, smooth):
    """Pad f's point (link frame) whose outward normal is ν (link frame, unit)."""
    rot, A, c, rho = pads[0][f], pads[1][f], pads[2][f], pads[3][f]
    lx, ly, lz = _mtv(rot, nx, ny, nz)
    ax, ay, az = lx * A[0], ly * A[1], lz * A[2]
    r = 1.0 / math.sqrt(ax * ax + ay * ay + az * az + smooth)
    px, py, pz = _mv(rot, ax * A[0] * r + rho * lx, ay * A[1] * r + rho * ly,
                     az * A[2] * r + rho * lz)
    return c[0] + px, c[1] + py, c[2] + pz


@njit(cache=True)
def _to_object(Rk, ok, p):
    x, y, z = _mv(Rk, p[0], p[1], p[2])
    return x + ok[0], y + ok[1], z + ok[2]


@njit(cache=True)
def _excess(pads, f, nx, ny, nz, lever, smooth):
    """pad_contact.pad_excess of one normal ν (link frame): m beyond the touching part."""
    rot = pads[0][f]
    l0, _, l2 = _mtv(rot, nx, ny, nz)
    angle = math.degrees(math.acos(min(max(l0, -1.0), 1.0)))
    side = math.degrees(math.asin(min(max(abs(l2), 0.0), 1.0)))
    out = math.radians(max(angle - pads[4][f], side - pads[5][f])) * lever
    if pads[6][f]:
        e = pads[7][f]
        c = pads[2][f]
        sx, sy, sz = _support(pads, f, nx, ny, nz, smooth)
        _, py, pz = _mtv(rot, sx - c[0], sy - c[1], sz - c[2])
        out = max(out, max(max(e[0] - py, py - e[1]), max(e[2] - pz, pz - e[3])))
    return out


@njit(cache=True)
def _unit3(x, y, z):
    r = 1.0 / math.sqrt(x * x + y * y + z * z)
    return x * r, y * r, z * r


@njit(cache=True)
def _tangents3(nx, ny, nz):
    """hand_chain.tangent_basis of one unit normal, as floats: (e1, e2)."""
    a0, a1, a2 = abs(nx), abs(ny), abs(nz)
    if a0 <= a1 and a0 <= a2:  # e = x: n × x
        e1 = _unit3(0.0, nz, -ny)
    elif a1 <= a2:  # e = y
        e1 = _unit3(-nz, 0.0, nx)
    else:  # e = z
        e1 = _unit3(ny, -nx, 0.0)
    e2 = (ny * e1[2] - nz * e1[1], nz * e1[0] - nx * e1[2], nx * e1[1] - ny * e1[0])
    return e1, e2


@njit(cache=True)
def _touch(pads, f, Rk, ok, surface, n0, newton, h, stencil, smooth, turn, floor, fractions):
    """pad_contact.touch of one pad: (object-frame point (3,), link-frame normal ν (3,));
    the line search tries ``fractions`` of each step in turn, stopping at the first that
    lowers d (numpy's evaluates them all at once, and takes the same)."""
    nx, ny, nz = _unit3(n0[0], n0[1], n0[2])
    v = np.empty(7)
    kind, sp, a1, a2, a3 = surface
    for _ in range(newton):
        e1, e2 = _tangents3(nx, ny, nz)
        _stencil(pads, f, Rk, ok, surface, nx, ny, nz, e1, e2, h, stencil, smooth, 0, 7, v)
        s0, s1 = _descent(v, h, floor)
        size = math.sqrt(s0 * s0 + s1 * s1)
        if size < 1e-7:
            break
        cap = min(1.0, turn / size)
        mx = (s0 * e1[0] + s1 * e2[0]) * cap
        my = (s0 * e1[1] + s1 * e2[1]) * cap
        mz = (s0 * e1[2] + s1 * e2[2]) * cap
        moved = False
        for fr in fractions:
            tx, ty, tz = _unit3(nx + fr * mx, ny + fr * my, nz + fr * mz)
            sx, sy, sz = _support(pads, f, tx, ty, tz, smooth)
            px, py, pz = _mv(Rk, sx, sy, sz)
            if value(kind, sp, a1, a2, a3, px + ok[0], py + ok[1], pz + ok[2]) < v[0]:
                nx, ny, nz = tx, ty, tz
                moved = True
                break
        if not moved:
            break
    sx, sy, sz = _support(pads, f, nx, ny, nz, smooth)
    px, py, pz = _mv(Rk, sx, sy, sz)
    return np.array([px + ok[0], py + ok[1], pz + ok[2]]), np.array([nx, ny, nz])


@njit(cache=True)
def _descent(v, h, floor):
    """pad_contact._descent of one stencil v (7,): the saddle-free Newton step (s_u, s_v)."""
    g0, g1, huu, hvv, huv = _derivatives(v, h)
    mid = 0.5 * (huu + hvv)
    rad = math.sqrt(0.25 * (huu - hvv) ** 2 + huv * huv)
    if abs(huv) <= 1e-12 * max(abs(huu) + abs(hvv), 1e-300):
        c, s = (1.0, 0.0) if huu >= hvv else (0.0, 1.0)
    else:
        c, s = huv, mid + rad - huu
        norm = math.sqrt(c * c + s * s)
        c, s = c / norm, s / norm
    l1 = max(abs(mid + rad), floor)
    l2 = max(abs(mid - rad), floor)
    k1 = -(c * g0 + s * g1) / l1
    k2 = -(c * g1 - s * g0) / l2
    return c * k1 - s * k2, s * k1 + c * k2


@njit(cache=True)
def _derivatives(v, h):
    """(g_u, g_v, h_uu, h_vv, h_uv): d's gradient and Hessian in ν's tangent plane from its
    7 stencil values v (pad_contact._STENCIL, h rad apart)."""
    return ((v[1] - v[2]) / (2 * h), (v[3] - v[4]) / (2 * h),
            (v[1] - 2 * v[0] + v[2]) / h ** 2, (v[3] - 2 * v[0] + v[4]) / h ** 2,
            (v[5] - v[1] - v[3] + 2 * v[0] - v[2] - v[4] + v[6]) / (2 * h * h))


@njit(cache=True)
def _stencil(pads, f, Rk, ok, surface, nx, ny, nz, e1, e2, h, stencil, smooth, first, last,
             v):
    """v[first:last]: d(S(ν')) of pad f on a link at (Rk, ok) at the stencil's normals
    ``first`` … ``last`` − 1 around ν (link frame), h rad apart in its tangent plane (e1, e2)."""
    kind, sp, a1, a2, a3 = surface
    for s in range(first, last):
        u, w = h * stencil[s, 0], h * stencil[s, 1]
        dx, dy, dz = _unit3(nx + u * e1[0] + w * e2[0], ny + u * e1[1] + w * e2[1],
                            nz + u * e1[2] + w * e2[2])
        sx, sy, sz = _support(pads, f, dx, dy, dz, smooth)
        px, py, pz = _mv(Rk, sx, sy, sz)
        v[s] = value(kind, sp, a1, a2, a3, px + ok[0], py + ok[1], pz + ok[2])


@njit(cache=True)
def _row(p, n, t, Z, O, moves_link, C, out):
    """nᵀ ∂p/∂(δt, δω, δq) for a point p fixed on a link (hand_chain.rows_many)."""
    out[:3] = n
    r = np.empty(3)
    _cross(p - t, n, r)
    out[3:6] = r
    dth = np.zeros(len(moves_link))
    rn = np.empty(3)
    for j in range(len(moves_link)):
        if moves_link[j] != 0.0:
            _cross(p - O[j], n, rn)
            dth[j] = (rn[0] * Z[j, 0] + rn[1] * Z[j, 1] + rn[2] * Z[j, 2]) * moves_link[j]
    out[6:] = dth @ C


@njit(cache=True)
def _cholesky_solve(M, b):
    """x with M x = b for a symmetric positive definite M (the damped normal equations)."""
    n = len(b)
    Lc = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = M[i, j]
            for k in range(j):
                s -= Lc[i, k] * Lc[j, k]
            Lc[i, j] = math.sqrt(s) if i == j else s / Lc[j, j]
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= Lc[i, k] * y[k]
        y[i] = s / Lc[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= Lc[k, i] * x[k]
        x[i] = s / Lc[i, i]
    return x


@njit(cache=True)
def repair_one(joints, moves, C, c0, lo, hi, spheres, contact_link, grids, pads, surface,
               consts, stencil, t, quat, q, iters, slide, pull_dp, pull_da, has_target, tp, tq,
               tol, clearance, canon, d_canon):
    """One candidate's repair (runtime/repair.py repair_many, the same steps): palm t (3,),
    quat (4,) and q (nq,) are updated in place, ``canon`` (F, 3) and ``d_canon`` (F,)
    filled. Returns (iterations, converged, min sphere clearance m)."""
    rot_w, joint_w, band, max_step, max_turn, damping, slack, lever, smooth = (
        consts[0], consts[1], consts[2], consts[3], consts[4], consts[5], consts[6], consts[7],
        consts[8])
    touch_turn, floor, hs, fractions = consts[9], consts[10], consts[11], consts[12:]
    sph_link, sph_local, radii = spheres
    pad_grid, pad_normals, pad_valid = grids
    L, n_theta = moves.shape
    nq = C.shape[1]
    n_x = 6 + nq
    F, S = len(contact_link), len(radii)
    W = np.empty(n_x)
    W[:3], W[3:6], W[6:] = 1.0, rot_w ** 2, joint_w ** 2
    pts = np.empty((F, 3))
    nus = np.empty((F, 3))
    d = np.empty(F)
    n_t = np.empty((F, 3))
    centres = np.empty((S, 3))
    ds = np.empty(S)
    row = np.empty(n_x)
    turns = np.empty((3, 3, 3))
    for a in range(3):
        e = np.zeros(3)
        e[a] = 1e-5
        turns[a] = _rotvec_matrix(e)
    v7, vm = np.empty(7), np.empty(5)
    min_ds = np.inf
    for it in range(iters + 1):
        theta = C @ q + c0
        R, o, Z, O = _frames(joints, L, n_theta, _quat_matrix(quat), t, theta)
        for f in range(F):
            k = contact_link[f]
            # the first step from the pad's sample nearest the object, the others from the
            # last step's touch (runtime/pad_contact.py touch_points)
            if it == 0:
                best, arg = np.inf, 0
                kind, sp, a1, a2, a3 = surface
                for m in range(pad_grid.shape[1]):
                    if pad_valid[f, m]:
                        px, py, pz = _to_object(R[k], o[k], pad_grid[f, m])
                        v = value(kind, sp, a1, a2, a3, px, py, pz)
                        if v < best:
                            best, arg = v, m
                start = pad_normals[f, arg].copy()
            else:
                start = nus[f].copy()
            pts[f], nus[f] = _touch(pads, f, R[k], o[k], surface, start, 6, hs, stencil,
                                    smooth, touch_turn, floor, fractions)
            d[f] = _value(surface, pts[f])
            n_t[f] = _normal(surface, pts[f])
            # the verifier's contact: where the pad's normal opposes the surface's there
            mx, my, mz = _mtv(R[k], -n_t[f, 0], -n_t[f, 1], -n_t[f, 2])
            canon[f, 0], canon[f, 1], canon[f, 2] = _to_object(
                R[k], o[k], _support(pads, f, mx, my, mz, smooth))
            d_canon[f] = _value(surface, canon[f])
        min_ds = np.inf
        any_in = False
        for s in range(S):
            centres[s, 0], centres[s, 1], centres[s, 2] = _to_object(
                R[sph_link[s]], o[sph_link[s]], sph_local[s])
            ds[s] = _value(surface, centres[s]) - radii[s]
            min_ds = min(min_ds, ds[s])
            any_in = any_in or ds[s] < -1e-6
        # the pad rows: fingers whose contact is within PAD_SLACK of the pad's edge
        e0 = np.empty(F)
        worst = -np.inf
        for f in range(F):
            e0[f] = _excess(pads, f, nus[f, 0], nus[f, 1], nus[f, 2], lever, smooth)
            if e0[f] >= -slack:
                worst = max(worst, e0[f])
        err = 0.0
        for f in range(F):
            err = max(err, max(abs(d[f]), abs(d_canon[f])))
        done = err <= tol and not any_in and worst <= 1e-6
        pulling = slide > it
        if (done and not pulling) or it == iters:
            return it, done and not pulling, min_ds
        H = damping * np.diag(W)
        g = np.zeros(n_x)
        for f in range(F):
            _row(pts[f], n_t[f], t, Z, O, moves[contact_link[f]], C, row)
            H += np.outer(row, row)
            g += row * (-d[f])
        if any_in:
            # spheres that dip in are lifted to ``clearance``, those just above held
            for s in range(S):
                if ds[s] < band:
                    _row(centres[s], _normal(surface, centres[s]), t, Z, O,
                         moves[sph_link[s]], C, row)
                    H += np.outer(row, row)
                    g += row * max(clearance - ds[s], 0.0)
        for f in range(F):
            if e0[f] < -slack:
                continue
            # ∂e/∂(v, ω) by differences over the link's 6 motions of the touch moved by one
            # Newton step from ν₀ with the Hessian at ν₀ (runtime/pad_contact.py pad_rows)
            k = contact_link[f]
            Rl, ol = R[k], o[k]
            nx, ny, nz = nus[f, 0], nus[f, 1], nus[f, 2]
            e1, e2 = _tangents3(nx, ny, nz)
            _stencil(pads, f, Rl, ol, surface, nx, ny, nz, e1, e2, hs, stencil, smooth, 0, 7, v7)
            g0u, g0v, huu, hvv, huv = _derivatives(v7, hs)
            det = huu * hvv - huv * huv
            convex = det > 1e-12 and huu + hvv > 0
            de = np.empty(6)
            for a in range(6):
                if a < 3:
                    oa = ol.copy()
                    oa[a] += 1e-5
                    _stencil(pads, f, Rl, oa, surface, nx, ny, nz, e1, e2, hs, stencil, smooth,
                             1, 5, vm)
                else:
                    Rt = np.empty((3, 3))
                    _mm3(turns[a - 3], Rl, Rt)
                    _stencil(pads, f, Rt, ol, surface, nx, ny, nz, e1, e2, hs, stencil, smooth,
                             1, 5, vm)
                du = (vm[1] - vm[2]) / (2 * hs) - g0u
                dw_ = (vm[3] - vm[4]) / (2 * hs) - g0v
                if convex:
                    s0, s1 = -(hvv * du - huv * dw_) / det, -(huu * dw_ - huv * du) / det
                else:
                    s0, s1 = -du, -dw_
                mx, my, mz = _unit3(nx + s0 * e1[0] + s1 * e2[0], ny + s0 * e1[1] + s1 * e2[1],
                                    nz + s0 * e1[2] + s1 * e2[2])
                de[a] = (_excess(pads, f, mx, my, mz, lever, smooth) - e0[f]) / 1e-5
            dv, dw = de[:3], de[3:]
            joint = np.zeros(n_theta)
            lev = np.empty(3)
            for j in range(n_theta):
                mv = moves[k, j]
                if mv != 0.0:
                    zp = Z[j] * mv
                    _cross(zp, ol - O[j], lev)
                    joint[j] = dv @ lev + dw @ zp
            row[:3] = dv
            r = np.empty(3)
            _cross(ol - t, dv, r)
            row[3:6] = r + dw
            row[6:] = joint @ C
            H += np.outer(row, row)
            g += row * (-slack - e0[f])
        rhs = g.copy()
        if has_target and pulling:
            pull = np.zeros(n_x)
            pull[:3] = tp - t
            rel = _quat_mul(tq, np.array([-quat[0], -quat[1], -quat[2], quat[3]]))
            if rel[3] < 0:
                rel = -rel
            sn = math.sqrt(rel[0] ** 2 + rel[1] ** 2 + rel[2] ** 2)
            pull[3:6] = 2 * rel[:3] * (math.asin(min(sn, 1.0)) / max(sn, 1e-12))
            for lo_c, cap in ((0, pull_dp), (3, pull_da)):
                size = math.sqrt(pull[lo_c] ** 2 + pull[lo_c + 1] ** 2 + pull[lo_c + 2] ** 2)
                pull[lo_c:lo_c + 3] *= min(1.0, cap / max(size, 1e-12))
            rhs += damping * W * pull
        step = _cholesky_solve(H, rhs)
        # a joint at its limit that the step pushes further is frozen and the step solved
        # again
        free = np.ones(n_x)
        stuck = False
        for j in range(nq):
            if (q[j] <= lo[j] + 1e-12 and step[6 + j] < 0) or \
                    (q[j] >= hi[j] - 1e-12 and step[6 + j] > 0):
                free[6 + j] = 0.0
                stuck = True
        if stuck:
            H2 = (H - damping * np.diag(W)) * np.outer(free, free) + damping * np.diag(W)
            step = _cholesky_solve(H2, (rhs - g) + g * free) * free
        tn = math.sqrt(step[0] ** 2 + step[1] ** 2 + step[2] ** 2)
        rn = math.sqrt(step[3] ** 2 + step[4] ** 2 + step[5] ** 2)
        jn = 0.0
        for j in range(nq):
            jn = max(jn, abs(step[6 + j]))
        scale = min(1.0, min(max_step / max(tn, 1e-12), max_turn / max(max(rn, jn), 1e-12)))
        step *= scale
        t += step[:3]
        w = step[3:6]
        a = math.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
        if a < 1e-12:
            dq = np.array([0.5 * w[0], 0.5 * w[1], 0.5 * w[2], 1.0])
        else:
            sa = math.sin(0.5 * a) / a
            dq = np.array([sa * w[0], sa * w[1], sa * w[2], math.cos(0.5 * a)])
        nq4 = _quat_mul(dq, quat)
        quat[:] = nq4 / math.sqrt(nq4 @ nq4)
        for j in range(nq):
            q[j] = min(max(q[j] + step[6 + j], lo[j]), hi[j])
    return iters, False, min_ds


def run(model: CompiledModel, t, quat, q, iters: int, slide: int, pull_step, target,
        tol: float, clearance: float):
    """repair_one on copies: (t, quat, q, canon, d_canon, iterations, converged, min_ds)."""
    t, quat, q = (np.array(v, float) for v in (t, quat, q))
    F = len(model.contact_link)
    canon, d_canon = np.empty((F, 3)), np.empty(F)
    has = target is not None
    # copies: numba compiles again for a read-only array (a library's are)
    tp = np.array(target[0], float) if has else np.zeros(3)
    tq = np.array(target[1], float) if has else np.array([0.0, 0.0, 0.0, 1.0])
    it, ok, min_ds = repair_one(model.joints, model.moves, model.C, model.c0, model.lo,
                                model.hi, model.spheres, model.contact_link, model.grids,
                                model.pads, model.surface, model.consts, _STENCIL, t, quat, q,
                                int(iters), int(slide), float(pull_step[0]),
                                float(pull_step[1]), has, tp, tq, float(tol), float(clearance),
                                canon, d_canon)
    return t, quat, q, canon, d_canon, int(it), bool(ok), float(min_ds)
