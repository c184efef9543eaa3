"""Labelled points from a mesh: inside points inside, outside points outside, carving points
in the air that the prior ellipsoid calls solid, and a GP without a phantom filling."""

import numpy as np
import pytest
import trimesh

from graspdb.objects.gp import ellipsoid_mean, ellipsoid_mean_gradient
from graspdb.objects.gp_fit import fit_gp_surface
from graspdb.objects.mesh_truth import MeshTruth
from graspdb.objects.models import mesh_labels
from graspdb.objects.off_surface import mesh_carving_points, mesh_off_surface_points
from graspdb.objects.surface_error import surface_error


@pytest.fixture(scope="module")
def torus():
    # the centre of its box is in the hole: the case a single inside point gets wrong
    return trimesh.creation.torus(major_radius=0.05, minor_radius=0.015)


def _prior(mesh):
    lo, hi = mesh.bounds
    return (lo + hi) / 2, (hi - lo) / 2


def test_off_surface_points_are_on_the_side_their_label_says(torus):
    centre, axes = _prior(torus)
    X, y = mesh_off_surface_points(torus, centre, axes, n=30)
    assert len(X) == 60  # the tube is 15 mm thick: no point had to be dropped
    inside = torus.contains(X)
    assert np.array_equal(inside, y < 0)
    # |label| = δ · ‖∇m‖, with δ ≤ a fifth of the narrowest half-extent
    slope = np.linalg.norm(ellipsoid_mean_gradient(X, centre, axes), axis=1)
    assert np.all(np.abs(y) <= 0.2 * axes.min() * slope * 1.5)


def test_thin_walls_halve_delta_instead_of_crossing_them():
    wall = trimesh.creation.box((0.10, 0.10, 0.004))  # 4 mm plate, 20 mm wide box prior
    centre, axes = np.zeros(3), np.array([0.05, 0.05, 0.02])  # δ0 = 4 mm > half the wall
    X, y = mesh_off_surface_points(wall, centre, axes, n=30)
    inner = X[y < 0]
    assert len(inner) > 0
    depth = -MeshTruth(wall).signed_distance(inner)  # > 0 inside
    assert np.all(depth > 0) and np.all(depth <= 0.002 + 1e-9)


def test_carving_points_lie_in_the_hole_outside_the_mesh(torus):
    centre, axes = _prior(torus)
    X, y = mesh_carving_points(torus, centre, axes, n=20)
    assert len(X) > 0 and not torus.contains(X).any()
    assert np.all(ellipsoid_mean(X, centre, axes) < 0)  # where the prior says "solid"
    dist = MeshTruth(torus).signed_distance(X)
    slope = np.linalg.norm(ellipsoid_mean_gradient(X, centre, axes), axis=1)
    # labels from the nearest of 50k surface samples: within half a millimetre of exact
    np.testing.assert_array_less(np.abs(y / slope - dist), 5e-4)
    assert np.any(np.linalg.norm(X[:, :2], axis=1) < 0.035 - 0.003)  # some are in the hole


def test_mesh_labels_remove_the_phantom_filling_of_the_hole(torus):
    cloud = trimesh.sample.sample_surface_even(torus, 2000, seed=0)[0]
    centre, axes = _prior(torus)
    q = trimesh.sample.sample_surface_even(torus, 1000, seed=1)[0]

    plain = fit_gp_surface(cloud)
    labels = mesh_labels(torus, cloud)
    assert labels["centre_inside"] is False
    labelled = fit_gp_surface(cloud, **labels)
    e_plain = surface_error(plain, q, MeshTruth(torus).signed_distance, centre, axes, n=1500)
    e_lab = surface_error(labelled, q, MeshTruth(torus).signed_distance, centre, axes, n=1500)
    # without labels the box centre (in the hole) is labelled inside: the hole fills in
    assert plain.g(centre[None])[0] < 0
    assert labelled.g(centre[None])[0] > 0
    assert e_plain.model_far_fraction > 0.05
    assert e_lab.model_far_fraction < 0.02 and e_lab.model_to_truth_p95 < 3e-3
    assert e_lab.truth_to_model_mean < 1e-3
