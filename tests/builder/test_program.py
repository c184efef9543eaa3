"""The grasp program: inspectable without solving, solved repeatedly without a rebuild."""

import numpy as np
import pytest

from graspdb.builder.program import ProgramOptions, TrialParams
from graspdb.builder.starts import paper_starts
from graspdb.builder.synth import program_for, run_trial, sweep_cells
from graspdb.errors import InvalidValueError, SolverError
from graspdb.hands import load_hand
from graspdb.hands.kinematics import hand_points_in_object
from graspdb.objects.superquadric import Superquadric, cylinder


def verifying_start(hand, obj, trial, n=8):
    """The first of the paper's starts whose trial verifies on this machine.

    Which start converges differs between CPUs (IPOPT/MUMPS/BLAS rounding), so a test that
    needs a verified grasp looks for one; the Barrett cylinder cells verify 80–95 % of their
    starts, so none of 8 verifying is a regression, not rounding."""
    for start in paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal)[:n]:
        g = run_trial(hand, obj, trial, start)
        if g.verified:
            return start, g
    pytest.fail(f"none of {n} starts verified {trial} on {obj.name}")


#: 54 N against at most 3 × 15 N of finger force: no solver outcome can hold it
TOO_HEAVY = TrialParams(0.1, 1.2 * 3 * 15.0)


@pytest.fixture(scope="module")
def barrett_program():
    return program_for(load_hand("barrett"), Superquadric, 5, ProgramOptions())


def test_program_is_inspectable_without_solving(barrett_program):
    d = barrett_program.describe()
    hand = load_hand("barrett")
    F, m = 3, 8
    # (β, the forces for the weight along ±x, ±y, ±z, only with margins.all_loads)
    assert d["variables"] == {"d": 3, "quat": 4, "q": 4, "p": 3 * F, "phi": F * m,
                              "alpha": F * m}
    names = d["constraints"]
    assert sum(n.startswith("contact_surface") for n in names) == F
    assert sum(n.startswith("contact_on_pad[") for n in names) == 3 * F  # rolling contact
    assert sum(n.startswith("pad_patch[") for n in names) == F
    assert sum(n.startswith("normal_force_min[") for n in names) == F
    assert sum(n.startswith("force_closure[") for n in names) == 6
    assert sum(n.startswith("gravity_balance[") for n in names) == 6
    assert sum(n.startswith("collision[") for n in names) == len(hand.spheres)
    assert d["n_parameters"] == 10 + 5  # μ, w, g, L, radius scale, centre of mass, shape


def test_collision_points_of_links_without_a_contact_keep_the_link_clearance():
    """margins.link_clearance: at a verified Barrett grasp every collision sphere of a link
    that carries no contact is at least 1 mm beyond the cylinder, by the surface's own numpy
    distance; fingertip spheres only outside it. The bound is the program's lbg, an argument
    of each solve, so the compiled program is the same."""
    from graspdb.builder.margins import Margins

    hand, obj = load_hand("barrett"), cylinder()
    options = ProgramOptions(margins=Margins(link_clearance=1e-3))
    trial = TrialParams(mu=0.5, weight=0.22 * 3 * 15.0)
    g = next((g for g in (run_trial(hand, obj, trial, st, options) for st in
                          paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal)[:8])
              if g.verified), None)
    assert g is not None, "none of 8 starts verified with a 1 mm link clearance"
    s = g.solution
    hp = hand_points_in_object(hand, s.position, s.quaternion, s.q)
    gap = obj.signed_distance(np.array(hp.sphere_centers)) - [c.radius for c in hand.spheres]
    tips = np.array([c.link in {k.link for k in hand.contacts} for c in hand.spheres])
    assert ProgramOptions().margins.link_clearance == 1e-3  # the default (builder/margins)
    assert np.min(gap[~tips]) >= 1e-3 - 1e-6
    assert np.min(gap[tips]) >= -1e-6


