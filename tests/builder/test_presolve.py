"""The grid's first stage: a smoothed grid and the inscribed cover only, then the real
program from that answer (builder/presolve.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from graspdb.builder import synth
from graspdb.builder.iterate_watch import Stall
from graspdb.builder.presolve import first_stage, inscribed_only
from graspdb.builder.program import ProgramOptions, TrialParams
from graspdb.builder.starts import paper_starts
from graspdb.hands import load_hand
from graspdb.hands.model import CollisionSphere
from graspdb.objects.registry import load_object
from graspdb.objects.sdf_fit import grid_from_mesh

OPTS = ProgramOptions(compile=False)


@pytest.fixture(scope="module")
def cube_grid():
    return grid_from_mesh(trimesh.creation.box((0.06, 0.06, 0.06)), "cube", n=32)


def test_smoothing_rounds_a_convex_corner_inwards(cube_grid):
    """A convex distance is raised by a Gaussian (Jensen): the cube's corner, on the raw
    grid's zero level, lies outside the smoothed one; a face centre barely moves."""
    smooth = cube_grid.smoothed(1.0)
    corner, face = np.array([[0.03, 0.03, 0.03]]), np.array([[0.03, 0.0, 0.0]])
    assert abs(cube_grid.g(corner)[0]) < 1e-3
    assert smooth.g(corner)[0] > 1e-3  # rounded by more than a millimetre
    assert abs(smooth.g(face)[0] - cube_grid.g(face)[0]) < 2e-4
    assert smooth.error == {} and smooth.source["smoothed_nodes"] == 1.0
    np.testing.assert_array_equal(smooth.origin, cube_grid.origin)
    assert smooth.program_key() != cube_grid.program_key()


def test_first_stage_only_for_grids_and_without_zero_radius_points(cube_grid):
    hand = load_hand("barrett")
    assert first_stage(hand, load_object("cylinder"), 1.0) is None  # not a grid
    assert first_stage(hand, cube_grid, 0.0) is None  # switched off
    h1, s1 = first_stage(hand, cube_grid, 1.0)
    assert h1 is hand  # no points to drop
    assert first_stage(hand, cube_grid, 1.0)[1] is s1  # smoothed once per grid
    pointed = dataclasses.replace(hand, spheres=hand.spheres + (
        CollisionSphere(hand.spheres[0].link, np.zeros(3), 0.0),))
    h2 = inscribed_only(pointed)
    assert len(h2.spheres) == len(hand.spheres) and all(s.radius > 0 for s in h2.spheres)


def test_the_real_program_reports_the_trial_from_the_first_stage_s_answer(cube_grid,
                                                                           monkeypatch):
    hand = load_hand("barrett")
    trial = TrialParams(0.5, hand.weight_for_ratio(0.22))
    start = paper_starts(0.052, palm_normal=hand.palm_normal, n=12)[0]
    calls, stalls = [], []
    real_solve = synth.GraspProgram.solve

    def solve(prog, x0, trial_, surface, **kw):
        sol = real_solve(prog, x0, trial_, surface, **kw)
        calls.append((surface, np.array(x0), sol, kw.get("max_iterations")))
        stalls.append(prog.stall)
        return sol

    monkeypatch.setattr(synth.GraspProgram, "solve", solve)
    result = synth.run_trial(hand, cube_grid, trial, start,
                             dataclasses.replace(OPTS, presolve_max_iter=40))
    (s1, x1, sol1, cap1), (s2, x2, sol2, cap2) = calls
    # the first stage alone is capped (it only serves as a start)
    assert (cap1, cap2) == (40, None) and sol1.iterations <= 40
    # and only the real program stops solves that stall (the grid's rule)
    assert stalls == [None, Stall(*cube_grid.program_stall)]
    assert s1 is first_stage(hand, cube_grid, 1.0)[1] and s2 is cube_grid
    np.testing.assert_array_equal(x2, sol1.x)  # the second starts where the first ended
    assert result.solution is sol2
    assert (result.attempts_time, result.attempts_iterations) == (sol1.solve_time,
                                                                  sol1.iterations)
    # the verdict is the real model's: contacts measured on the raw grid
    np.testing.assert_allclose(result.verdict.contact_g, cube_grid.g(sol2.contact_points),
                               atol=1e-12)
    calls.clear()
    direct = synth.run_trial(hand, cube_grid, trial, start,
                             dataclasses.replace(OPTS, presolve_sigma=0.0))
    assert len(calls) == 1 and calls[0][0] is cube_grid and direct.attempts_iterations == 0


