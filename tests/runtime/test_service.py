"""The service over real zenoh sessions on 127.0.0.1 (peer mode, no multicast scouting):
round trips, tracked poses, and an error reply for each bad input — with the service still
answering the next good query."""

from __future__ import annotations

import json
import logging
import math
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from service_fixtures import endpoint

from graspdb.runtime.client import GraspClient, ServiceError
from graspdb.runtime.pose_message import make_pose
from graspdb.runtime.query import QueryError
from graspdb.runtime.service import GraspService
from graspdb.runtime.session import open_session, pose_key

POSE = ([0.4, -0.1, 0.82], [0.0, 0.0, 0.3826834, 0.9238795])
GOOD = json.dumps({"schema": "graspdb.query/1", "object_pose": {
    "position_m": POSE[0], "quaternion_xyzw": POSE[1]}})


def wait_until(predicate, timeout: float = 10.0):
    """Poll ``predicate`` until it returns a truthy value (zenoh routes take a moment)."""
    end = time.monotonic() + timeout
    while True:
        try:
            value = predicate()
            if value:
                return value
        except ServiceError as exc:
            if exc.code not in ("timeout", "no_service") or time.monotonic() > end:
                raise
        if time.monotonic() > end:
            raise AssertionError("condition not met in time")
        time.sleep(0.05)


@pytest.fixture(scope="module")
def running(index):
    ep = endpoint()
    service = GraspService(index, listen=[ep], summary_interval_s=0, max_pose_age_s=0.5)
    with service:
        with GraspClient(connect=[ep]) as client:
            wait_until(lambda: client.request("barrett", "cylinder", POSE, timeout=0.5))
            yield service, client


def test_round_trip_in_one_process(running, index):
    service, client = running
    reply = client.request("barrett", "cylinder", object_pose=POSE, n=2,
                           support_plane=([0, 0, 0.70], [0, 0, 1]))
    assert reply.hand == "barrett" and reply.object == "cylinder" and reply.frame == "world"
    assert reply.object_pose.source == "query" and reply.object_pose.age_s is None
    # how many grasps survive the table depends on which the solver found: count them
    assert reply.n_feasible >= 1 and len(reply.grasps) == min(2, reply.n_feasible)
    assert reply.n_stored == index.libraries[("barrett", "cylinder")].n_grasps
    assert 0 < reply.server_time_us < 1e5
    g = reply.grasps[0]
    assert g.origin == "stored-verified" and g.log_likelihood is not None
    lib = index.libraries[("barrett", "cylinder")]
    rot = Rotation.from_quat(POSE[1])
    np.testing.assert_allclose(g.fingertip_positions,
                               rot.apply(np.array(lib.contact_points[g.row])) + POSE[0], atol=1e-11)
    np.testing.assert_allclose(g.fingertip_forces, rot.apply(np.array(lib.contact_forces[g.row])),
                               atol=1e-11)
    T = g.palm_matrix()
    np.testing.assert_allclose(T[:3, 3], g.palm_position)
    assert set(g.joint_positions) == set(lib.joint_names)
    assert g.plane_clearance >= 0 and g.palm_distance is None


