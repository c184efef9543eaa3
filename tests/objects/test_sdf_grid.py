"""The grid surrogate of a signed distance: an analytic sphere, an independent B-spline
evaluation (scipy), finite differences, the compiled tricubic functions, storage."""

import numpy as np
import pytest
import trimesh
from scipy import ndimage

from graspdb.errors import InvalidValueError
from graspdb.objects.sdf_fit import grid_from_mesh
from graspdb.objects.sdf_grid import GridSDF

R = 0.03


@pytest.fixture(scope="module")
def sphere_grid():
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=R)
    return grid_from_mesh(mesh, "sphere", n=40)


def band_points(n=500, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * (R + rng.uniform(-0.01, 0.02, size=(n, 1)))


def test_a_sphere_grid_is_the_distance_to_the_sphere(sphere_grid):
    p = band_points()
    exact = np.linalg.norm(p, axis=1) - R
    err = np.abs(sphere_grid.g(p) - exact)
    # the icosphere's facets sit up to R (1 − cos(edge/2R)) ≈ 0.03 mm inside the sphere
    assert err.max() < 3e-4, err.max()
    e = sphere_grid.error  # measured at build time, against the mesh itself
    assert e["max_m"] < 3e-4 and e["p99_m"] <= e["max_m"] and e["points"] > 1000
    np.testing.assert_allclose(sphere_grid.normal(p), p / np.linalg.norm(p, axis=1)[:, None],
                               atol=0.02)
    far = np.array([[0.5, 0.0, 0.0], [0.0, -0.4, 0.3]])  # beyond the grid: still a distance
    np.testing.assert_allclose(sphere_grid.g(far), np.linalg.norm(far, axis=1) - R, atol=0.01)


def test_the_spline_is_scipys_cubic_b_spline_of_the_same_coefficients(sphere_grid):
    p = band_points(200, seed=1)
    u = (p - sphere_grid.origin) / sphere_grid.spacing
    ref = ndimage.map_coordinates(sphere_grid.coefficients, u.T, order=3, prefilter=False)
    np.testing.assert_allclose(sphere_grid.g(p), ref, atol=1e-12)


def test_gradient_and_hessian_are_the_derivatives(sphere_grid):
    p = band_points(20, seed=2)
    h = 1e-6
    E = np.eye(3) * h
    num = np.stack([(sphere_grid.g(p + e) - sphere_grid.g(p - e)) / (2 * h) for e in E], 1)
    np.testing.assert_allclose(sphere_grid.grad(p), num, atol=1e-7)
    numH = np.stack([(sphere_grid.grad(p + e) - sphere_grid.grad(p - e)) / (2 * h) for e in E], 2)
    np.testing.assert_allclose(sphere_grid.hessian(p), numH, atol=2e-4 * np.abs(numH).max())


def test_compiled_tricubic_matches_numpy_to_the_third_derivative(sphere_grid):
    casadi = pytest.importorskip("casadi")
    from graspdb.builder.sdf_external import surface_functions

    g, g_grad, _, prepare = surface_functions(sphere_grid)
    prepare()
    x = casadi.SX.sym("x", 3)
    v, gr = g_grad(x)
    # a function of the normal: its Hessian needs third derivatives of g
    L = casadi.dot(casadi.DM([0.3, -0.5, 0.8]), gr / casadi.norm_2(gr)) + v ** 2
    F = casadi.Function("F", [x], [v, gr, casadi.hessian(v, x)[0], casadi.gradient(L, x),
                                   casadi.hessian(L, x)[0]])
    for p in band_points(5, seed=3):
        val, grad, hess, dL, HL = (np.asarray(o) for o in F(p))
        assert val.item() == pytest.approx(sphere_grid.g(p[None])[0], abs=1e-14)
        np.testing.assert_allclose(grad.ravel(), sphere_grid.grad(p[None])[0], atol=1e-12)
        np.testing.assert_allclose(hess, sphere_grid.hessian(p[None])[0], atol=1e-9)
        h = 1e-6
        num = np.stack([(np.asarray(F(p + e)[3]) - np.asarray(F(p - e)[3])).ravel() / (2 * h)
                        for e in np.eye(3) * h])
        np.testing.assert_allclose(HL, num, atol=1e-5 * np.abs(HL).max())


def test_compiled_orders_are_computed_on_demand_with_the_same_values(sphere_grid):
    """The C computes derivatives only up to the order asked (cached per point); a point
    first asked for its third derivative, or first for its value and then its Hessian,
    gives bit-identical values, and every order agrees with numpy's."""
    casadi = pytest.importorskip("casadi")
    from graspdb.builder import sdf_external

    g, g_grad, slot, prepare = sdf_external.surface_functions(sphere_grid)
    path, lib, _ = sdf_external.library()
    x = casadi.SX.sym("x", 3)
    v, gr = g_grad(x)
    low = casadi.Function("low", [x], [v, gr])
    hess = casadi.Function("hessian_of_g", [x], [casadi.hessian(v, x)[0]])
    third = casadi.external(f"jac_jac_jac_sdf{slot}", str(path))
    zeros = [np.zeros(s) for s in ((1, 1), (1, 3), (3, 3), (3, 1))]

    def fresh():  # reloading a slot empties its cache
        sdf_external._load(lib, slot, sphere_grid, sphere_grid.program_key())

    for p in band_points(6, seed=7):
        fresh()
        v1, g1 = (np.asarray(o) for o in low(p))  # computed to order 1
        h1 = np.asarray(hess(p))  # the same point again, now to order 2
        fresh()
        d3 = np.asarray(third(p, *zeros)[0]).reshape(3, 3, 3, order="F")  # order 3 first
        v3, g3 = (np.asarray(o) for o in low(p))  # from the order-3 entry
        h3 = np.asarray(hess(p))
        assert v1.item() == v3.item() and np.array_equal(g1, g3) and np.array_equal(h1, h3)
        assert v1.item() == pytest.approx(sphere_grid.g(p[None])[0], abs=1e-14)
        np.testing.assert_allclose(g1.ravel(), sphere_grid.grad(p[None])[0], atol=1e-12)
        np.testing.assert_allclose(h3, sphere_grid.hessian(p[None])[0], atol=1e-9)
        # the third derivative against central differences of the Hessian
        e = 1e-6
        num = np.stack([(sphere_grid.hessian((p + d)[None])[0]
                         - sphere_grid.hessian((p - d)[None])[0]) / (2 * e)
                        for d in np.eye(3) * e], 2)
        np.testing.assert_allclose(d3, num, atol=1e-4 * np.abs(num).max())
    prepare()


def test_round_trip_and_bad_grids(sphere_grid):
    back = GridSDF.from_dict(sphere_grid.to_dict())
    np.testing.assert_array_equal(back.coefficients, sphere_grid.coefficients)
    assert back.program_key() == sphere_grid.program_key() and back.error == sphere_grid.error
    d = sphere_grid.to_dict()
    with pytest.raises(InvalidValueError, match="n³"):
        GridSDF.from_dict({**d, "coefficients": d["coefficients"][:-1]})
    with pytest.raises(InvalidValueError, match="4 ≤ n ≤ 128"):
        GridSDF.from_dict({**d, "n": 100000})
    c = sphere_grid.coefficients.copy()
    c[3, 3, 3] = np.nan
    with pytest.raises(InvalidValueError, match="finite"):
        GridSDF(sphere_grid.origin, sphere_grid.spacing, c, R, 0.03)
    with pytest.raises(InvalidValueError, match="spacing"):
        GridSDF(sphere_grid.origin, [0.001, -1.0, 0.001], sphere_grid.coefficients, R, 0.03)


def test_a_library_stores_the_grid_as_a_dataset_and_reads_it_back(sphere_grid, tmp_path):
    import h5py

    from graspdb.databases import GraspLibrary
    from graspdb.hands import load_hand

    path = tmp_path / "grid.h5"
    GraspLibrary.create(path, load_hand("barrett"), sphere_grid, {"object": {}}, {}).close()
    with GraspLibrary.open(path) as lib:
        back = lib.surface()
    np.testing.assert_array_equal(back.coefficients, sphere_grid.coefficients)
    assert back.error == sphere_grid.error and back.kind == "sdf_grid"
    with h5py.File(path) as f:  # h5py alone sees the grid, and model_json stays small
        assert f["object/sdf_grid/coefficients"].shape == (40, 40, 40)
        assert len(f["object"].attrs["model_json"]) < 10_000


def test_a_library_of_a_file_object_says_how_to_get_back_to_the_file(tmp_path, shared_data):
    import h5py

    from graspdb.databases import GraspLibrary
    from graspdb.hands import load_hand
    from graspdb.objects.loading import load_object_file

    can = shared_data / "objects/ycb/005_tomato_soup_can/decimated_3k.ply"
    loaded = load_object_file(can)
    grid = grid_from_mesh(loaded.mesh, "can", n=24)
    path = tmp_path / "can.h5"
    GraspLibrary.create(path, load_hand("barrett"), grid, {}, {},
                        file_to_object=loaded.file_to_object).close()
    with h5py.File(path) as f:
        T = f["object"].attrs["file_to_object"]
    raw = trimesh.load(can, force="mesh")  # the file's own vertices, in its frame
    p_obj = (T[:3, :3] @ np.asarray(raw.vertices).T).T + T[:3, 3]
    np.testing.assert_allclose(p_obj, loaded.mesh.vertices, atol=1e-9)
