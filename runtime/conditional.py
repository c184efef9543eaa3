"""Grasps drawn from a library's density near a requested palm pose; numpy only.

The density (runtime.density.GraspDensity) is a Gaussian mixture over raw features
x = [a | b]: a the palm pose (position, 6-D rotation: 9 features, runtime.features), b the
joint angles (J). A controller asks for grasps near its hand's current palm pose a*. Each
draw comes from the density weighted by a Gaussian kernel around a*,

    p(a, b | a*) ∝ p(a, b) · N(a; a*, Kσ),   Kσ = diag(σ_p² I₃, σ_r² I₆),

which is again a mixture and is sampled exactly: component k is chosen with weight
w_k N(a*; μ_a, Σ_aa + Kσ), the palm features from the product of its palm marginal and the
kernel, N(μ_a + Σ_aa S⁻¹ (a* − μ_a), Σ_aa S⁻¹ Kσ) with S = Σ_aa + Kσ, and the joints from
its Gaussian-mixture-regression conditional N(μ_b + Σ_ba Σ_aa⁻¹ (a − μ_a),
Σ_bb − Σ_ba Σ_aa⁻¹ Σ_ab). So draws stay inside the density's support (where grasps were
found) and as near a* as the support allows; the kernel width trades the one for the other.
Everything pose-independent is factored once per density (PalmConditioner).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from graspdb.errors import InvalidValueError
from graspdb.runtime.density import GraspDensity
from graspdb.runtime.features import POSE_FEATURES, decode
from graspdb.runtime.rotations import quat_to_sixd

A = slice(0, POSE_FEATURES)  # palm pose features
B = slice(POSE_FEATURES, None)  # joint angles
SIGMA_POSITION = 0.02  # m: the kernel around the requested palm position
SIGMA_ROTATION = 0.15  # per 6-D rotation component (≈ rad for small rotations)


@dataclass(frozen=True, eq=False)
class PalmConditioner:
    """The pose-independent factors of ``density`` for sampling near a palm pose."""

    density: GraspDensity
    mean_a: np.ndarray = field(init=False)  # (K, 9) raw palm-feature means
    mean_b: np.ndarray = field(init=False)  # (K, J) raw joint means
    cov_aa: np.ndarray = field(init=False)  # (K, 9, 9)
    gain: np.ndarray = field(init=False)  # (K, J, 9) Σ_ba Σ_aa⁻¹
    cond_chol: np.ndarray = field(init=False)  # (K, J, J) Cholesky of Σ_b|a

    def __post_init__(self) -> None:
        d = self.density
        if d.n_features <= POSE_FEATURES:
            raise InvalidValueError("density features", d.n_features,
                                    f"> {POSE_FEATURES} (palm pose and joints)")
        s = d.feature_scale
        mu = d.means * s + d.feature_mean
        cov = d.covariances * s[None, :, None] * s[None, None, :]  # raw space
        caa, cab, cbb = cov[:, A, A], cov[:, A, B], cov[:, B, B]
        gain = np.linalg.solve(caa, cab).transpose(0, 2, 1)  # Σ_aa symmetric
        cond = cbb - gain @ cab
        cond = 0.5 * (cond + cond.transpose(0, 2, 1))
        J = cbb.shape[1]
        chol = np.linalg.cholesky(cond + 1e-12 * np.eye(J))  # Schur complement of an SPD: SPD
        for name, value in (("mean_a", mu[:, A]), ("mean_b", mu[:, B]), ("cov_aa", caa),
                            ("gain", gain), ("cond_chol", chol)):
            value = np.ascontiguousarray(value)
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    def _posterior(self, a_star: np.ndarray, sigma_position: float, sigma_rotation: float):
        """(log weights (K,), palm means (K, 9), palm Cholesky factors (K, 9, 9))."""
        kern = np.r_[np.full(3, sigma_position ** 2), np.full(6, sigma_rotation ** 2)]
        S = self.cov_aa + np.diag(kern)[None]
        Ls = np.linalg.cholesky(S)
        r = a_star[None] - self.mean_a  # (K, 9)
        y = np.linalg.solve(Ls, r[..., None])[..., 0]
        logw = (np.log(self.density.weights) - 0.5 * np.sum(y * y, axis=1)
                - np.log(np.diagonal(Ls, axis1=1, axis2=2)).sum(axis=1))
        Sinv_r = np.linalg.solve(S, r[..., None])[..., 0]
        mean = self.mean_a + np.einsum("kij,kj->ki", self.cov_aa, Sinv_r)
        cov = self.cov_aa @ np.linalg.solve(S, np.broadcast_to(np.diag(kern), S.shape))
        cov = 0.5 * (cov + cov.transpose(0, 2, 1))
        return logw, mean, np.linalg.cholesky(cov + 1e-15 * np.eye(POSE_FEATURES))

    def sample(self, position, quaternion_xyzw, n: int, rng: np.random.Generator,
               sigma_position: float = SIGMA_POSITION,
               sigma_rotation: float = SIGMA_ROTATION, include_mode: bool = True):
        """(positions (n, 3) m, quaternions (n, 4) xyzw w ≥ 0, joints (n, J) rad), object
        frame, drawn near the palm pose (position (3,) m, quaternion (4,) xyzw, object
        frame). With ``include_mode`` the first is no draw but the most likely component's
        palm mean and its regression joints (the surest candidate). Joints are clipped to
        the density's limits."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise InvalidValueError("n", n, "an integer ≥ 1")
        for name, v in (("sigma_position", sigma_position), ("sigma_rotation", sigma_rotation)):
            if not (np.isfinite(v) and v > 0):
                raise InvalidValueError(name, v, "a finite number > 0")
        a_star = np.concatenate([np.asarray(position, float).reshape(3),
                                 quat_to_sixd(np.asarray(quaternion_xyzw, float)[None])[0]])
        logw, mean, chol = self._posterior(a_star, sigma_position, sigma_rotation)
        w = np.exp(logw - logw.max())
        w /= w.sum()
        comp = rng.choice(len(w), size=n, p=w)
        a = mean[comp] + np.einsum("nij,nj->ni", chol[comp], rng.standard_normal((n, 9)))
        if include_mode:
            comp[0] = int(np.argmax(w))
            a[0] = mean[comp[0]]
        b = self.mean_b[comp] + np.einsum("nij,nj->ni", self.gain[comp], a - self.mean_a[comp])
        noise = np.einsum("nij,nj->ni", self.cond_chol[comp], rng.standard_normal(b.shape))
        if include_mode:
            noise[0] = 0.0
        position, quat, joints = decode(np.concatenate([a, b + noise], axis=1))
        d = self.density
        if d.joint_lower is not None:
            np.clip(joints, d.joint_lower, d.joint_upper, out=joints)
        return position, quat, joints


