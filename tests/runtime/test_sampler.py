"""runtime/sampler.py on real Barrett grasps of the cylinder: how far its anchors slide, how
it keeps to a budget, what its warm-up measures."""

from __future__ import annotations

import numpy as np
import pytest

from graspdb.runtime.sampler import FAR_STEPS, SLIDES


@pytest.fixture(scope="module")
def sampler(library_dir):
    from graspdb.runtime.library_index import load_library
    from graspdb.runtime.sampler import LibrarySampler

    path = library_dir / "barrett_cylinder.h5"
    return LibrarySampler.load(path, load_library(path).density)


@pytest.mark.parametrize("gap_m, steps", [(0.0, 5), (0.03, 5), (0.06, 8), (0.5, FAR_STEPS)])
def test_the_far_slide_covers_the_gap_to_the_palm_pose_up_to_its_cap(sampler, gap_m, steps):
    far, near = SLIDES
    p, q = sampler.palm_position[0], sampler.palm_quaternion[0]
    target = p + np.array([gap_m, 0.0, 0.0])
    assert sampler._reach(0, far, target, q) == (steps, far[1])  # ceil(gap / 8 mm), 5..12
    assert sampler._reach(0, near, target, q) == near  # the near slide is never lengthened


def test_the_far_slide_covers_a_turn_too(sampler):
    from graspdb.runtime.hand_chain import quat_mul, rotvec_to_quat

    far = SLIDES[0]
    p, q = sampler.palm_position[0], sampler.palm_quaternion[0]
    turned = quat_mul(rotvec_to_quat(np.array([0.0, 0.0, 0.6])), q)  # 0.6 rad: 8 × 0.08
    assert sampler._reach(0, far, p, turned / np.linalg.norm(turned))[0] == 8


def _fresh(sampler):
    import dataclasses

    return dataclasses.replace(sampler)  # the same library with fresh running costs


def test_the_warm_up_measures_a_repair_and_its_passing_checks(sampler):
    """A repair's cost is measured; the quickest-pass estimate is there exactly when a
    warm-up check passed (which of the solver's grasps pass is the CPU's, not asserted)."""
    c = sampler.costs
    assert c.overhead >= 0 and c.repair_s(18) > c.repair_s(0) > 0
    assert (c.check_s() > 0) == bool(c._passed)


def test_the_running_percentile_is_numpys_linear_one():
    from graspdb.runtime.sampler import percentile

    rng = np.random.default_rng(4)
    assert percentile([], 90) == 0.0
    for n in (1, 2, 3, 7, 64):
        x = list(rng.exponential(size=n))
        for q in (0, 10, 50, 90, 100):
            assert percentile(x, q) == pytest.approx(np.percentile(x, q), rel=1e-12)


def test_the_quickest_pass_is_the_10th_percentile_and_comes_down_by_a_tenth():
    from graspdb.runtime.sampler import Costs

    c = Costs()
    assert c.check_s() == 0.0
    times = [0.004, 0.005, 0.006, 0.008, 0.02]
    for t in times:
        c.add_passed_check(t)
    assert c.check_s() == pytest.approx(np.percentile(times, 10))
    c.turned_away("check")
    assert c.check_s() == pytest.approx(0.9 * np.percentile(times, 10))
    assert c.repair_s(18) == 0.0  # the repair's estimates untouched


def test_a_check_shorter_than_the_quickest_pass_is_not_begun_and_the_estimate_comes_down(
        sampler):
    """With passing checks of 10 s, a 1 s budget begins none ("budget"), and each such turn
    shortens the estimate by a tenth."""
    s = _fresh(sampler)
    s.costs.add_passed_check(10.0)
    out, st = s.sample(s.palm_position[0], s.palm_quaternion[0], 1, 1.0,
                       np.random.default_rng(0))
    assert out == [] and st.accepted == 0 and st.drawn >= 1
    if st.repaired:
        assert st.rejected_by.get("budget") == 1
        assert s.costs.check_s() == pytest.approx(9.0)


