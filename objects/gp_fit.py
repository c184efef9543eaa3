"""Fit a GPSurface to a point cloud: Algorithm 1 of the paper, with torch for the maths.

Surface points are added in rounds where the posterior variance on the cloud is largest;
λ, σ minimise the negative log marginal likelihood (4) by torch L-BFGS.

Two schedules for the hyperparameters (``GPFitOptions.hyper_schedule``):

* ``"every_round"`` (this module's earlier behaviour): L-BFGS every round,
  then a fresh Cholesky factor and variance for every cloud point.
* ``"growth"`` (default): L-BFGS only when the surface set has grown by ``hyper_growth``
  since the last optimisation, warm-started, and again on the final set before the fit is
  accepted. In between, λ, σ are fixed, so the Cholesky factor of K + B only gains rows: it
  is grown by a block update and each cloud point's variance loses only the new rows of
  L⁻¹k* (O(b·m·N) per round instead of O(m²·N) for the full triangular solve).

The stopping rule is the same for both: max posterior variance on the cloud < threshold·λ²,
or the point budget spent, judged with hyperparameters optimised on the final set (if they
moved enough there for the test to fail, rounds go on). The fit runs on one torch thread
by default (``torch_threads``): see GPFitOptions.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from graspdb.errors import InvalidValueError
from graspdb.objects.gp import N_OUTSIDE, GPSurface, box_prior, ellipsoid_mean, fibonacci_sphere
from graspdb.objects.gp_likelihood import optimise_hyperparameters
from graspdb.objects.gp_posterior import IncrementalPosterior
from graspdb.objects.sampling import farthest_points

SCHEDULES = ("growth", "every_round")
_LOG_LAM_RANGE = (-6.0, 6.0)  # λ within a sane range: see _log_bounds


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
    hyper_schedule: str = "growth"  # or "every_round" (the earlier one, slower): module doc
    hyper_growth: float = 1.5  # "growth": re-optimise once the surface set is this × larger
    autograd_nll: bool = False  # L-BFGS gradient by autograd through Cholesky (slower)
    # torch intra-op threads during the fit, restored after; None: leave torch's setting.
    # The matrices (m ≤ ~400) gain nothing from more on 2 cores, and while another process
    # holds a core, OpenMP threads wait on each other: a fit took ~16 s with 2, 0.26 s with 1
    torch_threads: int | None = 1
    # where torch computes: "cpu", "cuda", or "auto" (cuda when torch sees one). The
    # batched variance of every cloud point is the part a GPU would take; at m ≤ ~500 the
    # CPU is fast (0.13–0.23 s), and no GPU was available to measure the cuda path on
    device: str = "cpu"


def _torch():
    import torch  # deferred: only fitting needs torch

    return torch


DEVICES = ("cpu", "cuda", "auto")


def resolve_device(device: str) -> str:
    """"cpu" or "cuda" for GPFitOptions.device; an unknown name or a cuda that torch cannot
    see is an InvalidValueError that says so."""
    if device not in DEVICES:
        raise InvalidValueError("GP fit device", device, " or ".join(map(repr, DEVICES)))
    if device == "cpu":
        return "cpu"
    has_cuda = _torch().cuda.is_available()
    if device == "cuda" and not has_cuda:
        raise InvalidValueError("GP fit device", device, "'cpu' or 'auto' (torch sees no CUDA)")
    return "cuda" if has_cuda else "cpu"


def _log_bounds(r0: float, options: GPFitOptions):
    """Bounds on (log λ, log σ), (2,) torch each: σ from 1 mm to a fraction of the object
    (the ML optimum can over-smooth), λ within a sane range: the line search would otherwise
    try matrices Cholesky cannot factor."""
    torch = _torch()
    dev = resolve_device(options.device)
    lo = torch.tensor([_LOG_LAM_RANGE[0], np.log(1e-3)], dtype=torch.float64, device=dev)
    hi = torch.tensor([_LOG_LAM_RANGE[1], np.log(options.sigma_max_fraction * r0)],
                      dtype=torch.float64, device=dev)
    return lo, hi


def _fixed_points(P, options: GPFitOptions, prior, interior, centre_inside: bool = True):
    """The labelled non-surface points and the prior mean's ellipsoid (the centre, labelled
    −1, only when ``centre_inside``).

    Returns X (k, 3), y (k,), centre (3,), axes (3,), r0 (median cloud radius, m)."""
    centre, axes = box_prior(P)
    if prior is not None:
        centre, axes = (np.asarray(a, dtype=float) for a in prior)
    radii = np.linalg.norm(P - centre, axis=1)
    outside = centre + options.outside_factor * radii.max() * fibonacci_sphere(N_OUTSIDE)
    X = np.vstack([outside, centre[None]]) if centre_inside else outside
    # the paper labels outside points +1 for a zero-mean GP; with the growing prior mean
    # that label would pull g far below m there (residual 1 − m ≪ 0) and bend the surface
    # out towards them, so they carry m itself (residual 0), which is ≥ 1 on the sphere
    y = np.concatenate([np.maximum(1.0, ellipsoid_mean(outside, centre, axes)),
                        [-1.0] if centre_inside else []])
    if interior is not None:
        X = np.vstack([X, interior[0]])
        y = np.concatenate([y, interior[1]])
    return X, y, centre, axes, float(np.median(radii))


def _check_options(P: np.ndarray, options: GPFitOptions) -> None:
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < options.n_initial:
        raise InvalidValueError("point cloud", f"shape {P.shape}",
                                f"(N, 3) with N >= {options.n_initial}")
    if options.hyper_schedule not in SCHEDULES:
        raise InvalidValueError("hyper_schedule", options.hyper_schedule, " or ".join(SCHEDULES))
    if options.hyper_schedule == "growth" and not options.hyper_growth > 1.0:
        raise InvalidValueError("hyper_growth", options.hyper_growth, "a factor > 1")
    if options.torch_threads is not None and options.torch_threads < 1:
        raise InvalidValueError("torch_threads", options.torch_threads, "None or >= 1")
    resolve_device(options.device)


@contextmanager
def _torch_threads(n: int | None) -> Iterator[None]:
    """torch's intra-op thread count set to n inside, put back after (None: untouched)."""
    torch = _torch()
    before = torch.get_num_threads()
    if n is None or n == before:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _optimisation_due(options: GPFitOptions, n_surface: int, n_at_last: int | None) -> bool:
    """Whether λ, σ are re-optimised at the start of a round with n_surface points."""
    if n_at_last is None:
        return True
    if options.hyper_schedule == "every_round":
        return n_surface != n_at_last
    return n_surface >= options.hyper_growth * n_at_last