def test_a_cell_with_no_payload_goes_straight_to_the_real_program(cube_grid, monkeypatch):
    """Weight 0 (force closure alone): no first stage unless ``presolve_unloaded``."""
    hand = load_hand("barrett")
    start = paper_starts(0.052, palm_normal=hand.palm_normal, n=12)[0]
    surfaces = []
    real_solve = synth.GraspProgram.solve

    def solve(prog, x0, trial_, surface, **kw):
        surfaces.append(surface)
        return real_solve(prog, x0, trial_, surface, **kw)

    monkeypatch.setattr(synth.GraspProgram, "solve", solve)
    opts = dataclasses.replace(OPTS, max_iter=30)
    bare = synth.run_trial(hand, cube_grid, TrialParams(0.5, 0.0), start, opts)
    assert surfaces == [cube_grid] and bare.attempts_iterations == 0
    surfaces.clear()
    both = synth.run_trial(hand, cube_grid, TrialParams(0.5, 0.0), start,
                           dataclasses.replace(opts, presolve_unloaded=True))
    assert surfaces == [first_stage(hand, cube_grid, 1.0)[1], cube_grid]
    assert both.attempts_iterations > 0


def test_a_warm_start_skips_the_first_stage_and_a_cold_retry_runs_it(cube_grid, monkeypatch):
    """sweep_cells: a cell warm-started from the last verified grasp is solved on the real
    program alone; the start pose (the first cell, a cold retry) goes through the first
    stage. The solves are faked: this is the sweep's bookkeeping, not IPOPT's outcome."""
    hand = load_hand("barrett")
    cells = [TrialParams(0.9, 1.0), TrialParams(0.5, 1.0), TrialParams(0.5, 2.0)]
    start = paper_starts(0.052, palm_normal=hand.palm_normal, n=12)[0]
    x_start = synth.program_of(hand, cube_grid, OPTS).initial_guess(start.position,
                                                                     start.quaternion)
    verdicts = iter([True, False, True, True])  # cell 1 ok; cell 2 warm fails, cold ok
    calls = []

    @dataclasses.dataclass(frozen=True)
    class Solution:
        x: np.ndarray
        solve_time: float = 0.0
        iterations: int = 0

    @dataclasses.dataclass(frozen=True)
    class Result:
        verified: bool
        solution: Solution
        attempts_time: float = 0.0
        attempts_iterations: int = 0

    def fake_run_trial(hand_, surface, trial, start_, options, tol, x0=None, truth=None,
                       geometry=None, presolve=True):
        calls.append((trial.mu, trial.weight, np.array_equal(x0, x_start), presolve))
        return Result(next(verdicts), Solution(np.asarray(x0) + 1.0))

    monkeypatch.setattr(synth, "run_trial", fake_run_trial)
    synth.sweep_cells(hand, cube_grid, cells, start, True, True, OPTS)
    # (μ, weight, from the start pose, first stage) in the sweep's order, easiest first
    assert calls == [(0.9, 1.0, True, True),   # cold: both stages
                     (0.5, 1.0, False, False),  # warm from cell 1: the real program only
                     (0.5, 1.0, True, True),   # its cold retry: both stages
                     (0.5, 2.0, False, False)]  # warm from the retry's grasp