def test_end_to_end_solve_gives_a_verified_grasp():
    hand, obj = load_hand("barrett"), cylinder()
    _, g = verifying_start(hand, obj, TrialParams(mu=0.5, weight=0.22 * 3 * 15.0))
    assert g.solution.success and g.verified, g.verdict.reasons
    assert g.verdict.epsilon > 0
    assert np.all(np.abs(g.joint_torques) <= hand.tau_max * (1 + 1e-3))
    # every fingertip really is on the cylinder
    assert np.max(np.abs(obj.signed_distance(g.contact_points))) < 1e-5


def test_one_program_serves_many_parameters(barrett_program):
    hand = load_hand("barrett")
    built = barrett_program.build_time
    start = paper_starts(cylinder().bounding_radius, palm_normal=hand.palm_normal)[0]
    x0 = barrett_program.initial_guess(start.position, start.quaternion)
    cases = [(0.9, 10.0, cylinder()), (0.5, 5.0, cylinder(0.035, 0.1))]
    results = [barrett_program.solve(x0, TrialParams(mu=mu, weight=w), obj)
               for mu, w, obj in cases]
    # whether each converges is the CPU's business; that each solve used its own parameters
    # is not: the friction, weight and shape it was given are the ones in its answer
    for r, (mu, w, obj) in zip(results, cases):
        assert np.all(np.isfinite(r.x)) and r.iterations > 0 and r.status
        if r.success:
            assert np.sum(r.forces, axis=0) == pytest.approx([0, 0, w], abs=1e-4)
            assert np.max(np.abs(obj.signed_distance(r.contact_points))) < 1e-5
    assert results[0].objective != results[1].objective
    assert barrett_program.build_time == built  # no rebuild
    assert program_for(hand, Superquadric, 5, barrett_program.options) is barrett_program


def test_program_refuses_a_surface_of_another_kind(barrett_program):
    class NotASuperquadric:
        kind = "mesh"

    with pytest.raises(SolverError, match="built for superquadric"):
        barrett_program.solve(np.zeros(barrett_program.nx), TrialParams(0.5, 1.0),
                              NotASuperquadric())


@pytest.mark.parametrize("kwargs", [dict(mu=0.0, weight=1.0), dict(mu=-1, weight=1.0),
                                    dict(mu=float("nan"), weight=1.0),
                                    dict(mu=0.5, weight=-1.0),
                                    dict(mu=0.5, weight=1.0, gravity=(0, 0, -2))])
def test_bad_trial_parameters_are_refused(kwargs):
    with pytest.raises(InvalidValueError) as err:
        TrialParams(**kwargs)
    assert "valid" in str(err.value)


@pytest.mark.parametrize("mu", [0.1, 0.5, 0.9])
def test_the_programs_friction_cones_are_real_cones(barrett_program, mu):
    """Every edge is unit, at atan(μ (1 − m_μ)) from the inward normal (the friction
    margin), evenly spread around it (cos for both tangents would make a fan)."""
    hand, obj = load_hand("barrett"), cylinder()
    trial = TrialParams(mu=mu, weight=5.0)
    start = paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal)[4]
    x = barrett_program.initial_guess(start.position, start.quaternion)
    edges = barrett_program.cone_edges(x, trial, obj)
    pts = np.array(hand_points_in_object(hand, x[:3], x[3:7],
                                         x[barrett_program.sl["q"]]).contact_points)
    for e, n_out in zip(edges, obj.normal(pts)):
        assert np.allclose(np.linalg.norm(e, axis=1), 1.0)
        mu_in = mu * (1 - barrett_program.options.margins.friction)
        assert np.allclose(np.degrees(np.arccos(e @ -n_out)), np.degrees(np.arctan(mu_in)))
        radial = e - np.outer(e @ -n_out, -n_out)
        radial /= np.linalg.norm(radial, axis=1, keepdims=True)
        steps = np.degrees(np.arccos(np.clip(np.sum(radial * np.roll(radial, -1, 0), 1), -1, 1)))
        assert np.allclose(steps, 360 / len(e))


