"""Fingertip pads: support points on analytic bodies, CasADi = numpy, fits to known shapes
and to the Barrett's real fingertip mesh."""

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import trimesh

from graspdb.errors import HandModelError
from graspdb.hands import load_hand
from graspdb.hands.barrett import PAD as BARRETT_PAD, _PAD_ALONG, _PAD_AXIS
from graspdb.hands.pad_fit import cap_directions, fit_pad, support_error
from graspdb.hands.pads import FingertipPad, pad_frame, point_pad, sphere_pad

RNG = np.random.default_rng(3)
REPO = Path(__file__).resolve().parents[2]


def unit(n):
    v = RNG.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_a_sphere_pad_touches_at_centre_plus_radius_times_the_normal():
    pad = sphere_pad((0.01, -0.02, 0.03), 0.006, (0, 0, 1))
    nu = unit(50)
    np.testing.assert_allclose(pad.support(nu), pad.centre + 0.006 * nu, atol=1e-12)
    np.testing.assert_allclose(pad.middle, [0.01, -0.02, 0.036], atol=1e-12)


def test_a_point_pad_touches_at_its_point_whatever_the_normal():
    pad = point_pad((0.001, 0.002, 0.003), (1, 1, 0))
    np.testing.assert_allclose(pad.support(unit(20)), np.tile([0.001, 0.002, 0.003], (20, 1)),
                               atol=1e-12)
    assert pad.is_point and pad.half_angle_deg == 60.0


def test_an_ellipsoid_pad_touches_on_its_surface_where_its_normal_is_nu():
    """S(ν) − ρν lies on the ellipsoid (Σ (x_i / a_i)² = 1) and the ellipsoid's normal there,
    ∝ x_i / a_i², is ν: the support point of the grown body for the direction ν."""
    R = pad_frame((1, 2, 0), (0, 0, 1))
    A, rho = np.array([0.002, 0.02, 0.01]), 0.004
    pad = FingertipPad((0.0, 0.01, 0.02), R, A, rho, 80.0)
    nu = unit(200)
    x = (pad.support(nu) - pad.centre - rho * nu) @ R  # on the ellipsoid, pad frame
    np.testing.assert_allclose(np.sum((x / A) ** 2, axis=1), 1.0, atol=1e-9)
    normal = x / A ** 2
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    np.testing.assert_allclose(normal @ R.T, nu, atol=1e-9)
    # and it is the farthest point of the body along ν: h(ν) = S(ν)·ν ≥ any body point's
    body = pad.support(unit(4000))
    h = np.sum(pad.support(nu) * nu, axis=1)
    assert np.all(h[:, None] >= nu @ body.T - 1e-12)


def test_casadi_support_is_the_numpy_support():
    pad = FingertipPad((0.0, 0.01, 0.02), pad_frame((0, 1, 1)), (0.001, 0.015, 0.008), 0.003)
    nu = ca.SX.sym("nu", 3)
    f = ca.Function("S", [nu], [pad.casadi_support(nu, ca)])
    for v in unit(20):
        np.testing.assert_allclose(np.asarray(f(v)).ravel(), pad.support(v)[0], atol=1e-15)


def test_pads_round_trip_and_refuse_nonsense():
    pad = FingertipPad((0.0, 0.01, 0.02), pad_frame((0, 1, 1)), (0.001, 0.015, 0.008), 0.003,
                       55.0, 30.0)
    back = FingertipPad.from_dict(pad.to_dict())
    for k in ("centre", "rotation", "semi_axes"):
        np.testing.assert_array_equal(getattr(back, k), getattr(pad, k))
    assert (back.radius, back.half_angle_deg, back.side_half_angle_deg) == (0.003, 55.0, 30.0)
    with pytest.raises(HandModelError, match="valid: 0 <= r < 0.2 m"):
        FingertipPad((0, 0, 0), np.eye(3), (0, 0, 0), -0.001)
    with pytest.raises(HandModelError, match="valid: \\(0, 90\\] deg"):
        FingertipPad((0, 0, 0), np.eye(3), (0, 0, 0), 0.001, 120.0)
    with pytest.raises(HandModelError, match="proper rotation"):
        FingertipPad((0, 0, 0), np.diag([1.0, 1.0, -1.0]), (0, 0, 0), 0.001)
    with pytest.raises(HandModelError, match="valid keys: centre"):
        FingertipPad.from_dict({"centre": [0, 0, 0]})


