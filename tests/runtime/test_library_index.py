"""Loading libraries into memory: contents, precomputed geometry, and files that are skipped."""

from __future__ import annotations

import logging
import shutil

import h5py
import numpy as np
import pytest

from graspdb.databases import GraspLibrary
from graspdb.errors import InvalidValueError
from graspdb.hands.kinematics import hand_points
from graspdb.runtime.library_index import load_folder, load_library

from service_fixtures import HASHES, SPEC, copy_as


def test_a_library_is_loaded_whole_and_its_file_closed(library_dir):
    path = library_dir / "barrett_cylinder.h5"
    lib = load_library(path)
    with GraspLibrary.open(path) as f:
        G, hand = f.grasps(), f.hand_model()
        density_arrays, _ = f.read_group("density")
    assert (lib.hand, lib.object, lib.n_grasps) == ("barrett", "cylinder", len(G))
    assert lib.joint_names == G.joint_names and lib.finger_names == G.finger_names
    for name in ("palm_position", "joint_positions", "contact_points", "contact_normals",
                 "contact_forces", "torque_objective", "epsilon", "cluster"):
        np.testing.assert_array_equal(getattr(lib, name), getattr(G, name))
        assert not getattr(lib, name).flags.writeable
    # spheres: the hand's own forward kinematics, then the palm pose
    F, S = len(G.finger_names), len(hand.spheres)
    assert lib.hand_points.shape == (len(G), 1 + F + S, 3)
    for i in (0, len(G) - 1):
        centres = np.array(hand_points(hand, G.joint_positions[i]).sphere_centers)
        R = lib.palm_rotation[i]
        np.testing.assert_allclose(lib.hand_points[i, 1 + F:], centres @ R.T + G.palm_position[i],
                                   atol=1e-14)
        np.testing.assert_allclose(lib.approach[i], R @ np.asarray(hand.palm_normal), atol=1e-14)
    np.testing.assert_array_equal(lib.hand_points[:, 0], G.palm_position)
    np.testing.assert_array_equal(lib.hand_points[:, 1:1 + F], G.contact_points)
    np.testing.assert_array_equal(lib.hand_radii[1 + F:], [s.radius for s in hand.spheres])
    assert lib.density is not None
    np.testing.assert_array_equal(lib.density.means, density_arrays["means"])
    np.testing.assert_allclose(lib.log_likelihood, lib.density.score_grasps(
        G.palm_position, G.palm_quaternion_xyzw, G.joint_positions))
    assert list(lib.order) == sorted(range(len(G)), key=lambda i: -lib.log_likelihood[i])


def test_the_file_is_closed_after_loading(tmp_path, library_dir):
    path = shutil.copyfile(library_dir / "barrett_cylinder.h5", tmp_path / "lib.h5")
    lib = load_library(path)
    # HDF5 refuses to truncate a file this process still holds open
    with h5py.File(path, "w") as f:
        f.attrs["x"] = 1
    assert lib.n_grasps > 0 and lib.palm_position.sum() != 0