def fit_gp_surface(cloud, options: GPFitOptions = GPFitOptions(), name: str = "gp",
                   prior: tuple[np.ndarray, np.ndarray] | None = None,
                   interior: tuple[np.ndarray, np.ndarray] | None = None,
                   centre_inside: bool = True) -> GPSurface:
    """Algorithm 1 on a cloud (N, 3), object frame (centroid origin), metres.

    ``prior`` (centre (3,), half-extents (3,)) replaces the cloud's bounding box as the
    prior-mean ellipsoid and inside point; ``interior`` (points (k, 3), labels (k,): < 0
    inside, > 0 outside) adds labelled off-surface points (a single view's, a mesh's); with
    ``centre_inside`` False the centre is not labelled −1 (it lies outside a banana)."""
    _torch()  # the import (~0.6 s, once per process) is not part of the fit time
    t0 = time.perf_counter()
    P = np.asarray(cloud, dtype=float)
    _check_options(P, options)
    with _torch_threads(options.torch_threads):
        return _fit(P, options, name, prior, interior, t0, centre_inside)


def _fit(P: np.ndarray, options: GPFitOptions, name: str, prior, interior,
         t0: float, centre_inside: bool = True) -> GPSurface:
    """fit_gp_surface's rounds on a checked cloud P (N, 3); t0: its start (perf_counter, s)."""
    fit = _Algorithm1(P, options, prior, interior, centre_inside)
    rounds = 0
    while True:
        rounds += 1
        fit.update_posterior()
        done = fit.stop()
        if done and fit.optimised_at != len(fit.chosen):
            # the stop is judged, and the model returned, with λ, σ of the final set
            fit.reoptimise()
            done = fit.stop()
        new = [] if done else _spread_top(P, fit.var, options.batch, fit.post.sigma2 ** 0.5 / 4)
        if not new:  # done, or (degenerate) no candidate left to add
            break
        fit.chosen += new
    return fit.surface(name, rounds, time.perf_counter() - t0)


