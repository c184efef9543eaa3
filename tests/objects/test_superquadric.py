"""Analytic checks of the superquadric surface: numpy g/grad/distance, CasADi, validation."""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np
import pytest
from scipy.spatial import cKDTree

from graspdb.errors import InvalidValueError
from graspdb.objects.superquadric import Superquadric, cylinder

R = 0.05
SPHERE = Superquadric(R, R, R, 1.0, 1.0)
ELL = Superquadric(0.10, 0.06, 0.04, 1.0, 1.0)
SHAPES = [SPHERE, ELL, cylinder(), Superquadric(0.05, 0.04, 0.03, 0.2, 0.5),
          Superquadric(0.05, 0.04, 0.03, 0.2, 1.5), Superquadric(0.04, 0.06, 0.05, 1.5, 0.5),
          Superquadric(0.05, 0.03, 0.04, 1.9, 1.9)]
IDS = [f"{s.a}-{s.b}-{s.c}-e{s.eps1}-{s.eps2}" for s in SHAPES]


def directions(n, seed=0):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def shell(s, n, lo, hi, seed=0):
    """Points at radial scale h in [lo, hi] (h = 1 on the surface) along random rays."""
    d = directions(n, seed)
    return d / s.h(d)[:, None] * np.random.default_rng(seed + 1).uniform(lo, hi, (n, 1))


def _cells(xyz):
    """Half the largest cell diagonal of a grid of surface points: a covering radius."""
    du = np.linalg.norm(np.diff(xyz, axis=-3), axis=-1).max()
    dv = np.linalg.norm(np.diff(xyz, axis=-2), axis=-1).max()
    return float(np.hypot(du, dv)) / 2


def surface_sample(s, n=600):
    """Parametric surface points and their resolution."""
    sgn = lambda w, e: np.sign(w) * np.abs(w) ** e  # noqa: E731
    u, v = np.meshgrid(np.linspace(-np.pi / 2, np.pi / 2, n), np.linspace(-np.pi, np.pi, 2 * n))
    xyz = np.stack([s.a * sgn(np.cos(u), s.eps1) * sgn(np.cos(v), s.eps2),
                    s.b * sgn(np.cos(u), s.eps1) * sgn(np.sin(v), s.eps2),
                    s.c * sgn(np.sin(u), s.eps1)], axis=-1)
    return xyz.reshape(-1, 3), _cells(xyz)


@functools.lru_cache(maxsize=None)
def cube_sample(s, n=400):
    """Cube-face grid rays projected onto g = 0 (fine on flat caps too): KD-tree, resolution."""
    u, v = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n))
    faces = [np.roll(np.stack([sg * np.ones_like(u), u, v], -1), ax, -1)
             for ax in range(3) for sg in (1, -1)]
    xyz = np.stack(faces)
    xyz = xyz / s.h(xyz.reshape(-1, 3)).reshape(xyz.shape[:-1])[..., None]
    return cKDTree(xyz.reshape(-1, 3)), _cells(xyz)


def test_sphere_g_distance_normal_are_radial():
    p = directions(500) * np.random.default_rng(1).uniform(0.1 * R, 3 * R, (500, 1))
    r = np.linalg.norm(p, axis=1)
    assert np.allclose(SPHERE.g(p), r / R - 1, rtol=0, atol=1e-9)
    assert (SPHERE.g(p) < 0).sum() > 50 and (SPHERE.g(p) > 0).sum() > 50
    assert np.allclose(SPHERE.signed_distance(p), r - R, rtol=0, atol=1e-7)
    assert np.allclose(SPHERE.normal(p), p / r[:, None], rtol=0, atol=1e-9)


def test_ellipsoid_axes_classification_and_distance():
    a, b, c = ELL.a, ELL.b, ELL.c
    for axis, size in enumerate((a, b, c)):
        for sign in (1, -1):
            e = np.zeros(3)
            e[axis] = sign
            assert ELL.g(e * (size - 1e-4))[0] < 0 < ELL.g(e * (size + 1e-4))[0]
            out = e * (size + np.array([[1e-3], [0.01], [0.2]]))  # outside: nearest is the vertex
            assert np.allclose(ELL.signed_distance(out), np.abs(out).sum(1) - size, atol=1e-9)
    # inside, the vertex is the nearest point only along the shortest axis or past the evolute
    z = np.array([[0, 0, 0.001], [0, 0, 0.01], [0, 0, -0.03]])
    assert np.allclose(ELL.signed_distance(z), np.abs(z[:, 2]) - c, atol=1e-9)
    x = np.array([[a - 0.5 * c ** 2 / a, 0, 0], [-(a - 0.001), 0, 0]])
    assert np.allclose(ELL.signed_distance(x), np.abs(x[:, 0]) - a, atol=1e-9)


