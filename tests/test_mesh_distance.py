"""The exact mesh distance (graspdb/mesh_distance.py): analytic distances to a box, agreement
with a brute-force search over every triangle of a real scan, pickling and bad input."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import trimesh

from graspdb.errors import InvalidValueError
from graspdb.mesh_distance import MeshDistance
from graspdb.objects.mesh_truth import MeshTruth


@pytest.fixture(scope="module")
def box():
    return trimesh.creation.box(extents=(0.2, 0.1, 0.04))  # centred at the origin


def test_a_box_gives_the_distances_of_its_faces_edges_and_corner(box):
    P = np.array([[0.0, 0.0, 0.05],  # 3 cm above the top face
                  [0.13, 0.0, 0.0],  # 3 cm beyond the +x face
                  [0.13, 0.09, 0.0],  # off the +x+y edge by (3, 4) cm
                  [0.13, 0.09, 0.04],  # off the corner by (3, 4, 2) cm
                  [0.0, 0.0, 0.01],  # inside, 1 cm under the top face
                  [0.09, 0.0, 0.0]])  # inside, 1 cm from the +x face
    want = np.array([0.03, 0.03, 0.05, np.sqrt(0.03**2 + 0.04**2 + 0.02**2), -0.01, -0.01])
    d = MeshDistance(box)
    np.testing.assert_allclose(d.signed(P), want, atol=1e-12)
    dist, face, nearest = d.closest(P)
    np.testing.assert_allclose(dist, np.abs(want), atol=1e-12)
    np.testing.assert_allclose(nearest[0], [0.0, 0.0, 0.02], atol=1e-12)
    np.testing.assert_allclose(nearest[3], [0.1, 0.05, 0.02], atol=1e-12)
    # the nearest face of the point over the top face is a top triangle (normal +z)
    np.testing.assert_allclose(box.face_normals[face[0]], [0, 0, 1], atol=1e-12)


def test_a_scan_agrees_with_a_search_over_every_triangle(shared_data):
    mesh = trimesh.load(shared_data / "objects/ycb/005_tomato_soup_can/"
                        "google_16k_nontextured.ply", process=False)
    rng = np.random.default_rng(4)
    s, _ = trimesh.sample.sample_surface(mesh, 40, seed=4)
    P = s + rng.normal(0.0, 0.004, s.shape)  # where the verifier asks: near the surface
    dist, face, nearest = MeshDistance(mesh).closest(P)
    tri = mesh.triangles
    for p, d, f, c in zip(P, dist, face, nearest):
        every = trimesh.triangles.closest_point(tri, np.repeat(p[None], len(tri), axis=0))
        brute = np.linalg.norm(every - p, axis=1)
        assert d == pytest.approx(brute.min(), abs=1e-9)
        assert brute[f] == pytest.approx(d, abs=1e-9)  # the face it names is a nearest one
        assert np.linalg.norm(c - p) == pytest.approx(d, abs=1e-12)
    # the side is the mesh's own inside test
    np.testing.assert_array_equal(MeshTruth(mesh).signed_distance(P) < 0, mesh.contains(P))


def test_it_pickles_as_its_mesh_and_rebuilds_the_tree(box):
    d = pickle.loads(pickle.dumps(MeshDistance(box)))
    assert d.signed([0.0, 0.0, 0.05])[0] == pytest.approx(0.03, abs=1e-12)
    truth = pickle.loads(pickle.dumps(MeshTruth(box)))  # with its tree already built
    truth.signed_distance([[0.0, 0.0, 0.0]])
    assert pickle.loads(pickle.dumps(truth)).signed_distance([[0, 0, 0]])[0] == \
        pytest.approx(-0.02, abs=1e-12)


def test_no_points_and_bad_points(box):
    d = MeshDistance(box)
    assert d.signed(np.zeros((0, 3))).shape == (0,)
    assert d.closest(np.zeros((0, 3)))[2].shape == (0, 3)
    with pytest.raises(InvalidValueError, match="finite"):
        d.signed([[np.nan, 0.0, 0.0]])
    with pytest.raises(InvalidValueError, match="shape"):
        d.closest(np.zeros((4, 2)))
    with pytest.raises(InvalidValueError, match="no triangles"):
        MeshDistance(trimesh.Trimesh(vertices=np.zeros((3, 3)), faces=np.zeros((0, 3), int)))
