"""runtime/truth_checks.py: the service's check on the library's truth mesh."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from graspdb.objects.mesh_lookup import MeshLookup
from graspdb.runtime.truth_checks import TruthMesh, truth_closure, truth_contacts


@pytest.fixture(scope="module")
def can_grid(shared_data):
    """The YCB soup can's mesh and the grid a build fits to it (objects/sdf_fit.py)."""
    from graspdb.objects.loading import load_object_file
    from graspdb.objects.sdf_fit import grid_from_mesh

    m = load_object_file(shared_data / "objects/ycb/005_tomato_soup_can/"
                         "google_16k_nontextured.ply").mesh
    return m, grid_from_mesh(m, "tomato_soup_can")


def test_the_grids_local_error_bound_holds_at_points_it_was_not_measured_at(can_grid):
    """Twice the largest error per 5 mm cell and its neighbours, measured at 30k points:
    at 50k other points within 4 mm of the can (its rims, where the grid is 1 mm off,
    too) the grid's distance is within that bound of the mesh's, and the bound is
    tighter than the global one over most of the surface."""
    from graspdb.runtime.surface_calls import estimate

    m, grid = can_grid
    truth = TruthMesh.of(m.vertices, m.faces, grid)
    assert truth.bound == pytest.approx(2 * grid.error["max_m"])
    on, face = trimesh.sample.sample_surface(m, 50_000, seed=11)
    p = on + np.random.default_rng(11).uniform(-4e-3, 4e-3, (len(on), 1)) * \
        m.face_normals[face]
    err = np.abs(estimate(grid, p) - truth.signed(p))
    bound = truth.local_bound(p)
    assert np.all(err <= bound), float(np.max(err / bound))
    assert np.median(bound) < 0.6 * truth.bound
    assert np.all(truth.local_bound(p, wide=True) >= bound)
    # far from the measured cells: the global bound
    assert truth.local_bound([[1.0, 1.0, 1.0]])[0] == truth.bound
    # the compiled lookup (where numba is installed) is numpy's, cell for cell
    far = np.array([[1.0, 1.0, 1.0], [-1.0, 0.0, 0.0]])
    for wide in (False, True):
        q = np.vstack([p, far])
        np.testing.assert_array_equal(truth.local_bound(q, wide, engine="auto"),
                                      truth.local_bound(q, wide, engine="numpy"))


def test_corrected_asks_the_mesh_only_where_the_grid_leaves_a_doubt(can_grid):
    """Points the grid puts far above their limit keep the grid's distance; the others get
    the mesh's (or, compiled, a bound above their limit); which fall below is the mesh's."""
    from graspdb.runtime.surface_calls import estimate

    m, grid = can_grid
    truth = TruthMesh.of(m.vertices, m.faces, grid)
    on, face = trimesh.sample.sample_surface(m, 4000, seed=12)
    p = on + np.random.default_rng(12).uniform(-3e-3, 6e-3, (len(on), 1)) * m.face_normals[face]
    sd_grid = estimate(grid, p)
    for engine in ("numpy", "auto"):
        got = truth.corrected(p, sd_grid, -9e-4, engine)
        exact = truth.signed(p, "numpy")
        asked = sd_grid < -9e-4 + truth.local_bound(p)
        np.testing.assert_array_equal(got[~asked], sd_grid[~asked])
        np.testing.assert_array_equal(got < -9e-4, exact < -9e-4)
        assert 0 < asked.sum() < len(p)


def test_truth_contacts_on_a_cube():
    """On a cube's faces with its normals: passes; a contact 3 mm off the face, or a model
    normal 25° off the face's, fails as the verifier would."""
    m = trimesh.creation.box(extents=(0.06, 0.06, 0.06)).subdivide().subdivide()
    truth = TruthMesh(MeshLookup(m.vertices, m.faces), None)
    pts = np.array([[0.03, 0.01, 0.0], [-0.03, -0.005, 0.01], [0.0, 0.03, -0.01]])
    n = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0]])
    for engine in ("numpy", "auto"):
        assert truth_contacts(truth, pts, n, engine)[0] is None
        off = pts + [[0.003, 0, 0], [0, 0, 0], [0, 0, 0]]
        assert truth_contacts(truth, off, n, engine)[0] == "truth_contact_distance"
        tilt = n.copy()
        tilt[2] = [np.sin(np.radians(25)), np.cos(np.radians(25)), 0.0]
        code, figures, n_true = truth_contacts(truth, pts, tilt, engine)
        assert code == "truth_normal"
        assert figures["truth_normal_angle_deg"] == pytest.approx(25.0, abs=1e-6)
        np.testing.assert_allclose(n_true, n, atol=1e-12)


def test_truth_closure_with_the_meshs_normals():
    """Three contacts 120° apart round a sphere's equator, pinching: closure at μ 0.5 with
    the sphere mesh's own normals; at μ 0.004 none, as the cone's half angle (0.22°) is
    less than the slack kept for the normals (0.25°)."""
    m = trimesh.creation.icosphere(subdivisions=4, radius=0.04)
    truth = TruthMesh(MeshLookup(m.vertices, m.faces), None)
    a = np.radians([0.0, 120.0, 240.0])
    pts = 0.04 * np.stack([np.cos(a), np.sin(a), np.zeros(3)], axis=1)
    _, _, n_true = truth_contacts(truth, pts, pts / 0.04)
    assert truth_closure(pts, n_true, 0.5, 8, 0.05)
    assert not truth_closure(pts, n_true, 0.004, 8, 0.05)


