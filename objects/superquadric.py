"""Superquadrics: sizes a, b, c (m) and shape exponents ε1 (along z), ε2 (around z).

We use the radial form g = h − 1 with h = F^(ε1/2) and
F = ((x/a)^(2/ε2) + (y/b)^(2/ε2))^(ε2/ε1) + (z/c)^(2/ε1).
h is positively homogeneous of degree 1 (h(λp) = λ h(p)), which keeps ∇g bounded and the
solver well scaled even for the flat caps of a cylinder (small ε1), where F itself has
exponents of 10 or more. For ε1, ε2 ≤ 2 the solid is convex, so h is convex and
(h − 1)/|∇h| is a rigorous lower bound on the distance to the surface (the tangent plane of
a convex set separates it from the point) — the collision constraint uses exactly that.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from graspdb.errors import InvalidValueError
from graspdb.objects.base import ImplicitSurface
from graspdb.validation import as_points

EPS_RANGE = (0.1, 1.9)
#: keeps (x²)^s differentiable twice at x = 0; moves the surface by nanometres (most for
#: exponents near 1.9, where (1e-12)^(1/ε) is largest)
_SMOOTH = 1e-12
NEAR_ITERATIONS = 16  # signed_distance_near's descent steps (runtime/surface_kernel.py too)


@dataclass(frozen=True)
class Superquadric(ImplicitSurface):
    a: float
    b: float
    c: float
    eps1: float
    eps2: float
    name: str = "superquadric"

    kind = "superquadric"
    PARAM_NAMES = ("a", "b", "c", "eps1", "eps2")

    def __post_init__(self):
        for f in ("a", "b", "c"):
            v = getattr(self, f)
            if not (np.isfinite(v) and 0.001 <= v <= 2.0):
                raise InvalidValueError(f"superquadric size {f}", v, "0.001 m <= size <= 2 m")
        for f in ("eps1", "eps2"):
            v = getattr(self, f)
            if not (np.isfinite(v) and EPS_RANGE[0] <= v <= EPS_RANGE[1]):
                raise InvalidValueError(f"superquadric exponent {f}", v,
                                        f"{EPS_RANGE[0]} <= eps <= {EPS_RANGE[1]} (convex)")

    @property
    def params(self) -> np.ndarray:
        return np.array([self.a, self.b, self.c, self.eps1, self.eps2])

    # --- numpy -------------------------------------------------------------------------
    def _parts(self, p):
        """(p, F (N,), the terms ∇F is made of) at points p of the inside-outside function
        F = h^(2/ε1); each power is taken once and reused: u^(k−1) = u^k / u (u ≥ _SMOOTH)."""
        p = as_points(p)
        x2 = (p[:, 0] / self.a) ** 2 + _SMOOTH
        y2 = (p[:, 1] / self.b) ** 2 + _SMOOTH
        z2 = (p[:, 2] / self.c) ** 2 + _SMOOTH
        xk, yk, zk = x2 ** (1 / self.eps2), y2 ** (1 / self.eps2), z2 ** (1 / self.eps1)
        s = xk + yk
        sk = s ** (self.eps2 / self.eps1)
        return p, sk + zk, (x2, y2, z2, xk, yk, zk, s, sk)

    def _grad_F(self, p, terms) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """∂F/∂x, ∂F/∂y, ∂F/∂z, each (N,), from ``_parts``' terms (unstacked: the repair's
        distance estimate needs only their norm)."""
        x2, y2, z2, xk, yk, zk, s, sk = terms
        c = (sk / s) * (2 / self.eps1)  # ∂F/∂s · (1/ε2) · 2, the x and y terms' factor
        return (c * (xk / x2) * p[:, 0] / self.a ** 2, c * (yk / y2) * p[:, 1] / self.b ** 2,
                (2 / self.eps1) * (zk / z2) * p[:, 2] / self.c ** 2)

    def h(self, p) -> np.ndarray:
        return self._parts(p)[1] ** (self.eps1 / 2)

    def g(self, p) -> np.ndarray:
        return self.h(p) - 1.0

    def grad(self, p) -> np.ndarray:
        p, F, terms = self._parts(p)
        e1 = self.eps1
        return ((e1 / 2) * F ** (e1 / 2 - 1))[:, None] * np.stack(self._grad_F(p, terms), axis=1)

    def distance_estimate(self, p) -> np.ndarray:
        """g/‖∇g‖ from one evaluation of the shared terms (the repair calls it thousands of
        times a query): with h = F^(ε1/2), ∂h/∂F = (ε1/2) h / F, so g/‖∇g‖ =
        (h − 1) F / ((ε1/2) h ‖∇F‖)."""
        p, F, terms = self._parts(p)
        gx, gy, gz = self._grad_F(p, terms)
        h = F ** (self.eps1 / 2)
        return (h - 1.0) * F / ((self.eps1 / 2) * h * np.sqrt(gx * gx + gy * gy + gz * gz))

    def signed_distance(self, p, iterations: int = 80) -> np.ndarray:
        """True signed Euclidean distance: nearest surface sample, then a descent on the surface.

        A dense sample of the surface (rays through a grid on each cube face, projected
        radially) gives a start on the right face; tangential steps towards p, re-projected
        along their ray, are accepted only when they bring the point closer (else the step
        halves), so the iteration cannot cycle or climb onto another face. It stops early
        once no point has a tangential move of more than 10 nm left to try (the verifier
        calls this for every collision sphere and real-geometry sample of every trial).
        """
        p = as_points(p)
        q = self._surface_sample[self._sample_tree.query(p)[1]]
        dist = np.linalg.norm(p - q, axis=1)
        step = np.full(len(p), 0.5)
        live = np.arange(len(p))  # points with a tangential move of > 10 nm left to try
        for _ in range(iterations):
            pl, ql = p[live], q[live]
            n = self.normal(ql)
            v = pl - ql
            vt = v - np.sum(v * n, axis=1, keepdims=True) * n
            cand = self._radial_projection(ql + step[live, None] * vt)
            cand_dist = np.linalg.norm(pl - cand, axis=1)
            better = cand_dist < dist[live]
            q[live] = np.where(better[:, None], cand, ql)
            dist[live] = np.where(better, cand_dist, dist[live])
            step[live] = np.where(better, np.minimum(step[live] * 1.5, 1.0), step[live] * 0.5)
            live = live[step[live] * np.linalg.norm(vt, axis=1) >= 1e-8]
            if not len(live):
                break
        return np.where(self.g(p) < 0, -dist, dist)

    def distance_lower_bound(self, p) -> np.ndarray:
        """(N,) m, at most the distance of points p (N, 3) outside the surface (negative
        inside): n · (p − q), q the radial projection of p onto the surface and n the
        normal there. A convex body lies behind each of its tangent planes, so no point of
        it is nearer p than that plane. One evaluation, no descent (the service's check
        leaves out hand samples with it, runtime/sample_check.py)."""
        p = as_points(p)
        q = self._radial_projection(p)
        return np.sum(self.normal(q) * (p - q), axis=1)

    def signed_distance_near(self, p) -> np.ndarray:
        """signed_distance in 16 descent steps: from the surface sample's nearest point, 16
        steps leave < 0.3 µm of error within 10 cm of a 3 cm cylinder (measured against
        300), at a fifth of the cost of 80."""
        return self.signed_distance(p, iterations=NEAR_ITERATIONS)

    @cached_property
    def _surface_sample(self) -> np.ndarray:
        t = np.linspace(-1.0, 1.0, 41)
        u, v = (a.ravel() for a in np.meshgrid(t, t))
        one = np.ones_like(u)
        dirs = np.concatenate([np.stack(f, axis=1) for s in (1.0, -1.0) for f in
                               ((s * one, u, v), (u, s * one, v), (u, v, s * one))])
        return self._radial_projection(dirs * np.array([self.a, self.b, self.c]))

    @cached_property
    def _sample_tree(self) -> cKDTree:
        return cKDTree(self._surface_sample)

    def _radial_projection(self, p):
        # the centre has no ray: nudge points that deep inside off it
        near_centre = (self.h(p) < 1e-3)[:, None]
        p = np.where(near_centre, p + np.array([1e-3 * self.a, 0.0, 0.0]), p)
        return p / self.h(p)[:, None]

    @property
    def bounding_radius(self) -> float:
        return float(np.sqrt(self.a ** 2 + self.b ** 2 + self.c ** 2))

    def to_dict(self) -> dict:
        return {"kind": self.kind, "name": self.name, "frame": self.frame,
                **{k: float(v) for k, v in zip(self.PARAM_NAMES, self.params)}}

    # --- CasADi (static: the program is built once per kind) ----------------------------
    @staticmethod
    def _casadi_h(p, params):
        a, b, c, e1, e2 = (params[i] for i in range(5))
        x2 = (p[0] / a) ** 2 + _SMOOTH
        y2 = (p[1] / b) ** 2 + _SMOOTH
        z2 = (p[2] / c) ** 2 + _SMOOTH
        F = (x2 ** (1 / e2) + y2 ** (1 / e2)) ** (e2 / e1) + z2 ** (1 / e1)
        return F ** (e1 / 2)

    @staticmethod
    def casadi_g(p, params):
        return Superquadric._casadi_h(p, params) - 1.0

    @staticmethod
    def casadi_clearance(p, params):
        import casadi as ca

        h = Superquadric._casadi_h(p, params)
        return (h - 1.0) / ca.norm_2(ca.gradient(h, p))


def cylinder(radius: float = 0.03, height: float = 0.12, eps1: float = 0.2) -> Superquadric:
    """The paper's cylinder as a superquadric (round section, nearly flat caps)."""
    return Superquadric(radius, radius, height / 2, eps1, 1.0, name="cylinder")
