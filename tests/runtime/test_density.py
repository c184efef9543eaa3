"""GraspDensity (numpy only): log density vs scipy, sampling moments, seeds, storage, errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from graspdb.errors import InvalidValueError
from graspdb.runtime.density import JSON_KEY, GraspDensity
from graspdb.runtime.features import encode

REPO = Path(__file__).resolve().parents[2]


def _spd(rng, D: int, scale: float = 1.0) -> np.ndarray:
    A = rng.normal(size=(D, D))
    return scale * (A @ A.T / D + 0.2 * np.eye(D))


def _model(K: int = 3, D: int = 4, seed: int = 0, **kw) -> GraspDensity:
    """A hand-built mixture with a non-trivial standardisation."""
    rng = np.random.default_rng(seed)
    w = rng.uniform(0.5, 1.5, K)
    return GraspDensity(w / w.sum(), rng.normal(0, 2, (K, D)),
                        np.stack([_spd(rng, D) for _ in range(K)]),
                        rng.normal(0, 1, D), rng.uniform(0.05, 3.0, D), **kw)


def _raw_mixture(d: GraspDensity):
    """Raw-space weights, means, covariances: x = s·z + m."""
    s = d.feature_scale
    return (d.weights, d.means * s + d.feature_mean,
            d.covariances * s[None, :, None] * s[None, None, :])


@pytest.mark.parametrize("K", [1, 3])
def test_score_samples_matches_a_direct_scipy_mixture(K):
    d = _model(K=K, D=5, seed=K)
    w, mu, cov = _raw_mixture(d)
    X = d.sample(64, random_state=1)[0] + np.random.default_rng(2).normal(0, 0.5, (64, 5))
    expected = logsumexp([np.log(w[k]) + multivariate_normal(mu[k], cov[k]).logpdf(X)
                          for k in range(K)], axis=0)
    np.testing.assert_allclose(d.score_samples(X), expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(d.score_samples(X[0]), expected[:1], rtol=0, atol=1e-9)


def test_far_points_do_not_underflow():
    d = _model(K=3, D=4)
    far = np.full((2, 4), 1e3)
    w, mu, cov = _raw_mixture(d)
    expected = logsumexp([np.log(w[k]) + multivariate_normal(mu[k], cov[k]).logpdf(far)
                          for k in range(3)], axis=0)
    got = d.score_samples(far)
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, expected, rtol=1e-9)


@pytest.mark.parametrize("K", [1, 3])
def test_sample_moments_match_the_model(K):
    d = _model(K=K, D=4, seed=10 + K)
    w, mu, cov = _raw_mixture(d)
    mean = w @ mu
    second = np.einsum("k,kij->ij", w, cov + np.einsum("ki,kj->kij", mu, mu))
    C = second - np.outer(mean, mean)
    n = 200_000
    X = d.sample(n, random_state=3)[0]
    assert X.shape == (n, 4)
    se = np.sqrt(np.diag(C) / n)
    assert np.all(np.abs(X.mean(axis=0) - mean) < 4 * se)
    rel = np.abs(np.cov(X.T) - C) / np.sqrt(np.outer(np.diag(C), np.diag(C)))
    assert rel.max() < 0.03
    # the one-sample fast path draws from the same distribution
    rng = np.random.default_rng(4)
    ones = np.concatenate([d.sample(1, rng)[0] for _ in range(20_000)])
    assert np.all(np.abs(ones.mean(axis=0) - mean) < 4 * np.sqrt(np.diag(C) / 20_000))
    rel1 = np.abs(np.cov(ones.T) - C) / np.sqrt(np.outer(np.diag(C), np.diag(C)))
    assert rel1.max() < 0.1


def test_component_frequencies_match_the_weights():
    # well separated unit components: each sample's nearest mean tells its component
    w = np.array([0.6, 0.3, 0.1])
    d = GraspDensity(w, np.array([[-20.0], [0.0], [20.0]]), np.ones((3, 1, 1)) * 1e-2,
                     np.zeros(1), np.ones(1))
    X, labels = d.sample(100_000, random_state=0)
    x = X[:, 0]
    freq = np.array([np.mean(x < -10), np.mean(np.abs(x) < 10), np.mean(x > 10)])
    assert np.all(np.abs(freq - w) < 4 * np.sqrt(w * (1 - w) / 100_000))
    # the labels (scikit-learn's sample contract) name each sample's component
    np.testing.assert_array_equal(labels, np.argmin(np.abs(x[:, None] - [-20, 0, 20]), axis=1))
    x1, k1 = d.sample(1, random_state=5)
    assert k1.shape == (1,) and abs(x1[0, 0] - [-20, 0, 20][k1[0]]) < 1
    # score: the mean of score_samples
    assert d.score(X[:50]) == pytest.approx(float(np.mean(d.score_samples(X[:50]))))


def test_sample_is_reproducible_with_a_seed():
    d = _model()
    np.testing.assert_array_equal(d.sample(5, 7)[0], d.sample(5, 7)[0])
    np.testing.assert_array_equal(d.sample(1, np.random.default_rng(9))[0],
                                  d.sample(1, np.random.default_rng(9))[0])
    assert not np.array_equal(d.sample(5, 7)[0], d.sample(5, 8)[0])
    rng = np.random.default_rng(0)
    assert not np.array_equal(d.sample(1, rng)[0], d.sample(1, rng)[0])  # a Generator advances


def _grasp_model() -> GraspDensity:
    J = 3
    return _model(K=2, D=9 + J, seed=5, joint_names=("a", "b", "c"),
                  joint_lower=np.array([-0.1, -2.0, 0.0]), joint_upper=np.array([0.1, 2.0, 0.5]),
                  metadata={"criterion": "bic", "scores": [1.5, 0.1 + 0.2], "n_components": 2})


def test_sample_grasps_are_valid_and_clipped_to_the_limits():
    d = _grasp_model()
    p, q, j = d.sample_grasps(2000, random_state=0)
    assert p.shape == (2000, 3) and q.shape == (2000, 4) and j.shape == (2000, 3)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-14)
    assert np.all(q[:, 3] >= 0)
    assert np.all(j >= d.joint_lower) and np.all(j <= d.joint_upper)
    assert j[:, 0].min() == -0.1 and j[:, 0].max() == 0.1  # the narrow limit really clips
    raw = d.sample(2000, random_state=0)[0]
    np.testing.assert_array_equal(p, raw[:, :3])  # positions are not touched
    np.testing.assert_allclose(d.score_grasps(p, q, j), d.score_samples(encode(p, q, j)))


def test_to_arrays_from_arrays_is_exact():
    d = _grasp_model()
    arrays = d.to_arrays()
    assert all(isinstance(v, np.ndarray) for v in arrays.values())
    assert arrays[JSON_KEY].shape == () and arrays[JSON_KEY].dtype.kind == "S"
    e = GraspDensity.from_arrays(arrays)
    for name in ("weights", "means", "covariances", "feature_mean", "feature_scale",
                 "joint_lower", "joint_upper", "cholesky", "precision_cholesky",
                 "log_normalisers"):
        np.testing.assert_array_equal(getattr(e, name), getattr(d, name))
    assert e.joint_names == d.joint_names and dict(e.metadata) == dict(d.metadata)
    assert e.metadata["scores"][1] == 0.1 + 0.2  # floats survive JSON bit for bit
    X = d.sample(64, 1)[0]
    np.testing.assert_array_equal(e.score_samples(X), d.score_samples(X))
    np.testing.assert_array_equal(e.sample(8, 3)[0], d.sample(8, 3)[0])
    # the JSON attribute may come back as a str or bytes (as HDF5 readers return it)
    text = {**arrays, JSON_KEY: arrays[JSON_KEY].item().decode()}
    np.testing.assert_array_equal(GraspDensity.from_arrays(text).means, d.means)
    plain = _model()  # no joints, no limits
    assert "joint_lower" not in plain.to_arrays()
    assert GraspDensity.from_arrays(plain.to_arrays()).joint_lower is None


def test_model_is_frozen():
    d = _model()
    with pytest.raises(AttributeError):
        d.weights = np.ones(3) / 3
    with pytest.raises(ValueError):
        d.means[0, 0] = 1.0


def test_bad_queries_raise_clear_errors():
    d = _model(D=4)
    X = d.sample(3, 0)[0]
    X[1, 2] = np.nan
    with pytest.raises(InvalidValueError, match="non-finite"):
        d.score_samples(X)
    with pytest.raises(InvalidValueError, match=r"\(N, 4\)"):
        d.score_samples(np.zeros((3, 5)))
    for n in (0, -1, 1.5, True):
        with pytest.raises(InvalidValueError, match="invalid n"):
            d.sample(n)[0]
    with pytest.raises(InvalidValueError, match="random_state"):
        d.sample(1, random_state="seed")[0]
    with pytest.raises(InvalidValueError, match="n_features"):
        d.sample_grasps(1)  # D = 4 features are not grasps


def test_bad_models_raise_clear_errors():
    good = _model(K=2, D=9 + 1)
    args = dict(weights=good.weights, means=good.means, covariances=good.covariances,
                feature_mean=good.feature_mean, feature_scale=good.feature_scale)
    bad = [dict(weights=np.array([0.5, 0.6])),
           dict(covariances=-good.covariances),
           dict(covariances=good.covariances[:, :9, :9]),
           dict(feature_scale=np.zeros(10)),
           dict(means=np.full((2, 10), np.nan)),
           dict(joint_names=("a", "b")),
           dict(joint_lower=np.zeros(1)),
           dict(joint_lower=np.ones(1), joint_upper=np.zeros(1))]
    for change in bad:
        with pytest.raises(InvalidValueError):
            GraspDensity(**{**args, **change})
    arrays = good.to_arrays()
    del arrays["covariances"]
    with pytest.raises(InvalidValueError, match="covariances"):
        GraspDensity.from_arrays(arrays)


def test_runtime_imports_no_heavy_packages():
    code = ("import sys, runtime.density, runtime.features, runtime.rotations; "
            "print(sorted(m for m in ('casadi', 'torch', 'sklearn') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == "[]"