def test_bad_files_are_skipped_with_their_reasons(tmp_path, library_dir, barrett_grasps, caplog):
    good = library_dir / "barrett_cylinder.h5"
    shutil.copyfile(good, tmp_path / "a_good.h5")
    (tmp_path / "b_garbage.h5").write_bytes(b"not an HDF5 file at all\n" * 10)
    data = good.read_bytes()
    (tmp_path / "c_truncated.h5").write_bytes(data[: len(data) // 2])
    with h5py.File(copy_as(good, tmp_path / "d_schema.h5", "other"), "r+") as f:
        f.attrs["schema"] = "graspdb.library/2"
    hand, obj, grasps = barrett_grasps
    with GraspLibrary.create(tmp_path / "e_building.h5", hand, obj, SPEC, HASHES,
                             fsync=False) as lib:
        lib.append_trial(grasps[0].to_record(), "k0")  # closed without finalise(): still "building"
    shutil.copyfile(good, tmp_path / "f_duplicate.h5")
    with h5py.File(copy_as(good, tmp_path / "g_density.h5", "dens"), "r+") as f:
        f["density"].attrs["schema"] = "graspdb.density/9"
    with h5py.File(copy_as(good, tmp_path / "h_badname.h5", "my/object"), "r+"):
        pass
    (tmp_path / "notes.txt").write_text("not a library: not even looked at")
    with caplog.at_level(logging.INFO, logger="graspdb.service"):
        index = load_folder(tmp_path)
    assert index.known() == ["barrett/cylinder", "barrett/dens"]
    reasons = dict(index.skipped)
    assert len(reasons) == 6
    assert "not an HDF5 file" in reasons[str(tmp_path / "b_garbage.h5")]
    assert str(tmp_path / "c_truncated.h5") in reasons
    assert "schema 'graspdb.library/2'; valid: 'graspdb.library/1'" in reasons[
        str(tmp_path / "d_schema.h5")]
    assert "state 'building'" in reasons[str(tmp_path / "e_building.h5")]
    assert "already served from" in reasons[str(tmp_path / "f_duplicate.h5")]
    assert "object name" in reasons[str(tmp_path / "h_badname.h5")]
    dens = index.libraries[("barrett", "dens")]
    assert dens.density is None and dens.log_likelihood is None
    assert "density ignored" in dens.notes[0] and "graspdb.density/9" in dens.notes[0]
    warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warned) == 6 and all(m.startswith("skipped library ") for m in warned)
    assert any("loaded barrett/cylinder" in r.getMessage() for r in caplog.records)


def test_a_missing_folder_is_an_error(tmp_path):
    with pytest.raises(InvalidValueError, match="libraries folder"):
        load_folder(tmp_path / "nowhere")


def test_the_density_json_may_be_a_dataset_as_the_batch_builder_writes_it(tmp_path,
                                                                          library_dir):
    from graspdb.runtime.density import JSON_KEY

    path = shutil.copyfile(library_dir / "barrett_cylinder.h5", tmp_path / "lib.h5")
    with GraspLibrary.open(path, "a") as lib:
        arrays, attrs = lib.read_group("density")
        text = attrs.pop(JSON_KEY)
        lib.write_group("density", {**arrays, JSON_KEY: np.array(text)}, attrs)
    with GraspLibrary.open(path) as lib:
        arrays, attrs = lib.read_group("density")
        assert JSON_KEY in arrays and JSON_KEY not in attrs
    reference = load_library(library_dir / "barrett_cylinder.h5")
    np.testing.assert_array_equal(load_library(path).log_likelihood, reference.log_likelihood)


def test_files_that_read_elsewhere_or_hold_non_finite_grasps_are_refused(tmp_path,
                                                                          library_dir):
    """An external or virtual dataset would hand another file's bytes to the service's
    replies; a NaN grasp would go out as non-JSON. Each library is skipped, naming the file
    and the column (issue 16)."""
    good = library_dir / "barrett_cylinder.h5"
    secret = tmp_path / "secret.bin"
    secret.write_bytes(np.arange(4096, dtype=float).tobytes())
    folder = tmp_path / "libs"
    folder.mkdir()
    with h5py.File(copy_as(good, folder / "a_external.h5", "ext"), "r+") as f:
        n = f["grasps/epsilon"].shape[0]
        del f["grasps/epsilon"]
        f.create_dataset("grasps/epsilon", shape=(n,), dtype="f8",
                         external=[(str(secret), 0, 8 * n)])
    src = tmp_path / "source.h5"
    with h5py.File(src, "w") as s:
        s["eps"] = np.ones(4096)
    with h5py.File(copy_as(good, folder / "b_virtual.h5", "virt"), "r+") as f:
        n = f["grasps/epsilon"].shape[0]
        layout = h5py.VirtualLayout(shape=(n,), dtype="f8")
        layout[:] = h5py.VirtualSource(str(src), "eps", shape=(4096,))[:n]
        del f["grasps/epsilon"]
        f.create_virtual_dataset("grasps/epsilon", layout)
    with h5py.File(copy_as(good, folder / "c_nan.h5", "nan"), "r+") as f:
        f["grasps/contact_points"][1, 0, 0] = np.nan
    with h5py.File(copy_as(good, folder / "d_link.h5", "link"), "r+") as f:
        f["extra"] = h5py.ExternalLink(str(src), "eps")
    shutil.copyfile(good, folder / "e_good.h5")
    index = load_folder(folder)
    assert index.known() == ["barrett/cylinder"]
    reasons = dict(index.skipped)
    assert "/grasps/epsilon uses external storage" in reasons[str(folder / "a_external.h5")]
    assert "/grasps/epsilon is a virtual dataset" in reasons[str(folder / "b_virtual.h5")]
    assert "/grasps/contact_points holds NaN or infinity in 1 row(s), the first 1" in \
        reasons[str(folder / "c_nan.h5")]
    assert "/extra links to another file" in reasons[str(folder / "d_link.h5")]
    assert all(why.startswith(name) for name, why in reasons.items()), reasons  # the file
