"""The repair's pad contact (runtime/pad_contact.py): the touch is where d(S(ν)) is least, and
the pad rows are the derivative of the pad excess at the touch, against central differences
of the touch solved again to convergence on the moved hand."""

import numpy as np
import pytest


@pytest.fixture(scope="module")
def grasps(library_dir):
    from graspdb.databases import GraspLibrary

    with GraspLibrary.open(library_dir / "barrett_cylinder.h5", "r") as lib:
        G = lib.grasps()
        return lib.hand_model(), lib.surface(), G


def _frames(ch, hand, t, quat, q):
    from graspdb.runtime.repair import _matrices

    C, c0 = hand.coupling
    return ch.frames_many(_matrices(quat[None]), t[None], (q @ C.T + c0)[None])


def _excess(ch, hand, surface, t, quat, q, start):
    """(F,) the pad excess of each finger with the touch solved to convergence from
    ``start`` (F, 3), and the touch normals."""
    from graspdb.runtime.pad_contact import pad_excess

    R, o, _, _ = _frames(ch, hand, t, quat, q)
    from graspdb.runtime import pad_contact

    k = ch.contact_link
    # 40 Newton steps: converged far below the differences' step
    _, nu = pad_contact.touch(ch.pads, np.arange(len(k)), R[0, k], o[0, k], surface, start,
                              newton=40)
    return np.array([pad_excess(c.pad, nu[j][None])[0]
                     for j, c in enumerate(hand.contacts)]), nu