def test_tracked_pose_is_used_with_its_age_and_refused_when_stale(running, caplog):
    service, client = running
    session = client.session
    pub = session.declare_publisher(pose_key("cylinder"))
    try:
        pub.put(make_pose("cylinder", [1.0, 2.0, 3.0], [0, 0, 0, 1], source="test").to_json())
        reply = wait_until(lambda: _tracked(client))
        assert reply.object_pose.source == "tracked" and reply.object_pose.tracker == "test"
        assert 0 <= reply.object_pose.age_s < 0.5
        assert reply.object_pose.position == (1.0, 2.0, 3.0)
        lib = service.index.libraries[("barrett", "cylinder")]
        np.testing.assert_allclose(reply.grasps[0].palm_position,
                                   lib.palm_position[reply.grasps[0].row] + [1, 2, 3], atol=1e-11)
        # a malformed pose message is logged and ignored; the last good pose stays
        bad = service.stats.summary()["bad_pose_messages"]
        with caplog.at_level(logging.WARNING, logger="graspdb.service"):
            pub.put('{"schema": "graspdb.pose/1", "object": "cylinder"}')
            wait_until(lambda: service.stats.summary()["bad_pose_messages"] > bad)
        assert any("ignored pose message on graspdb/pose/cylinder" in r.getMessage()
                   for r in caplog.records)
        assert client.request("barrett", "cylinder").object_pose.position == (1.0, 2.0, 3.0)
        # stale: older than --max-pose-age (0.5 s here)
        pub.put(make_pose("cylinder", [1, 2, 3], [0, 0, 0, 1], stamp=time.time() - 5).to_json())
        err = wait_until(lambda: _error(client, "barrett", "cylinder"))
        assert err.code == "stale_pose" and "limit is 0.5 s" in err.message
        assert 4.9 < err.details["age_s"] < 10
        # the query may allow an older pose
        assert client.request("barrett", "cylinder", max_pose_age_s=60).object_pose.age_s > 4.9
        # a query pose wins over the tracked one
        assert client.request("barrett", "cylinder", POSE).object_pose.source == "query"
    finally:
        pub.undeclare()


def _tracked(client):
    try:
        return client.request("barrett", "cylinder", timeout=0.5)
    except ServiceError as exc:
        if exc.code in ("no_pose", "timeout", "no_service"):
            return None
        raise


def _error(client, hand, obj):
    try:
        client.request(hand, obj, timeout=0.5)
    except ServiceError as exc:
        return exc if exc.code not in ("timeout", "no_service") else None
    return None


NAN_POSE = '{"schema": "graspdb.query/1", "object_pose": {"position_m": [0, 0, 0], ' \
           '"quaternion_xyzw": [NaN, 0, 0, 1]}}'
BAD = [
    ("barrett", "cylinder", "{not json", "malformed_json", "not valid JSON"),
    ("barrett", "cylinder", "[1, 2]", "malformed_json", "JSON list"),
    ("barrett", "cylinder", '{"schema": "graspdb.query/2"}', "schema", "graspdb.query/1"),
    ("barrett", "cylinder", '{"n": 1}', "schema", "query schema None"),
    ("barrett", "cylinder", NAN_POSE, "invalid_value", "object_pose.quaternion_xyzw"),
    ("barrett", "cylinder", GOOD.replace("0.9238795", "0.5"), "invalid_value", "unit quaternion"),
    ("barrett", "cylinder", GOOD.replace('"object_pose"', '"n": 0, "object_pose"'),
     "invalid_value", "integer 1..64"),
    ("barrett", "cylinder", GOOD.replace('"object_pose"', '"support_plan": {}, "object_pose"'),
     "invalid_value", "unknown fields ['support_plan']"),
    ("barrett", "cylinder", GOOD.replace('"object_pose"', '"approach_cone": {"axis": [0, 0, 0],'
                                         ' "half_angle_rad": 1}, "object_pose"'),
     "invalid_value", "non-zero direction"),
    ("shadow", "cylinder", GOOD, "unknown_library", "barrett/cylinder, barrett/cylinder_b"),
    ("barrett", "mug", GOOD, "unknown_library", "unknown hand/object 'barrett/mug'"),
    ("barrett", "cylinder_b", "", "no_pose", "no tracked pose of 'cylinder_b'"),
    ("barrett", "cylinder", GOOD.replace('"object_pose"', '"support_plane": {"point_m": '
                                         '[0, 0, 2], "normal": [0, 0, 1]}, "object_pose"'),
     "no_feasible_grasp", "support_plane removes"),
]


@pytest.mark.parametrize("hand, obj, payload, code, needle", BAD,
                         ids=[b[3] + "-" + str(i) for i, b in enumerate(BAD)])
