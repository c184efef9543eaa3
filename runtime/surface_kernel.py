"""The object surfaces the service's compiled repair evaluates (runtime/repair_kernel.py).

The repair asks a surface for its first-order distance g/‖∇g‖ and its normal at a few
hundred points per step, one point at a time from inside a compiled loop; numpy's cost per
call, not the arithmetic, is what the numpy repair pays for them. ``pack`` turns a stored
surface into plain arrays and ``evaluate`` computes, for one point, what the surface's own
numpy methods compute (objects/superquadric.py ``distance_estimate``, objects/sdf_grid.py
``_eval``, objects/gp.py ``g`` and ``grad``): the same formulas, summed in another order
(tests/runtime/test_repair_kernel.py compares them). Object frame, SI units.

Kinds: superquadric (analytic), sdf_grid (a tricubic B-spline of the signed distance) and
gp (an m-term kernel sum). Any other surface is not packed (``pack`` returns None) and the
repair stays in numpy for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

SUPERQUADRIC, SDF_GRID, GP = 0, 1, 2


@dataclass(frozen=True, eq=False)
class PackedSurface:
    """A surface as the kernel's arrays: ``kind``, its scalars ``params`` and up to three
    arrays (``a1`` (m,), ``a2`` (m, 3), ``a3`` (n, n, n)); empty where the kind has none."""

    kind: int
    params: np.ndarray
    a1: np.ndarray
    a2: np.ndarray
    a3: np.ndarray


def pack(surface) -> PackedSurface | None:
    """The kernel's arrays of ``surface``, or None for a kind it does not evaluate."""
    e1, e2, e3 = np.zeros(0), np.zeros((0, 3)), np.zeros((1, 1, 1))
    kind = getattr(surface, "kind", None)
    if kind == "superquadric":
        from graspdb.objects.superquadric import _SMOOTH

        return PackedSurface(SUPERQUADRIC, np.r_[surface.params, _SMOOTH], e1, e2, e3)
    if kind == "sdf_grid":
        from graspdb.objects.sdf_grid import EPS_OUT

        return PackedSurface(SDF_GRID, np.r_[surface.origin, surface.spacing, surface.n,
                                             EPS_OUT], e1, e2,
                             np.ascontiguousarray(surface.coefficients, float))
    if kind == "gp":
        from graspdb.objects.gp import _EPS_MEAN

        return PackedSurface(GP, np.r_[surface.lam, surface.sigma, surface.centre,
                                       surface.axes, _EPS_MEAN],
                             np.ascontiguousarray(surface.alpha, float),
                             np.ascontiguousarray(surface.points, float), e3)
    return None


@njit(cache=True, fastmath=False)
def _superquadric(sp, x, y, z):
    a, b, c, eps1, eps2, smooth = sp[0], sp[1], sp[2], sp[3], sp[4], sp[5]
    x2 = (x / a) ** 2 + smooth
    y2 = (y / b) ** 2 + smooth
    z2 = (z / c) ** 2 + smooth
    xk, yk, zk = x2 ** (1 / eps2), y2 ** (1 / eps2), z2 ** (1 / eps1)
    s = xk + yk
    sk = s ** (eps2 / eps1)
    F = sk + zk
    f = (sk / s) * (2 / eps1)
    gx = f * (xk / x2) * x / a ** 2
    gy = f * (yk / y2) * y / b ** 2
    gz = (2 / eps1) * (zk / z2) * z / c ** 2
    h = F ** (eps1 / 2)
    d = (h - 1.0) * F / ((eps1 / 2) * h * math.sqrt(gx * gx + gy * gy + gz * gz))
    return d, gx, gy, gz  # ∇F is parallel to ∇g (∂g/∂F > 0)


@njit(cache=True, fastmath=False)
def _weights(t):
    """The uniform cubic B-spline's 4 weights of coefficients i−1 … i+2 at offset t ∈ [0, 1]
    (objects/sdf_grid.py ``_weights``)."""
    s = 1.0 - t
    t2, t3 = t * t, t * t * t
    return (s ** 3 / 6.0, (3 * t3 - 6 * t2 + 4) / 6.0, (-3 * t3 + 3 * t2 + 3 * t + 1) / 6.0,
            t3 / 6.0)


