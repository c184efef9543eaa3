"""The iterate watch: a per-solve iteration cap and a stop for solves that stay infeasible
(builder/iterate_watch.py), on the Barrett's compiled cylinder program."""

import numpy as np
import pytest

from graspdb.builder.iterate_watch import STEP, Stall
from graspdb.builder.program import ProgramOptions, TrialParams
from graspdb.builder.starts import paper_starts
from graspdb.builder.synth import program_for
from graspdb.hands import load_hand
from graspdb.objects.superquadric import Superquadric, cylinder


@pytest.fixture(scope="module")
def setting():
    hand, obj = load_hand("barrett"), cylinder()
    trial = TrialParams(0.5, hand.weight_for_ratio(0.22))
    starts = paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal, n=4)
    return hand, obj, trial, starts


def _x0(prog, start):
    return prog.initial_guess(start.position, start.quaternion)


def test_a_cap_stops_the_solve_there_and_the_watch_saw_its_last_iterate(setting):
    hand, obj, trial, starts = setting
    prog = program_for(hand, Superquadric, 5, ProgramOptions())
    sol = prog.solve(_x0(prog, starts[0]), trial, obj, max_iterations=2 * STEP)
    assert sol.status == "User_Requested_Stop" and not sol.success
    # looks are counted (STEP iterations each); IPOPT may call back a little more often
    assert 0 < sol.iterations <= 2 * STEP and "cap of 20" in sol.stopped
    looks = prog._watch.history
    assert [it for it, _ in looks] == [0, STEP, 2 * STEP]
    # the last look is the returned point: its violation is the program's own measure
    assert looks[-1][1] == pytest.approx(sol.constraint_violation, rel=1e-9, abs=1e-12)
    # the next solve is armed afresh: no cap, no stop
    again = prog.solve(_x0(prog, starts[0]), trial, obj)
    assert again.stopped == "" and again.status != "User_Requested_Stop"
    assert len(prog._watch.history) >= again.iterations // STEP + 1


def test_a_stall_rule_stops_only_solves_above_its_violation(setting):
    hand, obj, trial, starts = setting
    free = program_for(hand, Superquadric, 5, ProgramOptions())
    lax = program_for(hand, Superquadric, 5, ProgramOptions(stall=Stall(STEP, 1e9)))
    strict = program_for(hand, Superquadric, 5, ProgramOptions(stall=Stall(STEP, 1e-9)))
    for start in starts:
        a = free.solve(_x0(free, start), trial, obj)
        best_by_first_look = min(v for it, v in free._watch.history if it <= STEP)
        b = lax.solve(_x0(lax, start), trial, obj)
        # a threshold no iterate reaches changes nothing
        assert (b.status, b.iterations, b.stopped) == (a.status, a.iterations, "")
        np.testing.assert_allclose(b.x, a.x, atol=1e-9)
        c = strict.solve(_x0(strict, start), trial, obj)
        if a.iterations >= STEP and best_by_first_look > 1e-9:  # not yet feasible: stopped
            assert c.status == "User_Requested_Stop" and 0 < c.iterations <= STEP
            assert "stalled" in c.stopped and f"by iteration {STEP}" in c.stopped


def test_the_default_stall_rule_is_the_surface_kinds():
    from graspdb.objects.sdf_grid import GridSDF

    hand = load_hand("barrett")
    assert program_for(hand, Superquadric, 5, ProgramOptions()).stall is None
    assert Superquadric.program_stall is None and GridSDF.program_stall == (200, 0.01)
    own = Stall(300, 0.05)
    assert program_for(hand, Superquadric, 5, ProgramOptions(stall=own)).stall == own


def test_a_stall_that_is_no_rule_is_refused_naming_the_valid_ones():
    from graspdb.errors import InvalidValueError

    with pytest.raises(InvalidValueError, match="'auto', None or a Stall"):
        program_for(load_hand("barrett"), Superquadric, 5, ProgramOptions(stall="fast"))


@pytest.mark.parametrize("after, violation", [(0, 1e-3), (10, 0.0), (10, float("nan")),
                                              (10, float("inf"))])
def test_a_stall_rule_refuses_meaningless_values(after, violation):
    with pytest.raises(ValueError, match="Stall needs"):
        Stall(after, violation)


def test_a_stall_rule_with_an_earlier_checkpoint_stops_at_the_first_one_missed():
    """Checkpoints by hand: the best violation only falls, so a solve misses a checkpoint
    at any look at or after it where its best is still above that checkpoint's bound."""
    rule = Stall(200, 0.01, earlier=[[100, 0.03]])  # JSON gives lists: kept as tuples
    assert rule.earlier == ((100, 0.03),) and hash(rule) == hash(Stall(200, 0.01, ((100, 0.03),)))
    assert rule.missed(90, 1.0) is None  # before any checkpoint
    assert rule.missed(100, 0.05) == (100, 0.03)
    assert rule.missed(150, 0.02) is None  # within the earlier bound, before the later one
    assert rule.missed(200, 0.02) == (200, 0.01)
    assert rule.missed(400, 0.005) is None
    assert Stall(200, 0.01).missed(199, 1.0) is None and Stall(200, 0.01).missed(200, 0.011)
    with pytest.raises(ValueError, match="Stall needs"):
        Stall(200, 0.01, earlier=((100, 0.0),))