def test_the_touching_part_is_the_cone_and_the_side_band():
    pad = FingertipPad((0, 0, 0), np.eye(3), (0, 0, 0), 0.01, 60.0, 20.0)
    assert pad.allows([[1, 0, 0], [0.6, 0.8, 0]]).tolist() == [True, True]
    assert pad.allows([[0.4, 0.9165, 0], [0.8, 0, 0.6], [-1, 0, 0]]).tolist() == [False] * 3


def test_a_fit_recovers_a_sphere_and_a_capsule():
    ball = trimesh.creation.icosphere(4, 0.01).apply_translation([0.002, 0.03, -0.001])
    fit = fit_pad(ball, (1, 0, 0), (0, 1, 0), 70.0, None)
    assert fit.max_error < 2e-4  # the icosphere's facets are ~0.1 mm inside the sphere
    np.testing.assert_allclose(fit.pad.middle, [0.012, 0.03, -0.001], atol=2e-4)
    cap = trimesh.creation.capsule(0.02, 0.012, count=[48, 48])  # axis z, ends z = 0, 0.02
    exact = fit_pad(cap, (1, 0, 0), (0, 0, 1), 75.0, None, min_semi_axis=1e-4)
    assert exact.max_error < 3e-4 and exact.pad.radius == pytest.approx(0.012, abs=5e-4)
    # the default keeps a round tip's ellipsoid ≥ 2 mm thick: within 1 mm of the capsule,
    # and its contact point no longer runs along the side for a hair of tilt
    fit = fit_pad(cap, (1, 0, 0), (0, 0, 1), 75.0, None)
    assert fit.max_error < 1e-3 and fit.pad.semi_axes.min() >= 0.002 - 1e-12
    tilt = np.radians(0.6)  # about the capsule's cross axis, towards its tip
    nu = np.array([[1.0, 0.0, 0.0], [np.cos(tilt), 0.0, np.sin(tilt)]])
    run_exact = np.linalg.norm(np.diff(exact.pad.support(nu), axis=0))
    run = np.linalg.norm(np.diff(fit.pad.support(nu), axis=0))
    assert run_exact > 5e-3 and run < 1e-3, (run_exact, run)


def test_the_barrett_pad_is_the_fit_to_its_real_fingertip(shared_data):
    """hands/barrett.py's pad is fit_pad on the URDF's finger_tip.stl (the numbers it quotes:
    0.47 mm rms, 1.66 mm max, the mesh ≤ 0.73 mm beyond the pad); the pad it replaces, a
    point 6.8 mm off the finger's surface, is far outside the real finger."""
    mesh = trimesh.load(shared_data / "hands/barrett_bh280_urdf/meshes/stl/finger_tip.stl")
    fit = fit_pad(mesh, _PAD_AXIS, _PAD_ALONG, 60.0, 0.008, 25.0)
    nu = cap_directions(BARRETT_PAD.rotation, 60.0, 2000, 25.0)
    np.testing.assert_allclose(BARRETT_PAD.support(nu), fit.pad.support(nu), atol=5e-5)
    err = support_error(BARRETT_PAD, mesh.convex_hull.vertices)
    assert np.sqrt(np.mean(err ** 2)) < 5e-4 and np.max(np.abs(err)) < 1.7e-3
    assert -np.min(err) < 7.5e-4
    # the pad's middle is on the real surface (within the fit); the old pad point was not
    sd = trimesh.proximity.signed_distance(mesh, [BARRETT_PAD.middle,
                                                  [-0.021648, 0.0405785, 0.0]])
    assert abs(sd[0]) < 1e-3 and sd[1] < -6e-3
    assert all(c.pad is BARRETT_PAD for c in load_hand("barrett").contacts)


def test_hand_show_draws_the_pads_large_enough_to_judge(shared_data, tmp_path):
    from matplotlib.image import imread

    from graspdb.hands.draw import draw_hand
    from graspdb.hands.registry import load_hand_files

    imported = load_hand_files(shared_data / "hands/wonik_allegro_mjcf/right_hand.xml",
                               REPO / "hands/sidecars/allegro_right.yaml")
    out = tmp_path / "allegro.png"
    drawn = draw_hand(imported.model, imported.link_meshes, out)
    assert drawn["contacts"] == 4 and drawn["pad_points"] > 4 * 50
    assert imread(out).shape[:2] == (1320, 1540)