def test_a_check_begun_past_its_deadline_stops_with_budget(sampler):
    """Through every step (stop_early off, so whatever the grasp): with a deadline already
    past the check fails with "budget" (neither accepted nor refused), without one it never
    does; and a query whose budget a repair has used up accepts nothing, its candidate
    turned away with "budget"."""
    import time

    from graspdb.runtime.sample_check import check_sample

    s = _fresh(sampler)
    s.warm_up()
    r = s._repair(s.palm_position[0], s.palm_quaternion[0], s.joints[0], 3, 0, (0.008, 0.08),
                  None, None)
    args = (s.hand, s.surface, r.position, r.quaternion_xyzw, r.theta, r.contact_points,
            s.cells[s.cell[0]])
    late = check_sample(*args, stop_early=False, geometry=s.geometry,
                        deadline=time.perf_counter() - 1.0)
    assert not late.ok and late.failed[-1] == "budget"
    assert "budget" not in check_sample(*args, stop_early=False, geometry=s.geometry).failed
    s.costs.overhead = 0.0
    s.costs._est = [0.0, 0.0, 0.0]  # every repair and check fits: the check meets the deadline
    out, st = s.sample(s.palm_position[0], s.palm_quaternion[0], 1, 1e-6,
                       np.random.default_rng(0))
    assert out == [] and st.accepted == 0
    if st.repaired:
        assert st.rejected_by.get("budget") == 1  # the first: then the query stops


def test_a_repair_that_would_not_fit_is_not_begun(sampler):
    s = _fresh(sampler)
    s.costs.overhead = 10.0
    out, st = s.sample(s.palm_position[0], s.palm_quaternion[0], 1, 1.0,
                       np.random.default_rng(0))
    assert out == [] and st.drawn == 0


def test_grasps_come_nearest_first_and_farther_slides_only_once_n_are_found(sampler):
    """n = 3 at a stored grasp's own pose: what is returned is sorted by the palm distance,
    and a slide is turned away as "farther" only once 3 are found."""
    from graspdb.runtime.sampler import LibrarySampler

    s = _fresh(sampler)
    s.warm_up()
    p, q = s.palm_position[1], s.palm_quaternion[1]
    out, st = s.sample(p, q, 3, 5.0, np.random.default_rng(1))
    d = [float(LibrarySampler.distance(g.position[None], g.quaternion_xyzw[None], p, q)[0])
         for g in out]
    assert d == sorted(d) and len(out) <= 3
    assert st.accepted == len(out) and st.repaired <= st.drawn
    if (st.rejected_by or {}).get("farther"):
        assert len(out) == 3


def test_the_budget_turning_a_repair_away_drops_the_longest_measurement():
    """Costs come down when the budget turns a repair away (else an estimate above the
    budget would never be measured again), to at least three measurements."""
    from graspdb.runtime.sampler import Costs

    c = Costs()
    c.overhead = 1e-4
    for s in (0.002, 0.004, 0.003, 0.05, 0.06):
        c.add_repair(s, 10)
    r = c.repair_s(18)
    c.turned_away("repair")
    assert c.repair_s(18) < r and c.repair_s(0) == pytest.approx(1e-4 + c._est[0])
    assert len(c._step) == 4
    c.turned_away("repair")
    assert len(c._step) == 3
    before = sorted(c._step)
    c.turned_away("repair")  # three left: all shortened, so the estimate still comes down
    assert sorted(c._step) == pytest.approx([0.8 * v for v in before])


