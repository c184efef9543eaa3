"""The compiled repair (runtime/repair_kernel.py) and its surfaces (runtime/surface_kernel.py)
against the numpy ones they compile: the same values on every surface kind, the same steps
from the same starts, and the engine choice's errors."""

import numpy as np
import pytest

pytest.importorskip("numba")


def _surfaces():
    import trimesh

    from graspdb.objects.gp import GPSurface
    from graspdb.objects.sdf_fit import grid_from_mesh
    from graspdb.objects.superquadric import Superquadric

    rng = np.random.default_rng(4)
    X = rng.normal(size=(60, 3)) * 0.03
    gp = GPSurface(X, rng.normal(size=60) * 0.05, 0.7, 0.02, np.array([0.001, 0.0, -0.002]),
                   np.array([0.03, 0.04, 0.05]), np.zeros(60), np.full(60, 0.01))
    grid = grid_from_mesh(trimesh.creation.icosphere(subdivisions=3, radius=0.03), "ball", n=24)
    return [Superquadric(0.03, 0.03, 0.08, 0.1, 1.0), Superquadric(0.05, 0.02, 0.04, 0.6, 0.3),
            grid, gp]


@pytest.mark.parametrize("k", range(4))
def test_every_packed_surface_gives_what_its_numpy_methods_give(k):
    """The distance estimate and the unit normal at points in and around the object, also
    beyond the grid's box (where its distance to the box takes over)."""
    from graspdb.runtime.surface_kernel import evaluate_many, pack

    s = _surfaces()[k]
    P = np.random.default_rng(k).normal(size=(400, 3)) * 0.06
    P[:5] *= 10  # far out
    ps = pack(s)
    d, n = evaluate_many(ps.kind, ps.params, ps.a1, ps.a2, ps.a3, P)
    np.testing.assert_allclose(d, s.distance_estimate(P), rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(n, s.normal(P), atol=1e-10)


def test_a_kind_it_does_not_evaluate_is_not_packed():
    from graspdb.runtime.surface_kernel import pack

    class Other:
        kind = "mesh"

    assert pack(Other()) is None


@pytest.fixture(scope="module")
def sampler(library_dir):
    from graspdb.runtime.library_index import load_library
    from graspdb.runtime.sampler import LibrarySampler

    path = library_dir / "barrett_cylinder.h5"
    lib = load_library(path)
    return lib, LibrarySampler.load(path, lib.density)


def _starts(lib, n=8, seed=1):
    rng = np.random.default_rng(seed)
    k = np.arange(min(lib.n_grasps, n))
    P = lib.palm_position[k] + rng.normal(size=(len(k), 3)) * 0.003
    TH = lib.joint_positions[k] + rng.normal(size=(len(k), lib.joint_positions.shape[1])) * 0.03
    return P, lib.palm_quaternion[k], TH


def test_the_compiled_repair_takes_the_numpy_repairs_steps(sampler):
    """Stored grasps moved 3 mm and their joints 0.03 rad, some slid towards a target: the
    candidates' converged flags and step counts agree (all but at most one: a borderline
    candidate may flip on rounding), and where both converged, the pose, joints and
    contacts agree to 1e-6 m and 1e-4 rad. Rounding differs (numpy's sums and LAPACK
    against the kernel's loops and Cholesky) and the pad rows' finite differences (1e-5)
    magnify it: measured here, converged candidates within 7e-8 m and 6e-6 rad; one that
    never converges may wander off (a joint frozen at its limit in one and not the other)."""
    from graspdb.runtime.repair import repair_many

    lib, s = sampler
    P, Q, TH = _starts(lib)
    B = len(P)
    steps = np.arange(B) % 3
    kw = dict(iterations=steps + 6, target=(lib.palm_position[0] + 0.004, lib.palm_quaternion[0]),
              slide=steps, pull_step=np.array([(0.008, 0.08), (0.005, 0.05)])[np.arange(B) % 2])
    ref = repair_many(s.hand, s.surface, P, Q, TH, engine="numpy", **kw)
    got = repair_many(s.hand, s.surface, P, Q, TH, engine="compiled", **kw)
    assert any(r.converged for r in ref)
    same = [(a.converged, a.iterations) == (b.converged, b.iterations) for a, b in zip(got, ref)]
    assert sum(same) >= B - 1, same
    for a, b, ok in zip(got, ref, same):
        if not (ok and a.converged):
            continue
        for f, tol in (("position", 1e-6), ("quaternion_xyzw", 1e-4), ("theta", 1e-4),
                       ("contact_points", 1e-6), ("contact_distance", 1e-6)):
            np.testing.assert_allclose(getattr(a, f), getattr(b, f), atol=tol, err_msg=f)
        assert a.min_clearance == pytest.approx(b.min_clearance, abs=1e-6)


@pytest.mark.parametrize("k", range(4))
def test_three_steps_on_every_surface_kind_agree(sampler, k):
    """The Barrett's grasps on other surfaces (they converge nowhere there: the steps are
    what is compared, spheres dipping in and pads at their edges included). The contact
    points to 10 µm: on the Barrett's flat pads the touch point moves far for a small
    tilt, so a rounding-sized difference in the pose shows there (measured: 2 µm on the
    grid's ball)."""
    from graspdb.runtime.repair import repair_many

    lib, s = sampler
    P, Q, TH = _starts(lib, 4, seed=k)
    surface = _surfaces()[k]
    ref = repair_many(s.hand, surface, P, Q, TH, iterations=3, engine="numpy")
    got = repair_many(s.hand, surface, P, Q, TH, iterations=3, engine="compiled")
    for a, b in zip(got, ref):
        assert (a.converged, a.iterations) == (b.converged, b.iterations)
        np.testing.assert_allclose(a.position, b.position, atol=1e-6)
        np.testing.assert_allclose(a.theta, b.theta, atol=1e-4)
        np.testing.assert_allclose(a.contact_points, b.contact_points, atol=1e-5)


def test_engine_choices_and_their_errors(sampler):
    from graspdb.errors import UnknownNameError
    from graspdb.runtime.repair import ENGINES, repair_many

    lib, s = sampler
    P, Q, TH = _starts(lib, 1)
    with pytest.raises(UnknownNameError, match="valid: auto, compiled, numpy"):
        repair_many(s.hand, s.surface, P, Q, TH, engine="fast")
    assert set(ENGINES) == {"auto", "numpy", "compiled"}

    class Flat:  # a surface kind the kernel does not evaluate: numpy, or a clear refusal
        kind = "plane"

    with pytest.raises(ModuleNotFoundError, match="superquadric, sdf_grid or gp"):
        repair_many(s.hand, Flat(), P, Q, TH, engine="compiled")


def test_a_spent_deadline_starts_no_candidate(sampler):
    """Compiled, a candidate runs to its end; those not started by the deadline are not
    converged and say so with NaN contacts."""
    import time

    from graspdb.runtime.repair import repair_many

    lib, s = sampler
    P, Q, TH = _starts(lib, 3)
    out = repair_many(s.hand, s.surface, P, Q, TH, deadline=time.perf_counter() - 1.0,
                      engine="compiled")
    assert [r.converged for r in out] == [False] * 3
    assert all(np.isnan(r.contact_points).all() and r.iterations == 0 for r in out)


@pytest.mark.parametrize("k", range(2))
def test_the_compiled_superquadric_distance_is_its_own(k):
    """The check's exact distance to a superquadric (runtime/surface_kernel.py) against
    Superquadric.signed_distance_near, inside, outside and far; a grid's g compiled, a GP
    passing through."""
    from graspdb.runtime.surface_kernel import signed_distance_near

    s = _surfaces()[k]
    P = np.random.default_rng(k).normal(size=(300, 3)) * 0.05
    np.testing.assert_allclose(signed_distance_near(s, P), s.signed_distance_near(P),
                               atol=1e-12)
    grid, gp = _surfaces()[2:]
    np.testing.assert_allclose(signed_distance_near(grid, P), grid.signed_distance_near(P),
                               rtol=1e-11, atol=1e-13)
    np.testing.assert_array_equal(signed_distance_near(gp, P), gp.signed_distance_near(P))


@pytest.mark.parametrize("k", range(2))
def test_the_compiled_lower_bound_is_the_superquadrics_and_a_bound(k):
    """surface_kernel.distance_lower_bound against Superquadric.distance_lower_bound, and
    below the exact distance everywhere (near the centre too, where the projection nudges
    the point) outside it; a grid passes through to its own method's error."""
    from graspdb.runtime.surface_kernel import distance_lower_bound

    s = _surfaces()[k]
    P = np.random.default_rng(k + 5).normal(size=(300, 3)) * 0.05
    P[0] = 0.0  # the centre: no ray
    got = distance_lower_bound(s, P)
    np.testing.assert_allclose(got, s.distance_lower_bound(P), rtol=1e-12, atol=1e-15)
    exact = s.signed_distance(P)
    assert np.all(got[exact > 0] <= exact[exact > 0] + 1e-9) and np.all(got[exact < 0] < 0)
    with pytest.raises(AttributeError):
        distance_lower_bound(_surfaces()[2], P)  # a grid has no such bound


@pytest.mark.parametrize("method", ["distance_estimate", "normal"])
@pytest.mark.parametrize("k", range(4))
def test_the_checks_estimates_and_normals_are_the_surfaces_own(k, method):
    """surface_kernel.distance_estimate and .normal: compiled for a grid and a GP, the
    superquadric's own numpy methods as they are; the same values either way, beyond the
    grid's box too."""
    from graspdb.runtime import surface_kernel

    s = _surfaces()[k]
    P = np.random.default_rng(k + 9).normal(size=(500, 3)) * 0.06
    P[:5] *= 10
    got, own = getattr(surface_kernel, method)(s, P), getattr(s, method)(P)
    if k < 2:
        np.testing.assert_array_equal(got, own)
    else:
        np.testing.assert_allclose(got, own, rtol=1e-10, atol=1e-13)


def test_a_touch_started_from_the_last_one_finds_it_again(sampler):
    """pad_contact.touch_points from the pad normals it found (a repair's next step from its
    last) gives the same touch points as from the scan of the pad's samples, on stored
    Barrett grasps; and after a 2 mm, 0.02 rad move of the palm, the same as a fresh scan."""
    from graspdb.hands.kinematics import quat_to_matrix
    from graspdb.runtime.hand_chain import chain
    from graspdb.runtime.pad_contact import touch_points

    _, sampler = sampler
    ch = chain(sampler.hand)
    for row in range(0, len(sampler.joints), 15):
        th = sampler.joints[row]
        R0 = quat_to_matrix(sampler.palm_quaternion[row])
        R, o, _, _ = ch.frames_many(R0[None], sampler.palm_position[row][None], th[None])
        scan_p, scan_n = touch_points(ch, R, o, sampler.surface)
        warm_p, _ = touch_points(ch, R, o, sampler.surface, scan_n)
        np.testing.assert_allclose(warm_p, scan_p, atol=1e-7)
        turn = quat_to_matrix(np.array([0.01, 0.0, 0.0, 1.0]) / np.hypot(0.01, 1.0))
        R2, o2, _, _ = ch.frames_many((turn @ R0)[None],
                                      sampler.palm_position[row][None] + 0.002, th[None])
        moved_p, _ = touch_points(ch, R2, o2, sampler.surface)
        moved_warm, _ = touch_points(ch, R2, o2, sampler.surface, scan_n)
        np.testing.assert_allclose(moved_warm, moved_p, atol=2e-5)

    class Counting:  # the surface, counting the points it is asked about
        def __init__(self, s):
            self.s, self.points = s, 0

        def distance_estimate(self, p):
            self.points += len(p)
            return self.s.distance_estimate(p)

        def __getattr__(self, name):
            return getattr(self.s, name)

    scan, warm = Counting(sampler.surface), Counting(sampler.surface)
    touch_points(ch, R, o, scan)
    touch_points(ch, R, o, warm, scan_n)
    # the pad samples are not scanned: (F, M) fewer points
    assert scan.points - warm.points >= ch.pad_valid.sum()