class _Algorithm1:
    """The state of one fit: training set, hyperparameters, posterior on the cloud.

    Invariant: ``post`` always belongs to the current training set and to λ, σ = exp(params).
    """

    def __init__(self, P: np.ndarray, options: GPFitOptions, prior, interior,
                 centre_inside: bool = True):
        torch = _torch()
        self.P, self.options = P, options
        self.fixed_X, self.fixed_y, self.centre, self.axes, r0 = _fixed_points(
            P, options, prior, interior, centre_inside)
        self.chosen = farthest_points(P, options.n_initial, np.random.default_rng(options.seed))
        self.device = resolve_device(options.device)
        self.cloud = self._tensor(P)
        self.params = torch.tensor([0.0, np.log(r0)], dtype=torch.float64,
                                   device=self.device, requires_grad=True)
        self.bounds = _log_bounds(r0, options)
        self.budget = min(options.max_surface_points, len(P))
        self.capacity = len(self.fixed_X) + self.budget + options.batch
        self.post: IncrementalPosterior | None = None
        self.optimised_at: int | None = None  # surface points at the last L-BFGS
        self.n_opt = self.n_eval = 0
        self.var, self.full = np.empty(0), False

    def training(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """X (m, 3), labels y (m,), noise std (m,): fixed points first, then surface points in
        the order chosen, so a round only appends rows."""
        o = self.options
        X = np.vstack([self.fixed_X, self.P[self.chosen]])
        y = np.concatenate([self.fixed_y, np.zeros(len(self.chosen))])
        noise = np.concatenate([np.full(len(self.fixed_X), o.noise_other),
                                np.full(len(self.chosen), o.noise_surface)])
        return X, y, noise

    def _tensor(self, a: np.ndarray):
        torch = _torch()
        return torch.tensor(a, dtype=torch.float64, device=self.device)

    def residual(self, X: np.ndarray, y: np.ndarray):
        """Targets y − m(X) for the zero-mean GP on the residual, torch (m,)."""
        return self._tensor(y - ellipsoid_mean(X, self.centre, self.axes))

    def reoptimise(self) -> None:
        """λ, σ by L-BFGS on the current training set, warm-started from the last optimum,
        then the posterior from scratch with them."""
        torch = _torch()
        X, y, noise = self.training()
        Xt, nt = self._tensor(X), self._tensor(noise)
        self.n_eval += optimise_hyperparameters(self.params, Xt, self.residual(X, y), nt,
                                                self.bounds, self.options.lbfgs_iterations,
                                                self.options.autograd_nll)
        self.n_opt, self.optimised_at = self.n_opt + 1, len(self.chosen)
        lam, sigma = torch.exp(self.params.detach()).tolist()
        self.post = IncrementalPosterior(self.cloud, Xt, nt, lam, sigma, self.capacity)

    def update_posterior(self) -> None:
        """At the start of a round: re-optimise if the schedule says so, else append the
        surface points added since the last round to the factor (same λ, σ)."""
        if _optimisation_due(self.options, len(self.chosen), self.optimised_at):
            self.reoptimise()
            return
        X, _, noise = self.training()
        m = len(self.post)
        self.post.append(self._tensor(X[m:]), self._tensor(noise[m:]))

    def stop(self) -> bool:
        """Algorithm 1's test; sets ``var`` (N,), the cloud's variance (−∞ on training
        points), and ``full``: the point budget is spent, or the cloud is all training."""
        self.var = self.post.var.cpu().numpy().copy()
        self.var[self.chosen] = -np.inf
        self.full = len(self.chosen) >= self.budget
        # relative to the prior variance λ², so the criterion does not depend on the scale of g
        thr = self.options.variance_threshold * self.post.lam2
        return bool(self.var.max() < thr or self.full)

    def surface(self, name: str, rounds: int, seconds: float) -> GPSurface:
        """The fitted model with its stats, from the current posterior."""
        X, y, noise = self.training()
        alpha = self.post.alpha(self.residual(X, y)).cpu().numpy()
        finite = np.isfinite(self.var)  # none: the cloud is all training points
        rest = float(self.var[finite].max()) if finite.any() else 0.0
        stats = {"training_points": len(X), "surface_points": len(self.chosen),
                 "max_variance_on_cloud": rest,
                 "max_relative_variance": rest / self.post.lam2,
                 "rounds": rounds, "fit_time_s": seconds,
                 "hit_point_budget": bool(self.full),
                 "hyper_schedule": self.options.hyper_schedule,
                 "hyper_optimisations": self.n_opt, "nll_evaluations": self.n_eval,
                 "device": self.device}
        return GPSurface(X, alpha, self.post.lam2 ** 0.5, self.post.sigma2 ** 0.5,
                         self.centre, self.axes, y, noise, name, stats)


def _spread_top(P: np.ndarray, var: np.ndarray, k: int, min_gap: float) -> list[int]:
    """Up to k cloud points of largest (finite) variance, at least ``min_gap`` apart (m).

    P (N, 3), var (N,). Greedy in order of decreasing variance, as the scalar loop was, but
    over blocks of candidates with their pairwise distances computed at once."""
    finite = np.flatnonzero(np.isfinite(var))
    order = finite[np.argsort(-var[finite])]
    out: list[int] = []
    block = max(8 * k, 64)
    for start in range(0, len(order), block):
        cand = order[start:start + block]
        free = np.ones(len(cand), dtype=bool)
        if out:
            gap = np.linalg.norm(P[cand][:, None] - P[out][None], axis=2)
            free &= np.all(gap >= min_gap, axis=1)
        near = np.linalg.norm(P[cand][:, None] - P[cand][None], axis=2) < min_gap
        while len(out) < k and free.any():
            i = int(np.argmax(free))  # the free candidate of largest variance
            out.append(int(cand[i]))
            free &= ~near[i]
            free[i] = False  # (min_gap may be 0)
        if len(out) == k:
            break
    return out
