"""Analytic checks of builder.quality (friction cones, force closure, balance LP)."""

import numpy as np
import pytest

from graspdb.quality import (
    GravityBalance,
    ferrari_canny_epsilon,
    friction_cone_edges,
    gravity_balance,
    positively_spans,
    primitive_wrenches,
)

RADIUS = 0.05  # m


def _sphere_grasp(outward_dirs: np.ndarray, mu: float, m: int = 8):
    """Contacts on a sphere of RADIUS at the given outward directions, inward normals."""
    dirs = outward_dirs / np.linalg.norm(outward_dirs, axis=1, keepdims=True)
    points = RADIUS * dirs
    edges = np.stack([friction_cone_edges(-d, mu, m) for d in dirs])
    return points, edges


def _equator_dirs(count: int = 3) -> np.ndarray:
    ang = 2 * np.pi * np.arange(count) / count
    return np.stack([np.cos(ang), np.sin(ang), np.zeros(count)], axis=1)


def _clustered_dirs() -> np.ndarray:
    # Outward directions within 20 deg of -x, so inward normals within 20 deg of +x.
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    return np.array([[-c, s, 0.0], [-c, -s * 0.5, s * 0.8], [-c, -s * 0.5, -s * 0.8]])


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
    points, edges = _sphere_grasp(_equator_dirs(), 0.5)
    w = primitive_wrenches(points, edges, torque_length=0.05)
    assert w.shape == (24, 6)
    np.testing.assert_allclose(w[8, :3], edges[1, 0])
    np.testing.assert_allclose(w[8, 3:], np.cross(points[1], edges[1, 0]) / 0.05)


def test_three_contacts_at_120_deg_are_force_closure():
    points, edges = _sphere_grasp(_equator_dirs(), 0.5)
    w = primitive_wrenches(points, edges, RADIUS)
    assert ferrari_canny_epsilon(w) > 1e-3
    assert positively_spans(w)


def test_clustered_contacts_are_not_force_closure():
    points, edges = _sphere_grasp(_clustered_dirs(), 0.5)
    w = primitive_wrenches(points, edges, RADIUS)
    assert np.linalg.matrix_rank(w) == 6  # the hull exists; the origin is outside it
    assert ferrari_canny_epsilon(w) < 0.0
    assert not positively_spans(w)


def test_two_antipodal_contacts_cannot_resist_axial_torque():
    points, edges = _sphere_grasp(np.array([[1.0, 0, 0], [-1.0, 0, 0]]), 0.5)
    w = primitive_wrenches(points, edges, RADIUS)
    np.testing.assert_allclose(w[:, 3], 0.0, atol=1e-15)  # no torque about the x axis
    assert ferrari_canny_epsilon(w) <= 0.0
    assert not positively_spans(w)


@pytest.mark.parametrize("dirs,closed", [(_equator_dirs(), True), (_clustered_dirs(), False)])
def test_epsilon_sign_invariant_to_torque_length(dirs, closed):
    points, edges = _sphere_grasp(dirs, 0.5)
    for length in (0.005, 0.05, 1.0, 10.0):
        w = primitive_wrenches(points, edges, length)
        assert (ferrari_canny_epsilon(w) > 0) == closed
        assert positively_spans(w) == closed


def test_epsilon_increases_with_friction():
    eps = []
    for mu in (0.3, 0.9):
        points, edges = _sphere_grasp(_equator_dirs(), mu)
        eps.append(ferrari_canny_epsilon(primitive_wrenches(points, edges, RADIUS)))
    assert 0 < eps[0] < eps[1]


def _balance_case(f_max=10.0, tau_max=10.0, wrench_ext=None, torque_length=RADIUS,
                  min_normal_force=0.0):
    points, edges = _sphere_grasp(_equator_dirs(), 0.5)
    jac = np.zeros((3, 3, 9))
    for j in range(3):
        jac[j, :, 3 * j:3 * j + 3] = np.eye(3)  # each finger owns 3 joints, tau = f
    w = np.array([0, 0, -1.0, 0, 0, 0]) if wrench_ext is None else wrench_ext
    res = gravity_balance(points, edges, jac, np.full(9, tau_max), f_max, w, torque_length,
                          min_normal_force)
    return points, edges, w, res


def test_gravity_balance_with_a_least_normal_force_squeezes_every_finger():
    """Minimal torques hold a 1 N weight by friction alone, pushing little; with a least
    normal force of 2 N every finger pushes at least that (still balanced, in its cone),
    and more than f_max allows is infeasible."""
    points, _, w, free = _balance_case()
    points, _, _, res = _balance_case(min_normal_force=2.0)
    assert free.feasible and res.feasible
    normal_in = -points / RADIUS
    fn_free = np.sum(free.forces * normal_in, axis=1)
    fn = np.sum(res.forces * normal_in, axis=1)
    assert fn_free.min() < 2.0 - 1e-6 and fn.min() >= 2.0 - 1e-6
    np.testing.assert_allclose(res.forces.sum(axis=0) + w[:3], 0.0, atol=1e-6)
    assert res.torque_sum > free.torque_sum
    assert not _balance_case(min_normal_force=11.0)[3].feasible


