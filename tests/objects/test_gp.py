"""GP implicit surfaces: analytic shapes, the phantom surface, NLL gradient, round trips."""

import json

import casadi as ca
import numpy as np
import pytest
import torch

from objects.gp import GPSurface, fibonacci_sphere
from objects.gp_fit import GPFitOptions, fit_gp_surface, negative_log_marginal_likelihood
from objects.superquadric import Superquadric

R = 0.04


@pytest.fixture(scope="module")
def sphere_gp():
    return fit_gp_surface(fibonacci_sphere(1500) * R)


@pytest.fixture(scope="module")
def box_gp():
    box = Superquadric(0.03, 0.04, 0.05, 0.3, 0.3)
    pts = box._surface_sample[::3]
    return box, fit_gp_surface(pts, GPFitOptions(variance_threshold=0.002))


def test_sphere_zero_level_set_is_the_sphere(sphere_gp):
    truth = fibonacci_sphere(400) * R
    assert np.max(np.abs(sphere_gp.signed_distance(truth))) < 5e-4
    assert sphere_gp.g([[0, 0, 0]])[0] < 0 < sphere_gp.g([[0, 0, 2 * R]])[0]


def test_box_surface_error_is_within_two_millimetres(box_gp):
    box, gp = box_gp
    truth = box._surface_sample[1::7]
    err = np.abs(gp.signed_distance(truth))
    assert err.mean() < 2e-3  # fit time is measured in bench/gp_objects.py, not asserted
    assert np.all(gp.g(truth * 0.5) < 0)  # the inside stays inside


@pytest.mark.parametrize("fixture", ["sphere_gp", "box_gp"])
def test_no_phantom_surface_far_from_the_data(fixture, request):
    gp = request.getfixturevalue(fixture)
    gp = gp[1] if isinstance(gp, tuple) else gp
    r = np.linspace(1.3 * gp.bounding_radius, 1.0, 400)
    for u in fibonacci_sphere(60):
        g = gp.g(u[None] * r[:, None])
        assert np.all(g > 0), "g crosses zero away from the object"
    # a zero-mean GP would tend to 0 far away; ours keeps growing
    assert gp.g([[1.0, 0, 0]])[0] > gp.g([[0.2, 0, 0]])[0] > 0


def test_gradient_matches_finite_differences(box_gp):
    _, gp = box_gp
    p = np.random.default_rng(1).normal(size=(20, 3)) * 0.04
    h = 1e-6
    fd = np.stack([(gp.g(p + h * e) - gp.g(p - h * e)) / (2 * h) for e in np.eye(3)], 1)
    assert np.allclose(gp.grad(p), fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def test_nll_gradient_matches_finite_differences():
    rng = np.random.default_rng(2)
    X = torch.tensor(rng.normal(size=(25, 3)) * 0.05)
    y = torch.tensor(rng.normal(size=25))
    noise = torch.full((25,), 0.05, dtype=torch.float64)
    params = torch.tensor([0.3, np.log(0.04)], dtype=torch.float64, requires_grad=True)
    nll = negative_log_marginal_likelihood(params[0], params[1], X, y, noise)
    (grad,) = torch.autograd.grad(nll, params)
    h = 1e-6
    for i in range(2):
        e = torch.zeros(2, dtype=torch.float64)
        e[i] = h
        up = negative_log_marginal_likelihood(*(params.detach() + e), X, y, noise)
        dn = negative_log_marginal_likelihood(*(params.detach() - e), X, y, noise)
        assert float(grad[i]) == pytest.approx(float((up - dn) / (2 * h)), rel=1e-5)


def test_save_load_round_trip_gives_identical_g(box_gp, tmp_path):
    _, gp = box_gp
    f = tmp_path / "model.json"
    f.write_text(json.dumps(gp.to_dict()))
    back = GPSurface.from_dict(json.loads(f.read_text()))
    p = np.random.default_rng(3).normal(size=(50, 3)) * 0.05
    assert np.array_equal(back.g(p), gp.g(p))


def test_casadi_expression_equals_numpy(box_gp):
    _, gp = box_gp
    pt, P = ca.SX.sym("p", 3), ca.SX.sym("params", len(gp.params))
    f = ca.Function("g", [pt, P], [GPSurface.casadi_g(pt, P)])
    for p in np.random.default_rng(4).normal(size=(10, 3)) * 0.05:
        assert float(f(p, gp.params)) == pytest.approx(gp.g(p)[0], rel=1e-10, abs=1e-12)


def test_real_single_view_clouds_fit_and_close_behind(shared_data):
    from objects.loading import load_object_file

    for f in ("find-superquadric/cylinder", "find-superquadric/box",
              "superquadric-lib/example-bottle"):
        obj = load_object_file(shared_data / f"objects/pointclouds/{f}.xyzrgb.txt")
        gp = fit_gp_surface(obj.points)
        assert np.mean(np.abs(gp.signed_distance(obj.points))) < 5e-3, f
        # closed: every ray from the centre leaves the object exactly once, within 0.5 m
        r = np.linspace(0.0, 0.5, 500)
        for u in fibonacci_sphere(40):
            g = gp.g(gp.centre + u[None] * r[:, None])
            assert g[0] < 0 < g[-1] and np.count_nonzero(np.diff(np.sign(g))) % 2 == 1, f


def test_object_show_renders_the_level_set(box_gp, tmp_path):
    from objects.render import level_set_points, render_gp

    box, gp = box_gp
    pts = level_set_points(gp, n=800)
    assert len(pts) > 700 and np.max(np.abs(box.signed_distance(pts))) < 5e-3
    info = render_gp(gp, tmp_path / "gp.png")
    assert (tmp_path / "gp.png").stat().st_size > 10_000 and info["level_set_points"] > 0


def test_a_cloud_small_enough_to_take_whole_is_fitted():
    """Fewer cloud points than the budget: once all are training points the fit stops
    (it used to fail looking for the largest variance among no points)."""
    cloud = 0.04 * fibonacci_sphere(60)
    gp = fit_gp_surface(cloud, GPFitOptions(n_initial=30, batch=10))
    assert gp.stats["surface_points"] == 60 and gp.stats["max_variance_on_cloud"] == 0.0
    assert np.max(np.abs(gp.g(cloud))) < 0.05