def test_ellipsoid_signed_distance_matches_parametric_sample():
    pts, res = surface_sample(ELL)
    assert np.abs(ELL.g(pts)).max() < 1e-9  # the parametric sample really lies on g = 0
    p = np.vstack([shell(ELL, 300, 0.3, 0.98, seed=2), shell(ELL, 300, 1.02, 1.4, seed=3)])
    sd, (brute, _) = ELL.signed_distance(p), cKDTree(pts).query(p)
    assert np.array_equal(sd < 0, ELL.g(p) < 0) and (sd < 0).sum() > 100
    assert np.max(np.abs(np.abs(sd) - brute)) < res + 1e-7, res  # res: 0.37 mm


SHELLS = {"inside": (0.3, 0.98), "near": (1.02, 1.4), "far": (1.8, 3.0)}
FAILING = {1: {"far"}, 6: {"near", "far"}, **{i: set(SHELLS) for i in (2, 3, 4, 5)}}


@pytest.mark.parametrize("i,where", [pytest.param(i, w, id=f"{IDS[i]}-{w}")
                                     for i in range(len(SHAPES)) for w in SHELLS])
def test_signed_distance_matches_brute_force(i, where):
    s = SHAPES[i]
    tree, res = cube_sample(s)
    p = shell(s, 300, *SHELLS[where], seed=4)
    assert np.max(np.abs(np.abs(s.signed_distance(p)) - tree.query(p)[0])) < res + 1e-7, res


def test_signed_distance_at_the_centre_and_on_the_major_axis():
    p = np.array([[0, 0, 0.0], [0.01, 0, 0], [-0.05, 0, 0]])  # true: -0.0398, ..., -0.0335
    assert np.max(np.abs(np.abs(ELL.signed_distance(p)) - cube_sample(ELL)[0].query(p)[0])) < 1e-3


def test_cylinder_side_caps_and_normals():
    r, hh, d = 0.03, 0.06, 1e-3
    cyl = cylinder(radius=r, height=2 * hh)
    for e, size in [([1, 0, 0], r), ([0, -1, 0], r), ([0, 0, 1], hh), ([0, 0, -1], hh)]:
        assert cyl.g(np.multiply(e, size + d))[0] > 0 > cyl.g(np.multiply(e, size - d))[0]
    assert cyl.g([r - d, 0, 0.5 * hh])[0] < 0  # the side is straight half way up
    assert np.allclose(cyl.normal([[r, 0, 0], [0, 0, hh], [0, 0, -hh]]),
                       [[1, 0, 0], [0, 0, 1], [0, 0, -1]], atol=1e-9)
    assert np.allclose(cyl.normal([r * np.cos(1), r * np.sin(1), 0]),
                       [np.cos(1), np.sin(1), 0], atol=1e-9)


@pytest.mark.parametrize("s", SHAPES, ids=IDS)
def test_h_is_homogeneous_of_degree_one(s):
    p = shell(s, 400, 0.5, 2.0, seed=5)
    p = p[np.min(np.abs(p) / [s.a, s.b, s.c], axis=1) > 0.1]  # _SMOOTH matters near the planes
    for lam in (0.1, 0.7, 3.0, 10.0):
        assert np.allclose(s.h(lam * p), lam * s.h(p), rtol=1e-8, atol=0)
    # ...and there it shifts the surface: by (1e-12)^(1/eps) per term, ~1e-6 for eps = 1.9
    assert np.all(np.abs(s.g(np.diag([s.a, s.b, s.c]))) < 2e-6)


@pytest.mark.parametrize("s", SHAPES, ids=IDS)
def test_grad_matches_central_differences(s):
    p = shell(s, 200, 0.6, 1.6, seed=6)
    step = 1e-6 * max(s.a, s.b, s.c)
    fd = np.stack([(s.g(p + step * e) - s.g(p - step * e)) / (2 * step) for e in np.eye(3)], 1)
    err = np.linalg.norm(fd - s.grad(p), axis=1) / np.linalg.norm(s.grad(p), axis=1)
    assert err.max() < 1e-5, err.max()