def test_bad_input_gets_an_error_reply_and_the_service_keeps_serving(running, hand, obj,
                                                                     payload, code, needle):
    service, client = running
    with pytest.raises(ServiceError) as info:
        client.request_text(hand, obj, payload)
    assert info.value.code == code and needle in info.value.message, info.value
    if code == "unknown_library":
        assert info.value.details["known"] == ["barrett/cylinder", "barrett/cylinder_b"]
    if code == "no_feasible_grasp":
        n = service.index.libraries[("barrett", "cylinder")].n_grasps
        assert info.value.details["removed"] == {"support_plane": n}
    assert len(client.request("barrett", "cylinder", POSE).grasps) == 1


def test_a_wildcard_query_lists_the_libraries(running):
    _, client = running
    replies = list(client.session.get("graspdb/grasp/**", payload=GOOD, timeout=1.0))
    assert len(replies) == 1 and replies[0].err is not None
    doc = json.loads(replies[0].err.payload.to_string())
    assert doc["error"]["code"] == "unknown_library"
    assert doc["error"]["known"] == ["barrett/cylinder", "barrett/cylinder_b"]


def test_the_client_refuses_what_the_service_would_before_sending(running):
    _, client = running
    with pytest.raises(QueryError, match="unit quaternion"):
        client.request("barrett", "cylinder", ([0, 0, 0], [0, 0, 0, 2]))
    with pytest.raises(QueryError, match="half_angle_rad"):
        client.request("barrett", "cylinder", POSE, approach_cone=([0, 0, 1], 4.0))
    with pytest.raises(QueryError, match="finite"):
        client.request("barrett", "cylinder", ([0, math.nan, 0], [0, 0, 0, 1]))


def test_no_service_says_so_and_when_to_retry():
    """Nothing serves the key: zenoh ends the get at once. The client says that (not a
    timeout it never waited for) and gives a retry interval, so a controller does not spin."""
    with GraspClient(connect=[endpoint()]) as client:
        t0 = time.monotonic()
        with pytest.raises(ServiceError, match="no grasp service answers on graspdb/grasp/"
                                               "barrett/cylinder") as e:
            client.request("barrett", "cylinder", POSE, timeout=2.0)
        assert time.monotonic() - t0 < 1.0
    assert e.value.code == "no_service" and e.value.details["retry_after_s"] == 1.0
    assert "Retry in 1 s" in e.value.message


def test_statistics_and_summary_log(index, caplog):
    service = GraspService(index, summary_interval_s=0)
    for _ in range(20):
        service.handle("graspdb/grasp/barrett/cylinder", GOOD)
    service.handle("graspdb/grasp/barrett/cylinder", "{")
    s = service.stats.summary()
    assert s["queries"] == 21 and s["errors"] == {"malformed_json": 1}
    assert 0 < s["p50_us"] <= s["p99_us"]
    with caplog.at_level(logging.INFO, logger="graspdb.service"):
        service._log_summary()
    line = caplog.records[-1].getMessage()
    assert "21 queries (1 errors, malformed_json 1)" in line and "p99" in line
    assert service.stats.summary()["queries"] == 0  # the summary starts a new interval


def test_one_debug_line_per_query(index, caplog):
    service = GraspService(index, summary_interval_s=0)
    with caplog.at_level(logging.DEBUG, logger="graspdb.service"):
        service.handle("graspdb/grasp/barrett/cylinder", GOOD)
        service.handle("graspdb/grasp/barrett/nope", GOOD)
    lines = [r.getMessage() for r in caplog.records if r.levelno == logging.DEBUG]
    assert len(lines) == 2 and ": ok, " in lines[0] and "error unknown_library" in lines[1]


def test_a_session_given_to_the_service_stays_open(index):
    ep = endpoint()
    session = open_session(listen=[ep])
    try:
        with GraspService(index, session=session, summary_interval_s=0):
            pass
        assert not session.is_closed()
    finally:
        session.close()


