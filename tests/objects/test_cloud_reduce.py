"""objects/cloud_reduce.py and the loader's handling of dense clouds: a 60,000-point cloud
of a sphere becomes an even training cloud on the sphere, strays are still dropped, and the
GP fitted from it is the sphere."""

import numpy as np
import pytest

from graspdb.objects.cloud_reduce import reduce_cloud, voxel_means
from graspdb.objects.gp import fibonacci_sphere
from graspdb.objects.loading import load_object_file

R = 0.04  # m


def sphere_cloud(n: int, seed: int = 0) -> np.ndarray:
    """n points uniformly at random on a sphere of radius R about (0.1, -0.2, 0.3)."""
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return R * v / np.linalg.norm(v, axis=1, keepdims=True) + [0.1, -0.2, 0.3]


def test_voxel_means_are_the_means_of_each_cube():
    pts = np.array([[0.001, 0.001, 0.001], [0.003, 0.002, 0.001],  # one 5 mm cube
                    [0.012, 0.001, 0.001]])  # the next cube but one along x
    means = voxel_means(pts, 0.005)
    assert len(means) == 2
    np.testing.assert_allclose(sorted(map(tuple, means)),
                               [(0.002, 0.0015, 0.001), (0.012, 0.001, 0.001)], atol=1e-15)


def test_a_dense_cloud_is_reduced_to_an_even_cloud_on_the_same_surface():
    cloud = sphere_cloud(60_000)
    pts, red = reduce_cloud(cloud, 4000)
    assert 0.85 * 4000 <= len(pts) <= 4000 and red.points_out == len(pts)
    assert red.points_in == 60_000 and red.voxel > 0
    r = np.linalg.norm(pts - [0.1, -0.2, 0.3], axis=1)
    # a cube's mean of points on the sphere sits a sagitta (h²/8R ≈ 0.03 mm) inside it
    assert np.max(np.abs(r - R)) < 1e-4
    # every original point has a reduced point within one cube's diagonal
    from scipy.spatial import cKDTree

    gap = cKDTree(pts).query(cloud)[0]
    assert np.max(gap) <= np.sqrt(3) * red.voxel
    assert "reduced 60000 points to" in red.describe()


def test_a_cloud_within_the_target_is_taken_whole():
    cloud = sphere_cloud(3000)
    pts, red = reduce_cloud(cloud, 4000)
    assert np.array_equal(pts, cloud)
    assert (red.points_in, red.points_out, red.voxel) == (3000, 3000, 0.0)


def test_the_loader_drops_strays_on_the_full_cloud_then_reduces_it(tmp_path):
    rng = np.random.default_rng(1)
    strays = rng.normal(scale=0.002, size=(40, 3)) + [0.1, -0.2, 0.3 + R + 0.03]  # 3 cm above
    path = tmp_path / "dense.xyz"
    np.savetxt(path, np.vstack([sphere_cloud(60_000), strays]))
    obj = load_object_file(path)
    assert obj.kind == "cloud" and len(obj.points) <= 4000
    assert obj.repairs[0].startswith("dropped 40 outlying points")  # the 40 strays, no more
    assert obj.repairs[1].startswith("reduced 60000 points to")
    # no stray survived into the training cloud: every point is on the sphere
    T = obj.file_to_object
    centre = T[:3, :3] @ [0.1, -0.2, 0.3] + T[:3, 3]
    assert np.max(np.abs(np.linalg.norm(obj.points - centre, axis=1) - R)) < 2e-4
    whole = load_object_file(path, cloud_points=100_000)
    assert len(whole.points) == 60_000 and len(whole.repairs) == 1
    with pytest.raises(Exception, match="cloud_points"):
        load_object_file(path, cloud_points=10)


def test_the_gp_of_a_reduced_dense_cloud_is_the_sphere(tmp_path):
    from graspdb.objects.models import gp_from_file

    path = tmp_path / "dense.xyz"
    np.savetxt(path, sphere_cloud(60_000))
    gp, loaded = gp_from_file(path)
    T = loaded.file_to_object
    truth = fibonacci_sphere(400) * R + T[:3, :3] @ [0.1, -0.2, 0.3] + T[:3, 3]
    assert np.max(np.abs(gp.signed_distance(truth))) < 1e-3