@njit(cache=True, fastmath=False)
def _dweights(t):
    """The derivatives of ``_weights`` at t."""
    s = 1.0 - t
    t2 = t * t
    return (-0.5 * s ** 2, 1.5 * t2 - 2 * t, -1.5 * t2 + t + 0.5, 0.5 * t2)


@njit(cache=True, fastmath=False)
def _axis(x, o, h, n):
    """Along one axis of an n-node grid (node 0 at o, spacing h): (x clamped onto the
    spline's box, the cell i, x's offset in it)."""
    q = min(max(x, o + h), o + h * (n - 2))
    u = (q - o) / h
    i = min(max(int(math.floor(u)), 1), n - 3)  # t reaches 1 at the last node
    return q, i, u - i


@njit(cache=True, fastmath=False)
def _cells(sp, x, y, z):
    """The spline's cell about (x, y, z) on each axis: (clamped coordinate, cell, offset)
    three times, as ``_axis`` gives them (sp: origin (3), spacing (3), nodes, ε_out)."""
    n = int(sp[6])
    return (_axis(x, sp[0], sp[3], n), _axis(y, sp[1], sp[4], n), _axis(z, sp[2], sp[5], n))


@njit(cache=True, fastmath=False)
def _grid(sp, C, x, y, z):
    eps = sp[7]
    (ox, ix, tx), (oy, iy, ty), (oz, iz, tz) = _cells(sp, x, y, z)
    wx, wy, wz = _weights(tx), _weights(ty), _weights(tz)
    dx, dy, dz = _dweights(tx), _dweights(ty), _dweights(tz)
    v = gx = gy = gz = 0.0
    for i in range(4):
        for j in range(4):
            c = C[ix - 1 + i, iy - 1 + j]
            cz = (c[iz - 1] * wz[0] + c[iz] * wz[1] + c[iz + 1] * wz[2] + c[iz + 2] * wz[3])
            cdz = (c[iz - 1] * dz[0] + c[iz] * dz[1] + c[iz + 1] * dz[2] + c[iz + 2] * dz[3])
            v += wx[i] * wy[j] * cz
            gx += dx[i] * wy[j] * cz
            gy += wx[i] * dy[j] * cz
            gz += wx[i] * wy[j] * cdz
    ex, ey, ez = x - ox, y - oy, z - oz
    smooth = math.sqrt(ex * ex + ey * ey + ez * ez + eps * eps)
    # a clamped axis: the spline is constant along it, the box distance's slope counts
    return (v + smooth - eps,  # a distance field: g is the estimate
            ex / smooth if ex != 0 else gx / sp[3],
            ey / smooth if ey != 0 else gy / sp[4],
            ez / smooth if ez != 0 else gz / sp[5])


@njit(cache=True, fastmath=False)
def _grid_value(sp, C, x, y, z):
    """``_grid``'s value alone at one point (a third of its time: no gradient)."""
    eps = sp[7]
    (ox, ix, tx), (oy, iy, ty), (oz, iz, tz) = _cells(sp, x, y, z)
    wx, wy, wz = _weights(tx), _weights(ty), _weights(tz)
    v = 0.0
    for i in range(4):
        vy = 0.0
        for j in range(4):
            c = C[ix - 1 + i, iy - 1 + j]
            vy += wy[j] * (c[iz - 1] * wz[0] + c[iz] * wz[1] + c[iz + 1] * wz[2]
                           + c[iz + 2] * wz[3])
        v += wx[i] * vy
    d2 = (x - ox) ** 2 + (y - oy) ** 2 + (z - oz) ** 2
    return v + math.sqrt(d2 + eps * eps) - eps


@njit(cache=True, fastmath=False)
def grid_values(sp, C, P):
    """(N,) a grid's g at points P (N, 3): ``_grid``'s value alone, with nothing allocated
    per point (the check asks it of some 4000 hand samples per grasp; _grid, which also
    makes the gradient, takes three times as long: 0.05 against 0.17 µs a point)."""
    out = np.empty(P.shape[0])
    for m in range(P.shape[0]):
        out[m] = _grid_value(sp, C, P[m, 0], P[m, 1], P[m, 2])
    return out