def test_gravity_balance_holds_1N_weight():
    points, edges, w, res = _balance_case()
    assert isinstance(res, GravityBalance) and res.feasible
    np.testing.assert_allclose(res.forces.sum(axis=0) + w[:3], 0.0, atol=1e-6)
    np.testing.assert_allclose(np.cross(points, res.forces).sum(axis=0) + w[3:], 0.0, atol=1e-6)
    np.testing.assert_allclose(res.joint_torques, res.forces.ravel(), atol=1e-9)
    assert res.torque_sum == pytest.approx(np.abs(res.joint_torques).sum(), abs=1e-7)
    for j in range(3):  # each force lies in its friction cone (normal = -point / R)
        normal = -points[j] / RADIUS
        fn = res.forces[j] @ normal
        assert fn > 0 and np.linalg.norm(res.forces[j] - fn * normal) <= 0.5 * fn + 1e-9
        assert np.linalg.norm(res.forces[j]) <= 10.0 + 1e-9


@pytest.mark.parametrize("length", [0.01, 1.0])
def test_gravity_balance_uses_physical_torque(length):
    # Weight applied 1 cm off-centre: torque about the origin in N m, not scaled.
    w = np.array([0, 0, -1.0, -0.01, 0.0, 0.0])
    points, _, _, res = _balance_case(wrench_ext=w, torque_length=length)
    assert res.feasible
    np.testing.assert_allclose(res.forces.sum(axis=0) + w[:3], 0.0, atol=1e-6)
    np.testing.assert_allclose(np.cross(points, res.forces).sum(axis=0) + w[3:], 0.0, atol=1e-6)


def test_gravity_balance_torque_sum_independent_of_torque_length():
    sums = [_balance_case(torque_length=L)[3].torque_sum for L in (0.01, 0.05, 1.0)]
    np.testing.assert_allclose(sums, sums[0], rtol=1e-6)


@pytest.mark.parametrize("kwargs", [dict(f_max=0.1), dict(tau_max=0.01)])
def test_gravity_balance_infeasible_with_tight_limits(kwargs):
    *_, res = _balance_case(**kwargs)
    assert not res.feasible
    assert res.forces is None and res.joint_torques is None
    assert np.isnan(res.torque_sum)


def test_the_least_grip_for_every_axis_load_of_three_equator_contacts():
    """Three fingers at 120° on the equator of a sphere, μ 0.5, a 1 N weight: along ±z each
    finger's friction carries a third, so each needs (1/3)/μ' N (μ' the pyramid's friction
    straight up: its steepest edge's vertical over normal component); the sideways loads
    need more of the fingers they push against; too weak a finger (f_max 0.5 N) makes it
    infeasible."""
    from graspdb.quality import squeeze_for_all_loads

    points, edges = _sphere_grasp(_equator_dirs(), 0.5, 32)
    jac, tau = np.zeros((3, 3, 3)), np.ones(3)
    axes = np.vstack([np.eye(3), -np.eye(3)])
    loads = np.hstack([axes, np.zeros((6, 3))])
    inward = -points / RADIUS
    mu_up = np.max(edges[:, :, 2] / np.einsum("fmd,fd->fm", edges, inward), axis=1)
    down = squeeze_for_all_loads(points, edges, jac, tau, 10.0, loads[5:], RADIUS)
    np.testing.assert_allclose(down.normal_forces, (1 / 3) / mu_up, rtol=1e-6)
    np.testing.assert_allclose(down.forces[0].sum(axis=0), [0, 0, 1], atol=1e-9)
    every = squeeze_for_all_loads(points, edges, jac, tau, 10.0, loads, RADIUS)
    assert every.feasible and np.all(every.normal_forces >= down.normal_forces - 1e-9)
    for k, load in enumerate(loads):  # each load balanced, no finger beyond its grip
        np.testing.assert_allclose(every.forces[k].sum(axis=0), -load[:3], atol=1e-9)
        fn = np.einsum("fd,fd->f", every.forces[k], -points / RADIUS)
        assert np.all(fn <= every.normal_forces + 1e-9)
    assert not squeeze_for_all_loads(points, edges, jac, tau, 0.5, loads, RADIUS).feasible


@pytest.mark.parametrize("tilt_deg", [0.0, 30.0])
def test_a_force_cut_bounds_the_fingers_force_along_its_direction_in_its_loads_block(tilt_deg):
    """One finger at the origin pushing up (+z) holds a weight W pushing down: its force
    must be (0, 0, W), so the cut d · f ≤ b with d at ``tilt_deg`` from +z is feasible
    exactly when b ≥ W cos(tilt). The same cut in the block of a second load that needs no
    force (zero wrench) changes nothing."""
    from graspdb.quality import gravity_balance_loads

    W, t = 2.0, np.radians(tilt_deg)
    points = np.zeros((1, 3))
    edges = friction_cone_edges(np.array([0.0, 0.0, 1.0]), 0.5, 8)[None]
    jac = np.eye(3)[None]  # τ = f: three unit joints
    loads = np.array([[0, 0, -W, 0, 0, 0], [0, 0, 0, 0, 0, 0]], float)
    d = np.array([np.sin(t), 0.0, np.cos(t)])
    need = W * np.cos(t)

    def solve(bound, k=0):
        return gravity_balance_loads(points, edges, jac, np.full(3, 10.0), 10.0, loads, RADIUS,
                                     force_cuts=[(k, 0, d, bound)])

    ok = solve(need * 1.001)
    assert ok[0].feasible and ok[1].feasible
    np.testing.assert_allclose(ok[0].forces[0], [0, 0, W], atol=1e-7)
    np.testing.assert_allclose(ok[1].forces[0], 0.0, atol=1e-9)
    assert not solve(need * 0.999)[0].feasible
    assert solve(need * 0.5, k=1)[0].feasible  # the second load's block: its force is 0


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
