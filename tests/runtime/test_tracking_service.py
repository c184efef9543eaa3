"""End to end on 127.0.0.1: a rendered frame → tracker → graspdb/pose/cylinder → the grasp
service's subscriber → a client's query without an object pose → grasps placed at the
tracked pose."""

from __future__ import annotations

import time

import numpy as np
import pytest
from service_fixtures import endpoint
from tracking_scenes import CAL, DICT, camera_at, errors, pose, render

from graspdb.runtime.client import GraspClient, ServiceError
from graspdb.runtime.service import GraspService
from graspdb.runtime.session import open_session
from graspdb.runtime.tracking.estimator import Estimator
from graspdb.runtime.tracking.marker_map import parse_marker_map
from graspdb.runtime.tracking.synthetic import cube_object
from graspdb.runtime.tracking.tracker import Tracker

# the library's object is "cylinder": its markers sit on an 8 cm cube mount around its origin
MAP = parse_marker_map({"dictionary": DICT, "objects": [cube_object("cylinder", 0.08, 0.05)]})
T_OBJ = pose([0.45, -0.05, 0.80], (0, 0, 30))
T_WC = camera_at(0.55, 40, 75, target=T_OBJ[:3, 3])


def _tracked_reply(client, stamp: float, timeout: float = 10.0):
    """The first reply whose object pose is the tracked one stamped ``stamp``."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            reply = client.request("barrett", "cylinder", n=2, timeout=0.5, max_pose_age_s=60)
            if reply.object_pose.source == "tracked" and reply.object_pose.stamp == stamp:
                return reply
        except ServiceError as exc:
            if exc.code not in ("no_pose", "timeout", "no_service"):
                raise
        time.sleep(0.002)
    raise AssertionError("no reply with the tracked pose in time")


def test_frame_to_grasp_reply_through_the_service(index):
    ep = endpoint()
    service = GraspService(index, listen=[ep], summary_interval_s=0, max_pose_age_s=2.0)
    with service, open_session(connect=[ep]) as tracker_session, \
            GraspClient(connect=[ep]) as client:
        tracker = Tracker(Estimator(CAL, MAP, camera_to_world=T_WC), tracker_session)
        assert tracker.wait_for_subscribers(5.0)
        latencies = []
        for k in range(4):
            T = T_OBJ.copy()
            T[1, 3] += 0.01 * k
            frame = render({"cylinder": T}, T_WC, marker_map=MAP, seed=k)
            stamp = time.time()
            t0 = time.perf_counter()
            est = tracker.process(frame, stamp)
            assert est.poses, est.rejected
            reply = _tracked_reply(client, stamp)
            latencies.append(time.perf_counter() - t0)
            assert reply.object_pose.tracker == "aruco" and reply.frame == "world"
            t_err, r_err = errors(reply.object_pose.position, reply.object_pose.quaternion_xyzw,
                                  T)
            assert t_err < 1.0 and r_err < 0.5
            # grasps are the library's, moved to the tracked pose (within the tracking error)
            lib = service.index.libraries[("barrett", "cylinder")]
            g = reply.grasps[0]
            expected = T[:3, :3] @ lib.palm_position[g.row] + T[:3, 3]
            # the palm error is the tracking error plus the rotation error times the palm's
            # distance from the object origin (which grasp ranks first depends on the solves)
            bound = t_err * 1e-3 + np.radians(r_err) * np.linalg.norm(lib.palm_position[g.row])
            assert np.linalg.norm(g.palm_position - expected) < bound + 1e-6
        tracker.close()
    # frame → reply includes the client's polling; the first includes route set-up
    assert np.median(latencies) < 1.0, latencies
    print(f"frame → grasp reply: {[round(x * 1e3, 1) for x in latencies]} ms")


def test_no_marker_means_no_tracked_pose_for_the_service(index):
    ep = endpoint()
    with GraspService(index, listen=[ep], summary_interval_s=0), \
            open_session(connect=[ep]) as session, GraspClient(connect=[ep]) as client:
        tracker = Tracker(Estimator(CAL, MAP, camera_to_world=T_WC), session)
        assert tracker.wait_for_subscribers(5.0)
        unseen = render({"cylinder": T_OBJ}, T_WC, marker_map=MAP, hidden=range(5))
        assert tracker.process(unseen, time.time()).poses == ()
        time.sleep(0.3)
        with pytest.raises(ServiceError) as info:
            client.request("barrett", "cylinder", timeout=2.0)
        assert info.value.code == "no_pose"
        tracker.close()
