"""Where an object's weight acts: mass properties of meshes, analytic and real."""

import numpy as np
import trimesh

from graspdb.objects.loading import load_object_file
from graspdb.objects.mass import mesh_mass_properties, object_centre_of_mass


def test_a_solid_box_has_its_centre_and_inertia_where_the_formulas_put_them():
    box = trimesh.creation.box((0.1, 0.04, 0.02))
    box.apply_translation((0.01, -0.02, 0.03))
    props = mesh_mass_properties(box)
    np.testing.assert_allclose(props.centre_of_mass, (0.01, -0.02, 0.03), atol=1e-12)
    a, b, c = 0.1, 0.04, 0.02  # I/m = (b² + c²)/12 ... about the box's own centre
    np.testing.assert_allclose(np.diag(props.inertia_per_kg),
                               [(b * b + c * c) / 12, (a * a + c * c) / 12,
                                (a * a + b * b) / 12], rtol=1e-9)
    assert "volume" in props.source


def test_an_open_mesh_weighs_as_its_convex_hull():
    """A cone without its base is not watertight: its centre of mass is the solid cone's,
    a quarter of the height above the base (h/4), not the shell's (h/3)."""
    cone = trimesh.creation.cone(radius=0.03, height=0.08, sections=256)
    base = np.flatnonzero(np.all(np.isclose(cone.triangles[:, :, 2], 0.0), axis=1))
    cone.update_faces(np.setdiff1d(np.arange(len(cone.faces)), base))
    assert not cone.is_watertight
    props = mesh_mass_properties(cone)
    np.testing.assert_allclose(props.centre_of_mass, (0.0, 0.0, 0.02), atol=2e-5)
    assert "convex hull" in props.source


def test_a_model_and_a_cloud_weigh_at_their_origin():
    com, source = object_centre_of_mass(None)
    np.testing.assert_array_equal(com, 0.0)
    assert "origin" in source


def test_the_ycb_mugs_weight_acts_off_its_frames_origin(shared_data):
    """The scan's frame is centred on the centroid of its surface, which the handle and the
    thin wall pull away from the volume's centre: measured 8.5 mm on the 16k scan."""
    loaded = load_object_file(shared_data / "objects/ycb/025_mug/google_16k_nontextured.ply")
    com, source = object_centre_of_mass(loaded)
    solid = loaded.mesh if loaded.mesh.is_watertight else loaded.mesh.convex_hull
    np.testing.assert_allclose(com, solid.center_mass, atol=1e-12)
    assert 0.004 < np.linalg.norm(com) < 0.015
    assert "uniform density" in source
