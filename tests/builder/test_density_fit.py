"""Fitting the grasp density: BIC picks the true K, means and weights, sklearn agreement."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from graspdb.builder.density_fit import fit_grasp_density, fit_grasp_density_report
from graspdb.errors import InvalidValueError
from graspdb.runtime.density import GraspDensity
from graspdb.runtime.features import encode

TRUE_MEANS = {2: np.array([[0.0, 0.0, 0.0], [4.0, 1.0, -2.0]]),
              3: np.array([[0.0, 0.0, 0.0], [4.0, 1.0, -2.0], [-3.0, 4.0, 1.0]])}
TRUE_WEIGHTS = {2: np.array([0.6, 0.4]), 3: np.array([0.5, 0.3, 0.2])}


def _mixture_data(K: int, n: int = 900, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    counts = rng.multinomial(n, TRUE_WEIGHTS[K])
    # different units per feature (m vs rad-like) so standardisation matters
    units = np.array([0.05, 1.0, 0.5])
    parts = [rng.multivariate_normal(m, np.diag([0.5, 0.3, 0.6]) ** 2, c) * units
             for m, c in zip(TRUE_MEANS[K], counts)]
    return np.concatenate(parts) + np.array([0.2, -1.0, 0.0])


def _raw_means(d: GraspDensity) -> np.ndarray:
    return d.means * d.feature_scale + d.feature_mean


@pytest.mark.parametrize("K", [2, 3])
def test_bic_picks_the_true_number_of_components(K):
    X = _mixture_data(K)
    fit = fit_grasp_density_report(X, max_components=6)
    d = fit.density
    assert d.n_components == K and d.metadata["n_components"] == K
    assert fit.candidates == (1, 2, 3, 4, 5, 6)
    assert int(np.argmin(fit.scores)) == K - 1
    assert list(d.metadata["scores"]) == list(fit.scores)
    # fitted means near the true ones (true std 0.3–0.6 units, ≥ 180 points each)
    true = TRUE_MEANS[K] * np.array([0.05, 1.0, 0.5]) + np.array([0.2, -1.0, 0.0])
    got = _raw_means(d)
    order = [int(np.argmin(np.linalg.norm((got - t) / [0.05, 1, 0.5], axis=1))) for t in true]
    assert sorted(order) == list(range(K))  # one fitted component per true one
    np.testing.assert_allclose((got[order] - true) / [0.05, 1.0, 0.5], 0.0, atol=0.1)
    np.testing.assert_allclose(d.weights[order], TRUE_WEIGHTS[K], atol=0.05)


def test_bic_value_is_the_documented_formula():
    X = _mixture_data(2)
    fit = fit_grasp_density_report(X, max_components=3)
    gm, N, D = fit.estimator, X.shape[0], X.shape[1]
    Z = (X - fit.density.feature_mean) / fit.density.feature_scale
    K = gm.n_components
    p = K * D * (D + 3) / 2 + K - 1
    bic = -2 * gm.score_samples(Z).sum() + p * np.log(N)
    assert fit.scores[K - 1] == pytest.approx(bic, rel=1e-12)
    aic = fit_grasp_density_report(X, max_components=3, criterion="aic")
    assert aic.density.metadata["criterion"] == "aic"
    assert aic.scores[K - 1] == pytest.approx(bic - p * np.log(N) + 2 * p, rel=1e-12)


def test_score_samples_equals_sklearn_on_the_same_model():
    X = _mixture_data(3)
    fit = fit_grasp_density_report(X, max_components=4)
    d, gm = fit.density, fit.estimator
    Q = np.concatenate([X[:64], X[:64] + np.random.default_rng(1).normal(0, 0.3, (64, 3))])
    Z = (Q - d.feature_mean) / d.feature_scale
    # the density is of raw features: sklearn's (standardised) log density + log|dz/dx|
    expected = gm.score_samples(Z) - np.log(d.feature_scale).sum()
    np.testing.assert_allclose(d.score_samples(Q), expected, rtol=0, atol=1e-9)


def test_component_cap_and_few_grasps_fallback():
    rng = np.random.default_rng(0)
    fit = fit_grasp_density_report(rng.normal(size=(40, 9)), max_components=8)
    assert fit.candidates == (1, 2, 3, 4)  # 40 // (9 + 1)
    few = fit_grasp_density_report(rng.normal(size=(10, 9)) * 0.1 + 1.0)  # N < 2D
    d = few.density
    assert few.estimator is None and few.candidates == ()
    assert d.n_components == 1 and d.metadata["covariance_type"] == "diag"
    assert np.count_nonzero(d.covariances[0] - np.diag(np.diag(d.covariances[0]))) == 0
    np.testing.assert_allclose(np.diag(d.covariances[0]), 1.0 + 1e-4)  # standardised variance
    assert np.all(np.isfinite(d.score_samples(d.sample(5, 0)[0])))


@pytest.mark.parametrize("bad, match", [
    (np.zeros((1, 3)), "grasp count"),
    (np.full((50, 3), np.nan), "non-finite"),
    (np.zeros(5), "shape"),
])
def test_bad_training_data_is_refused(bad, match):
    with pytest.raises(InvalidValueError, match=match):
        fit_grasp_density(bad)


def test_bad_options_are_refused():
    X = _mixture_data(2, n=100)
    with pytest.raises(InvalidValueError, match="criterion"):
        fit_grasp_density(X, criterion="likelihood")
    with pytest.raises(InvalidValueError, match="max_components"):
        fit_grasp_density(X, max_components=0)
    with pytest.raises(InvalidValueError, match="joint_names"):
        fit_grasp_density(X, joint_names=("a",))  # D = 3 has no joint part


def test_grasp_density_end_to_end():
    """Two grasp families (pose + 2 joints): fit, sample grasps near them, store exactly."""
    rng = np.random.default_rng(3)
    n = 300
    base = Rotation.from_euler("xyz", [[0, 0, 0], [np.pi, 0, 0.5]])  # second: a half turn
    fam = rng.integers(0, 2, n)
    rot = base[fam] * Rotation.from_rotvec(rng.normal(0, 0.05, (n, 3)))
    pos = np.array([[0.0, 0.0, 0.08], [0.05, 0.0, 0.0]])[fam] + rng.normal(0, 0.004, (n, 3))
    joints = np.array([[0.3, 1.0], [1.2, 0.2]])[fam] + rng.normal(0, 0.05, (n, 2))
    X = encode(pos, rot.as_quat(), joints)
    d = fit_grasp_density(X, max_components=5, joint_names=("spread", "flex"),
                          joint_lower=np.zeros(2), joint_upper=np.full(2, 1.25))
    assert d.n_components == 2
    p, q, j = d.sample_grasps(500, random_state=0)
    assert np.all((j >= 0) & (j <= 1.25))
    # every sampled grasp lies near one family: position within 2 cm, orientation within 20°
    for k in range(2):
        near = np.linalg.norm(p - pos[fam == k].mean(axis=0), axis=1) < 0.02
        angle = (Rotation.from_quat(q[near]) * base[k].inv()).magnitude()
        assert near.sum() > 100 and np.all(angle < np.radians(20))
    e = GraspDensity.from_arrays(d.to_arrays())
    np.testing.assert_array_equal(e.covariances, d.covariances)
    assert dict(e.metadata) == dict(d.metadata) and e.joint_names == ("spread", "flex")
    np.testing.assert_array_equal(e.score_samples(X[:64]), d.score_samples(X[:64]))