def test_concurrent_queries_and_pose_updates(index):
    import threading

    service = GraspService(index, summary_interval_s=0)
    results = []

    def ask():
        for _ in range(100):
            ok, text = service.handle("graspdb/grasp/barrett/cylinder", "")
            results.append(ok or json.loads(text)["error"]["code"])

    def track():
        for k in range(300):
            service.set_pose(make_pose("cylinder", [k * 1e-3, 0, 0], [0, 0, 0, 1]))

    service.set_pose(make_pose("cylinder", [0, 0, 0], [0, 0, 0, 1]))
    threads = [threading.Thread(target=ask) for _ in range(4)] + [threading.Thread(target=track)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results.count(True) == 400
    assert service.stats.summary()["queries"] == 400


def test_a_bug_is_an_internal_error_reply_not_a_dead_service(index, monkeypatch, caplog):
    import graspdb.runtime.service as service_module

    service = GraspService(index, summary_interval_s=0)
    real = service_module.select
    monkeypatch.setattr(service_module, "select", lambda *a: 1 / 0)
    with caplog.at_level(logging.ERROR, logger="graspdb.service"):
        ok, text = service.handle("graspdb/grasp/barrett/cylinder", GOOD)
    assert not ok and json.loads(text)["error"]["code"] == "internal"
    assert "ZeroDivisionError" in json.loads(text)["error"]["message"]
    assert any(r.exc_info for r in caplog.records)  # the traceback is logged
    monkeypatch.setattr(service_module, "select", real)
    assert service.handle("graspdb/grasp/barrett/cylinder", GOOD)[0]


def test_endpoints_from_a_zenoh_config_file(index, tmp_path):
    ep = endpoint()
    config = tmp_path / "zenoh.json5"
    config.write_text('{ // listen where the file says\n  listen: { endpoints: ["%s"] },\n}\n'
                      % ep)
    with GraspService(index, config_file=config, summary_interval_s=0):
        with GraspClient(connect=[ep]) as client:
            reply = wait_until(lambda: client.request("barrett", "cylinder", POSE, timeout=0.5))
    assert reply.grasps


class _Sample:
    """What zenoh hands a subscriber: a key expression and a payload."""

    def __init__(self, key: str, payload: str):
        self.key_expr, self._payload = key, payload.encode()

    @property
    def payload(self):
        return self

    def to_bytes(self) -> bytes:
        return self._payload


def test_poses_of_objects_not_served_are_ignored_and_the_table_stays_bounded(index):
    svc = GraspService(index, summary_interval_s=0)
    try:
        for i in range(3000):  # a flood of names (issue 16: 20,000 names grew it by 21 MB)
            name = f"spoof{i}"
            svc._on_pose(_Sample(pose_key(name), make_pose(name, [0, 0, 0], [0, 0, 0, 1],
                                                           source="flood").to_json()))
        assert svc._poses == {} and svc.stats.summary()["bad_pose_messages"] == 3000
        assert len(svc._warned) <= 1024
        svc._on_pose(_Sample(pose_key("cylinder"), make_pose(
            "cylinder", [1, 0, 0], [0, 0, 0, 1], source="tracker").to_json()))
        assert list(svc._poses) == ["cylinder"]
        # deep nesting and 400-digit numbers are counted and ignored, not raised
        svc._on_pose(_Sample(pose_key("cylinder"), "[" * 5000 + "]" * 5000))
        svc._on_pose(_Sample(pose_key("cylinder"), make_pose(
            "cylinder", [1, 0, 0], [0, 0, 0, 1]).to_json().replace("1.0, 0.0, 0.0", "9" * 400
                                                                 + ", 0.0, 0.0")))
        assert svc.stats.summary()["bad_pose_messages"] == 3002
        assert svc._poses["cylinder"].position == (1.0, 0.0, 0.0)
    finally:
        svc.stop()
