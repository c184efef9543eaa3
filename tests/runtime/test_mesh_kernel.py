"""runtime/mesh_kernel.py: the compiled mesh lookup gives objects/mesh_lookup.py's answers."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

pytest.importorskip("numba")

from graspdb.objects.mesh_lookup import MeshLookup  # noqa: E402
from graspdb.runtime import mesh_kernel  # noqa: E402


@pytest.fixture(scope="module")
def can(shared_data):
    from graspdb.objects.loading import load_object_file

    m = load_object_file(shared_data / "objects/ycb/005_tomato_soup_can/"
                         "google_16k_nontextured.ply").mesh
    return m, MeshLookup(m.vertices, m.faces)


def _points(m, n, seed):
    on, face = trimesh.sample.sample_surface(m, n, seed=seed)
    rng = np.random.default_rng(seed)
    near = on + rng.uniform(-0.01, 0.01, (n, 1)) * m.face_normals[face]
    # and some far beyond the kernel's cells, searched over every triangle
    return np.vstack([near, rng.normal(scale=0.3, size=(20, 3))])


def test_signed_distances_and_normals_are_the_numpy_lookups(can):
    m, L = can
    p = _points(m, 2000, 0)
    sd, n = mesh_kernel.signed_and_normal(L, p)
    sd0, n0 = L.signed_and_normal(p)
    np.testing.assert_allclose(sd, sd0, atol=1e-15)
    np.testing.assert_allclose(n, n0, atol=1e-12)
    np.testing.assert_allclose(mesh_kernel.signed(L, p), sd0, atol=1e-15)


def test_on_a_thin_wall_the_kernels_normal_is_the_sheets():
    """The slab 2 mm thick (tests/objects/test_mesh_lookup.py): the compiled mean normal
    keeps to the point's own side, as the numpy lookup's."""
    m = trimesh.creation.box(extents=(0.04, 0.04, 0.002)).subdivide_to_size(0.001)
    L = MeshLookup(m.vertices, m.faces)
    p = np.array([[0.003, -0.002, 0.0012], [0.0, 0.0, -0.0013], [0.0202, 0.005, 0.0],
                  [0.0195, 0.0195, 0.001]])
    _, n = mesh_kernel.signed_and_normal(L, p)
    np.testing.assert_allclose(n[:2], [[0, 0, 1], [0, 0, -1]], atol=1e-12)
    np.testing.assert_allclose(n, L.normal(p), atol=1e-12)


def test_on_a_cube_the_kernel_gives_the_analytic_distance():
    m = trimesh.creation.box(extents=(0.06, 0.04, 0.02))
    L = MeshLookup(m.vertices, m.faces)
    p = np.random.default_rng(1).uniform(-0.05, 0.05, size=(3000, 3))
    q = np.abs(p) - [0.03, 0.02, 0.01]
    exact = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    np.testing.assert_allclose(mesh_kernel.signed(L, p), exact, atol=1e-12)


def test_signed_above_limits_keeps_every_point_below_its_limit_exact(can):
    """Where a point is given a bound instead of its distance, the bound is at most its
    distance and at least its limit; every point below its limit gets its distance."""
    m, L = can
    p = _points(m, 3000, 2)[:3000]
    exact = L.signed(p)
    limits = np.random.default_rng(3).uniform(-2e-3, 1e-3, len(p))
    got = mesh_kernel.signed_above_limits(L, p, limits)
    below = exact < limits
    assert below.any() and (~below).any()
    np.testing.assert_allclose(got[below], exact[below], atol=1e-15)
    assert np.all(got <= exact + 1e-15) and np.all(got[~below] >= limits[~below])
    # the clusters of the hand's dense samples are what it is for: most are vouched for
    assert np.sum(got != exact) > 0


def test_a_mesh_of_large_crossing_triangles_gets_larger_cells_not_the_memory():
    """3000 random triangles half a metre across (an untrusted file's mesh): listed in
    every cell of their boxes at the usual cell size they would take billions of entries;
    the cells grow until at most MAX_LISTINGS, and the distances stay the numpy lookup's."""
    rng = np.random.default_rng(4)
    V = rng.uniform(-0.25, 0.25, size=(9000, 3))
    L = MeshLookup(V, np.arange(9000).reshape(-1, 3))
    cells = mesh_kernel.pack_mesh(L)
    assert len(cells.tri_ids) <= mesh_kernel.MAX_LISTINGS
    p = rng.uniform(-0.3, 0.3, size=(200, 3))
    np.testing.assert_allclose(mesh_kernel.signed_and_normal(L, p)[0],
                               L.signed_and_normal(p)[0], atol=1e-15)
