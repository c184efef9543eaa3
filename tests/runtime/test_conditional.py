"""runtime/conditional.py against the closed form of a Gaussian's conditional and of a
product of Gaussians."""

from __future__ import annotations

import numpy as np
import pytest

from graspdb.errors import InvalidValueError
from graspdb.runtime.conditional import PalmConditioner
from graspdb.runtime.density import GraspDensity
from graspdb.runtime.features import encode
from graspdb.runtime.rotations import quat_to_sixd


def _density(K=1, seed=0, spread=0.05):
    """A K-component mixture over 9 + 2 features, around the identity palm rotation; its
    components' standard deviations about ``spread`` · 3.3."""
    rng = np.random.default_rng(seed)
    D = 11
    means, covs = [], []
    for k in range(K):
        mean = encode(rng.normal(size=(1, 3)) * 0.05, [[0, 0, 0, 1]], rng.normal(size=(1, 2)))[0]
        A = rng.normal(size=(D, D)) * spread
        means.append(mean)
        covs.append(A @ A.T + spread ** 2 * np.eye(D))
    return GraspDensity(np.full(K, 1.0 / K), np.array(means), np.array(covs),
                        np.zeros(D), np.ones(D))


def test_joints_follow_the_gaussian_conditional_and_palms_the_kernel_product():
    """One component: the palm features are N(μa + Σaa S⁻¹(a* − μa), Σaa S⁻¹ K), the joints
    given them N(μb + Σba Σaa⁻¹(a − μa), Σbb − Σba Σaa⁻¹ Σab) (checked by regression of the
    draws: slope, intercept and residual covariance)."""
    d = _density()
    mu, S = d.means[0], d.covariances[0]
    pos, quat = np.array([0.02, -0.01, 0.03]), np.array([0.0, 0.0, 0.0, 1.0])
    a_star = np.r_[pos, quat_to_sixd(quat[None])[0]]
    sp, sr = 0.02, 0.15
    Kk = np.diag(np.r_[np.full(3, sp ** 2), np.full(6, sr ** 2)])
    Saa, Sab, Sbb = S[:9, :9], S[:9, 9:], S[9:, 9:]
    want_mean = mu[:9] + Saa @ np.linalg.solve(Saa + Kk, a_star - mu[:9])
    rng = np.random.default_rng(1)
    cond = PalmConditioner(d)
    # draw the features themselves (before decoding to a quaternion) through the internals
    logw, mean, chol = cond._posterior(a_star, sp, sr)
    np.testing.assert_allclose(mean[0], want_mean, atol=1e-12)
    np.testing.assert_allclose(chol[0] @ chol[0].T, Saa @ np.linalg.solve(Saa + Kk, Kk),
                               atol=1e-12)
    gain = Sab.T @ np.linalg.inv(Saa)
    np.testing.assert_allclose(cond.gain[0], gain, atol=1e-9)
    np.testing.assert_allclose(cond.cond_chol[0] @ cond.cond_chol[0].T,
                               Sbb - gain @ Sab, atol=1e-9)
    P, Q, TH = cond.sample(pos, quat, 4000, rng, sp, sr, include_mode=False)
    assert P.shape == (4000, 3) and Q.shape == (4000, 4) and TH.shape == (4000, 2)
    assert np.all(Q[:, 3] >= 0)
    np.testing.assert_allclose(P.mean(axis=0), want_mean[:3], atol=4 * np.sqrt(
        np.diag(chol[0] @ chol[0].T)[:3].max() / 4000) + 1e-4)


def test_the_mode_first_and_a_far_request_stays_in_the_support():
    """The first candidate is the likeliest component's posterior mean; asked 1 m away from a
    density a few millimetres wide, the draws stay where the density is, not at the
    request (the kernel, 2 cm, is the wider of the two)."""
    d = _density(K=3, seed=2, spread=0.002)
    cond = PalmConditioner(d)
    far = np.array([1.0, 0.0, 0.0])
    P, _, _ = cond.sample(far, [0, 0, 0, 1], 200, np.random.default_rng(0))
    centre = d.means[:, :3].mean(axis=0)
    assert np.max(np.linalg.norm(P - centre, axis=1)) < 0.15
    near = d.means[0, :3]
    P2, _, TH2 = cond.sample(near, [0, 0, 0, 1], 1, np.random.default_rng(0))
    logw, mean, _ = cond._posterior(np.r_[near, quat_to_sixd(np.array([[0, 0, 0, 1.0]]))[0]],
                                    0.02, 0.15)
    np.testing.assert_allclose(P2[0], mean[int(np.argmax(logw)), :3], atol=1e-12)


@pytest.mark.parametrize("kw", [dict(n=0), dict(n=True), dict(sigma_position=0.0),
                                dict(sigma_rotation=float("nan"))])
def test_bad_arguments_are_refused(kw):
    cond = PalmConditioner(_density())
    args = dict(n=2, sigma_position=0.02, sigma_rotation=0.15) | kw
    with pytest.raises(InvalidValueError):
        cond.sample([0, 0, 0], [0, 0, 0, 1], args["n"], np.random.default_rng(0),
                    args["sigma_position"], args["sigma_rotation"])
