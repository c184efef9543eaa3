"""Forward kinematics: Jacobians vs finite differences, CasADi vs numpy, quaternions, couplings."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from graspdb.hands.kinematics import NUMPY, casadi_ops, hand_points, quat_to_matrix
from graspdb.hands.model import Contact, HandModel, Joint, Mimic
from graspdb.hands.registry import load_hand

HANDS = ("barrett", "icub")

# The iCub palm -> finger transforms H0 are iKin's numbers, printed to 6 digits (ring/little:
# 4), so their rotation parts are orthonormal only to ~7.8e-7 (thumb, index) / 8.2e-5 (ring,
# little). Everything that assumes a proper rotation is off by that much: pad normals are not
# exactly unit (|n| - 1 up to 4.5e-7) and the omega x r Jacobian differs from the true
# derivative of the contact point by up to 1.02e-6 of its scale. "icub-ortho" is the same hand
# with every joint origin's rotation replaced by its nearest rotation (polar decomposition):
# it must meet the tight tolerances, which shows the rounding is the only cause.
LOOSE = {"icub": 3e-6}


def _orthonormalised(hand):
    joints = []
    for j in hand.joints:
        U, _, Vt = np.linalg.svd(j.origin[:3, :3])
        T = j.origin.copy()
        T[:3, :3] = U @ Vt
        joints.append(dataclasses.replace(j, origin=T))
    return dataclasses.replace(hand, joints=tuple(joints))


def _hand(name):
    return _orthonormalised(load_hand("icub")) if name == "icub-ortho" else load_hand(name)


ALL = HANDS + ("icub-ortho",)


def _random_theta(hand, rng):
    """Every joint independently inside its own limits (ignores couplings on purpose)."""
    return np.array([rng.uniform(j.lower, j.upper) for j in hand.revolute_joints])


def _fd_jacobian(f, x, h=1e-6):
    cols = []
    for k in range(len(x)):
        e = np.zeros(len(x))
        e[k] = h
        cols.append((f(x + e) - f(x - e)) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("name", ALL)
def test_contact_jacobians_match_finite_differences(name):
    hand, tol = _hand(name), LOOSE.get(name, 1e-6)
    rng = np.random.default_rng(1)
    for _ in range(5):
        theta = _random_theta(hand, rng)
        hp = hand_points(hand, theta)
        for i, J in enumerate(hp.contact_jacobians):
            assert J.shape == (3, len(hand.joint_names))
            fd = _fd_jacobian(lambda t: hand_points(hand, t).contact_points[i], theta)
            scale = np.abs(fd).max()
            assert scale > 1e-3  # the finger does move
            np.testing.assert_allclose(J, fd, rtol=tol, atol=tol * scale)


@pytest.mark.parametrize("name", ALL)
def test_jacobian_chain_rule_through_couplings(name):
    hand, tol = _hand(name), LOOSE.get(name, 1e-6)
    C, _ = hand.coupling
    q = np.random.default_rng(2).uniform(*hand.q_bounds)
    hp = hand_points(hand, hand.theta(q))
    for i, J in enumerate(hp.contact_jacobians):
        fd = _fd_jacobian(lambda x: hand_points(hand, hand.theta(x)).contact_points[i], q)
        np.testing.assert_allclose(J @ C, fd, rtol=tol, atol=tol * np.abs(fd).max())


@pytest.mark.parametrize("name", ALL)
def test_casadi_backend_matches_numpy(name):
    ca = pytest.importorskip("casadi")
    hand, tol = _hand(name), LOOSE.get(name, 1e-10)
    n = len(hand.joint_names)
    th = ca.SX.sym("theta", n)
    hp = hand_points(hand, th, casadi_ops())
    outs = (hp.contact_points + hp.pad_normals + hp.contact_jacobians + hp.sphere_centers
            + [ca.jacobian(p, th) for p in hp.contact_points])
    f = ca.Function("fk", [th], outs)
    rng = np.random.default_rng(3)
    nc = len(hand.contacts)
    for _ in range(4):
        theta = _random_theta(hand, rng)
        got = [np.array(v, dtype=float) for v in f(theta)]
        ref = hand_points(hand, theta, NUMPY)
        expected = ([p.reshape(3, 1) for p in ref.contact_points]
                    + [v.reshape(3, 1) for v in ref.pad_normals] + list(ref.contact_jacobians)
                    + [c.reshape(3, 1) for c in ref.sphere_centers])
        for g, e in zip(got[:len(expected)], expected, strict=True):
            np.testing.assert_allclose(g, e, rtol=0, atol=1e-12)
        # the hand-written Jacobian is the exact derivative of the symbolic contact point
        for J, AD in zip(got[2 * nc:3 * nc], got[-nc:], strict=True):
            np.testing.assert_allclose(J, AD, rtol=0, atol=tol * np.abs(AD).max())


def test_quat_to_matrix_is_a_rotation_matching_scipy():
    rng = np.random.default_rng(4)
    quats = rng.normal(size=(50, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    for q in list(quats) + [np.array([0.0, 0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0, 0.0])]:
        R = quat_to_matrix(q)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(R, Rotation.from_quat(q).as_matrix(), atol=1e-12)


def test_quat_to_matrix_casadi_matches_numpy():
    ca = pytest.importorskip("casadi")
    x = ca.SX.sym("q", 4)
    f = ca.Function("R", [x], [quat_to_matrix(x, casadi_ops())])
    q = np.array([0.1, -0.5, 0.3, 0.8])
    q /= np.linalg.norm(q)
    np.testing.assert_allclose(np.array(f(q)), quat_to_matrix(q), atol=1e-14)


@pytest.mark.parametrize("name", ALL)
def test_pad_normals_stay_unit(name):
    hand, tol = _hand(name), {"icub": 1e-6}.get(name, 1e-12)
    rng = np.random.default_rng(5)
    for _ in range(10):
        hp = hand_points(hand, _random_theta(hand, rng))
        for n, t in zip(hp.pad_normals, hp.tangent_hints):
            assert np.linalg.norm(n) == pytest.approx(1.0, abs=tol)
            assert np.linalg.norm(t) == pytest.approx(1.0, abs=tol)
            assert abs(n @ t) < tol


def _assert_theta_respects_couplings(hand, q):
    theta = dict(zip(hand.joint_names, hand.theta(q)))
    for j in hand.revolute_joints:
        if j.held_at is not None:
            assert theta[j.name] == pytest.approx(j.held_at, abs=1e-15)
        elif j.mimic is not None:
            m = j.mimic
            assert theta[j.name] == pytest.approx(m.multiplier * theta[m.joint] + m.offset,
                                                  abs=1e-14), j.name
        else:
            assert theta[j.name] == q[hand.dof_names.index(j.name)]


def _chain_hand():
    """a free; b = 0.5 a + 0.1; c = −2 b + 0.3 (a chained, sign-flipping coupling); d held."""
    E = np.eye(4)
    joints = [Joint("a", "palm", "l1", E, (0, 0, 1), -1.0, 1.0),
              Joint("b", "l1", "l2", E, (0, 0, 1), -0.2, 0.5, mimic=Mimic("a", 0.5, 0.1)),
              Joint("c", "l2", "l3", E, (0, 0, 1), -0.4, 1.0, mimic=Mimic("b", -2.0, 0.3)),
              Joint("d", "palm", "l4", E, (1, 0, 0), 0.0, 1.0, held_at=0.25)]
    contacts = [Contact("f1", "l3", (0.1, 0, 0), (1, 0, 0)),
                Contact("f2", "l4", (0, 0.1, 0), (0, 1, 0))]
    return HandModel("chain", "palm", joints, contacts)


@pytest.mark.parametrize("name", HANDS + ("chain",))
def test_theta_respects_mimic_multipliers(name):
    hand = _chain_hand() if name == "chain" else load_hand(name)
    rng = np.random.default_rng(6)
    for q in [rng.uniform(-2, 2, len(hand.dof_names)) for _ in range(5)]:
        _assert_theta_respects_couplings(hand, q)
    if name == "chain":
        assert hand.theta([0.4]) == pytest.approx([0.4, 0.3, -0.3, 0.25])


@pytest.mark.parametrize("name", HANDS + ("chain",))
def test_q_of_inverts_theta(name):
    """q_of(theta(q)) = q: the coordinates of coupled angles, exactly."""
    hand = _chain_hand() if name == "chain" else load_hand(name)
    rng = np.random.default_rng(7)
    for q in [rng.uniform(-1, 1, len(hand.dof_names)) for _ in range(5)]:
        np.testing.assert_allclose(hand.q_of(hand.theta(q)), q, atol=1e-12)


@pytest.mark.parametrize("name", HANDS + ("chain",))
def test_q_bounds_keep_every_coupled_joint_in_its_limits(name):
    hand = _chain_hand() if name == "chain" else load_hand(name)
    lo, hi = hand.q_bounds
    assert np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)
    free = [j for j in hand.revolute_joints if j.held_at is None]
    lower, upper = np.array([j.lower for j in free]), np.array([j.upper for j in free])
    rows = [hand.joint_names.index(j.name) for j in free]
    at_limit = np.zeros((len(hand.dof_names), 2), dtype=bool)
    for bits in itertools.product((0, 1), repeat=len(lo)):
        q = np.where(np.array(bits, dtype=bool), hi, lo)
        theta = hand.theta(q)[rows]
        assert np.all(theta >= lower - 1e-12) and np.all(theta <= upper + 1e-12), q
        hits = np.isclose(theta, lower, atol=1e-12) | np.isclose(theta, upper, atol=1e-12)
        C = hand.coupling[0][rows]
        for k in range(len(lo)):  # is some joint driven by q_k at a limit?
            at_limit[k, bits[k]] |= np.any(hits & (C[:, k] != 0))
    # and the bounds are tight: each end of each q range is where some joint hits a limit
    assert at_limit.all(), at_limit
    if name == "chain":  # b ∈ [-0.2, 0.5] → a ∈ [-0.6, 0.8]; c = 0.1 − a ∈ [-0.4, 1] → a ≤ 0.5
        assert (lo[0], hi[0]) == pytest.approx((-0.6, 0.5))
