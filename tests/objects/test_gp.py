"""GP implicit surfaces: analytic shapes, the phantom surface, NLL gradient, round trips."""

import dataclasses
import json

import casadi as ca
import numpy as np
import pytest
import torch

from graspdb.errors import InvalidValueError
from graspdb.objects.gp import GPSurface, fibonacci_sphere
from graspdb.objects.gp_fit import GPFitOptions, _spread_top, fit_gp_surface
from graspdb.objects.gp_likelihood import negative_log_marginal_likelihood, nll_with_gradient
from graspdb.objects.gp_posterior import IncrementalPosterior
from graspdb.objects.superquadric import Superquadric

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
    from graspdb.objects.loading import load_object_file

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
    from graspdb.objects.render import level_set_points, render_gp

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


# --- the fit's machinery: analytic NLL gradient, incremental posterior, schedule ----------

def _random_training(m, seed):
    rng = np.random.default_rng(seed)
    X = torch.tensor(rng.normal(size=(m, 3)) * 0.04)
    noise = torch.tensor(np.where(rng.random(m) < 0.2, 0.05, 0.01))
    return X, noise, rng


def test_analytic_nll_gradient_equals_autograd():
    X, noise, rng = _random_training(60, 5)
    y = torch.tensor(rng.normal(size=60) * 0.2)
    for log_lam, log_sigma in [(-1.5, np.log(0.02)), (0.4, np.log(0.06))]:
        p = torch.tensor([log_lam, log_sigma], dtype=torch.float64, requires_grad=True)
        ref = negative_log_marginal_likelihood(p[0], p[1], X, y, noise)
        (ref_grad,) = torch.autograd.grad(ref, p)
        nll, grad = nll_with_gradient(p[0].detach(), p[1].detach(), torch.cdist(X, X) ** 2,
                                      y, noise ** 2)
        assert float(nll) == pytest.approx(float(ref.detach()), rel=1e-12)
        assert torch.allclose(grad, ref_grad, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("capacity", [0, 200])  # 0: the buffer has to grow on the way
def test_incrementally_grown_posterior_equals_the_one_from_scratch(capacity):
    X, noise, rng = _random_training(90, 6)
    cloud = torch.tensor(rng.normal(size=(700, 3)) * 0.05)
    lam, sigma = 0.15, 0.025
    grown = IncrementalPosterior(cloud, X[:21], noise[:21], lam, sigma, capacity)
    for a, b in [(21, 31), (31, 32), (32, 90)]:  # blocks of 10, 1 and 58 rows
        grown.append(X[a:b], noise[a:b])
    scratch = IncrementalPosterior(cloud, X, noise, lam, sigma)
    assert torch.allclose(grown.L, scratch.L, rtol=0, atol=1e-10)
    assert torch.allclose(grown.var, scratch.var, rtol=0, atol=1e-10)
    y = torch.tensor(rng.normal(size=90))
    assert torch.allclose(grown.alpha(y), scratch.alpha(y), rtol=1e-10, atol=1e-10)
    # and both are the posterior variance (6) as GPSurface evaluates it (numpy, no factor)
    gp = GPSurface(X.numpy(), np.zeros(90), lam, sigma, np.zeros(3), np.ones(3),
                   np.zeros(90), noise.numpy())
    assert np.allclose(grown.var.numpy(), gp.variance(cloud.numpy()), rtol=0, atol=1e-10)


def _stop_reason_and_consistency(gp, cloud, options):
    """The fit's stopping rule holds, and α and its stats belong to the returned λ, σ."""
    s = gp.stats
    assert s["hit_point_budget"] or s["max_relative_variance"] < options.variance_threshold
    assert s["hit_point_budget"] == (s["surface_points"] >= options.max_surface_points)
    residual = gp.labels - gp.mean(gp.points)
    alpha = np.linalg.solve(gp._k(gp.points) + np.diag(gp.noise ** 2), residual)
    assert np.allclose(gp.alpha, alpha, rtol=0, atol=1e-9 * np.abs(alpha).max())
    surface = gp.points[gp.labels == 0]
    rest = ~np.any(np.all(cloud[:, None] == surface[None], axis=2), axis=1)
    var = gp.variance(cloud[rest])
    assert s["max_variance_on_cloud"] == pytest.approx(var.max(), rel=1e-8)
    assert s["max_relative_variance"] == pytest.approx(var.max() / gp.lam ** 2, rel=1e-8)
    # λ, σ were optimised on the final training set: λ at a stationary point of (4), σ
    # there too or held at its upper bound σ ≤ ½ median radius (there on these shapes)
    X, y = torch.tensor(gp.points), torch.tensor(residual)
    _, grad = nll_with_gradient(torch.tensor(np.log(gp.lam)), torch.tensor(np.log(gp.sigma)),
                                torch.cdist(X, X) ** 2, y, torch.tensor(gp.noise ** 2))
    r0 = np.median(np.linalg.norm(cloud - gp.centre, axis=1))
    assert abs(float(grad[0])) < 1e-3
    assert abs(float(grad[1])) < 1e-3 or gp.sigma == pytest.approx(
        options.sigma_max_fraction * r0, rel=1e-9)


@pytest.mark.parametrize("threshold, budget", [(0.01, 380), (0.002, 120)])
def test_scheduled_fit_stops_by_its_rule_with_consistent_alpha(threshold, budget):
    """Growth schedule: by the variance threshold (first) or the point budget (second)."""
    cloud = Superquadric(0.03, 0.04, 0.05, 0.3, 0.3)._surface_sample[::6]
    options = GPFitOptions(variance_threshold=threshold, max_surface_points=budget)
    gp = fit_gp_surface(cloud, options)
    # which rule fires is by a wide margin, not by rounding: at 0.01 the variance is below
    # the threshold at 180 points and at 0.0028 by 380 (so budget 380 is never reached); at
    # 0.002 it is still 0.041 (20×) when the 120-point budget runs out (measured on two
    # OpenBLAS kernels, which round differently)
    assert gp.stats["hit_point_budget"] == (budget == 120)
    assert gp.stats["hyper_schedule"] == "growth"
    assert 1 < gp.stats["hyper_optimisations"] < gp.stats["rounds"]
    _stop_reason_and_consistency(gp, cloud, options)


def test_every_round_schedule_is_kept_and_agrees_with_the_growth_schedule(box_gp):
    box, new = box_gp
    options = GPFitOptions(variance_threshold=0.002, hyper_schedule="every_round")
    cloud = box._surface_sample[::3]
    old = fit_gp_surface(cloud, options)
    assert old.stats["hyper_optimisations"] == old.stats["rounds"]
    _stop_reason_and_consistency(old, cloud, options)
    # the two schedules may stop one round apart: the stopping test compares a variance
    # with a threshold, and different λ, σ on the way round differently
    assert abs(new.stats["training_points"] - old.stats["training_points"]) <= options.batch
    assert new.lam == pytest.approx(old.lam, rel=0.02)
    assert new.sigma == pytest.approx(old.sigma, rel=0.02)
    truth = box._surface_sample[1::7]
    err_old, err_new = (np.abs(gp.signed_distance(truth)).mean() for gp in (old, new))
    assert err_new < max(1.2 * err_old, err_old + 1e-4)


def test_every_round_with_autograd_gives_the_analytic_gradient_fit():
    """One round on the same seeded points (no greedy choice that a rounding-level tie could
    flip): L-BFGS with autograd and with the analytic gradient land on the same λ, σ."""
    cloud = 0.04 * fibonacci_sphere(400)
    opts = GPFitOptions(hyper_schedule="every_round", max_surface_points=30)
    a, b = (fit_gp_surface(cloud, dataclasses.replace(opts, autograd_nll=grad))
            for grad in (True, False))
    assert a.stats["rounds"] == b.stats["rounds"] == 1
    assert np.array_equal(a.points, b.points)
    assert a.lam == pytest.approx(b.lam, rel=1e-6) and a.sigma == pytest.approx(b.sigma,
                                                                                rel=1e-6)


def _spread_top_reference(P, var, k, min_gap):
    """The scalar greedy loop _spread_top replaced."""
    out = []
    for i in np.argsort(-var, kind="stable"):
        if not np.isfinite(var[i]) or len(out) == k:
            break
        if all(np.linalg.norm(P[i] - P[j]) >= min_gap for j in out):
            out.append(int(i))
    return out


@pytest.mark.parametrize("k, min_gap", [(10, 0.01), (10, 0.0), (25, 0.03), (5, 1.0)])
def test_spread_top_picks_what_the_scalar_loop_picked(k, min_gap):
    rng = np.random.default_rng(7)
    P = rng.normal(size=(3000, 3)) * 0.05
    var = rng.random(3000)  # distinct values: no ties to order differently
    var[rng.choice(3000, 500, replace=False)] = -np.inf  # already training points
    assert _spread_top(P, var, k, min_gap) == _spread_top_reference(P, var, k, min_gap)


def test_an_unknown_schedule_is_refused():
    with pytest.raises(InvalidValueError):
        fit_gp_surface(0.04 * fibonacci_sphere(100), GPFitOptions(hyper_schedule="weekly"))
    with pytest.raises(InvalidValueError):
        fit_gp_surface(0.04 * fibonacci_sphere(100), GPFitOptions(hyper_growth=1.0))


def test_the_fit_puts_torch_thread_count_back():
    before = torch.get_num_threads()
    cloud = 0.04 * fibonacci_sphere(100)
    fit_gp_surface(cloud, GPFitOptions(max_surface_points=40, torch_threads=1))
    fit_gp_surface(cloud, GPFitOptions(max_surface_points=40, torch_threads=None))
    assert torch.get_num_threads() == before


def test_fit_device_auto_matches_cpu_and_bad_devices_are_refused():
    import torch

    cloud = R * fibonacci_sphere(200)
    opts = dict(max_surface_points=60)
    cpu = fit_gp_surface(cloud, GPFitOptions(device="cpu", **opts))
    auto = fit_gp_surface(cloud, GPFitOptions(device="auto", **opts))
    assert cpu.stats["device"] == "cpu"
    assert auto.stats["device"] == ("cuda" if torch.cuda.is_available() else "cpu")
    if auto.stats["device"] == "cpu":  # the same computation: the same bits
        np.testing.assert_array_equal(auto.alpha, cpu.alpha)
    else:  # a GPU rounds differently and may pick other points: compare the surfaces
        probe = R * fibonacci_sphere(300) * np.linspace(0.8, 1.2, 300)[:, None]
        np.testing.assert_allclose(auto.g(probe), cpu.g(probe), atol=1e-3)
    with pytest.raises(InvalidValueError, match="'cpu' or 'cuda' or 'auto'"):
        fit_gp_surface(cloud, GPFitOptions(device="tpu"))
    if not torch.cuda.is_available():
        with pytest.raises(InvalidValueError, match="sees no CUDA"):
            fit_gp_surface(cloud, GPFitOptions(device="cuda"))
