"""objects/mesh_lookup.py: exact nearest points, sides and mean normals in numpy and scipy."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from graspdb.errors import InvalidValueError
from graspdb.objects.mesh_lookup import MeshLookup, check_mesh, closest_on_triangles


def _cube(side: float = 0.1) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=(side, side, side))


def _box_distance(p: np.ndarray, half: float) -> np.ndarray:
    """The exact signed distance to an axis-aligned cube of half-side ``half``."""
    q = np.abs(p) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    return outside + np.minimum(q.max(axis=1), 0.0)


def test_a_cubes_distances_are_the_analytic_ones_and_its_sides_right_at_edges_and_corners():
    """Points all around a cube, many nearest to an edge or a corner, where one face's
    normal gives the wrong side: the distance and its sign are the analytic ones."""
    m = _cube()
    L = MeshLookup(m.vertices, m.faces)
    rng = np.random.default_rng(0)
    p = rng.uniform(-0.09, 0.09, size=(4000, 3))
    # and points just off the corners and edges, inside and out
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    p = np.vstack([p, 0.05 * corners * 1.001, 0.05 * corners * 0.999,
                   [[0.0501, 0.0501, 0.0], [0.0499, 0.0499, 0.01], [0.0, -0.0502, -0.0502]]])
    np.testing.assert_allclose(L.signed(p), _box_distance(p, 0.05), atol=1e-12)


def test_nearest_points_match_every_triangle_searched(shared_data):
    """On a real scan (the YCB soup can), against the nearest over all 16k triangles."""
    from graspdb.objects.loading import load_object_file

    m = load_object_file(shared_data / "objects/ycb/005_tomato_soup_can/"
                         "google_16k_nontextured.ply").mesh
    L = MeshLookup(m.vertices, m.faces)
    rng = np.random.default_rng(1)
    p = rng.normal(scale=0.04, size=(40, 3))
    d, face, q, _ = L.closest(p)
    for i in range(len(p)):
        every, _ = closest_on_triangles(np.repeat(p[i][None], L.n_faces, 0), L._a, L._b, L._c)
        brute = np.linalg.norm(every - p[i], axis=1)
        assert d[i] == pytest.approx(brute.min(), abs=1e-15)
        np.testing.assert_allclose(q[i], every[face[i]], atol=1e-15)


def test_it_agrees_with_the_verifiers_mesh_truth(shared_data):
    """The verifier's objects/mesh_truth.py (libigl's tree, trimesh's ray test, its mean
    normal) and this lookup give the same distances, sides and normals on real scans."""
    from graspdb.objects.loading import load_object_file
    from graspdb.objects.mesh_truth import MeshTruth

    for name in ("005_tomato_soup_can", "025_mug"):
        m = load_object_file(shared_data / f"objects/ycb/{name}/google_16k_nontextured.ply").mesh
        truth, L = MeshTruth(m), MeshLookup(m.vertices, m.faces)
        on, face = trimesh.sample.sample_surface(m, 1500, seed=2)
        rng = np.random.default_rng(3)
        p = on + rng.uniform(-0.006, 0.006, (len(on), 1)) * m.face_normals[face]
        sd, n = L.signed_and_normal(p)
        np.testing.assert_allclose(sd, truth.signed_distance(p), atol=1e-12)
        cos = np.sum(n * truth.normal(p), axis=1)
        assert np.degrees(np.arccos(np.clip(cos.min(), -1, 1))) < 1e-3


def test_a_mean_normal_is_the_area_weighted_mean_within_its_radius():
    """In a face's middle it is the face's; at a cube's edge the faces within 3 mm come
    from both sides: the normal lies between them, and is the area-weighted mean of the
    face normals of every centroid within 3 mm (searched over all of them here)."""
    m = trimesh.creation.box(extents=(0.02, 0.02, 0.02)).subdivide().subdivide().subdivide() \
        .subdivide()
    L = MeshLookup(m.vertices, m.faces)
    n = L.normal([[0.0, 0.0, 0.0101], [0.0101, 0.0101, 0.0]])
    np.testing.assert_allclose(n[0], [0, 0, 1], atol=1e-12)
    near = np.linalg.norm(L.centroids - [0.01, 0.01, 0.0], axis=1) <= 3e-3
    v = (L.face_normals[near] * L.areas[near, None]).sum(axis=0)
    np.testing.assert_allclose(n[1], v / np.linalg.norm(v), atol=1e-12)
    assert abs(n[1][2]) < 1e-12 and n[1][0] > 0.5 and n[1][1] > 0.5


def _thin_slab():
    """A 40 × 40 mm slab 2 mm thick, in facets of about 1 mm: thinner than the normal's 3 mm
    ball, whose far side faces the other way."""
    return trimesh.creation.box(extents=(0.04, 0.04, 0.002)).subdivide_to_size(0.001)


def test_on_a_wall_thinner_than_its_ball_the_normal_is_its_own_sides():
    """On a face of the thin slab the ball holds the other face too (2 mm away, its normal
    opposite): the mean over the ball would nearly cancel, the sheet's is the face's own.
    At the slab's edge the sheet holds the top, the rim and the bottom (connected around
    the rim): the normal points out of the rim. MeshTruth (the verifier's) agrees."""
    from graspdb.objects.mesh_truth import MeshTruth

    m = _thin_slab()
    L = MeshLookup(m.vertices, m.faces)
    p = np.array([[0.003, -0.002, 0.001], [0.0, 0.0, -0.001], [0.02, 0.005, 0.0]])
    n = L.normal(p)
    np.testing.assert_allclose(n[0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(n[1], [0, 0, -1], atol=1e-12)
    assert n[2][0] > 0.99
    # the whole ball's mean, the rule before the sheet: on the face it is no normal of it
    ball = np.linalg.norm(L.centroids - p[0], axis=1) <= 3e-3
    v = (L.face_normals[ball] * L.areas[ball, None]).sum(axis=0)
    assert np.linalg.norm(v) < 0.6 * (L.areas[ball] * (L.face_normals[ball] @ [0, 0, 1] > 0)).sum()
    np.testing.assert_allclose(MeshTruth(m).normal(p), n, atol=1e-9)


@pytest.mark.parametrize("vertices, faces, match", [
    (np.full((4, 3), np.nan), [[0, 1, 2]], "finite"),
    (np.zeros((4, 2)), [[0, 1, 2]], r"\(V, 3\)"),
    (np.eye(3), [[0, 1, 3]], r"\[0, 3\)"),
    (np.eye(3), [[0.0, 1.0, 2.0]], "integer"),
    (np.eye(3) * 2.0, [[0, 1, 2]], "1 m"),
])
def test_a_bad_mesh_is_refused_with_what_is_valid(vertices, faces, match):
    with pytest.raises(InvalidValueError, match=match):
        check_mesh(vertices, faces)


def test_a_mesh_of_only_degenerate_triangles_is_refused():
    with pytest.raises(InvalidValueError, match="non-degenerate"):
        MeshLookup(np.array([[0, 0, 0], [0.01, 0, 0], [0.02, 0, 0.0]]), [[0, 1, 2]])
