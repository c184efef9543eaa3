"""graspdb/balance.py: the gravity-balance LPs on contacts whose answers are known (a sphere's
equator, one finger under a weight)."""

import numpy as np
import pytest
from grasp_cases import RADIUS, equator_dirs, sphere_grasp

from graspdb.balance import GravityBalance, gravity_balance
from graspdb.quality import friction_cone_edges


def _own_joints(fingers: int = 3) -> np.ndarray:
    """Jacobians (F, 3, 3F) of fingers that each own 3 joints: τ = f."""
    jac = np.zeros((fingers, 3, 3 * fingers))
    for j in range(fingers):
        jac[j, :, 3 * j:3 * j + 3] = np.eye(3)
    return jac


def _balance_case(f_max=10.0, tau_max=10.0, wrench_ext=None, torque_length=RADIUS,
                  min_normal_force=0.0):
    points, edges = sphere_grasp(equator_dirs(), 0.5)
    jac = _own_joints()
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
    from graspdb.balance import squeeze_for_all_loads

    points, edges = sphere_grasp(equator_dirs(), 0.5, 32)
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
    from graspdb.balance import gravity_balance_loads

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


def test_loads_in_one_lp_with_cuts_are_each_loads_own_lp():
    """gravity_balance_loads' block-diagonal LP (its matrix laid out column by column, a
    cut in one block) has, per load, the minimal Σ|τ| of that load alone (the blocks share
    no variable): three equator contacts, the weight down and along ±x."""
    from graspdb.balance import gravity_balance_loads
    from graspdb.quality import load_wrenches

    points = RADIUS * equator_dirs()
    edges = np.stack([friction_cone_edges(-p, 0.8, 8) for p in points])
    jac = np.stack([np.eye(3)[:, [0, 1, 2]] for _ in range(3)])  # τ = f, shared joints
    loads = load_wrenches(2.0, np.array([[0, 0, -1.0], [1.0, 0, 0], [-1.0, 0, 0]]))
    cut = [(2, 1, np.array([0.0, 0.0, 1.0]), 0.3)]
    both = gravity_balance_loads(points, edges, jac, np.full(3, 20.0), 10.0, loads, RADIUS,
                                 min_normal_force=0.5, force_cuts=cut)
    for k in range(3):
        alone = gravity_balance_loads(points, edges, jac, np.full(3, 20.0), 10.0,
                                      loads[k:k + 1], RADIUS,
                                      min_normal_force=0.5 if k == 0 else 0.0,
                                      force_cuts=[(0, 1, cut[0][2], 0.3)] if k == 2 else ())
        assert both[k].feasible and alone[0].feasible
        assert both[k].torque_sum == pytest.approx(alone[0].torque_sum, abs=1e-9)
        np.testing.assert_allclose(both[k].forces.sum(axis=0), -loads[k][:3], atol=1e-7)
    assert both[2].forces[1] @ cut[0][2] <= 0.3 + 1e-9


def test_cutting_planes_bring_each_force_within_its_limit_solving_only_the_cut_loads():
    """Three equator fingers (μ 0.9, τ = f) and a 7 N weight along ±x, ±y, ±z: the minimal
    torques push the finger facing the +x load with all 7 N. With a 6 N limit the cut
    leaves it 6 N and the two others carry the rest by friction, one LP more, the other
    loads' answers untouched; with 5 N two more loads are cut and still held; with 3 N no
    grip holds the +x load. One round is the LP alone."""
    from graspdb.balance import gravity_balance_loads, gravity_balance_loads_cut
    from graspdb.quality import load_wrenches

    points, edges = sphere_grasp(equator_dirs(), 0.9)
    jac = _own_joints()
    loads = load_wrenches(7.0, np.vstack([np.eye(3), -np.eye(3)]))
    args = (points, edges, jac, np.full(9, 50.0), 20.0, loads, RADIUS)
    plain = gravity_balance_loads(*args, min_normal_force=0.5)
    assert np.linalg.norm(plain[0].forces, axis=1).max() == pytest.approx(7.0, abs=1e-6)

    one, n = gravity_balance_loads_cut(*args, 6.0, 1, min_normal_force=0.5)
    assert n == 1 and all(np.array_equal(a.forces, b.forces) for a, b in zip(one, plain))

    cut, n = gravity_balance_loads_cut(*args, 6.0, 8, min_normal_force=0.5)
    assert n == 2 and all(r.feasible for r in cut)
    for k, r in enumerate(cut):
        assert np.linalg.norm(r.forces, axis=1).max() <= 6.0 * (1 + 1e-3)
        np.testing.assert_allclose(r.forces.sum(axis=0), -loads[k, :3], atol=1e-7)
        np.testing.assert_allclose(np.cross(points, r.forces).sum(axis=0), 0.0, atol=1e-7)
        if k:  # within the limit at once: not solved again
            np.testing.assert_array_equal(r.forces, plain[k].forces)
    assert np.linalg.norm(cut[0].forces, axis=1).max() == pytest.approx(6.0, abs=1e-6)

    five, _ = gravity_balance_loads_cut(*args, 5.0, 12, min_normal_force=0.5)
    assert all(r.feasible and np.linalg.norm(r.forces, axis=1).max() <= 5.0 * (1 + 1e-3)
               for r in five)
    weak, _ = gravity_balance_loads_cut(*args, 3.0, 12, min_normal_force=0.5)
    assert not any(r.feasible for r in weak) and weak[0].forces is None