def test_a_friction_margin_narrows_the_programs_cones_to_mu_times_one_minus_it():
    """The margin a hand or spec gives (builder/jobs.margins_for, `synth --friction-margin`)
    is the program's: its cone edges lie at atan(μ (1 − m_μ)) from the inward normal."""
    from graspdb.builder.margins import Margins

    hand, obj = load_hand("barrett"), cylinder()
    prog = program_for(hand, Superquadric, 5,
                       ProgramOptions(compile=False, margins=Margins(friction=0.3)))
    trial = TrialParams(mu=0.5, weight=5.0)
    start = paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal)[4]
    x = prog.initial_guess(start.position, start.quaternion)
    pts = np.array(hand_points_in_object(hand, x[:3], x[3:7], x[prog.sl["q"]]).contact_points)
    for e, n_out in zip(prog.cone_edges(x, trial, obj), obj.normal(pts)):
        assert np.allclose(np.degrees(np.arccos(e @ -n_out)), np.degrees(np.arctan(0.5 * 0.7)))


def test_sweep_keeps_the_trial_order_and_cold_sweeps_equal_independent_trials():
    hand, obj = load_hand("barrett"), cylinder()
    trials = [TrialParams(0.5, 20.0), TrialParams(0.9, 5.0)]
    start, _ = verifying_start(hand, obj, trials[1])
    cold = sweep_cells(hand, obj, trials, start, continuation=False)
    assert [g.trial for g in cold] == trials
    for g, t in zip(cold, trials):
        alone = run_trial(hand, obj, t, start)
        assert g.solution.objective == pytest.approx(alone.solution.objective, rel=1e-9)
    warm = sweep_cells(hand, obj, trials, start, continuation=True)
    assert warm[1].verified  # the easy cell, solved first from the start pose
    assert warm[1].solution.objective == pytest.approx(cold[1].solution.objective, rel=1e-9)


def test_a_failed_warm_solve_is_retried_from_the_start_pose_and_its_time_counted():
    hand, obj = load_hand("barrett"), cylinder()
    trials = [TrialParams(0.9, 5.0), TOO_HEAVY]  # the second cannot be held
    start, _ = verifying_start(hand, obj, trials[0])
    g = sweep_cells(hand, obj, trials, start, continuation=True, retry_cold=True)
    assert g[0].verified and not g[1].verified
    assert g[1].attempts_iterations > 0 and g[1].attempts_time > 0
    alone = run_trial(hand, obj, trials[1], start)
    assert g[1].solution.objective == pytest.approx(alone.solution.objective, rel=1e-9)


def test_a_start_skips_the_cells_harder_than_one_it_failed():
    from graspdb.builder.synth import dominated

    hand, obj = load_hand("barrett"), cylinder()
    harder = TrialParams(0.05, TOO_HEAVY.weight * 1.5)  # lower μ, heavier: dominated
    other = TrialParams(0.9, TOO_HEAVY.weight * 2)  # heavier but higher μ: not dominated
    assert dominated(harder, [TOO_HEAVY]) is TOO_HEAVY and dominated(other, [TOO_HEAVY]) is None
    assert dominated(TOO_HEAVY, [TOO_HEAVY]) is TOO_HEAVY and dominated(harder, []) is None
    trials = [harder, TrialParams(0.9, 5.0), other, TOO_HEAVY]
    start, _ = verifying_start(hand, obj, trials[1])
    g = sweep_cells(hand, obj, trials, start, continuation=True, skip_dominated=True)
    assert [r.trial for r in g] == trials
    assert g[1].verified and not g[3].verified and g[3].solution.status != "Not_Attempted"
    assert g[2].solution.status != "Not_Attempted"  # tried, whatever its outcome
    skipped = g[0]
    assert skipped.solution.status == "Not_Attempted" and not skipped.verified
    assert skipped.verdict.failed == ("not_attempted",)
    assert "μ 0.1, 54 N" in skipped.verdict.reasons[0]
    assert skipped.solution.iterations == 0 and skipped.solution.solve_time == 0.0
    assert np.allclose(skipped.solution.position, start.position)
    rec = skipped.to_record()
    assert rec.grasp is None and rec.trial["status"] == "Not_Attempted"
    assert rec.trial["failed_checks"] == "not_attempted"
    # without the rule the same cell is solved
    assert sweep_cells(hand, obj, trials, start, True)[0].solution.status != "Not_Attempted"