@njit(cache=True, fastmath=False)
def _gp(sp, alpha, X, x, y, z):
    lam, sigma = sp[0], sp[1]
    ux, uy, uz = (x - sp[2]) / sp[5], (y - sp[3]) / sp[6], (z - sp[4]) / sp[7]
    dm = math.sqrt(ux * ux + uy * uy + uz * uz + sp[8] ** 2)
    s = sx = sy = sz = 0.0
    inv = 1.0 / sigma ** 2
    for i in range(len(alpha)):
        dx, dy, dz = x - X[i, 0], y - X[i, 1], z - X[i, 2]
        k = lam * lam * math.exp(-(dx * dx + dy * dy + dz * dz) * inv) * alpha[i]
        s += k
        sx += k * X[i, 0]
        sy += k * X[i, 1]
        sz += k * X[i, 2]
    g = dm - 1.0 + s
    gx = ux / (dm * sp[5]) - 2.0 * inv * (s * x - sx)
    gy = uy / (dm * sp[6]) - 2.0 * inv * (s * y - sy)
    gz = uz / (dm * sp[7]) - 2.0 * inv * (s * z - sz)
    return g / math.sqrt(gx * gx + gy * gy + gz * gz), gx, gy, gz


@njit(cache=True, fastmath=False)
def evaluate(kind, sp, a1, a2, a3, x, y, z):
    """(distance estimate m, ∇ direction (3 floats, not unit)) at one point (x, y, z) m."""
    if kind == 0:
        return _superquadric(sp, x, y, z)
    if kind == 1:
        return _grid(sp, a3, x, y, z)
    return _gp(sp, a1, a2, x, y, z)


@njit(cache=True, fastmath=False)
def value(kind, sp, a1, a2, a3, x, y, z):
    """``evaluate``'s distance estimate alone (m): a grid's without its gradient; the other
    kinds' estimate needs the gradient's norm anyway."""
    if kind == 1:
        return _grid_value(sp, a3, x, y, z)
    return evaluate(kind, sp, a1, a2, a3, x, y, z)[0]


@njit(cache=True, fastmath=False)
def evaluate_many(kind, sp, a1, a2, a3, P):
    """(distance estimates (N,), unit normals (N, 3)) at points P (N, 3) (the check's
    distances, ``distance_estimate``, and the tests)."""
    d = np.empty(len(P))
    n = np.empty((len(P), 3))
    for i in range(len(P)):
        v, gx, gy, gz = evaluate(kind, sp, a1, a2, a3, P[i, 0], P[i, 1], P[i, 2])
        size = math.sqrt(gx * gx + gy * gy + gz * gz)
        d[i] = v
        n[i, 0], n[i, 1], n[i, 2] = gx / size, gy / size, gz / size
    return d, n


@njit(cache=True, fastmath=False)
def _sq_h(sp, x, y, z):
    a, b, c, eps1, eps2, smooth = sp[0], sp[1], sp[2], sp[3], sp[4], sp[5]
    xk = ((x / a) ** 2 + smooth) ** (1 / eps2)
    yk = ((y / b) ** 2 + smooth) ** (1 / eps2)
    zk = ((z / c) ** 2 + smooth) ** (1 / eps1)
    return ((xk + yk) ** (eps2 / eps1) + zk) ** (eps1 / 2)


@njit(cache=True, fastmath=False)
def _sq_project(sp, x, y, z):
    """objects/superquadric.py _radial_projection of one point."""
    h = _sq_h(sp, x, y, z)
    if h < 1e-3:  # the centre has no ray: nudged off it
        x += 1e-3 * sp[0]
        h = _sq_h(sp, x, y, z)
    return x / h, y / h, z / h