@pytest.mark.parametrize("s", SHAPES, ids=IDS)
def test_distance_estimate_is_g_over_its_gradient_norm(s):
    p = shell(s, 300, 0.5, 2.0, seed=3)
    expected = s.g(p) / np.linalg.norm(s.grad(p), axis=1)
    np.testing.assert_allclose(s.distance_estimate(p), expected, rtol=1e-10, atol=1e-15)


def test_distance_estimate_is_the_distance_on_a_sphere():
    p = directions(50, seed=4) * np.linspace(0.2 * R, 3 * R, 50)[:, None]
    # g = r/R − 1, ‖∇g‖ = 1/R: the estimate is exact
    np.testing.assert_allclose(SPHERE.distance_estimate(p), np.linalg.norm(p, axis=1) - R,
                               atol=1e-12)


@pytest.mark.parametrize("s", SHAPES, ids=IDS)
def test_casadi_g_and_gradient_equal_numpy(s):
    x, th = ca.SX.sym("p", 3), ca.SX.sym("theta", 5)
    gs = Superquadric.casadi_g(x, th)
    f = ca.Function("g", [x, th], [gs, ca.gradient(gs, x)])
    p = shell(s, 50, 0.4, 2.5, seed=7)
    for pi, g_np, grad_np in zip(p, s.g(p), s.grad(p)):
        gv, dv = f(pi, s.params)
        assert float(gv) == pytest.approx(g_np, rel=1e-9, abs=1e-12)
        assert np.allclose(np.asarray(dv).ravel(), grad_np, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("s", SHAPES, ids=IDS)
def test_clearance_is_a_lower_bound_on_distance(s):
    x, th = ca.SX.sym("p", 3), ca.SX.sym("theta", 5)
    f = ca.Function("c", [x, th], [Superquadric.casadi_clearance(x, th)])
    p = shell(s, 200, 1.01, 2.5, seed=8)
    clear = np.array([float(f(pi, s.params)) for pi in p])
    dist = np.minimum(s.signed_distance(p), cube_sample(s)[0].query(p)[0])  # both >= the truth
    assert np.all(clear > 0) and np.all(clear <= dist + 1e-9), np.max(clear - dist)
    if s is SPHERE:
        assert np.allclose(clear, np.linalg.norm(p, axis=1) - R, rtol=0, atol=1e-9)


@pytest.mark.parametrize("s", SHAPES, ids=IDS)
def test_params_dict_and_bounding_radius(s):
    assert np.array_equal(s.params, [s.a, s.b, s.c, s.eps1, s.eps2])
    assert s.to_dict()["kind"] == "superquadric" and s.to_dict()["eps2"] == s.eps2
    pts, _ = surface_sample(s, 100)
    assert np.linalg.norm(pts, axis=1).max() <= s.bounding_radius + 1e-12


BAD = [(f, v, r"0\.001 m <= size <= 2 m") for f in "abc" for v in (0.0, -0.01, np.nan, np.inf, 2.5)]
BAD += [(f, v, r"0\.1 <= eps <= 1\.9") for f in ("eps1", "eps2")
        for v in (0.0, 0.09, 1.95, 2.0, -1.0, np.nan)]


@pytest.mark.parametrize("field,value,valid", BAD)
def test_bad_shape_raises_with_valid_range(field, value, valid):
    with pytest.raises(InvalidValueError, match=valid) as exc:
        Superquadric(**{**dict(a=0.05, b=0.05, c=0.05, eps1=1.0, eps2=1.0), field: value})
    assert exc.value.field.endswith(field)
    Superquadric(0.001, 2.0, 0.05, 0.1, 1.9)  # while the ends of the ranges are valid


@pytest.mark.parametrize("p", [[np.nan, 0, 0], [[0.1, 0, np.inf]], np.zeros((4, 2)), np.zeros(4),
                               np.zeros((2, 3, 1))])
def test_bad_points_raise(p):
    for fn in (SPHERE.g, SPHERE.grad, SPHERE.signed_distance):
        with pytest.raises(InvalidValueError, match="points"):
            fn(p)
