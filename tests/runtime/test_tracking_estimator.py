"""Poses from frames rendered at known poses (runtime/tracking/synthetic.py: each marker's
corners projected with the camera model and its image warped in, anti-aliased, with 2 grey
levels of noise).

Measured: the object-origin position error (mm, world frame) and the angle of the rotation
between estimated and true orientation (degrees). The bar asked for is 2 mm and 1° at 0.5 m;
asserted here is 1 mm and 0.5° (the worst of the 60 views below is ≈ 0.5 mm and 0.3°).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from tracking_scenes import CAL, CAL_DISTORTED, MAP, MAP_DOC, camera_at, errors, pose, render

from graspdb.errors import InvalidValueError, UnknownNameError
from graspdb.runtime.tracking.estimator import Estimator, EstimatorConfig
from graspdb.runtime.tracking.marker_map import parse_marker_map
from graspdb.runtime.tracking.smoothing import PoseSmoother, lag_frames, slerp
from graspdb.runtime.tracking.synthetic import project

CUBE = pose([0.03, -0.02, 0.01], (5, -3, 40))  # object → world
MM, DEG = 1.0, 0.5


def _estimate(image, T_world_camera, cal=CAL, marker_map=MAP, **config):
    est = Estimator(cal, marker_map, EstimatorConfig(**config), T_world_camera)
    return est.estimate(image, stamp=100.0)


def _only(frame, obj):
    poses = [p for p in frame.poses if p.object == obj]
    assert len(poses) == 1, (frame.rejected, frame.detected_ids)
    return poses[0]


@pytest.mark.parametrize("cal", [CAL, CAL_DISTORTED], ids=["pinhole", "distorted"])
def test_cube_pose_at_half_a_metre_from_60_directions(cal):
    worst = np.zeros(2)
    for elevation in (15, 30, 45, 60, 75):
        for azimuth in range(0, 360, 30):
            T_wc = camera_at(0.5, elevation, azimuth, target=CUBE[:3, 3])
            frame = _estimate(render({"cube": CUBE}, T_wc, cal, seed=elevation + azimuth), T_wc,
                              cal)
            p = _only(frame, "cube")
            worst = np.maximum(worst, errors(p.position, p.quaternion_xyzw, CUBE))
            assert p.reprojection_error_px < 0.5 and len(p.markers) >= 1
            assert frame.stamp == 100.0
    assert worst[0] <= MM and worst[1] <= DEG, worst


def test_plate_tilted_0_to_60_degrees_and_the_camera_frame_pose():
    for tilt in (0, 20, 40, 60):
        T_wc = camera_at(0.5, 90 - tilt, 30)
        T = pose([0.0, 0.01, 0.0], (0, 0, 15))
        p = _only(_estimate(render({"plate": T}, T_wc), T_wc), "plate")
        t, r = errors(p.position, p.quaternion_xyzw, T)
        assert t <= MM and r <= DEG and p.markers == (10, 11)
        tc, rc = errors(p.camera_position, p.camera_quaternion_xyzw, np.linalg.inv(T_wc) @ T)
        assert tc == pytest.approx(t, abs=1e-6) and rc == pytest.approx(r, abs=1e-6)


def test_two_objects_in_one_frame_and_an_unmapped_marker():
    T_wc = camera_at(0.6, 40, 20)
    plate = pose([-0.05, 0.12, 0.0], (0, 0, -20))
    extra = MAP_DOC | {"objects": MAP_DOC["objects"] + [
        {"name": "stray", "markers": [{"id": 30, "side": 0.04, "position": [0, 0, 0]}]}]}
    scene = parse_marker_map(extra)  # renders marker 30 too; the estimator's map lacks it
    image = render({"cube": CUBE, "plate": plate, "stray": pose([0.1, -0.12, 0.0])}, T_wc,
                   marker_map=scene)
    frame = _estimate(image, T_wc)
    for obj, T in (("cube", CUBE), ("plate", plate)):
        p = _only(frame, obj)
        t, r = errors(p.position, p.quaternion_xyzw, T)
        assert t <= MM and r <= DEG
    assert frame.unknown_ids == (30,) and 30 in frame.detected_ids


def test_a_painted_over_marker_leaves_the_pose_to_the_others():
    T_wc = camera_at(0.5, 40, 60, target=CUBE[:3, 3])
    image = render({"cube": CUBE}, T_wc)
    seen = _only(_estimate(image, T_wc), "cube").markers
    assert len(seen) >= 2
    victim = seen[0]
    T_cm = np.linalg.inv(T_wc) @ CUBE @ MAP.by_id()[victim][1].to_object()
    quad = project(CAL, np.array([[-1, 1, 0], [1, 1, 0], [1, -1, 0], [-1, -1, 0]]) * 0.03
                   @ T_cm[:3, :3].T + T_cm[:3, 3])  # the marker and some of its white margin
    cv2.fillConvexPoly(image, np.round(quad).astype(np.int32), 90)  # a grey thumb
    p = _only(_estimate(image, T_wc), "cube")
    assert victim not in p.markers and set(p.markers) == set(seen) - {victim}
    t, r = errors(p.position, p.quaternion_xyzw, CUBE)
    assert t <= MM and r <= DEG


def test_a_single_visible_marker_is_enough():
    T_wc = camera_at(0.5, 60, 10)
    T = pose([0.0, 0.0, 0.0], (0, 0, 30))
    p = _only(_estimate(render({"plate": T}, T_wc, hidden=(11,)), T_wc), "plate")
    assert p.markers == (10,)
    t, r = errors(p.position, p.quaternion_xyzw, T)
    assert t <= MM and r <= DEG


def test_no_marker_no_pose_even_after_a_pose():
    T_wc = camera_at(0.5, 40, 60, target=CUBE[:3, 3])
    est = Estimator(CAL, MAP, EstimatorConfig(smoothing=0.5), T_wc)
    assert _only(est.estimate(render({"cube": CUBE}, T_wc), 1.0), "cube")
    empty = est.estimate(np.full((480, 640), 200, np.uint8), 1.033)
    assert empty.poses == () and empty.rejected == () and empty.detected_ids == ()
    hidden = est.estimate(render({"cube": CUBE}, T_wc, hidden=range(5)), 1.066)
    assert hidden.poses == ()


def test_poses_above_the_reprojection_limit_are_rejected():
    # the map says marker 11 sits 2 cm further out than it does (it slid on the object)
    doc = {**MAP_DOC, "objects": [MAP_DOC["objects"][0], {"name": "plate", "markers": [
        {"id": 10, "side": 0.04, "position": [-0.03, 0, 0]},
        {"id": 11, "side": 0.04, "position": [0.05, 0, 0]}]}]}
    T_wc = camera_at(0.5, 60, 30)
    image = render({"plate": pose([0, 0, 0])}, T_wc)
    frame = _estimate(image, T_wc, marker_map=parse_marker_map(doc))
    assert frame.poses == ()
    (r,) = frame.rejected
    assert r.object == "plate" and r.markers == (10, 11) and r.reprojection_error_px > 2.0
    assert "reprojection error" in r.reason and "> 2 px" in r.reason
    loose = _estimate(image, T_wc, marker_map=parse_marker_map(doc),
                      max_reprojection_error_px=100.0)
    assert _only(loose, "plate").reprojection_error_px == pytest.approx(r.reprojection_error_px)


def test_a_marker_that_moved_is_outvoted_by_the_others():
    doc = {**MAP_DOC, "objects": [MAP_DOC["objects"][0] | {"markers": [
        m | ({"position": [0.04, 0.012, 0.0]} if m["id"] == 0 else {})  # marker 0: 12 mm off
        for m in MAP_DOC["objects"][0]["markers"]]}, MAP_DOC["objects"][1]]}
    T_wc = camera_at(0.5, 35, 85, target=CUBE[:3, 3])  # markers 0, 2, 4 all 55° off face-on
    frame = _estimate(render({"cube": CUBE}, T_wc), T_wc, marker_map=parse_marker_map(doc))
    p = _only(frame, "cube")
    assert p.dropped == (0,) and 0 not in p.markers and len(p.markers) == 2
    t, r = errors(p.position, p.quaternion_xyzw, CUBE)
    assert t <= MM and r <= DEG


def test_a_repeated_marker_id_is_not_trusted():
    T_wc = camera_at(0.5, 90, 0)
    twin = parse_marker_map({"dictionary": "DICT_4X4_50", "objects": [
        {"name": "a", "markers": [{"id": 10, "side": 0.04, "position": [-0.06, 0, 0]}]},
        {"name": "b", "markers": [{"id": 20, "side": 0.04, "position": [0.06, 0, 0]}]}]})
    image = render({"a": pose([0, 0, 0])}, T_wc, marker_map=twin)
    image2 = render({"a": pose([0.12, 0.05, 0])}, T_wc, marker_map=twin)
    both = np.minimum(image, image2)  # two copies of marker 10 in one frame
    frame = _estimate(both, T_wc)
    assert frame.poses == () and frame.rejected[0].object == "plate"
    assert "more than once" in frame.rejected[0].reason


def test_smoothing_lags_a_constant_motion_by_its_stated_frames():
    sm = PoseSmoother(alpha=0.25, reset_s=0.5)
    q = np.array([0, 0, 0, 1.0])
    for k in range(60):  # 1 mm per frame at 30 Hz
        p, _, smoothed = sm.update("cube", [0.001 * k, 0, 0], q, k / 30)
    assert smoothed and 0.059 - p[0] == pytest.approx(0.001 * lag_frames(0.25), rel=1e-3)
    assert lag_frames(0.5) == 1.0
    p, _, smoothed = sm.update("cube", [1.0, 0, 0], q, 59 / 30 + 0.6)  # after a gap: restart
    assert not smoothed and p[0] == 1.0
    q90 = np.array([0, 0, np.sqrt(0.5), np.sqrt(0.5)])
    np.testing.assert_allclose(slerp(q, q90, 0.5), [0, 0, np.sin(np.pi / 8), np.cos(np.pi / 8)])
    np.testing.assert_allclose(slerp(q, -q90, 0.5), slerp(q, q90, 0.5))  # the short way


def test_smoothed_estimates_follow_frames():
    T_wc = camera_at(0.5, 40, 60, target=CUBE[:3, 3])
    est = Estimator(CAL, MAP, EstimatorConfig(smoothing=0.5), T_wc)
    moved = CUBE.copy()
    moved[0, 3] += 0.01
    first = _only(est.estimate(render({"cube": CUBE}, T_wc), 0.0), "cube")
    second = _only(est.estimate(render({"cube": moved}, T_wc), 1 / 30), "cube")
    assert not first.smoothed and second.smoothed
    assert second.position[0] == pytest.approx(CUBE[0, 3] + 0.005, abs=5e-4)  # halfway


def test_wrong_frame_size_and_bad_settings():
    est = Estimator(CAL, MAP)
    with pytest.raises(InvalidValueError, match="640x480, the size the camera was calibrated"):
        est.estimate(np.zeros((720, 1280), np.uint8))
    with pytest.raises(InvalidValueError, match="max reprojection error"):
        EstimatorConfig(max_reprojection_error_px=0)
    with pytest.raises(InvalidValueError, match="smoothing"):
        EstimatorConfig(smoothing=1.5)
    with pytest.raises(UnknownNameError, match="valid: apriltag, contour, edges, none, subpix"):
        EstimatorConfig(corner_refinement="magic")
