"""A program on the grid surrogate: its surface constraints are the grid's own values, it
solves, and two grids' programs in one process each keep their own grid."""

import numpy as np
import pytest

from graspdb.builder.physics.object_mesh import superquadric_mesh
from graspdb.builder.program import ProgramOptions, TrialParams
from graspdb.builder.starts import paper_starts
from graspdb.builder.synth import program_of, run_trial
from graspdb.hands import load_hand
from graspdb.hands.kinematics import hand_points_in_object
from graspdb.objects.registry import load_object
from graspdb.objects.sdf_fit import grid_from_mesh

OPTS = ProgramOptions(compile=False)


@pytest.fixture(scope="module")
def setup():
    hand, cyl = load_hand("barrett"), load_object("cylinder")
    grid = grid_from_mesh(superquadric_mesh(*cyl.params), "cylinder_grid", n=40)
    return hand, cyl, grid


def constraint_values(prog, grid, x, trial):
    names = prog.constraint_names
    g = np.asarray(prog._g_fun(x, prog.parameter_vector(trial, grid))).ravel()
    return {n: v for n, v in zip(names, g)}


def test_surface_constraints_are_the_grids_values(setup):
    hand, cyl, grid = setup
    prog = program_of(hand, grid, OPTS)
    assert prog.describe()["surface"] == "sdf_grid" and prog.n_params == 10  # no shape
    trial = TrialParams(0.5, hand.weight_for_ratio(0.22))
    start = paper_starts(cyl.bounding_radius, palm_normal=hand.palm_normal, n=12)[0]
    x = prog.initial_guess(start.position, start.quaternion)
    prog._prepare()
    vals = constraint_values(prog, grid, x, trial)
    pts = x[prog.sl["p"]].reshape(-1, 3)
    for c, p in zip(hand.contacts, pts):
        assert vals[f"contact_surface[{c.finger}]"] == pytest.approx(grid.g(p[None])[0], abs=1e-12)
    hp = hand_points_in_object(hand, x[prog.sl["d"]], x[prog.sl["quat"]], x[prog.sl["q"]])
    for k, (s, centre) in enumerate(zip(hand.spheres, hp.sphere_centers)):
        assert vals[f"collision[{k}:{s.link}]"] == pytest.approx(
            grid.g(np.asarray(centre)[None])[0] - s.radius, abs=1e-12)


def test_solves_land_on_the_true_surface(setup):
    hand, cyl, grid = setup
    trial = TrialParams(0.5, hand.weight_for_ratio(0.22))
    starts = paper_starts(cyl.bounding_radius, palm_normal=hand.palm_normal, n=12)[:4]
    grasps = [run_trial(hand, grid, trial, s, OPTS) for s in starts]
    done = [g for g in grasps if g.solution.success]
    for g in done:  # converged: the contacts are on the grid, hence near the cylinder
        assert np.abs(grid.g(g.solution.contact_points)).max() < 1e-5
        assert np.abs(cyl.signed_distance(g.solution.contact_points)).max() < 1e-3
    assert all(g.verdict is not None for g in grasps)


def assert_each_sees_its_grid(hand, cyl, *programs):
    """Alternate evaluations of (program, grid) pairs: each must see its own grid's g at
    the first contact of the first start. Returns (trial, start)."""
    trial = TrialParams(0.5, hand.weight_for_ratio(0.22))
    start = paper_starts(cyl.bounding_radius, palm_normal=hand.palm_normal, n=12)[0]
    x = programs[0][0].initial_guess(start.position, start.quaternion)
    p0 = x[programs[0][0].sl["p"]].reshape(-1, 3)[0]
    for _ in range(2):
        for prog, grid in programs:
            v = prog.violations(x, trial, grid, tol=-np.inf)
            assert v["contact_surface[finger1]"] == pytest.approx(abs(grid.g(p0[None])[0]))
    return trial, start


def test_two_grids_in_one_process_keep_their_own_values(setup):
    hand, cyl, grid = setup
    other = grid_from_mesh(superquadric_mesh(0.04, 0.02, 0.05, 0.5, 1.0), "other", n=40)
    a, b = program_of(hand, grid, OPTS), program_of(hand, other, OPTS)
    assert a is not b
    assert_each_sees_its_grid(hand, cyl, (a, grid), (b, other))


def test_compiled_grid_programs_of_two_objects_share_code_and_keep_their_grids(setup):
    from graspdb.builder.compiled import compiler

    if compiler() is None:
        pytest.skip("no C compiler")
    hand, cyl, grid = setup
    other = grid_from_mesh(superquadric_mesh(0.04, 0.02, 0.05, 0.5, 1.0), "other", n=40)
    opts = ProgramOptions()  # compiled
    a, b = program_of(hand, grid, opts), program_of(hand, other, opts)
    assert a.library is not None and a.library == b.library  # one compiled program per hand
    trial, start = assert_each_sees_its_grid(hand, cyl, (a, grid), (b, other))
    # and a compiled solve reports forces computed on its own grid
    ga = run_trial(hand, grid, trial, start, opts)
    gb = run_trial(hand, other, trial, start, opts)
    for g, s in ((ga, grid), (gb, other)):
        if g.solution.success:
            assert np.abs(s.g(g.solution.contact_points)).max() < 1e-5