def slerp(q0, q1, alpha: float) -> np.ndarray:
    """The rotation ``alpha`` of the way from unit quaternion q0 to q1 (x y z w, (4,))."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    dot = float(q0 @ q1)
    if dot < 0:  # the short way round
        q1, dot = -q1, -dot
    if dot > 0.9995:
        out = q0 + alpha * (q1 - q0)
    else:
        th = np.arccos(dot)
        out = (np.sin((1 - alpha) * th) * q0 + np.sin(alpha * th) * q1) / np.sin(th)
    return out / np.linalg.norm(out)


def toward(cond: PalmConditioner, position, quaternion_xyzw, theta, target_position,
           target_quaternion, alpha: float):
    """A stored grasp (palm pose (3,), (4,), joints (J,), object frame) moved ``alpha`` of
    the way towards a target palm pose, its joints changed as the density's regression
    says they change with the palm (the gain of the component that explains the grasp
    best): (position (3,), quaternion (4,), joints (J,)), joints clipped to the limits."""
    p0 = np.asarray(position, float)
    q0 = np.asarray(quaternion_xyzw, float)
    p1 = p0 + alpha * (np.asarray(target_position, float) - p0)
    q1 = slerp(q0, target_quaternion, alpha)
    a0 = np.r_[p0, quat_to_sixd(q0[None])[0]]
    a1 = np.r_[p1, quat_to_sixd(q1[None])[0]]
    d = cond.density
    x = np.r_[a0, np.asarray(theta, float)]
    z = (x - d.feature_mean) / d.feature_scale
    # the responsibilities in standardised space: whitened distances to each component
    y = np.einsum("kij,kj->ki", d.precision_cholesky.transpose(0, 2, 1), z[None] - d.means)
    k = int(np.argmax(d.log_normalisers - 0.5 * np.sum(y * y, axis=1)))
    joints = np.asarray(theta, float) + cond.gain[k] @ (a1 - a0)
    if d.joint_lower is not None:
        joints = np.clip(joints, d.joint_lower, d.joint_upper)
    return p1, q1 if q1[3] >= 0 else -q1, joints
