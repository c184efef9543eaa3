"""Both directions of the level-set error, on cases with known answers."""

import numpy as np
import pytest

from graspdb.objects.gp import fibonacci_sphere
from graspdb.objects.gp_fit import fit_gp_surface
from graspdb.objects.surface_error import level_set_samples, surface_error

R = 0.04


@pytest.fixture(scope="module")
def sphere():
    return fit_gp_surface(R * fibonacci_sphere(600))


def test_level_set_samples_lie_on_the_zero_level_set(sphere):
    s = level_set_samples(sphere, np.zeros(3), np.full(3, R), n=500)
    assert len(s) > 450
    np.testing.assert_allclose(np.linalg.norm(s, axis=1), R, atol=1e-3)
    np.testing.assert_allclose(sphere.g(s), 0.0, atol=1e-6)


def test_a_truth_offset_by_five_millimetres_reads_five_both_ways(sphere):
    big = R + 5e-3
    truth_pts = big * fibonacci_sphere(400)
    e = surface_error(sphere, truth_pts, lambda p: np.linalg.norm(p, axis=1) - big,
                      np.zeros(3), np.full(3, R), n=500)
    for v in (e.truth_to_model_mean, e.model_to_truth_mean, e.model_to_truth_max):
        assert v == pytest.approx(5e-3, abs=1e-3)
    assert e.model_far_fraction == 1.0  # every model point is farther than 3 mm


def test_a_phantom_sheet_shows_only_from_the_model_side(sphere):
    class WithPhantom:  # the sphere's level set plus a plane x = 2R that the truth lacks
        def g(self, p):
            return np.minimum(sphere.g(p), np.abs(p[:, 0] - 2 * R) * 20)

        def project(self, p, iterations=30):
            q = sphere.project(p, iterations)
            plane = p.copy()
            plane[:, 0] = 2 * R
            use = np.linalg.norm(plane - p, axis=1) < np.linalg.norm(q - p, axis=1)
            q[use] = plane[use]
            return q

        def signed_distance(self, p):
            return sphere.signed_distance(p)

    truth_pts = R * fibonacci_sphere(400)
    e = surface_error(WithPhantom(), truth_pts, lambda p: np.linalg.norm(p, axis=1) - R,
                      np.zeros(3), np.full(3, 3 * R), n=1000)
    assert e.truth_to_model_max < 2e-3  # the truth side sees nothing wrong
    assert e.model_to_truth_max > R and e.model_far_fraction > 0.1