def test_hessian_defaults_to_the_surface_kinds_choice_and_rejects_unknown_names(
        barrett_program):
    from graspdb.builder.program import GraspProgram
    from graspdb.objects.gp import GPSurface

    assert barrett_program.describe()["hessian"] == "exact"
    hand, m = load_hand("barrett"), 5
    gp_prog = GraspProgram(hand, GPSurface, 8 + 4 * m, ProgramOptions(compile=False))
    assert gp_prog.describe()["hessian"] == "limited-memory"
    forced = GraspProgram(hand, GPSurface, 8 + 4 * m,
                          ProgramOptions(compile=False, hessian="exact"))
    assert forced.describe()["hessian"] == "exact"
    with pytest.raises(InvalidValueError, match="limited-memory"):
        GraspProgram(hand, Superquadric, 5, ProgramOptions(compile=False, hessian="bfgs"))
    # the limited-memory Hessian's step system: named where it is used, checked
    assert gp_prog.describe()["lbfgs_system"] == "extended"
    assert "lbfgs_system" not in barrett_program.describe()
    with pytest.raises(InvalidValueError, match="'extended' or 'sherman-morrison'"):
        GraspProgram(hand, GPSurface, 8 + 4 * m,
                     ProgramOptions(compile=False, lbfgs_system="woodbury"))


@pytest.mark.parametrize("system", ["extended", "sherman-morrison"])
def test_ipopt_uses_the_limited_memory_system_asked_for(capfd, system):
    """IPOPT's own list of the options it was given says it used the system; an exact
    Hessian's program is not given one."""
    from graspdb.builder.program import GraspProgram

    hand, obj = load_hand("barrett"), cylinder()
    start = paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal, n=1)[0]
    listed = {}
    for hessian in ("limited-memory", "exact"):
        prog = GraspProgram(hand, type(obj), len(obj.params), ProgramOptions(
            compile=False, hessian=hessian, lbfgs_system=system, max_iter=1, print_level=5,
            ipopt_extra=(("print_user_options", "yes"),)))
        capfd.readouterr()
        prog.solve(prog.initial_guess(start.position, start.quaternion),
                   TrialParams(0.5, 5.0), obj)
        listed[hessian] = [line.split() for line in capfd.readouterr().out.splitlines()
                           if "limited_memory_aug_solver" in line]
    assert listed["limited-memory"] == [["limited_memory_aug_solver", "=", system, "yes"]]
    assert listed["exact"] == []


def test_all_loads_adds_forces_for_the_weight_along_each_axis_and_they_verify():
    """With margins.all_loads the program carries forces for the weight along ±x, ±y, ±z
    (β, 6 × F × m) with their balance and torque limits; a verified grasp's forces for each
    axis balance that load (the verifier's certificate)."""
    from graspdb.builder.margins import Margins

    hand, obj = load_hand("barrett"), cylinder()
    # in CasADi's VM: compiling this program costs 90–150 s of gcc on a cold cache, and
    # the compiled path is tests/builder/test_compiled.py's (the same function either way)
    opts = ProgramOptions(margins=Margins(all_loads=True), compile=False)
    prog = program_for(hand, Superquadric, 5, opts)
    d = prog.describe()
    assert d["variables"]["beta"] == 6 * 3 * 8
    names = d["constraints"]
    assert sum(n.startswith("axis_balance[") for n in names) == 6 * 6
    trial = TrialParams(0.5, 0.22 * 3 * 15.0)
    for start in paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal)[:8]:
        g = run_trial(hand, obj, trial, start, opts)
        if g.verified:
            break
    assert g.verified, "none of 8 starts verified with all loads"
    axes = np.vstack([np.eye(3), -np.eye(3)])
    for f, axis in zip(g.solution.axis_forces, axes):
        np.testing.assert_allclose(f.sum(axis=0), -trial.weight * axis, atol=1e-3)
    assert len(g.verdict.all_loads_squeeze) == 3


