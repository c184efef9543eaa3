"""runtime/sample_check.py and runtime/repair.py on real Barrett grasps of the cylinder."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="module")
def sampler(library_dir):
    from graspdb.runtime.library_index import load_library
    from graspdb.runtime.sampler import LibrarySampler

    path = library_dir / "barrett_cylinder.h5"
    lib = load_library(path)
    return lib, LibrarySampler.load(path, lib.density)


def _check(s, row, position, quat, theta, points):
    """The service check in the cell (μ, weight) of stored grasp ``row``."""
    from graspdb.runtime.sample_check import check_sample

    return check_sample(s.hand, s.surface, position, quat, theta, points, s.cells[s.cell[row]])


def test_every_stored_grasp_passes_the_service_check(sampler):
    """The offline verifier accepted them at the library's cell; the service's stricter
    check, at the library's strictest cell (one cell here), accepts them too, and its own
    forces balance the weight."""
    lib, s = sampler
    for i in range(lib.n_grasps):
        chk = _check(s, i, lib.palm_position[i], lib.palm_quaternion[i],
                     lib.joint_positions[i], lib.contact_points[i])
        assert chk.ok, (i, chk.failed)
        cell = s.cells[s.cell[i]]
        w = cell.weight * np.asarray(cell.gravity)
        np.testing.assert_allclose(chk.forces.sum(axis=0) + w, 0.0, atol=1e-6)
        assert chk.epsilon >= cell.epsilon_min


def test_a_palm_pushed_into_the_object_fails_it(sampler):
    lib, s = sampler
    i = 0
    inward = -lib.contact_normals[i].mean(axis=0)
    chk = _check(s, i, lib.palm_position[i] - 0.004 * inward / np.linalg.norm(inward),
                 lib.palm_quaternion[i], lib.joint_positions[i], lib.contact_points[i])
    assert not chk.ok and chk.failed[0] in ("contact_distance", "pad_contact")


def test_repair_rows_match_finite_differences(sampler):
    """nᵀ ∂p/∂(δt, δω, δq) of a point on a finger link, against central differences of the
    forward kinematics."""
    from graspdb.hands.kinematics import quat_to_matrix
    from graspdb.runtime.hand_chain import chain, quat_mul, rotvec_to_quat

    lib, s = sampler
    hand, ch = s.hand, chain(s.hand)
    C = hand.coupling[0]
    q = hand.q_of(lib.joint_positions[0])
    t, quat = lib.palm_position[0], lib.palm_quaternion[0]
    k = int(ch.contact_link[0])
    local = np.array([0.01, 0.005, -0.002])

    def point(x):
        qq = quat_mul(rotvec_to_quat(x[3:6]), quat)
        R, o, _, _ = ch.frames(quat_to_matrix(qq), t + x[:3], hand.theta(q + x[6:]))
        return R[k] @ local + o[k]

    R, o, Z, O = ch.frames(quat_to_matrix(quat), t, hand.theta(q))
    n = np.array([0.3, -0.5, 0.81]) / np.linalg.norm([0.3, -0.5, 0.81])
    row = ch.rows(np.array([k]), (R[k] @ local + o[k])[None], n[None], t, Z, O, C)[0]
    h = 1e-6
    fd = [n @ (point(h * e) - point(-h * e)) / (2 * h) for e in np.eye(6 + C.shape[1])]
    np.testing.assert_allclose(row, fd, atol=1e-7)


@pytest.mark.parametrize("name", ["barrett", "icub"])
def test_the_chains_hand_points_are_the_generic_evaluators(name):
    """runtime.hand_chain.chain_points (the check's kinematics) against
    hands.kinematics.hand_points_in_object: link frames, joint axes, sphere centres, pad
    middles, normals, tangent hints and contact Jacobians, at random poses and angles."""
    from graspdb.hands.kinematics import hand_points_in_object
    from graspdb.hands.registry import load_hand
    from graspdb.runtime.hand_chain import chain_points, point_jacobians

    hand = load_hand(name)
    rng = np.random.default_rng(7)
    lo, hi = hand.q_bounds
    for _ in range(3):
        q = rng.uniform(np.maximum(lo, -3), np.minimum(hi, 3))
        p, quat = rng.normal(size=3) * 0.1, rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        a = chain_points(hand, p, quat, hand.theta(q))
        b = hand_points_in_object(hand, p, quat, q)
        assert a.link_frames.keys() == b.link_frames.keys()
        assert a.joint_axes.keys() == b.joint_axes.keys()
        for link, (R, o) in b.link_frames.items():
            np.testing.assert_allclose(a.link_frames[link][0], R, atol=1e-12)
            np.testing.assert_allclose(a.link_frames[link][1], o, atol=1e-12)
        for j, (z, o) in b.joint_axes.items():
            np.testing.assert_allclose(a.joint_axes[j][0], z, atol=1e-12)
            np.testing.assert_allclose(a.joint_axes[j][1], o, atol=1e-12)
        for f in ("contact_points", "pad_normals", "tangent_hints", "sphere_centers",
                  "contact_jacobians"):
            np.testing.assert_allclose(np.array(getattr(a, f), float),
                                       np.array(getattr(b, f), float), atol=1e-12, err_msg=f)
        # the check's Jacobians of other points on the contact links
        pts = np.array(b.contact_points) + rng.normal(size=(len(hand.contacts), 3)) * 0.01
        links = [c.link for c in hand.contacts]
        np.testing.assert_allclose(point_jacobians(hand, a, links, pts),
                                   [b.point_jacobian(hand, k, p) for k, p in zip(links, pts)],
                                   atol=1e-12)


def test_repair_brings_a_lifted_grasp_back_onto_the_surface(sampler):
    """A stored grasp whose palm is lifted 2 mm off the object: the repair's contacts end on
    the surface (|d| ≤ its tolerance) with no sphere inside, or it says it did not
    converge; whichever grasps it reports converged, their contacts are on the surface by
    the exact distance too."""
    from graspdb.runtime.repair import repair

    lib, s = sampler
    for i in range(min(lib.n_grasps, 6)):
        out = -lib.contact_normals[i].mean(axis=0)
        p = lib.palm_position[i] - 0.002 * out / np.linalg.norm(out)
        r = repair(s.hand, s.surface, p, lib.palm_quaternion[i], lib.joint_positions[i])
        if r.converged:
            assert np.max(np.abs(s.surface.signed_distance(r.contact_points))) < 3e-4
            assert r.min_clearance >= 0.0
        assert np.all(np.isfinite(r.position)) and abs(np.linalg.norm(r.quaternion_xyzw) - 1) < 1e-9


def test_a_batched_repair_gives_each_candidate_what_it_gets_alone(sampler):
    """repair_many takes candidates in lockstep, each with its own step count and slide
    towards a target: what each gets does not depend on the others in its batch (grasps
    lifted 2 mm, pushed 2 mm in, and a draw-like one with its joints turned 0.1 rad; the
    converged ones agree to 1e-9, and every candidate's converged flag and step count)."""
    from graspdb.runtime.repair import repair, repair_many

    lib, s = sampler
    P, Q, TH = [], [], []
    for i in range(min(lib.n_grasps, 4)):
        out = -lib.contact_normals[i].mean(axis=0)
        out /= np.linalg.norm(out)
        for shift, turn in ((0.002, 0.0), (-0.002, 0.0), (0.0, 0.1)):
            P.append(lib.palm_position[i] - shift * out)
            Q.append(lib.palm_quaternion[i])
            TH.append(lib.joint_positions[i] + turn)
    B = len(P)
    steps = np.arange(B) % 3  # 0-2 slide steps each, then 6 more
    target = (lib.palm_position[0], lib.palm_quaternion[0])
    pulls = np.array([(0.008, 0.08), (0.005, 0.05)])[np.arange(B) % 2]
    many = repair_many(s.hand, s.surface, np.array(P), np.array(Q), np.array(TH),
                       iterations=steps + 6, target=target, slide=steps, pull_step=pulls)
    assert sum(r.converged for r in many) >= 1
    for k in range(B):
        one = repair(s.hand, s.surface, P[k], Q[k], TH[k], iterations=int(steps[k]) + 6,
                     target=target, slide=int(steps[k]), pull_step=tuple(pulls[k]))
        assert (one.converged, one.iterations) == (many[k].converged, many[k].iterations)
        if one.converged:
            np.testing.assert_allclose(many[k].position, one.position, atol=1e-9)
            np.testing.assert_allclose(many[k].theta, one.theta, atol=1e-9)
            np.testing.assert_allclose(many[k].contact_points, one.contact_points, atol=1e-9)


def test_the_real_hand_geometry_is_checked_when_it_can_be_loaded(sampler, barrett_grasps,
                                                                 shared_data):
    """The Barrett's URDF meshes (../shared/data) are the sampler's real geometry: its depth
    of every stored grasp agrees with the offline verifier's, the least deep stored grasp
    passes, and with the palm pushed 4 mm into the object the real links are found inside too
    (the check continuing past the first failure)."""
    from graspdb.runtime.real_links import REAL_TOL
    from graspdb.runtime.sample_check import check_sample

    lib, s = sampler
    assert s.geometry is not None and s.geometry_note == ""
    verified = [g for g in barrett_grasps[2] if g.verified]  # the library's rows, in order
    assert len(verified) == lib.n_grasps
    depth = []
    for i in range(lib.n_grasps):
        chk = check_sample(s.hand, s.surface, lib.palm_position[i], lib.palm_quaternion[i],
                           lib.joint_positions[i], lib.contact_points[i], s.cells[s.cell[i]],
                           stop_early=False, geometry=s.geometry)
        depth.append(chk.figures.get("real_penetration_m") or 0.0)
        # measured within 0.016 mm on 20 grasps: the same samples against another distance
        assert depth[-1] == pytest.approx(verified[i].verdict.real_penetration, abs=5e-5), i
    i = int(np.argmin(depth))
    cell = s.cells[s.cell[i]]
    ok = check_sample(s.hand, s.surface, lib.palm_position[i], lib.palm_quaternion[i],
                      lib.joint_positions[i], lib.contact_points[i], cell, geometry=s.geometry)
    assert ok.ok and ok.figures["real_penetration_m"] <= REAL_TOL
    inward = -lib.contact_normals[i].mean(axis=0)
    bad = check_sample(s.hand, s.surface, lib.palm_position[i] + 0.004 * inward /
                       np.linalg.norm(inward), lib.palm_quaternion[i], lib.joint_positions[i],
                       lib.contact_points[i], cell, stop_early=False, geometry=s.geometry)
    assert "real_penetration" in bad.failed


def test_a_link_without_a_contact_just_inside_fails_the_service_check(sampler):
    """One real-geometry sample 0.05 mm inside the cylinder, next to a stored grasp's first
    contact: on that finger's tip link it passes (tips may touch up to 0.9 mm), on the palm
    (no contact) it fails, as the verifier would."""
    import dataclasses

    from graspdb.hands.kinematics import hand_points_in_object
    from graspdb.runtime.sample_check import check_sample

    lib, s = sampler
    i, hand = 0, s.hand
    hp = hand_points_in_object(hand, lib.palm_position[i], lib.palm_quaternion[i],
                               hand.q_of(lib.joint_positions[i]))
    inside = lib.contact_points[i][0] - 5e-5 * lib.contact_normals[i][0]
    verdicts = {}
    for link in (hand.contacts[0].link, hand.palm_link):
        R, o = (np.asarray(v, float) for v in hp.link_frames[link])
        local = (inside - o.ravel()) @ R
        samples = dict(s.geometry.samples)
        samples[link] = np.vstack([samples.get(link, np.zeros((0, 3))), local])
        geo = dataclasses.replace(s.geometry, samples=samples)
        verdicts[link] = check_sample(hand, s.surface, lib.palm_position[i],
                                      lib.palm_quaternion[i], lib.joint_positions[i],
                                      lib.contact_points[i], s.cells[s.cell[i]], geometry=geo)
    assert verdicts[hand.contacts[0].link].ok
    assert verdicts[hand.palm_link].failed == ("real_penetration",)


def test_grasps_planned_for_all_six_loads_pass_the_service_check_with_forces_within_f_max():
    """Barrett grasps planned for the weight along every axis at μ 0.9, ratio 0.44 (forces
    near f_max, where the LP's minimal-torque forces went beyond f_max and every such grasp
    failed before the force cuts): each one the offline verifier accepts passes the
    service's all-loads LP, with every axis force within f_max and balancing its load."""
    from graspdb.builder.margins import Margins
    from graspdb.builder.program import ProgramOptions, TrialParams
    from graspdb.builder.starts import paper_starts
    from graspdb.builder.synth import run_trial
    from graspdb.hands import load_hand
    from graspdb.objects.superquadric import cylinder
    from graspdb.runtime.sample_check import CheckSettings, check_sample

    hand, obj = load_hand("barrett"), cylinder()
    margins = Margins(all_loads=True)
    # in CasADi's VM, as in tests/builder/test_program.py: no 90–150 s compile for it
    opts = ProgramOptions(margins=margins, compile=False)
    trial = TrialParams(0.9, hand.weight_for_ratio(0.44))
    settings = CheckSettings(mu=0.9, weight=trial.weight, friction_margin=margins.friction,
                             epsilon_min=margins.epsilon_min,
                             min_normal_force_ratio=margins.min_normal_force_ratio,
                             all_loads=True)
    checked = 0
    for start in paper_starts(obj.bounding_radius, palm_normal=hand.palm_normal)[:10]:
        g = run_trial(hand, obj, trial, start, opts)
        if not g.verified:
            continue
        # every check run (the stricter pad tolerances here may refuse a stored grasp);
        # the loads are what this test is about
        chk = check_sample(hand, obj, g.solution.position, g.solution.quaternion,
                           g.joint_positions, g.solution.contact_points, settings,
                           stop_early=False)
        assert not {"balance", "all_loads"} & set(chk.failed), (start.index, chk.failed)
        f_max = hand.max_contact_force
        assert np.linalg.norm(chk.axis_forces, axis=-1).max() <= f_max * (1 + 1e-3)
        axes = np.vstack([np.eye(3), -np.eye(3)])
        np.testing.assert_allclose(chk.axis_forces.sum(axis=1), -trial.weight * axes, atol=1e-6)
        checked += 1
    # how many converge differs between CPUs; the test needs one (this cell verified 119
    # of 126 starts in the README's paper table, so none of 10 is a regression)
    assert checked >= 1, "none of 10 all-loads starts verified"


def test_the_service_check_balances_the_weight_at_its_cells_centre_of_mass(sampler):
    """The same stored grasps judged for an object whose weight acts 5 mm off the origin:
    where the check passes, its forces balance the weight's torque c × W about the origin as
    well as its force."""
    import dataclasses

    from graspdb.runtime.sample_check import check_sample

    lib, s = sampler
    c = np.array([0.005, -0.003, 0.004])
    passed = 0
    for i in range(min(lib.n_grasps, 20)):
        cell = dataclasses.replace(s.cells[s.cell[i]], centre_of_mass=tuple(c))
        chk = check_sample(s.hand, s.surface, lib.palm_position[i], lib.palm_quaternion[i],
                           lib.joint_positions[i], lib.contact_points[i], cell)
        if not chk.ok:
            continue
        passed += 1
        w = cell.weight * np.asarray(cell.gravity)
        np.testing.assert_allclose(chk.forces.sum(axis=0) + w, 0.0, atol=1e-6)
        torque = np.cross(chk.contact_points, chk.forces).sum(axis=0) + np.cross(c, w)
        np.testing.assert_allclose(torque, 0.0, atol=1e-6)
    assert passed > 0, "no stored grasp holds the weight 5 mm off the origin"


def test_samples_left_out_of_the_real_geometry_check_are_far_from_the_object(sampler):
    """At stored grasps and at their palms moved 2 cm out: every sample the check leaves
    out (real_links.near_samples) is farther than REFINE_MARGIN from the cylinder by the exact
    distance, and the check's depth and verdict are those it gives with every sample."""
    from graspdb.hands.real_geometry import REFINE_MARGIN
    from graspdb.runtime import real_links as rl
    from graspdb.runtime.hand_chain import chain_points

    lib, s = sampler
    g, left_out = s.geometry, 0
    for i in range(min(lib.n_grasps, 6)):
        for lift in (0.0, 0.02):
            out = -lib.contact_normals[i].mean(axis=0)
            p = lib.palm_position[i] + lift * out / np.linalg.norm(out)
            hp = chain_points(s.hand, p, lib.palm_quaternion[i], lib.joint_positions[i])
            near = rl.near_samples(s.surface, g, hp.link_frames)
            far = g.points(hp.link_frames)[~near]
            left_out += len(far)
            if len(far):
                assert s.surface.signed_distance(far).min() > REFINE_MARGIN
            got = rl.real_penetration(s.hand, s.surface, g, hp)
            orig = rl.near_samples
            try:
                rl.near_samples = lambda surface, geometry, frames, **kw: np.ones(
                    len(geometry.points(frames)), bool)  # every sample
                assert rl.real_penetration(s.hand, s.surface, g, hp) == got
            finally:
                rl.near_samples = orig
    assert left_out > 0


def test_on_a_grid_the_samples_left_out_are_far_and_the_verdict_the_same(sampler):
    """The same on a distance grid (a YCB library's surface): a 4 cm ball's grid at the
    cylinder's place, the Barrett at its stored grasps."""
    import trimesh

    from graspdb.hands.real_geometry import REFINE_MARGIN
    from graspdb.objects.sdf_fit import grid_from_mesh
    from graspdb.runtime import real_links as rl
    from graspdb.runtime.hand_chain import chain_points

    lib, s = sampler
    grid = grid_from_mesh(trimesh.creation.icosphere(subdivisions=3, radius=0.04), "ball", n=32)
    g, left_out, kept = s.geometry, 0, 0
    for i in range(min(lib.n_grasps, 6)):
        hp = chain_points(s.hand, lib.palm_position[i], lib.palm_quaternion[i],
                          lib.joint_positions[i])
        near = rl.near_samples(grid, g, hp.link_frames)
        far = g.points(hp.link_frames)[~near]
        left_out, kept = left_out + len(far), kept + int(near.sum())
        if len(far):
            assert grid.g(far).min() > REFINE_MARGIN
        got = rl.real_penetration(s.hand, grid, g, hp)
        orig = rl.near_samples
        try:
            rl.near_samples = lambda surface, geometry, frames, **kw: np.ones(
                len(geometry.points(frames)), bool)
            assert rl.real_penetration(s.hand, grid, g, hp) == got
        finally:
            rl.near_samples = orig
    assert left_out > 0 and kept > 0


def test_the_narrowed_cones_fit_the_verifiers_pyramids_about_any_normal_that_near():
    """Every edge of a pyramid at truth_cone_mu(μ, δ) about n lies in the cone that the
    verifier's 16-sided pyramids at μ hold (μ cos(π/16)) about any n' within δ of n, and
    no wider cone would: an edge tilted by δ more lies on that cone's boundary."""
    from graspdb.quality import friction_cone_edges
    from graspdb.runtime.closure_tests import TRUTH_SIDES, truth_cone_mu

    rng = np.random.default_rng(3)
    for mu, delta in ((0.5, 2.0), (0.9, 2.0), (0.3, 5.0)):
        mu_t = truth_cone_mu(mu, delta)
        held = np.arctan(mu * np.cos(np.pi / TRUTH_SIDES))
        assert np.arctan(mu_t) == pytest.approx(held - np.radians(delta))
        for _ in range(20):
            n = rng.normal(size=3)
            n /= np.linalg.norm(n)
            edges = friction_cone_edges(n, mu_t, 8)
            # the true normal δ away, towards the first edge: the worst case
            axis = np.cross(n, edges[0])
            axis /= np.linalg.norm(axis)
            c, s_ = np.cos(np.radians(delta)), np.sin(np.radians(delta))
            n_true = n * c - np.cross(axis, n) * s_  # turned away from edge 0
            angles = np.arccos(np.clip(edges @ n_true, -1, 1))
            assert angles.max() <= held + 1e-9
            assert angles.max() == pytest.approx(held, abs=1e-6)


def test_closure_with_a_normal_margin_on_a_sphere():
    """Three contacts 120° apart on a sphere's equator: force closure for any μ > 0, and
    still with cones narrowed by the margin at μ 0.5; at μ 0.03 (1.7° of cone) a margin of
    2° leaves no cone, and closure is not certain, while 1° leaves one."""
    from graspdb.quality import friction_cone_edges_many, positively_spans, primitive_wrenches
    from graspdb.runtime.closure_tests import closure_with_normal_margin

    a = np.radians([0.0, 120.0, 240.0])
    n = np.stack([np.cos(a), np.sin(a), np.zeros(3)], axis=1)
    pts = 0.04 * n
    for mu in (0.5, 0.03):
        assert positively_spans(primitive_wrenches(pts, friction_cone_edges_many(-n, mu, 8),
                                                   0.05))
    assert closure_with_normal_margin(pts, n, 0.5, 8, 0.05)
    assert not closure_with_normal_margin(pts, n, 0.03, 8, 0.05, delta_deg=2.0)
    assert closure_with_normal_margin(pts, n, 0.03, 8, 0.05, delta_deg=1.0)


def test_a_surface_that_approximates_a_truth_gets_the_normal_margin(sampler, monkeypatch):
    """The same stored grasp on the same surface: checked as an exact surface (a
    superquadric) it passes; seen as one that approximates a mesh, with a margin wider than
    its cones, it fails on ``normal_margin`` alone."""
    import graspdb.runtime.closure_tests as ct
    import graspdb.runtime.sample_check as sc

    lib, s = sampler

    class Approximate:  # the cylinder, flagged as a fit to some truth
        approximates_truth = True

        def __getattr__(self, name):
            return getattr(s.surface, name)

    def args(i):
        return (lib.palm_position[i], lib.palm_quaternion[i], lib.joint_positions[i],
                lib.contact_points[i], s.cells[s.cell[i]])

    # a grasp away from the cylinder's rims (the "approximate" view's sharp_contact test
    # refuses those)
    i = next((i for i in range(lib.n_grasps) if sc.check_sample(
        s.hand, Approximate(), *args(i), engine="numpy").ok), None)
    assert i is not None, "no stored grasp passes on the cylinder seen as approximate"
    args = args(i)
    monkeypatch.setattr(ct, "NORMAL_UNCERTAINTY_DEG", 60.0)
    assert sc.check_sample(s.hand, s.surface, *args).ok
    chk = sc.check_sample(s.hand, Approximate(), *args[:4], args[4], engine="numpy")
    assert chk.failed == ("normal_margin",)