def test_a_deadline_already_past_times_every_load_out():
    import time

    from graspdb.balance import gravity_balance_loads_cut
    from graspdb.quality import load_wrenches

    points, edges = sphere_grasp(equator_dirs(), 0.9)
    jac = _own_joints()
    loads = load_wrenches(1.0, np.vstack([np.eye(3), -np.eye(3)]))
    out, n = gravity_balance_loads_cut(points, edges, jac, np.full(9, 50.0), 20.0, loads,
                                       RADIUS, 6.0, 4, deadline=time.perf_counter() - 1.0)
    assert n == 1 and all(r.timed_out and not r.feasible for r in out)
    fine, _ = gravity_balance_loads_cut(points, edges, jac, np.full(9, 50.0), 20.0, loads,
                                        RADIUS, 6.0, 4, deadline=time.perf_counter() + 60.0)
    assert all(r.feasible and not r.timed_out for r in fine)


def test_loads_solved_from_a_kept_basis_answer_as_they_do_cold():
    """Three equator fingers, the weight down and along ±x, ±y, ±z (one 7-load LP, cut where
    a force passes its limit), for contacts moved a little each time: started from the last
    LP's basis (graspdb/lp.py WarmStart), every answer is the cold one."""
    from graspdb.balance import gravity_balance_loads_cut
    from graspdb.lp import WarmStart
    from graspdb.quality import load_wrenches

    rng = np.random.default_rng(4)
    warm = WarmStart()
    loads = load_wrenches(5.0, np.vstack([[0, 0, -1.0], np.eye(3), -np.eye(3)]))
    for _ in range(5):
        dirs = equator_dirs() + rng.normal(scale=0.05, size=(3, 3))
        points, edges = sphere_grasp(dirs / np.linalg.norm(dirs, axis=1, keepdims=True), 0.9)
        args = (points, edges, _own_joints(), np.full(9, 50.0), 20.0, loads, RADIUS, 6.0, 6)
        cold, _ = gravity_balance_loads_cut(*args, min_normal_force=0.5)
        hot, _ = gravity_balance_loads_cut(*args, min_normal_force=0.5, warm=warm)
        assert warm.basis is not None
        for a, b in zip(cold, hot):
            assert a.feasible == b.feasible
            if a.feasible:
                assert b.torque_sum == pytest.approx(a.torque_sum, abs=1e-9)
                np.testing.assert_allclose(b.forces.sum(axis=0), a.forces.sum(axis=0),
                                           atol=1e-7)


def test_a_load_beyond_the_fingers_reach_is_found_without_an_lp():
    """One finger at the origin pushing up (+z), μ 0.5, ‖f‖ ≤ 10 N: it holds 8 N down and
    4 N of it sideways (inside its cone), not 4 N sideways with 6 N down (outside it), nor
    12 N down (beyond 10 N)."""
    from graspdb.balance import load_beyond_reach
    from graspdb.runtime.closure_tests import DIRECTIONS as _DIRECTIONS

    p, n = np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]])

    def load(fx, fz):  # the weight's wrench: the finger must push (−fx, 0, −fz)
        return np.array([[fx, 0.0, fz, 0.0, 0.0, 0.0]])

    assert load_beyond_reach(p, n, 0.5, 10.0, load(-4.0, -8.0), RADIUS, _DIRECTIONS) is None
    assert load_beyond_reach(p, n, 0.5, 10.0, load(-4.0, -6.0), RADIUS, _DIRECTIONS) == 0
    assert load_beyond_reach(p, n, 0.5, 10.0, load(0.0, -12.0), RADIUS, _DIRECTIONS) == 0
    two = np.vstack([load(-4.0, -8.0), load(0.0, -12.0)])
    assert load_beyond_reach(p, n, 0.5, 10.0, two, RADIUS, _DIRECTIONS) == 1


