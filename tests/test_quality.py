"""Analytic checks of graspdb/quality.py (friction cones, primitive wrenches, force closure)."""

import numpy as np
import pytest

from grasp_cases import RADIUS, clustered_dirs, equator_dirs, sphere_grasp

from graspdb.quality import (
    ferrari_canny_epsilon,
    friction_cone_edges,
    positively_spans,
    primitive_wrenches,
)

@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("mu,m", [(0.5, 8), (0.2, 3), (1.3, 12)])
def test_cone_edges_form_even_circular_cone(seed, mu, m):
    normal = np.random.default_rng(seed).normal(size=3) * 3.0
    n = normal / np.linalg.norm(normal)
    edges = friction_cone_edges(normal, mu, m)
    assert edges.shape == (m, 3)
    np.testing.assert_allclose(np.linalg.norm(edges, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.arccos(edges @ n), np.arctan(mu), atol=1e-10)
    # Signed angle about the axis between consecutive edges must be 2*pi/m.
    nxt = np.roll(edges, -1, axis=0)
    step = np.arctan2(np.cross(edges, nxt) @ n, np.einsum("ij,ij->i", edges - np.outer(edges @ n, n), nxt - np.outer(nxt @ n, n)))
    np.testing.assert_allclose(np.abs(step), 2 * np.pi / m, atol=1e-10)
    assert np.all(np.sign(step) == np.sign(step[0]))


@pytest.mark.parametrize(
    "kwargs",
    [dict(normal_in=[0, 0, 0], mu=0.5), dict(normal_in=[np.nan, 0, 1], mu=0.5),
     dict(normal_in=[0, 0, 1], mu=0.0), dict(normal_in=[0, 0, 1], mu=np.inf),
     dict(normal_in=[0, 0, 1], mu=0.5, m=2)],
)
def test_cone_edges_reject_bad_input(kwargs):
    with pytest.raises(ValueError):
        friction_cone_edges(np.asarray(kwargs.pop("normal_in"), float), **kwargs)


def test_primitive_wrenches_rows():
    points, edges = sphere_grasp(equator_dirs(), 0.5)
    w = primitive_wrenches(points, edges, torque_length=0.05)
    assert w.shape == (24, 6)
    np.testing.assert_allclose(w[8, :3], edges[1, 0])
    np.testing.assert_allclose(w[8, 3:], np.cross(points[1], edges[1, 0]) / 0.05)


def test_three_contacts_at_120_deg_are_force_closure():
    points, edges = sphere_grasp(equator_dirs(), 0.5)
    w = primitive_wrenches(points, edges, RADIUS)
    assert ferrari_canny_epsilon(w) > 1e-3
    assert positively_spans(w)


def test_clustered_contacts_are_not_force_closure():
    points, edges = sphere_grasp(clustered_dirs(), 0.5)
    w = primitive_wrenches(points, edges, RADIUS)
    assert np.linalg.matrix_rank(w) == 6  # the hull exists; the origin is outside it
    assert ferrari_canny_epsilon(w) < 0.0
    assert not positively_spans(w)


def test_two_antipodal_contacts_cannot_resist_axial_torque():
    points, edges = sphere_grasp(np.array([[1.0, 0, 0], [-1.0, 0, 0]]), 0.5)
    w = primitive_wrenches(points, edges, RADIUS)
    np.testing.assert_allclose(w[:, 3], 0.0, atol=1e-15)  # no torque about the x axis
    assert ferrari_canny_epsilon(w) <= 0.0
    assert not positively_spans(w)


@pytest.mark.parametrize("dirs,closed", [(equator_dirs(), True), (clustered_dirs(), False)])
def test_epsilon_sign_invariant_to_torque_length(dirs, closed):
    points, edges = sphere_grasp(dirs, 0.5)
    for length in (0.005, 0.05, 1.0, 10.0):
        w = primitive_wrenches(points, edges, length)
        assert (ferrari_canny_epsilon(w) > 0) == closed
        assert positively_spans(w) == closed


def test_epsilon_increases_with_friction():
    eps = []
    for mu in (0.3, 0.9):
        points, edges = sphere_grasp(equator_dirs(), mu)
        eps.append(ferrari_canny_epsilon(primitive_wrenches(points, edges, RADIUS)))
    assert 0 < eps[0] < eps[1]


def test_cone_edges_turned_by_a_hint_lean_the_first_edge_towards_it_and_nest():
    """With a hint the first edge lies in the plane of the normal and the hint, on the
    hint's side (the grasp program's turn), and an 8-sided pyramid's edges are every fourth
    of the 32-sided one turned by the same hint."""
    n, hint, mu = np.array([0.2, -0.1, 1.0]), np.array([1.0, 0.3, 0.4]), 0.45
    e8 = friction_cone_edges(n, mu, 8, hint=hint)
    e32 = friction_cone_edges(n, mu, 32, hint=hint)
    u = n / np.linalg.norm(n)
    t = hint - (hint @ u) * u
    t /= np.linalg.norm(t)
    np.testing.assert_allclose(e8[0], (u + mu * t) / np.sqrt(1 + mu * mu), atol=1e-12)
    np.testing.assert_allclose(e32[::4], e8, atol=1e-12)
    np.testing.assert_allclose(e8 @ u, 1 / np.sqrt(1 + mu * mu), atol=1e-12)


def test_load_wrenches_put_the_weight_at_the_centre_of_mass():
    from graspdb.quality import load_wrenches

    dirs = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    w = load_wrenches(2.0, dirs, (0.01, 0.0, 0.0))
    np.testing.assert_allclose(w, [[0, 0, -2, 0, 0.02, 0], [2, 0, 0, 0, 0, 0]], atol=1e-15)
    np.testing.assert_array_equal(load_wrenches(2.0, dirs)[:, 3:], 0.0)  # at the origin
    np.testing.assert_allclose(load_wrenches(2.0, dirs[0]), [[0, 0, -2, 0, 0, 0]])
    with pytest.raises(ValueError, match=r"\(K, 3\)"):
        load_wrenches(1.0, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite 3-vector"):
        load_wrenches(1.0, dirs, (np.nan, 0.0, 0.0))


@pytest.mark.parametrize("hinted", [False, True])
def test_many_cone_edges_are_each_normals_own(hinted):
    """friction_cone_edges_many (the service's check: one call per grasp) gives each row
    what friction_cone_edges gives that normal alone, with and without a hint, and refuses
    what it refuses."""
    from graspdb.quality import friction_cone_edges_many

    rng = np.random.default_rng(3)
    n = rng.normal(size=(5, 3)) * rng.uniform(0.1, 3.0, size=(5, 1))
    hints = rng.normal(size=(5, 3)) if hinted else None
    got = friction_cone_edges_many(n, 0.6, 16, hints)
    for k in range(5):
        one = friction_cone_edges(n[k], 0.6, 16, hint=None if hints is None else hints[k])
        np.testing.assert_allclose(got[k], one, atol=1e-15)
    with pytest.raises(ValueError, match=r"\(F, 3\)"):
        friction_cone_edges_many(n[:, :2], 0.6, 8)
    with pytest.raises(ValueError, match="nonzero"):
        friction_cone_edges_many(np.vstack([n, np.zeros(3)]), 0.6, 8)


@pytest.mark.parametrize("sides", [8, 16])
def test_the_joggled_hull_gives_the_exact_epsilon(sides):
    """qhull's QJ (the service's check) against its exact merging (the verifier): random
    three- and four-finger grasps on a sphere, closed and not."""
    rng = np.random.default_rng(7)
    closed = 0
    for _ in range(40):
        dirs = rng.normal(size=(rng.integers(3, 5), 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        points = RADIUS * dirs
        edges = np.stack([friction_cone_edges(-d, rng.uniform(0.3, 1.0), sides) for d in dirs])
        w = primitive_wrenches(points, edges, RADIUS)
        exact, joggled = ferrari_canny_epsilon(w), ferrari_canny_epsilon(w, joggle=True)
        if exact > 0:
            closed += 1
            assert joggled == pytest.approx(exact, abs=1e-8)
        else:
            assert joggled <= 1e-8
    assert closed >= 5  # the cases include closed grasps
    two = primitive_wrenches(*sphere_grasp(np.array([[1.0, 0, 0], [-1.0, 0, 0]]), 0.5), RADIUS)
    assert ferrari_canny_epsilon(two, joggle=True) == 0.0  # rank 5: no ball, as exact


def test_the_half_pyramids_facets_bound_the_full_pyramids_epsilon():
    """Along any unit u a ball of radius ε inside a hull stays under its support max_k w_k·u,
    so the support of the full pyramids' wrenches along the half pyramids' facet normals
    (epsilon_and_facets) bounds their ε from above where the origin is inside (ε > 0), and
    the half's ε from below (their hull holds the half's); so a support below ε_min means
    an ε below it. On 150 random three- and four-finger grasps on a sphere."""
    from graspdb.quality import (epsilon_and_facets, ferrari_canny_epsilon,
                                 friction_cone_edges_many, primitive_wrenches)

    rng = np.random.default_rng(7)
    below = 0
    for _ in range(150):
        f = int(rng.integers(3, 5))
        n = rng.normal(size=(f, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        p = 0.04 * n
        w = primitive_wrenches(p, friction_cone_edges_many(-n, 0.5, 8), 0.05)
        eps_half, facets = epsilon_and_facets(w.reshape(f, 8, 6)[:, ::2].reshape(-1, 6))
        eps_full = ferrari_canny_epsilon(w)
        if facets is None:
            assert eps_half == 0.0
            continue
        np.testing.assert_allclose(np.linalg.norm(facets, axis=1), 1.0)
        reach = float((w @ facets.T).max(axis=0).min())
        if eps_full > 0:
            assert eps_full <= reach + 1e-12
        if eps_half > 0:
            assert eps_half <= eps_full + 1e-12
        if reach < 0.002:
            assert eps_full < 0.002
            below += 1
    assert below > 0  # the bound refuses some of these without the full hull