def test_the_steps_that_fit_follow_the_time_per_evaluation():
    """Overhead 1 ms and 0.5 ms an evaluation: 4 ms hold 6 evaluations, so 5 steps; a
    quicker repair after it leaves that, a slower one (1 ms) makes it 2; none measured
    yet: no cap."""
    from graspdb.runtime.sampler import Costs

    c = Costs()
    assert c.steps_within(1e-3) > 10**6
    c.overhead = 1e-3
    c.add_repair(3e-3, 4)  # (3 − 1) ms over 4 evaluations
    assert c.steps_within(4e-3) == 5
    assert c.steps_within(1e-3) == -1  # nothing fits: the sampler begins no repair
    c.add_repair(1e-3 + 4 * 1e-4, 4)  # a quicker one: the slowest rate still counts
    assert c.steps_within(4e-3) == 5
    c.add_repair(1e-3 + 4 * 1e-3, 4)  # a slower one: 1 ms an evaluation now
    assert c.steps_within(4e-3) == 2


def test_no_repair_is_given_more_steps_than_what_is_left_of_the_budget_holds(sampler):
    """Every repair a query begins takes at most the steps its time left holds (at the
    estimate when it began), and at least its slide's: a repair that runs to all its steps
    would otherwise overrun the budget."""
    import time

    s = _fresh(sampler)
    s.costs.overhead = 1e-4
    s.costs.add_repair(1e-4 + 18 * 2e-4, 18)  # 0.2 ms an evaluation
    begun = []
    plain = type(s)._repair

    def recorded(p, q, th, steps, slide, pull, target, deadline):
        begun.append((steps, slide, s.costs.steps_within(deadline - time.perf_counter())))
        return plain(s, p, q, th, steps, slide, pull, target, deadline)

    object.__setattr__(s, "_repair", recorded)
    for k in range(4):
        s.sample(s.palm_position[k] + 0.01, s.palm_quaternion[k], 1, 3e-3,
                 np.random.default_rng(k))
    assert begun
    for steps, slide, fit in begun:
        assert slide <= steps <= fit + 1  # + 1: the estimate may move between the two reads


def test_the_nearest_stored_grasps_are_slid_the_least_loaded_first(sampler):
    """With the stored grasps' loads known, the first group of candidates is the ANCHORS
    nearest grasps, the least loaded first, each slid far then near; without, nearest
    first."""
    import dataclasses

    from graspdb.runtime.sampler import ANCHORS

    p, q = sampler.palm_position[5] + 0.01, sampler.palm_quaternion[5]
    nearest = sampler.nearest(p, q, ANCHORS)
    for grip in (np.linspace(1.0, 0.1, len(sampler.joints)),
                 np.linspace(0.1, 1.0, len(sampler.joints))):
        s = dataclasses.replace(sampler, grip=grip)
        group = next(s.candidates(p, q, np.random.default_rng(0)))
        rows = [row for _, row, *_ in group]
        assert rows == [r for r in sorted(nearest, key=lambda r: grip[r]) for _ in SLIDES]
        assert [c[5] for c in group] == [s._reach(r, sl, p, q) for r in rows[::2]
                                         for sl in SLIDES]
    plain = dataclasses.replace(sampler, grip=None)
    rows = [row for _, row, *_ in next(plain.candidates(p, q, np.random.default_rng(0)))]
    assert rows == [r for r in nearest for _ in SLIDES]


def test_a_grasps_load_is_known_only_where_every_axis_load_is_held(sampler, library_dir):
    """anchor_loads: the largest contact force over the hand's limit where a cell holds all
    six axis loads; None otherwise, as for the test library (the default margins)."""
    import dataclasses

    from graspdb.databases import GraspLibrary
    from graspdb.runtime.sampler import anchor_loads

    with GraspLibrary.open(library_dir / "barrett_cylinder.h5", "r") as f:
        forces = np.asarray(f.grasps().contact_forces, float)
    f_max = sampler.hand.max_contact_force
    assert not any(c.all_loads for c in sampler.cells) and sampler.grip is None
    every = tuple(dataclasses.replace(c, all_loads=True) for c in sampler.cells)
    np.testing.assert_allclose(anchor_loads(forces, f_max, every),
                               np.linalg.norm(forces, axis=-1).max(axis=1) / f_max)
    assert anchor_loads(forces, f_max, sampler.cells) is None
