"""Grasp features: encode/decode round trip, quaternion sign, continuity, standardisation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from graspdb.errors import InvalidValueError
from graspdb.runtime.features import FeatureScaling, decode, encode
from graspdb.runtime.rotations import matrix_to_quat, quat_to_matrix, sixd_to_matrix


def _random_grasps(n: int, joints: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    rot = Rotation.random(n, random_state=seed)
    return rng.normal(0, 0.1, (n, 3)), rot.as_quat(), rng.uniform(-1.5, 1.5, (n, joints)), rot


def test_round_trip_on_random_poses():
    p, q, j, rot = _random_grasps(500, 4)
    f = encode(p, q, j)
    assert f.shape == (500, 13)
    p2, q2, j2 = decode(f)
    np.testing.assert_array_equal(p2, p)
    np.testing.assert_array_equal(j2, j)
    canonical = np.where(q[:, 3:4] < 0, -q, q)
    np.testing.assert_allclose(q2, canonical, atol=1e-12)
    assert np.all(q2[:, 3] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q2, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(quat_to_matrix(q2), rot.as_matrix(), atol=1e-12)


def test_rotation_part_is_the_first_two_columns():
    p, q, j, rot = _random_grasps(20, 2, seed=3)
    f = encode(p, q, j)
    R = rot.as_matrix()
    np.testing.assert_allclose(f[:, 3:6], R[:, :, 0], atol=1e-14)
    np.testing.assert_allclose(f[:, 6:9], R[:, :, 1], atol=1e-14)


def test_q_and_minus_q_give_identical_features():
    p, q, j, _ = _random_grasps(200, 3, seed=1)
    np.testing.assert_array_equal(encode(p, q, j), encode(p, -q, j))


def test_feature_path_is_continuous_through_180_degrees():
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    angles = np.linspace(0, 2 * np.pi, 1441)  # passes through 180° (and 360°)
    q = Rotation.from_rotvec(angles[:, None] * axis).as_quat()
    q = np.where(q[:, 3:4] < 0, -q, q)  # as a database would store them: w ≥ 0
    n = len(angles)
    f = encode(np.zeros((n, 3)), q, np.zeros((n, 0)))
    dtheta = angles[1] - angles[0]
    # the canonical quaternion jumps to its antipode at 180°: that is what features must avoid
    assert np.max(np.linalg.norm(np.diff(q, axis=0), axis=1)) > 1.5
    # each column of R moves at most dθ per step (unit angular speed), so the 6-D step ≤ √2·dθ
    assert np.max(np.linalg.norm(np.diff(f, axis=0), axis=1)) <= np.sqrt(2) * dtheta * 1.0001


def test_decode_re_orthonormalises_by_gram_schmidt():
    # first column kept in direction, second made orthogonal to it: known rotations
    f = np.array([[0.1, 0.2, 0.3, 2.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.5],
                  [0.0, 0.0, 0.0, 0.0, 3.0, 0.0, -1.0, 0.2, 0.0, -0.5]])
    p, q, j = decode(f)
    np.testing.assert_allclose(q[0], [0, 0, 0, 1], atol=1e-15)
    half = np.sqrt(0.5)
    np.testing.assert_allclose(q[1], [0, 0, half, half], atol=1e-15)  # 90° about z
    np.testing.assert_array_equal(p[0], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(j[:, 0], [0.5, -0.5])
    R = sixd_to_matrix(np.random.default_rng(2).normal(size=(100, 6)))
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)


def test_matrix_to_quat_is_stable_at_half_turns():
    axes = np.random.default_rng(4).normal(size=(50, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    R = Rotation.from_rotvec(np.pi * axes).as_matrix()
    q = matrix_to_quat(R)
    np.testing.assert_allclose(np.abs(q[:, :3]), np.abs(axes), atol=1e-12)
    np.testing.assert_allclose(q[:, 3], 0.0, atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(q), R, atol=1e-12)


def test_standardisation_is_invertible_and_standard():
    rng = np.random.default_rng(5)
    X = np.concatenate([rng.normal(0.05, 0.02, (300, 3)), rng.normal(1.0, 2.0, (300, 2)),
                        np.full((300, 1), 0.7)], axis=1)  # last: a locked joint
    s = FeatureScaling.fit(X)
    Z = s.transform(X)
    np.testing.assert_allclose(Z.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(Z.std(axis=0)[:5], 1.0, atol=1e-12)
    assert s.scale[5] == 1.0 and np.all(np.abs(Z[:, 5]) < 1e-14)
    np.testing.assert_allclose(s.inverse_transform(Z), X, rtol=0, atol=1e-15)
    with pytest.raises(ValueError):
        s.mean[0] = 1.0  # frozen arrays


@pytest.mark.parametrize("args", [
    (np.zeros((2, 3)), np.zeros((2, 4)), np.zeros((2, 1))),  # zero quaternion
    (np.full((2, 3), np.nan), np.tile([0, 0, 0, 1.0], (2, 1)), np.zeros((2, 1))),
    (np.zeros((2, 3)), np.tile([0, 0, 0, 1.0], (3, 1)), np.zeros((2, 1))),  # N mismatch
    (np.zeros((2, 2)), np.tile([0, 0, 0, 1.0], (2, 1)), np.zeros((2, 1))),  # width
])
def test_bad_grasps_are_refused(args):
    with pytest.raises(InvalidValueError):
        encode(*args)


def test_bad_features_are_refused():
    with pytest.raises(InvalidValueError, match="features"):
        decode(np.zeros((2, 8)))
    with pytest.raises(InvalidValueError, match="parallel"):
        decode(np.array([[0, 0, 0, 1.0, 0, 0, 2.0, 0, 0]]))
    with pytest.raises(InvalidValueError, match="non-finite"):
        decode(np.full((1, 9), np.nan))
