"""Gaussian-process implicit surfaces (paper §5, Algorithm 1), fitted with torch.

g(p) = m(p) + Σ_i α_i k(x_i, p),   k(x, x') = λ² exp(−‖x − x'‖² / σ²)          (1, 2)
α = (K + B)⁻¹ (y − m(X)),  B = diag(noise²)                                       (3)

Labels y: 0 on the surface, −1 at the centre (when it is inside), the prior mean (≥ 1) on an
enclosing sphere, and signed off-surface labels where a mesh or a single view provides them
(objects/off_surface.py, objects/single_view.py). The prior mean
m(p) = ‖(p − c) / a‖ − 1 is the radial function of the ellipsoid with the cloud's bounding
half-extents a: it grows with the distance from the object, so far from the data g tends to
a positive, growing value instead of 0 (a zero-mean GP has a *phantom surface* wherever the
data run out, and the solver would happily put fingertips on it), and where a single view
saw nothing the surface falls back to that ellipsoid.

λ and σ minimise the negative log marginal likelihood (4) by L-BFGS on log-parameters
(torch, objects/gp_likelihood.py). Surface points are added where the posterior variance
(6) of the cloud points is largest (objects/gp_posterior.py), until it is below a threshold;
objects/gp_fit.py runs the rounds.
Only the stored arrays are needed to evaluate g (numpy or CasADi), never torch.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from graspdb.errors import InvalidValueError
from graspdb.objects.base import ImplicitSurface
from graspdb.validation import as_points

N_OUTSIDE = 20  # the paper's 20 points on an enclosing sphere
_EPS_MEAN = 1e-6  # keeps ‖p − c‖ differentiable at the centre


def fibonacci_sphere(n: int) -> np.ndarray:
    """n nearly uniform unit vectors, (n, 3)."""
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = np.pi * (1 + 5 ** 0.5) * i
    return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)


def ellipsoid_mean(p: np.ndarray, centre: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """The prior mean m(p) = ‖(p − c) / a‖ − 1 at points p (N, 3) → (N,)."""
    u = (p - centre) / axes
    return np.sqrt(np.sum(u ** 2, axis=1) + _EPS_MEAN ** 2) - 1.0


def box_prior(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The default prior ellipsoid of points (N, 3): (centre (3,), half-extents (3,)) of
    their axis-aligned bounding box, m; half-extents at least 1 mm (a flat cloud)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    return (lo + hi) / 2, np.maximum((hi - lo) / 2, 1e-3)


def ellipsoid_mean_gradient(p: np.ndarray, centre: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """∇m at points p (N, 3) → (N, 3), 1/m."""
    u = (p - centre) / axes
    d = np.sqrt(np.sum(u ** 2, axis=1, keepdims=True) + _EPS_MEAN ** 2)
    return u / (d * axes)


@dataclass(frozen=True, eq=False)
class GPSurface(ImplicitSurface):
    """A fitted GP implicit surface: everything needed to evaluate g, nothing else."""

    points: np.ndarray  # (m, 3) training inputs, object frame, m
    alpha: np.ndarray  # (m,)
    lam: float  # λ, output scale
    sigma: float  # σ, length scale, m
    centre: np.ndarray  # (3,) prior-mean centre
    axes: np.ndarray  # (3,) prior-mean ellipsoid half-extents, m
    labels: np.ndarray  # (m,) y
    noise: np.ndarray  # (m,) output noise std
    name: str = "gp"
    stats: dict = field(default_factory=dict)  # fit figures: time, max variance, iterations

    kind = "gp"
    approximates_truth = True  # a fit to a cloud or mesh
    # exact: 12–26 ms per iteration, 70 % of it in the Hessian; limited-memory: 4.6–9.5 ms,
    # 1.6–4.4× less solve time in all, verified yield mixed (Barrett 25 exact vs 22 of 48
    # starts over three objects; bench/gp_solver.py)
    program_hessian = "limited-memory"

    def mean(self, p: np.ndarray) -> np.ndarray:
        return ellipsoid_mean(p, self.centre, self.axes)

    def _k(self, p: np.ndarray) -> np.ndarray:
        d2 = np.sum((p[:, None, :] - self.points[None]) ** 2, axis=2)
        return self.lam ** 2 * np.exp(-d2 / self.sigma ** 2)

    def g(self, p) -> np.ndarray:
        p = as_points(p)
        return self.mean(p) + self._k(p) @ self.alpha

    def grad(self, p) -> np.ndarray:
        p = as_points(p)
        k = self._k(p) * self.alpha  # (N, m)
        dk = -2.0 / self.sigma ** 2 * (k.sum(1, keepdims=True) * p - k @ self.points)
        return ellipsoid_mean_gradient(p, self.centre, self.axes) + dk

    def variance(self, p) -> np.ndarray:
        """Posterior variance (6) of g at p, (N,)."""
        p = as_points(p)
        K = self._k(self.points) + np.diag(self.noise ** 2)
        ks = self._k(p)
        return self.lam ** 2 - np.sum(ks * np.linalg.solve(K, ks.T).T, axis=1)

    def project(self, p, iterations: int = 30) -> np.ndarray:
        """Points moved onto g = 0 by damped Newton steps along ∇g, (N, 3).

        A full step g/|∇g|² overshoots wherever ∇g is small (a saddle between lobes, a thin
        part) and can land on a far part of the surface; steps are capped at a tenth of
        the object's radius and halved until |g| decreases."""
        q = as_points(p).copy()
        cap = 0.1 * self.bounding_radius
        gq = self.g(q)
        for _ in range(iterations):
            gr = self.grad(q)
            step = -(gq / np.maximum(np.sum(gr ** 2, axis=1), 1e-12))[:, None] * gr
            norm = np.linalg.norm(step, axis=1, keepdims=True)
            step *= np.minimum(1.0, cap / np.maximum(norm, 1e-15))
            active = np.arange(len(q))  # points still looking for a step that lowers |g|
            for _ in range(6):
                trial = q[active] + step[active]
                gt = self.g(trial)  # only where a step is still pending
                better = np.abs(gt) <= np.abs(gq[active])
                done = active[better]
                q[done], gq[done] = trial[better], gt[better]
                active = active[~better]
                if not len(active):
                    break
                step[active] *= 0.5
        return q

    def signed_distance(self, p, iterations: int = 30) -> np.ndarray:
        """Distance to the zero level set by Newton projection along ∇g (first order)."""
        p = as_points(p)
        return np.sign(self.g(p)) * np.linalg.norm(p - self.project(p, iterations), axis=1)

    @property
    def params(self) -> np.ndarray:
        return np.concatenate([[self.lam, self.sigma], self.axes, self.centre,
                               self.points.ravel(), self.alpha])

    @property
    def bounding_radius(self) -> float:
        surface = self.points[self.labels == 0]
        return float(np.max(np.linalg.norm(surface - self.centre, axis=1)))

    def to_dict(self) -> dict:
        return {"kind": self.kind, "name": self.name, "frame": self.frame,
                "points": self.points.tolist(), "alpha": self.alpha.tolist(),
                "labels": self.labels.tolist(), "noise": self.noise.tolist(),
                "lambda": self.lam, "sigma": self.sigma, "centre": self.centre.tolist(),
                "axes": self.axes.tolist(), "stats": self.stats}

    @classmethod
    def from_dict(cls, d: dict) -> GPSurface:
        if d.get("kind") != "gp":
            raise InvalidValueError("GP model kind", d.get("kind"), "'gp'")
        return cls(np.asarray(d["points"], float), np.asarray(d["alpha"], float),
                   float(d["lambda"]), float(d["sigma"]), np.asarray(d["centre"], float),
                   np.asarray(d["axes"], float), np.asarray(d["labels"], float),
                   np.asarray(d["noise"], float), d.get("name", "gp"), d.get("stats", {}))

    # --- CasADi: parameters [λ, σ, a (3), c (3), X (3m), α (m)] -----------------------------
    @staticmethod
    def _split(params):
        m = (params.shape[0] - 8) // 4
        lam, sigma, a, c = params[0], params[1], params[2:5], params[5:8]
        return lam, sigma, a, c, params[8:8 + 3 * m], params[8 + 3 * m:], m

    @staticmethod
    def casadi_g(p, params):
        import casadi as ca

        lam, sigma, a, c, X, alpha, m = GPSurface._split(params)
        g = ca.sqrt(ca.sumsqr((p - c) / a) + _EPS_MEAN ** 2) - 1.0
        for i in range(m):
            d2 = ca.sumsqr(p - X[3 * i:3 * i + 3])
            g = g + alpha[i] * lam ** 2 * ca.exp(-d2 / sigma ** 2)
        return g

    @staticmethod
    def casadi_clearance(p, params):
        """g / ‖∇g‖: a first-order distance estimate (not a bound: g is not convex)."""
        import casadi as ca

        g = GPSurface.casadi_g(p, params)
        return g / ca.norm_2(ca.gradient(g, p))