def test_the_weight_acts_at_the_trials_centre_of_mass():
    """A centre of mass 1 cm off the cylinder's axis: the verified grasp's finger forces
    balance the weight's torque about the origin, c × W, as well as its force, and the same
    forces judged with the weight at the origin leave that torque unbalanced."""
    from graspdb.builder.verify import verify_grasp

    hand, obj = load_hand("barrett"), cylinder()
    c = np.array([0.01, 0.0, 0.02])
    trial = TrialParams(mu=0.5, weight=0.22 * 3 * 15.0, centre_of_mass=tuple(c))
    _, g = verifying_start(hand, obj, trial)
    f, p = g.solution.forces, g.solution.contact_points
    W = trial.weight * np.asarray(trial.gravity)
    np.testing.assert_allclose(f.sum(axis=0) + W, 0.0, atol=1e-4)
    np.testing.assert_allclose(np.cross(p, f).sum(axis=0) + np.cross(c, W), 0.0, atol=1e-5)
    at_origin = verify_grasp(hand, obj, g.solution.position, g.solution.quaternion,
                             g.solution.q, f, trial.mu, trial.weight,
                             contact_points=p, cone_sides=8)
    assert not at_origin.ok and "balance" in at_origin.failed
    assert at_origin.force_residual == pytest.approx(
        np.linalg.norm(np.cross(c, W)) / trial.torque_length, rel=1e-3)


@pytest.mark.parametrize("com", [(0.0, 0.0), (float("nan"), 0.0, 0.0), (0.0, 2.0, 0.0)])
def test_a_centre_of_mass_that_is_not_a_nearby_point_is_refused(com):
    with pytest.raises(InvalidValueError, match="within 1 m") as err:
        TrialParams(0.5, 1.0, centre_of_mass=com)
    assert "centre of mass" in str(err.value)


def test_a_guess_moves_between_programs_with_and_without_the_axis_loads(barrett_program):
    """guess_from: the blocks both programs have are copied; β, which only the all-loads
    program has, starts as its initial guess does; a vector of another size is refused."""
    from graspdb.builder.margins import Margins

    hand = load_hand("barrett")
    loads = program_for(hand, Superquadric, 5,  # the VM's: no solve here
                        ProgramOptions(margins=Margins(all_loads=True), compile=False))
    start = paper_starts(0.05, palm_normal=hand.palm_normal)[3]
    small = barrett_program.initial_guess(start.position, start.quaternion)
    small += np.linspace(0.0, 0.1, small.size)  # every entry its own value
    big = loads.guess_from(small, barrett_program)
    assert big.shape == (loads.nx,)
    for name, sl in barrett_program.sl.items():
        np.testing.assert_array_equal(big[loads.sl[name]], small[sl])
    np.testing.assert_array_equal(big[loads.sl["beta"]],
                                  loads.initial_guess(start.position, start.quaternion)[
                                      loads.sl["beta"]])
    np.testing.assert_array_equal(barrett_program.guess_from(big, loads), small)
    np.testing.assert_array_equal(loads.guess_from(big, loads), big)
    with pytest.raises(InvalidValueError, match="primal vector"):
        loads.guess_from(small[:-1], barrett_program)