@njit(cache=True, fastmath=False)
def superquadric_distance(sp, P, Q, iterations):
    """Superquadric.signed_distance (the descent on the surface from its nearest surface
    sample) of points P (N, 3) from starts Q (N, 3), one point at a time: (N,) m."""
    out = np.empty(len(P))
    for i in range(len(P)):
        px, py, pz = P[i, 0], P[i, 1], P[i, 2]
        qx, qy, qz = Q[i, 0], Q[i, 1], Q[i, 2]
        dist = math.sqrt((px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2)
        step = 0.5
        for _ in range(iterations):
            _, gx, gy, gz = _superquadric(sp, qx, qy, qz)
            r = 1.0 / math.sqrt(gx * gx + gy * gy + gz * gz)
            nx, ny, nz = gx * r, gy * r, gz * r
            vx, vy, vz = px - qx, py - qy, pz - qz
            vn = vx * nx + vy * ny + vz * nz
            tx, ty, tz = vx - vn * nx, vy - vn * ny, vz - vn * nz
            cx, cy, cz = _sq_project(sp, qx + step * tx, qy + step * ty, qz + step * tz)
            cd = math.sqrt((px - cx) ** 2 + (py - cy) ** 2 + (pz - cz) ** 2)
            if cd < dist:
                qx, qy, qz, dist = cx, cy, cz, cd
                step = min(step * 1.5, 1.0)
            else:
                step *= 0.5
            if step * math.sqrt(tx * tx + ty * ty + tz * tz) < 1e-8:
                break
        out[i] = -dist if _sq_h(sp, px, py, pz) - 1.0 < 0 else dist
    return out


@njit(cache=True, fastmath=False)
def superquadric_lower_bound(sp, P):
    """Superquadric.distance_lower_bound of points P (N, 3): n · (p − q), q the radial
    projection of p and n the normal there, one point at a time (N,) m."""
    out = np.empty(len(P))
    for i in range(len(P)):
        px, py, pz = P[i, 0], P[i, 1], P[i, 2]
        qx, qy, qz = _sq_project(sp, px, py, pz)
        _, gx, gy, gz = _superquadric(sp, qx, qy, qz)
        out[i] = ((px - qx) * gx + (py - qy) * gy + (pz - qz) * gz) / math.sqrt(
            gx * gx + gy * gy + gz * gz)
    return out


@lru_cache(maxsize=32)
def packed(surface) -> PackedSurface | None:
    """``pack(surface)``, once per surface."""
    return pack(surface)


def _estimate_or_normal(surface, P, which: int, own: str) -> np.ndarray:
    """evaluate_many's distance estimates (``which`` 0) or unit normals (1) at P (N, 3) for
    a grid or a GP; a superquadric's (or an unpacked kind's) own method ``own``."""
    ps = packed(surface)
    if ps is None or ps.kind == SUPERQUADRIC:
        return getattr(surface, own)(P)
    P = np.array(P, float).reshape(-1, 3)  # a copy: a read-only array compiles again
    return evaluate_many(ps.kind, ps.params, ps.a1, ps.a2, ps.a3, P)[which]


def distance_estimate(surface, P) -> np.ndarray:
    """surface.distance_estimate(P) (N,) m, compiled for a grid or a GP (the service's check
    asks it of thousands of hand samples per grasp: a grid's numpy spline costs 5.0 against
    1.5 ms for 3000 points); a superquadric's stays in numpy, whose fractional powers over
    whole arrays are quicker than one point at a time (172 against 276 µs, 1300 points)."""
    ps = packed(surface)
    if ps is not None and ps.kind == SDF_GRID:
        return grid_values(ps.params, ps.a3, np.array(P, float).reshape(-1, 3))
    return _estimate_or_normal(surface, P, 0, "distance_estimate")


def normal(surface, P) -> np.ndarray:
    """surface.normal(P) (N, 3) outward unit normals, compiled for a grid or a GP (their
    numpy methods cost 0.2–0.3 ms a call for three points, against 5 µs: on a YCB grid most
    of the service's check of a sample was such calls); a superquadric's stays in numpy."""
    return _estimate_or_normal(surface, P, 1, "normal")


def distance_lower_bound(surface, P) -> np.ndarray:
    """surface.distance_lower_bound(P) (N,) m of a superquadric, compiled."""
    ps = packed(surface)
    P = np.array(P, float).reshape(-1, 3)
    if ps is None or ps.kind != SUPERQUADRIC:
        return surface.distance_lower_bound(P)
    return superquadric_lower_bound(ps.params, P)


def signed_distance_near(surface, P) -> np.ndarray:
    """surface.signed_distance_near(P) (N,) m, the superquadric's descent compiled (16 steps,
    as its own method takes) and a grid's g (its signed distance) compiled; a GP's Newton
    projection stays in numpy."""
    P = np.array(P, float).reshape(-1, 3)  # a copy: a read-only array compiles again
    kind = getattr(surface, "kind", None)
    if kind == "sdf_grid" and packed(surface) is not None:
        return distance_estimate(surface, P)  # a distance field: g itself
    if kind != "superquadric":
        return surface.signed_distance_near(P)
    from graspdb.objects.superquadric import _SMOOTH, NEAR_ITERATIONS

    Q = surface._surface_sample[surface._sample_tree.query(P)[1]]
    return superquadric_distance(np.r_[surface.params, _SMOOTH], P, np.array(Q, float),
                                 NEAR_ITERATIONS)
