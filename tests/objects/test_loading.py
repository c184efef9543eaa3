"""Loading real clouds and meshes into the object frame; bad files get clear errors."""

import numpy as np
import pytest

from graspdb.objects.loading import ObjectFileError, load_object_file, principal_frame


def test_principal_frame_centres_and_aligns():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(500, 3)) * [0.05, 0.02, 0.01]
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    moved = pts @ R.T + [0.3, -0.2, 0.5]
    T = principal_frame(moved)
    back = moved @ T[:3, :3].T + T[:3, 3]
    assert np.allclose(back.mean(0), 0, atol=1e-12)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)
    spread = back.std(0)
    assert spread[0] > spread[1] > spread[2]  # largest extent along x


@pytest.mark.parametrize("rel", ["pointclouds/find-superquadric/cylinder.xyzrgb.txt",
                                 "pointclouds/find-superquadric/box.xyzrgb.txt",
                                 "pointclouds/superquadric-lib/example-bottle.xyzrgb.txt"])
def test_real_clouds_load_with_their_extra_columns(shared_data, rel):
    obj = load_object_file(shared_data / "objects" / rel)
    raw = np.loadtxt(shared_data / "objects" / rel)[:, :3]
    dropped = sum(int(r.split()[1]) for r in obj.repairs if r.startswith("dropped"))
    assert obj.kind == "cloud" and len(obj.points) == len(raw) - dropped
    assert dropped < 0.01 * len(raw)  # only strays go
    back = (obj.points - obj.file_to_object[:3, 3]) @ obj.file_to_object[:3, :3]
    # every kept point is one of the file's points, unchanged
    from scipy.spatial import cKDTree
    assert np.max(cKDTree(raw).query(back)[0]) < 1e-12


def test_ycb_meshes_load_watertight_in_metres(shared_data):
    for mesh_dir in sorted((shared_data / "objects/ycb").iterdir()):
        obj = load_object_file(mesh_dir / "decimated_3k.ply")
        assert obj.kind == "mesh" and obj.mesh.is_watertight, mesh_dir.name
        assert 0.03 < np.ptp(obj.points, axis=0).max() < 0.35, mesh_dir.name
        # the samples lie on the mesh, which is in the object frame too
        assert np.allclose(obj.mesh.nearest.on_surface(obj.points[:50])[1], 0, atol=1e-6)


def test_an_open_artist_mesh_gets_a_stated_repair_and_a_scale(shared_data):
    duck = shared_data / "objects/misc/duck/duck.obj"
    with pytest.raises(ObjectFileError, match="not in metres"):
        load_object_file(duck)
    obj = load_object_file(duck, scale=0.05)
    assert obj.repairs and any("fragment" in r or "hole" in r for r in obj.repairs)
    assert 0.05 < np.ptp(obj.points, axis=0).max() < 0.12


@pytest.mark.parametrize("content, needle", [
    ("", "no points"),
    ("1 2 3\n4 5\n", "not a table"),
    ("0.1 0.2\n" * 60, "at least 3 numbers"),
    ("0.01 0.02 0.03\n" * 10, "need at least"),
    ("nan 0.0 0.0\n" + "0.01 0.02 0.03\n" * 60, "NaN"),
    ("".join(f"{i} {i * 2} {i * 3}\n" for i in range(100)), "millimetres"),
])
def test_bad_cloud_files_get_clear_errors(tmp_path, content, needle):
    f = tmp_path / "cloud.xyz"
    f.write_text(content)
    with pytest.raises(ObjectFileError, match=needle):
        load_object_file(f)


def test_unknown_suffix_and_missing_file(tmp_path):
    with pytest.raises(ObjectFileError, match="valid: "):
        (tmp_path / "x.vtk").write_text("1 2 3")
        load_object_file(tmp_path / "x.vtk")
    with pytest.raises(ObjectFileError, match="no such file"):
        load_object_file(tmp_path / "missing.ply")


def test_pcd_clouds_load_with_nan_returns_dropped_and_their_viewpoint(shared_data, tmp_path):
    """A real cloud written as binary PCD (via pypcd4) with NaN rows, as an organised
    sensor cloud has them, and the camera's position in the VIEWPOINT header."""
    from pypcd4 import PointCloud

    raw = np.loadtxt(shared_data / "objects/pointclouds/superquadric-lib/"
                     "example-bottle.xyzrgb.txt")[:, :3].astype(np.float32)
    with_nan = np.vstack([raw, np.full((7, 3), np.nan, np.float32)])
    pc = PointCloud.from_xyz_points(with_nan)
    pc.metadata.viewpoint = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    path = tmp_path / "bottle.pcd"
    pc.save(path)
    obj = load_object_file(path)
    assert obj.kind == "cloud"
    assert "dropped 7 NaN points (no sensor return)" in obj.repairs
    back = (obj.points - obj.file_to_object[:3, 3]) @ obj.file_to_object[:3, :3]
    text = load_object_file(shared_data / "objects/pointclouds/superquadric-lib/"
                            "example-bottle.xyzrgb.txt")
    text_back = (text.points - text.file_to_object[:3, 3]) @ text.file_to_object[:3, :3]
    assert len(back) == len(text.points)  # the same points, the same strays dropped
    assert np.allclose(np.sort(back, axis=0), np.sort(text_back, axis=0), atol=1e-5)
    assert obj.single_view.source.startswith("from the viewpoint")
    # the camera at the file's origin looks towards -x, at the object
    v_file = obj.file_to_object[:3, :3].T @ obj.single_view.view_direction
    assert v_file[0] < -0.9


def test_a_pcd_without_xyz_is_refused(tmp_path):
    from pypcd4 import PointCloud

    path = tmp_path / "intensity.pcd"
    PointCloud.from_points(np.ones((60, 1), np.float32), ("intensity",), (np.float32,)).save(path)
    with pytest.raises(ObjectFileError, match="lack x, y and z"):
        load_object_file(path)


def test_an_object_is_named_after_its_folder_when_its_file_name_says_only_how_it_was_made():
    from graspdb.objects.loading import object_name

    assert object_name("ycb/005_tomato_soup_can/decimated_3k.ply") == "005_tomato_soup_can"
    assert object_name("ycb/006_mustard_bottle/google_16k_nontextured.ply") == \
        "006_mustard_bottle"
    assert object_name("misc/duck/duck.obj") == "duck"
    assert object_name("scans/mug.ply") == "mug"
