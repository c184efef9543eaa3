"""Fit a GPSurface to a point cloud: Algorithm 1 of the paper, with torch for the maths.

torch does the two heavy parts: the marginal-likelihood fit (autograd through a Cholesky
factor) and the posterior variance of every cloud point in one batched triangular solve.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from graspdb.errors import InvalidValueError
from objects.gp import N_OUTSIDE, GPSurface, ellipsoid_mean, fibonacci_sphere


@dataclass(frozen=True)
class GPFitOptions:
    variance_threshold: float = 1e-3  # relative to the prior variance λ² (paper: 0.01 absolute)
    n_initial: int = 30  # surface points before the first fit
    batch: int = 10  # surface points added per round
    max_surface_points: int = 380
    noise_surface: float = 0.01  # output noise std on surface labels
    noise_other: float = 0.05  # on the inside / outside labels
    outside_factor: float = 1.5  # enclosing sphere radius / farthest cloud point
    lbfgs_iterations: int = 30
    seed: int = 0
    sigma_max_fraction: float = 0.5  # σ ≤ this × median radius: ML can over-smooth


def _torch():
    import torch  # deferred: only fitting needs torch

    return torch


def negative_log_marginal_likelihood(log_lam, log_sigma, X, y, noise):
    """Paper eq. (4) as a torch scalar; X (m,3), y (m,) residual targets, noise (m,)."""
    torch = _torch()
    lam2, sigma2 = torch.exp(2 * log_lam), torch.exp(2 * log_sigma)
    d2 = torch.cdist(X, X) ** 2
    K = lam2 * torch.exp(-d2 / sigma2) + torch.diag(noise ** 2)
    L = torch.linalg.cholesky(K)
    a = torch.cholesky_solve(y[:, None], L)
    return 0.5 * (y[:, None] * a).sum() + torch.log(torch.diagonal(L)).sum()


def _farthest_points(P: np.ndarray, n: int, rng) -> list[int]:
    idx = [int(rng.integers(len(P)))]
    d = np.linalg.norm(P - P[idx[0]], axis=1)
    for _ in range(n - 1):
        idx.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(P - P[idx[-1]], axis=1))
    return idx


def fit_gp_surface(cloud, options: GPFitOptions = GPFitOptions(), name: str = "gp",
                   prior: tuple[np.ndarray, np.ndarray] | None = None,
                   interior: tuple[np.ndarray, np.ndarray] | None = None) -> GPSurface:
    """Algorithm 1 on a cloud (N, 3), object frame (centroid origin), metres.

    ``prior`` (centre (3,), half-extents (3,)) replaces the cloud's bounding box as the
    prior-mean ellipsoid and inside point, and ``interior`` (points (k, 3), labels (k,) < 0)
    adds labelled points just inside a single-view cloud's visible surface."""
    torch = _torch()
    t0 = time.perf_counter()
    P = np.asarray(cloud, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < options.n_initial:
        raise InvalidValueError("point cloud", f"shape {P.shape}",
                                f"(N, 3) with N >= {options.n_initial}")
    rng = np.random.default_rng(options.seed)
    lo, hi = P.min(axis=0), P.max(axis=0)
    centre, axes = (lo + hi) / 2, np.maximum((hi - lo) / 2, 1e-3)
    if prior is not None:
        centre, axes = (np.asarray(a, dtype=float) for a in prior)
    radii = np.linalg.norm(P - centre, axis=1)
    r0 = float(np.median(radii))
    outside = centre + options.outside_factor * radii.max() * fibonacci_sphere(N_OUTSIDE)
    fixed_X = np.vstack([outside, centre[None]])
    # the paper labels outside points +1 for a zero-mean GP; with the growing prior mean
    # that label would pull g far below m there (residual 1 − m ≪ 0) and bend the surface
    # out towards them, so they carry m itself (residual 0), which is ≥ 1 on the sphere
    fixed_y = np.concatenate([np.maximum(1.0, ellipsoid_mean(outside, centre, axes)), [-1.0]])
    if interior is not None:
        fixed_X = np.vstack([fixed_X, interior[0]])
        fixed_y = np.concatenate([fixed_y, interior[1]])
    chosen = _farthest_points(P, options.n_initial, rng)
    Pt = torch.tensor(P, dtype=torch.float64)
    log_lam = torch.tensor(0.0, dtype=torch.float64, requires_grad=True)
    log_sigma = torch.tensor(float(np.log(r0)), dtype=torch.float64, requires_grad=True)
    rounds = 0
    while True:
        rounds += 1
        X = np.vstack([fixed_X, P[chosen]])
        y = np.concatenate([fixed_y, np.zeros(len(chosen))])
        noise = np.concatenate([np.full(len(fixed_X), options.noise_other),
                                np.full(len(chosen), options.noise_surface)])
        Xt, nt = torch.tensor(X), torch.tensor(noise)
        yt = torch.tensor(y - ellipsoid_mean(X, centre, axes))  # residual targets
        opt = torch.optim.LBFGS([log_lam, log_sigma], max_iter=options.lbfgs_iterations,
                                line_search_fn="strong_wolfe")

        # σ from 1 mm to a fraction of the object (the ML optimum can over-smooth), λ within
        # a sane range: the line search would otherwise try matrices Cholesky cannot factor
        s_lo, s_hi = float(np.log(1e-3)), float(np.log(options.sigma_max_fraction * r0))

        def closure():
            opt.zero_grad()
            loss = negative_log_marginal_likelihood(log_lam.clamp(-6.0, 6.0),
                                                    log_sigma.clamp(s_lo, s_hi), Xt, yt, nt)
            loss.backward()
            return loss

        opt.step(closure)
        with torch.no_grad():
            log_lam.clamp_(-6.0, 6.0)
            log_sigma.clamp_(s_lo, s_hi)
        with torch.no_grad():
            lam2, sigma2 = torch.exp(2 * log_lam), torch.exp(2 * log_sigma)
            K = lam2 * torch.exp(-torch.cdist(Xt, Xt) ** 2 / sigma2) + torch.diag(nt ** 2)
            L = torch.linalg.cholesky(K)
            ks = lam2 * torch.exp(-torch.cdist(Pt, Xt) ** 2 / sigma2)  # (N, m)
            v = torch.linalg.solve_triangular(L, ks.T, upper=False)
            var = (lam2 - (v ** 2).sum(0)).numpy()
            alpha = torch.cholesky_solve(yt[:, None], L)[:, 0].numpy()
        var[chosen] = -np.inf
        # full: the point budget is spent, or every cloud point is already a training point
        full = len(chosen) >= min(options.max_surface_points, len(P))
        # relative to the prior variance λ², so the criterion does not depend on the scale of g
        if var.max() < options.variance_threshold * float(lam2) or full:
            break
        chosen += _spread_top(P, var, options.batch, float(sigma2) ** 0.5 / 4)
    # the variance of points not in the training set (none left: the cloud is all training)
    rest = float(var[np.isfinite(var)].max()) if np.isfinite(var).any() else 0.0
    stats = {"training_points": len(X), "surface_points": len(chosen),
             "max_variance_on_cloud": rest,
             "max_relative_variance": rest / float(lam2),
             "rounds": rounds, "fit_time_s": time.perf_counter() - t0,
             "hit_point_budget": bool(full)}
    return GPSurface(X, alpha, float(lam2) ** 0.5, float(sigma2) ** 0.5, centre, axes,
                     y, noise, name, stats)


def _spread_top(P, var, k, min_gap) -> list[int]:
    """Up to k cloud points of largest variance, at least ``min_gap`` apart."""
    out = []
    for i in np.argsort(-var):
        if not np.isfinite(var[i]) or len(out) == k:
            break
        if all(np.linalg.norm(P[i] - P[j]) >= min_gap for j in out):
            out.append(int(i))
    return out
