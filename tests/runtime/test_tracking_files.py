"""Calibration, extrinsic and marker-map files: what OpenCV and ROS write is read; every bad
file is refused with the file, the field and what is valid."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import yaml

from graspdb.runtime.tracking import TrackingFileError
from graspdb.runtime.tracking.calibration import (Calibration, load_calibration, load_extrinsic,
                                          save_calibration)
from graspdb.runtime.tracking.marker_map import load_marker_map, parse_marker_map, save_marker_map

K = np.array([[600.0, 0, 320], [0, 601.0, 240], [0, 0, 1]])
D = np.array([0.1, -0.2, 0.001, 0.002, 0.05])


def _write_storage(path, **nodes):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for k, v in nodes.items():
        fs.write(k, v)
    fs.release()
    return path


@pytest.mark.parametrize("suffix", [".yaml", ".xml", ".json"])
def test_opencv_files_round_trip(tmp_path, suffix):
    path = tmp_path / f"cam{suffix}"
    save_calibration(Calibration(K, D, (640, 480), 0.31), path)
    cal = load_calibration(path)
    np.testing.assert_array_equal(cal.camera_matrix, K)
    np.testing.assert_array_equal(cal.dist_coeffs, D)
    assert cal.image_size == (640, 480) and cal.rms_px == pytest.approx(0.31)


def test_alternative_key_names_and_ros_camera_info(tmp_path):
    cal = load_calibration(_write_storage(tmp_path / "k.yaml", K=K, D=D[:4]))
    np.testing.assert_array_equal(cal.camera_matrix, K)
    assert cal.dist_coeffs.shape == (4,) and cal.image_size is None
    ros = {"image_width": 640, "image_height": 480, "camera_name": "cam",
           "camera_matrix": {"rows": 3, "cols": 3, "data": K.ravel().tolist()},
           "distortion_model": "plumb_bob",
           "distortion_coefficients": {"rows": 1, "cols": 5, "data": D.tolist()}}
    path = tmp_path / "ros.yaml"
    path.write_text(yaml.safe_dump(ros))
    cal = load_calibration(path)
    np.testing.assert_array_equal(cal.camera_matrix, K)
    np.testing.assert_array_equal(cal.dist_coeffs, D)
    assert cal.image_size == (640, 480)


@pytest.mark.parametrize("nodes, needle", [
    ({"distortion_coefficients": D}, "no camera matrix; found keys ['distortion_coefficients']; "
                                     "valid names: camera_matrix, K"),
    ({"camera_matrix": K}, "no distortion coefficients; found keys ['camera_matrix']"),
    ({"camera_matrix": K[:2], "D": D}, "shape (2, 3); valid: 3x3"),
    ({"camera_matrix": np.where(K == 600, np.nan, K), "D": D}, "NaN"),
    ({"camera_matrix": K, "D": np.array([0.1, np.inf, 0, 0, 0])}, "NaN or infinite"),
    ({"camera_matrix": K, "D": D[:3]}, "3 distortion coefficients; valid: 4, 5, 8, 12, 14"),
    ({"camera_matrix": -K, "D": D}, "not a pinhole matrix"),
    ({"camera_matrix": K, "D": D, "image_width": 100, "image_height": 100},
     "principal point (320.0, 240.0) lies outside the 100x100 image"),
    ({"camera_matrix": K, "D": D, "image_width": 640}, "image_width and image_height"),
])
def test_bad_calibration_files(tmp_path, nodes, needle):
    path = _write_storage(tmp_path / "bad.yaml", **nodes)
    with pytest.raises(TrackingFileError, match="bad.yaml") as info:
        load_calibration(path)
    assert needle in str(info.value)


@pytest.mark.parametrize("text, needle", [
    # a stray letter that a YAML reader turns into a huge number, or keeps as text
    ("camera_matrix: [[a, 0, 321.7], [0, 600, 240], [0, 0, 1]]\nD: [0, 0, 0, 0, 0]\n",
     "camera_matrix"),
    ("camera_matrix: [[600, 0, 320], [0, 600, 240], [0, 0, 1]]\nD: [1e300, 0, 0, 0, 0]\n",
     "distortion"),
    ("camera_matrix: [[600, 0, 320], [0, 600], [0, 0, 1]]\nD: [0, 0, 0, 0, 0]\n",
     "camera_matrix"),
    ("camera_matrix: [[" + "9" * 400 + ", 0, 320], [0, 600, 240], [0, 0, 1]]\n"
     "D: [0, 0, 0, 0, 0]\n", "camera_matrix"),
    ("camera_matrix: [[1e300, 0, 320], [0, 1e300, 240], [0, 0, 1]]\nD: [0, 0, 0, 0, 0]\n",
     "beyond 1e+06 px"),
])
def test_nonsense_numbers_in_a_calibration_are_refused(tmp_path, text, needle):
    """Whatever reader takes the file, a value no camera has is a TrackingFileError that
    names the file and the field, never a traceback or an fx of 1.8e308."""
    path = tmp_path / "cal.yaml"
    path.write_text(text)
    with pytest.raises(TrackingFileError, match="cal.yaml") as info:
        load_calibration(path)
    assert needle in str(info.value)


def test_missing_and_unreadable_calibration_files(tmp_path):
    with pytest.raises(TrackingFileError, match="no such calibration file"):
        load_calibration(tmp_path / "nope.yaml")
    garbage = tmp_path / "garbage.yaml"
    garbage.write_text("::: [[[ not yaml")
    with pytest.raises(TrackingFileError, match="not a readable OpenCV YAML/XML/JSON file"):
        load_calibration(garbage)
    with pytest.raises(TrackingFileError, match=r"end in \.yaml"):
        save_calibration(Calibration(K, D), tmp_path / "cam.txt")


def test_extrinsic_formats(tmp_path):
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # 90° about z
    T[:3, 3] = [0.1, 0.2, 1.5]
    (tmp_path / "m.yaml").write_text(yaml.safe_dump({"camera_to_world": T.tolist()}))
    q = [0, 0, np.sqrt(0.5), np.sqrt(0.5)]
    (tmp_path / "pq.json").write_text(json.dumps(
        {"camera_to_world": {"position": [0.1, 0.2, 1.5], "quaternion_xyzw": q}}))
    _write_storage(tmp_path / "cv.yaml", camera_to_world=T)
    for name in ("m.yaml", "pq.json", "cv.yaml"):
        np.testing.assert_allclose(load_extrinsic(tmp_path / name), T, atol=1e-12)


@pytest.mark.parametrize("doc, needle", [
    ({"camera_to_world": np.diag([1, 1, 2, 1]).tolist()}, "not a rigid transform"),
    ({"camera_to_world": np.diag([1, 1, -1, 1]).tolist()}, "not a rigid transform"),
    ({"camera_to_world": [[1, 0], [0, 1]]}, "expected a 4x4 matrix"),
    ({"camera_to_world": {"position": [0, 0, 1], "quaternion_xyzw": [0, 0, 0, 2]}},
     "unit quaternion"),
    ({"camera_to_world": {"position": [0, float("nan"), 1], "quaternion_xyzw": [0, 0, 0, 1]}},
     "position"),
    ({"pose": [1, 2, 3]}, "position [x, y, z] (m) + quaternion_xyzw"),
])
def test_bad_extrinsics(tmp_path, doc, needle):
    path = tmp_path / "ext.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(TrackingFileError, match="ext.yaml") as info:
        load_extrinsic(path)
    assert needle in str(info.value)
    with pytest.raises(TrackingFileError, match="no such extrinsic file"):
        load_extrinsic(tmp_path / "none.yaml")


GOOD = {"dictionary": "DICT_4X4_50", "objects": [
    {"name": "box", "side": 0.05, "markers": [
        {"id": 0, "position": [0, 0, 0.04]},
        {"id": 1, "position": [0.04, 0, 0], "quaternion_xyzw": [0.5, 0.5, 0.5, 0.5]}]},
    {"name": "mug", "markers": [{"id": 7, "side": 0.03}]}]}


def test_marker_map_reads_and_round_trips(tmp_path):
    mm = parse_marker_map(GOOD)
    assert [o.name for o in mm.objects] == ["box", "mug"]
    box = mm.object("box")
    assert box.markers[0].side == 0.05 and box.markers[0].quaternion_xyzw == (0, 0, 0, 1)
    # marker 1's frame: z along the object's +x, so its corners lie in the plane x = 0.04
    np.testing.assert_allclose(box.markers[1].corners()[:, 0], 0.04, atol=1e-12)
    # top-left corner: marker (−s/2, +s/2) → object (0.04, −0.025, +0.025)
    np.testing.assert_allclose(box.markers[1].corners()[0], [0.04, -0.025, 0.025], atol=1e-12)
    assert mm.by_id()[7][0] == "mug"
    save_marker_map(mm, tmp_path / "m.yaml")
    assert load_marker_map(tmp_path / "m.yaml") == mm


def _with(path: str, value):
    doc = json.loads(json.dumps(GOOD))
    target, keys = doc, path.split(".")
    for k in keys[:-1]:
        target = target[int(k)] if k.isdigit() else target[k]
    last = keys[-1]
    if value is KeyError:
        del target[last]
    else:
        target[int(last) if last.isdigit() else last] = value
    return doc


@pytest.mark.parametrize("path, value, needle", [
    ("objects.1.markers.0.id", 1, "objects[1].markers[0].id: marker 1 is already used by "
                                  "object 'box'"),
    ("dictionary", "DICT_9X9_1", "unknown ArUco dictionary 'DICT_9X9_1'; valid: "),
    ("dictionary", KeyError, "dictionary: missing; valid: "),
    ("objects.1.markers.0.side", -0.03, "objects[1].markers[0].side: a side length in metres"),
    ("objects.1.markers.0.side", 30, "0 < side ≤ 2"),
    ("objects.1.markers.0.side", KeyError, "objects[1].markers[0].side: missing"),
    ("objects.0.markers.0.position", [0, float("nan"), 0], "objects[0].markers[0].position: "
                                                           "expected a finite number"),
    ("objects.0.markers.0.position", [0, 0], "expected a list of 3 numbers"),
    ("objects.0.markers.1.quaternion_xyzw", [0.5, 0.5, 0.5, 0.6],
     "objects[0].markers[1].quaternion_xyzw: [0.5, 0.5, 0.5, 0.6]; valid: a unit quaternion"),
    ("objects.0.markers.0.id", 50, "an integer 0..49 (DICT_4X4_50 has 50 markers)"),
    ("objects.0.markers.0.colour", "red", "unknown key(s) ['colour']; valid: id, "),
    ("objects.1.name", "box", "object 'box' is listed twice"),
    ("objects.1.name", "my mug", "objects[1].name"),
    ("objects", [], "objects: expected a non-empty list"),
])
def test_bad_marker_maps_name_the_field(tmp_path, path, value, needle):
    file = tmp_path / "map.yaml"
    file.write_text(yaml.safe_dump(_with(path, value)))
    with pytest.raises(TrackingFileError) as info:
        load_marker_map(file)
    assert str(file) in str(info.value) and needle in str(info.value)
    if needle.startswith(("unknown ArUco", "dictionary:")):  # the valid names are listed
        assert "DICT_4X4_50" in str(info.value) and "DICT_APRILTAG_36h11" in str(info.value)


def test_missing_and_malformed_marker_map_files(tmp_path):
    with pytest.raises(TrackingFileError, match="no such marker map file"):
        load_marker_map(tmp_path / "none.yaml")
    (tmp_path / "bad.yaml").write_text("objects: [")
    with pytest.raises(TrackingFileError, match="not valid YAML"):
        load_marker_map(tmp_path / "bad.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(TrackingFileError, match="expected a mapping with dictionary and objects"):
        load_marker_map(tmp_path / "list.yaml")