def test_truth_closure_is_the_lps_verdict_on_random_grasps():
    """The half pyramids' hull proves closure only where the LP on every edge finds it
    too, and where it does not the LP decides: on 300 random 3- and 4-finger contact sets
    on a sphere, with the normals tilted up to 20°, the verdict is the LP's, both ways."""
    from graspdb.quality import friction_cone_edges_many, positively_spans, primitive_wrenches
    from graspdb.runtime.closure_tests import truth_cone_mu
    from graspdb.runtime.truth_checks import TRUTH_SLACK_DEG

    rng = np.random.default_rng(5)
    verdicts = []
    for k in range(300):
        f = 3 + k % 2
        u = rng.normal(size=(f, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        n = u + rng.normal(scale=0.2, size=u.shape)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        pts, mu = 0.04 * u, rng.uniform(0.2, 0.9)
        got = truth_closure(pts, n, mu, 8, 0.05)
        edges = friction_cone_edges_many(-n, truth_cone_mu(mu, TRUTH_SLACK_DEG), 8)
        assert got == positively_spans(primitive_wrenches(pts, edges, 0.05))
        verdicts.append(got)
    assert 0 < sum(verdicts) < len(verdicts)


def test_the_check_on_a_truth_mesh_of_the_librarys_own_surface(sampler):
    """The Barrett's stored cylinder grasps, with a fine mesh of that very superquadric as
    the truth: each passes as it does without it, and the truth's figures are reported;
    the same mesh shrunk by 15 % (4.5 mm on the side) fails them on
    truth_contact_distance, and grown by 10 % puts a collision sphere inside it
    (truth_penetration)."""
    from graspdb.builder.physics.object_mesh import superquadric_mesh
    from graspdb.runtime.sample_check import check_sample

    lib, s = sampler
    sq = s.surface
    m = superquadric_mesh(sq.a, sq.b, sq.c, sq.eps1, sq.eps2, grid=(80, 100))
    exact = TruthMesh.of(m.vertices, m.faces, sq)
    assert exact.bound is None  # not a grid of this mesh: every point asked
    shrunk = TruthMesh(MeshLookup(m.vertices * 0.85, m.faces), None)
    grown = TruthMesh(MeshLookup(m.vertices * 1.1, m.faces), None)
    for i in range(min(lib.n_grasps, 5)):
        args = (s.hand, s.surface, lib.palm_position[i], lib.palm_quaternion[i],
                lib.joint_positions[i], lib.contact_points[i], s.cells[s.cell[i]])
        chk = check_sample(*args, geometry=s.geometry, truth=exact)
        assert chk.ok, (i, chk.failed)
        assert chk.figures["truth_contact_distance_m"] < 5e-4
        assert chk.figures["truth_normal_angle_deg"] < 5.0
        assert check_sample(*args, truth=shrunk).failed == ("truth_contact_distance",)
        assert "truth_penetration" in check_sample(*args, truth=grown, stop_early=False).failed


@pytest.fixture(scope="module")
def sampler(library_dir):
    from graspdb.runtime.library_index import load_library
    from graspdb.runtime.sampler import LibrarySampler

    path = library_dir / "barrett_cylinder.h5"
    lib = load_library(path)
    return lib, LibrarySampler.load(path, lib.density)


def test_samples_checked_on_a_truth_mesh_pass_the_verifier_with_that_mesh(sampler):
    """The Barrett's cylinder library as a mesh library: a mesh of its superquadric, the
    grid a build fits to that mesh as the stored surface, the mesh as the truth mesh.
    Every sample the service accepts near the stored grasps (at least 3 of them), the
    offline verifier accepts with that very mesh as its truth (objects/mesh_truth.py:
    libigl, trimesh's inside test) and the URDF's real geometry, in the cell the sample
    was checked in."""
    import dataclasses

    from graspdb.builder.margins import Margins
    from graspdb.builder.physics.object_mesh import superquadric_mesh
    from graspdb.builder.verify import Tolerances, check_grasp
    from graspdb.objects.mesh_truth import MeshTruth
    from graspdb.objects.sdf_fit import grid_from_mesh

    lib, s = sampler
    sq = s.surface
    m = superquadric_mesh(sq.a, sq.b, sq.c, sq.eps1, sq.eps2, grid=(80, 100))
    grid = grid_from_mesh(m, "cylinder_mesh")
    s = dataclasses.replace(s, surface=grid, truth=TruthMesh.of(m.vertices, m.faces, grid))
    assert s.truth.cells is not None
    truth, rng, accepted = MeshTruth(m), np.random.default_rng(7), 0
    # through the stored grasps until 6 samples are in: which starts converged, and so
    # which grasps the library holds, differs between CPUs (the fixture holds ≥ 12)
    for i in range(lib.n_grasps):
        if accepted >= 6:
            break
        p = lib.palm_position[i] + rng.normal(scale=0.003, size=3)
        # a budget no check here runs out of (this is no timing): 200 ms
        for g in s.sample(p, lib.palm_quaternion[i], 1, 0.2, rng)[0]:
            c = s.cells[s.cell[g.anchor_row]]
            margins = Margins(friction=c.friction_margin, epsilon_min=c.epsilon_min,
                              min_normal_force_ratio=c.min_normal_force_ratio,
                              all_loads=c.all_loads)
            verdict, _ = check_grasp(s.hand, grid, g.position, g.quaternion_xyzw,
                                     s.hand.q_of(g.theta), g.check.forces, c.mu, c.weight,
                                     c.gravity, tol=Tolerances(margins=margins),
                                     contact_points=g.check.contact_points, truth=truth,
                                     geometry=s.geometry, axis_forces=g.check.axis_forces,
                                     centre_of_mass=c.centre_of_mass)
            assert verdict.ok, verdict.reasons
            assert g.check.figures["truth_contact_distance_m"] is not None
            accepted += 1
    assert accepted >= 3, accepted
