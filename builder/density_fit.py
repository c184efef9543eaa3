"""Fit a Gaussian-mixture density over the feasible grasps of one (hand, object).

After the follow-up to El-Khoury et al.: the offline builder's grasps become a density, and
the service samples a grasp for the object's pose from it in microseconds
(runtime/density.py, numpy only). Features are runtime.features.encode(...) rows.

Model choice. Features are standardised (per-feature mean and std), then full-covariance
mixtures with K = 1 … K_max components are fitted by EM (scikit-learn) and the K with the
lowest criterion is kept:

    BIC = −2 log L + p log N,   AIC = −2 log L + 2p,   p = K·D(D+3)/2 + K − 1

(scores are of the standardised data; standardising shifts every K by the same constant,
so the choice is unaffected). K_max = min(max_components, N // (D + 1)): a full covariance
needs at least D + 1 points to be non-singular.

Few grasps (2 ≤ N < 2·D): one component with a *diagonal* covariance (per-feature variance
plus reg_covar) — a full D×D covariance cannot be estimated from so few points, and a broad
blob that proposes candidates for the verifier is still of use. N < 2 raises.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits

from graspdb.errors import InvalidValueError
from graspdb.runtime.density import GraspDensity
from graspdb.runtime.features import POSE_FEATURES, FeatureScaling

CRITERIA = ("bic", "aic")


@dataclass(frozen=True, eq=False)
class DensityFit:
    """A fit and how it was chosen: the density, the chosen scikit-learn model (None for the
    few-grasps fallback), and the criterion's value for each candidate K."""

    density: GraspDensity
    estimator: GaussianMixture | None
    candidates: tuple[int, ...]
    scores: tuple[float, ...]


def fit_grasp_density(features, **options) -> GraspDensity:
    """GraspDensity of (N, D) raw grasp features; options as fit_grasp_density_report."""
    return fit_grasp_density_report(features, **options).density


def fit_grasp_density_report(features, *, max_components: int = 8, random_state: int = 0,
                             criterion: str = "bic", reg_covar: float = 1e-4, n_init: int = 2,
                             max_iter: int = 500, threads: int | None = 1, joint_names=(),
                             joint_lower=None, joint_upper=None) -> DensityFit:
    """Fit mixtures with K = 1 … K_max to (N, D) features and keep the best by `criterion`.

    reg_covar is added to the diagonal of each standardised covariance (so in units of the
    feature's variance): 1e-4 keeps components on the 3-D rotation manifold inside the 6-D
    features, or on a locked joint, from collapsing. joint_lower/upper (J,) rad are stored
    for clipping samples. threads: BLAS/OpenMP threads during the fits (None: no limit).
    """
    X = np.asarray(features, dtype=float)
    if X.ndim != 2 or X.shape[1] < 1:
        raise InvalidValueError("features", f"shape {X.shape}", "(N, D)")
    if not np.all(np.isfinite(X)):
        raise InvalidValueError("features", "non-finite entries", "finite numbers")
    N, D = X.shape
    if N < 2:
        raise InvalidValueError("grasp count", N, "at least 2 grasps to fit a density")
    if criterion not in CRITERIA:
        raise InvalidValueError("criterion", criterion, " or ".join(CRITERIA))
    if isinstance(max_components, bool) or not isinstance(max_components, (int, np.integer)) \
            or max_components < 1:
        raise InvalidValueError("max_components", max_components, "an integer ≥ 1")
    if not reg_covar > 0:
        raise InvalidValueError("reg_covar", reg_covar, "> 0")
    if joint_names and len(joint_names) != D - POSE_FEATURES:  # fail before the fits
        raise InvalidValueError("joint_names", tuple(joint_names), f"{D - POSE_FEATURES} names")
    scaling = FeatureScaling.fit(X)
    Z = scaling.transform(X)
    base = {"criterion": criterion, "n_samples": N, "n_features": D, "reg_covar": reg_covar,
            "random_state": random_state}

    def build(w, mu, cov, meta, estimator, ks, scores) -> DensityFit:
        density = GraspDensity(w, mu, cov, scaling.mean, scaling.scale,
                               joint_names=tuple(joint_names), joint_lower=joint_lower,
                               joint_upper=joint_upper, metadata={**base, **meta})
        return DensityFit(density, estimator, tuple(ks), tuple(scores))

    if N < 2 * D:
        var = Z.var(axis=0) + reg_covar
        meta = {"n_components": 1, "covariance_type": "diag", "fallback": "few grasps (N < 2D)",
                "candidates": [], "scores": [], "converged": True}
        return build(np.ones(1), Z.mean(axis=0)[None], np.diag(var)[None], meta, None, (), ())

    k_max = min(int(max_components), N // (D + 1))
    ks, scores, models = list(range(1, k_max + 1)), [], []
    # threads=1: EM on a few thousand grasps gains nothing from OpenMP/BLAS threads, and
    # threads spinning against other busy processes made these fits 10-20× slower here
    with threadpool_limits(limits=threads):
        for k in ks:
            gm = GaussianMixture(k, covariance_type="full", reg_covar=reg_covar, n_init=n_init,
                                 max_iter=max_iter, random_state=random_state).fit(Z)
            scores.append(float(gm.bic(Z) if criterion == "bic" else gm.aic(Z)))
            models.append(gm)
    best = int(np.argmin(scores))
    gm = models[best]
    # symmetrise: EM's covariances are symmetric only to rounding
    cov = 0.5 * (gm.covariances_ + gm.covariances_.transpose(0, 2, 1))
    meta = {"n_components": ks[best], "covariance_type": "full", "fallback": None,
            "candidates": ks, "scores": scores, "converged": bool(gm.converged_),
            "n_iter": int(gm.n_iter_)}
    return build(gm.weights_ / gm.weights_.sum(), gm.means_, cov, meta, gm, ks, scores)