def test_every_load_found_beyond_reach_is_one_the_cut_lp_cannot_hold():
    """Random three-finger grasps on a sphere under loads along ±x, ±y, ±z of growing
    weight: wherever the reach test finds a load, the LP (pyramids inside the cones, the
    force cut to f_max, torque limits, a least normal force) is infeasible; and it finds
    some (the test would be vacuous otherwise)."""
    from graspdb.balance import gravity_balance_loads_cut, load_beyond_reach
    from graspdb.quality import load_wrenches
    from graspdb.runtime.closure_tests import DIRECTIONS as _DIRECTIONS

    rng = np.random.default_rng(7)
    found = held = 0
    for _ in range(60):
        dirs = rng.normal(size=(3, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        mu = rng.uniform(0.3, 0.9)
        points, edges = sphere_grasp(dirs, mu, m=32)
        loads = load_wrenches(rng.uniform(1.0, 25.0), np.vstack([[0, 0, -1.0], np.eye(3),
                                                                  -np.eye(3)]))
        f_max = 10.0
        out, _ = gravity_balance_loads_cut(points, edges, _own_joints(), np.full(9, 8.0),
                                           f_max * np.sqrt(1 + mu**2), loads, RADIUS, f_max,
                                           8, min_normal_force=1.0)
        ok = out[0].feasible and all(np.linalg.norm(r.forces, axis=1).max() <= f_max * 1.001
                                     for r in out)
        k = load_beyond_reach(points, -points / RADIUS, mu, f_max * 1.001, loads, RADIUS,
                              _DIRECTIONS)
        if k is not None:
            found += 1
            assert not ok
        held += ok
    assert found >= 5 and held >= 3


def test_certificate_loads_hold_what_the_minimal_torque_loads_hold():
    """Three equator fingers and 7 N down then along ±x, ±y, ±z (the designed load first,
    −z again among the axes): with ``certificates`` the first load's answer is the minimal
    torque one as without; every axis load is held exactly where it is without, by forces
    that balance it within the cones, f_max and τ_max, with no less Σ|τ| than the least;
    and −z, equal to the first, is answered with the first's forces."""
    from graspdb.balance import gravity_balance_loads_cut
    from graspdb.quality import load_wrenches

    points, edges = sphere_grasp(equator_dirs(), 0.9, m=32)
    jac = _own_joints()
    tau_max = np.full(9, 6.5)
    loads = load_wrenches(7.0, np.vstack([[0, 0, -1.0], np.eye(3), -np.eye(3)]))
    args = (points, edges, jac, tau_max, 20.0 * np.sqrt(1 + 0.81), loads, RADIUS, 20.0, 6)
    least, _ = gravity_balance_loads_cut(*args, min_normal_force=0.5)
    cert, _ = gravity_balance_loads_cut(*args, min_normal_force=0.5, certificates=True)
    assert least[0].torque_sum == pytest.approx(cert[0].torque_sum, abs=1e-9)
    assert [r.feasible for r in least] == [r.feasible for r in cert]
    assert all(r.feasible for r in cert)
    for k, (a, b) in enumerate(zip(least, cert)):
        np.testing.assert_allclose(b.forces.sum(axis=0), -loads[k, :3], atol=1e-7)
        np.testing.assert_allclose(np.cross(points, b.forces).sum(axis=0), -loads[k, 3:],
                                   atol=1e-7)
        assert np.linalg.norm(b.forces, axis=1).max() <= 20.0 * (1 + 1e-3)
        n_in = -points / RADIUS
        normal = np.sum(b.forces * n_in, axis=1)
        tangent = np.linalg.norm(b.forces - normal[:, None] * n_in, axis=1)
        assert np.all(tangent <= 0.9 * normal + 1e-9)
        assert np.all(np.abs(b.joint_torques) <= tau_max + 1e-9)
        assert b.torque_sum == pytest.approx(np.abs(b.joint_torques).sum(), abs=1e-12)
        assert b.torque_sum >= a.torque_sum - 1e-9
    assert cert[6] is cert[0]  # −z is the first load: not solved again
    # a grip too weak for one axis load: infeasible both ways
    weak = (points, edges, jac, np.full(9, 2.0)) + args[4:]
    assert not gravity_balance_loads_cut(*weak, min_normal_force=0.5)[0][0].feasible
    assert not gravity_balance_loads_cut(*weak, min_normal_force=0.5,
                                         certificates=True)[0][0].feasible