def test_where_the_touch_stops_with_a_nil_gradient_it_is_the_pads_nearest_point_near_it(grasps):
    """Every neighbour of the touch's normal (2e-3 rad) puts the pad no nearer the object,
    wherever the touch ends with d's gradient in ν nil. It does not always get there: on
    the Barrett's flat pads d(S(ν)) is seldom convex (pad_contact.touch)."""
    from graspdb.runtime.hand_chain import chain, tangent_basis
    from graspdb.runtime.pad_contact import (STENCIL_STEP, _gradient, _pad_points,
                                             _stencil_values, touch, touch_points)

    hand, surface, G = grasps
    ch = chain(hand)
    k = ch.contact_link
    checked = 0
    for i in range(0, len(G.mu), max(1, len(G.mu) // 8)):
        q = hand.q_of(G.joint_positions[i])
        R, o, _, _ = _frames(ch, hand, G.palm_position[i], G.palm_quaternion_xyzw[i], q)
        _, n0 = touch_points(ch, R, o, surface)  # from the pad's sample nearest the object
        pts, nu = touch(ch.pads, np.arange(len(k)), R[0, k], o[0, k], surface, n0[0],
                        newton=40)
        points = _pad_points(ch.pads, np.arange(len(k)), R[0, k], o[0, k])
        # d's gradient on the touch's own stencil
        v = _stencil_values(points, surface, nu, STENCIL_STEP, range(5))
        at_min = np.hypot(*_gradient(v, STENCIL_STEP).T) < 1e-6
        d0 = surface.distance_estimate(pts)
        e1, e2 = tangent_basis(nu)
        for a, b in ((1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (-1, 1)):
            nb = nu + 2e-3 * (a * e1 + b * e2)
            nb /= np.linalg.norm(nb, axis=1, keepdims=True)
            d = surface.distance_estimate(points(nb[:, None, :])[:, 0])
            assert np.all(d[at_min] >= d0[at_min] - 1e-12), (i, (d - d0)[at_min])
        checked += at_min.sum()
    assert checked > 0  # some touch reached its minimum; how many depends on the CPU


def test_the_pad_rows_are_the_derivative_of_the_excess(grasps, monkeypatch):
    """Every finger given a row (the slack made wide), at stored grasps moved a little: the
    row's palm translation, palm turn and joint columns agree with differences of the
    excess of the touch re-solved to convergence on the moved hand (the rows take one
    Newton step from the touch instead)."""
    from graspdb.runtime import pad_contact
    from graspdb.runtime.hand_chain import chain, quat_mul, rotvec_to_quat
    from graspdb.runtime.repair import _matrices

    hand, surface, G = grasps
    ch = chain(hand)
    C, c0 = hand.coupling
    rng = np.random.default_rng(2)
    monkeypatch.setattr(pad_contact, "PAD_SLACK", 10.0)
    checked = 0
    for i in range(0, len(G.mu), max(1, len(G.mu) // 6)):
        t = G.palm_position[i] + rng.normal(size=3) * 1e-3
        quat = G.palm_quaternion_xyzw[i] / np.linalg.norm(G.palm_quaternion_xyzw[i])
        q = hand.q_of(G.joint_positions[i]) + rng.normal(size=C.shape[1]) * 0.01
        start = ch.pad_normal_grid[np.arange(len(ch.contact_link)), 0]
        e0, nu = _excess(ch, hand, surface, t, quat, q, start)
        R, o, Z, O = ch.frames_many(_matrices(quat[None]), t[None], (q @ C.T + c0)[None])
        owner, rows, _ = pad_contact.pad_rows(ch, R, o, surface, nu[None], t[None], Z, O, C)
        assert len(rows) == len(hand.contacts)
        # forward differences, as the rows' own: the excess is a max of smooth terms, and
        # at its kinks central differences average two slopes. 1e-4, not the rows' 1e-5: the
        # touch re-solved stops where d changes by rounding alone, which at 1e-5 left its
        # differences up to 15 % short (measured on the default Barrett library); at 3e-4
        # the touch's motion is no longer linear (the Barrett's pad is flat)
        h = 1e-4
        fd = np.empty_like(rows.T)
        for c in range(rows.shape[1]):
            dt, dq, qq = np.zeros(3), np.zeros(len(q)), quat
            if c < 3:
                dt[c] = h
            elif c < 6:
                w = np.zeros(3)
                w[c - 3] = h
                qq = quat_mul(rotvec_to_quat(w), quat)
            else:
                dq[c - 6] = h
            fd[c] = (_excess(ch, hand, surface, t + dt, qq, q + dq, nu)[0] - e0) / h
        scale = np.maximum(np.abs(fd).max(axis=0), 1e-3)  # per finger
        # only where the touch found its minimum (d's gradient in ν nil): elsewhere the
        # touch solved again goes on descending, which is no motion of the hand's
        h_s = pad_contact.STENCIL_STEP  # d's gradient on the touch's own stencil
        v = pad_contact._stencil_values(
            pad_contact._pad_points(ch.pads, np.arange(len(nu)), R[0, ch.contact_link],
                                    o[0, ch.contact_link]), surface, nu, h_s, range(5))
        at_min = np.hypot(*pad_contact._gradient(v, h_s).T) < 1e-6
        np.testing.assert_allclose(rows[at_min] / scale[at_min, None],
                                   fd.T[at_min] / scale[at_min, None], atol=0.05)
        checked += at_min.sum()
    assert checked > 0  # some touch reached its minimum; how many depends on the CPU


@pytest.mark.parametrize("shape", ["sphere", "cylinder"])
def test_a_flat_pad_tilted_from_its_touch_rolls_back_to_its_middle(shape):
    """Known answer: a Barrett-like flat pad (semi-axes 1.4 × 26 × 13 mm grown by 8 mm)
    held 2 mm above a sphere or a cylinder (radius 30 mm, axis along the pad's length)
    with its axis through their centre touches with its middle, 2 mm away. From normals
    tilted up to 0.15 rad (the pad's point then far out on its face or on its rim) the
    touch finds it. 40 steps are given, far more than it took here (11 at most, from 0.15
    rad towards (−1, 2, 0) on the sphere, where the first creep along the rim), so that
    how many it takes on another CPU does not matter. The plain Newton steps before it
    were left up to 152 mrad off on 11 of these 16 starts after 40 steps."""
    from graspdb.hands.pads import FingertipPad, pad_frame
    from graspdb.objects.superquadric import Superquadric
    from graspdb.runtime.pad_contact import touch

    r, gap = 0.03, 0.002
    surface = Superquadric(r, r, r, 1.0, 1.0) if shape == "sphere" else \
        Superquadric(r, 0.1, r, 1.0, 0.2)
    pad = FingertipPad(np.zeros(3), pad_frame((0, 0, -1.0), (0, 1.0, 0)),
                       np.array([0.0014, 0.026, 0.013]), 0.008, 75.0)
    origin = np.array([0.0, 0.0, r + gap + 0.0014 + 0.008])
    starts = []
    for tilt in (0.05, 0.15):
        for axis in ((1, 0, 0), (0, 1, 0), (1, 1, 0), (-1, 2, 0)):
            a = np.array(axis, float) / np.linalg.norm(axis)
            starts.append(np.cos(tilt) * np.array([0, 0, -1.0]) + np.sin(tilt) * a)
    B = len(starts)
    pts, nu = touch([pad], np.zeros(B, int), np.tile(np.eye(3), (B, 1, 1)),
                    np.tile(origin, (B, 1)), surface, np.array(starts), newton=40)
    np.testing.assert_allclose(nu, np.tile([0, 0, -1.0], (B, 1)), atol=2e-4)
    np.testing.assert_allclose(surface.distance_estimate(pts), gap, atol=1e-7)


def test_the_touch_step_is_newtons_where_d_is_convex_and_downhill_where_it_is_not():
    """_descent: −H⁻¹g for a positive definite H; for an indefinite one a step along each
    eigenvector against the gradient, of |g's part| / |λ| (a saddle-free Newton step)."""
    from graspdb.runtime.pad_contact import _STENCIL, _descent

    h = 1e-3
    rng = np.random.default_rng(0)
    for H in (np.array([[2.0, 0.5], [0.5, 1.0]]), np.array([[0.3, 0.8], [0.8, -0.4]])):
        g = rng.normal(size=2) * 0.01
        # the 7 stencil values of the quadratic g·x + xᵀHx/2 (exact for its differences)
        v = np.array([g @ (h * s) + 0.5 * (h * s) @ H @ (h * s) for s in _STENCIL])[None]
        step = _descent(v, h)[0]
        lam, V = np.linalg.eigh(H)
        # −|H|⁻¹ g, which for a positive definite H is −H⁻¹ g
        np.testing.assert_allclose(step, -V @ ((V.T @ g) / np.abs(lam)), rtol=1e-6)
        if np.all(lam > 0):
            np.testing.assert_allclose(step, -np.linalg.solve(H, g), rtol=1e-6)
        assert step @ g < 0
