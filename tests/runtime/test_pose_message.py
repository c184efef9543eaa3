"""The graspdb.pose/1 message and the shared zenoh configuration."""

import json
import socket
import threading

import numpy as np
import pytest

from graspdb.errors import InvalidValueError
from graspdb.runtime.pose_message import POSE_SCHEMA, make_pose, parse_pose
from graspdb.runtime.session import grasp_key, make_config, open_session, pose_key


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_round_trip_and_normalisation():
    p = make_pose("cyl", [0.4, -0.1, 0.8], 1.0004 * np.array([0, 0, 0.38268343, 0.92387953]),
                  stamp=1765700000.5, source="aruco", reprojection_error_px=0.4, markers=[3, 7])
    assert np.linalg.norm(p.quaternion_xyzw) == pytest.approx(1.0, abs=1e-15)
    back = parse_pose(p.to_json())
    assert back == p
    doc = json.loads(p.to_json())
    assert doc["schema"] == POSE_SCHEMA and doc["frame"] == "world"
    T = back.matrix()  # a rotation of 45° about z, the translation as given
    np.testing.assert_allclose(T[:3, 3], [0.4, -0.1, 0.8])
    np.testing.assert_allclose(T[:3, :3] @ [1, 0, 0], [np.sqrt(0.5), np.sqrt(0.5), 0],
                               atol=1e-6)


@pytest.mark.parametrize("change, needle", [
    ({"schema": "graspdb.pose/2"}, "valid: 'graspdb.pose/1'"),
    ({"position": [0, 0, float("nan")]}, "finite number"),
    ({"position": [0, 0]}, "a list of 3"),
    ({"quaternion_xyzw": [0, 0, 0, 2]}, "unit quaternion"),
    ({"quaternion_xyzw": [0, 0, 0, 0]}, "unit quaternion"),
    ({"object": "a/b"}, "one chunk of a zenoh key expression"),
    ({"stamp": "yesterday"}, "finite number"),
    ({"markers": ["three"]}, "integer marker ids"),
])
def test_bad_pose_messages_are_refused_with_the_reason(change, needle):
    doc = {**make_pose("cyl", [0, 0, 0], [0, 0, 0, 1], stamp=1.0).to_dict(), **change}
    with pytest.raises(InvalidValueError, match=needle):
        parse_pose(json.dumps(doc))


def test_missing_fields_and_non_json():
    with pytest.raises(InvalidValueError, match="missing"):
        parse_pose('{"schema": "graspdb.pose/1"}')
    with pytest.raises(InvalidValueError, match="JSON"):
        parse_pose(b"not json")
    with pytest.raises(InvalidValueError, match="valid: UTF-8 text"):  # not replaced silently
        parse_pose(b"\xff not json")


def test_hostile_payloads_are_refused_before_their_fields_are_read():
    good = make_pose("cyl", [0, 0, 0], [0, 0, 0, 1], stamp=1.0).to_dict()
    with pytest.raises(InvalidValueError, match="nested too deeply"):
        parse_pose("[" * 5000 + "]" * 5000)  # under the size bound, over the recursion limit
    with pytest.raises(InvalidValueError, match="at most 16384 bytes"):
        parse_pose(json.dumps({**good, "source": "x" * 20_000}))
    with pytest.raises(InvalidValueError, match="source") as err:
        parse_pose(json.dumps({**good, "source": "x" * 300}))
    assert len(str(err.value)) < 400  # the value is cut, not echoed
    with pytest.raises(InvalidValueError, match="position"):
        parse_pose(json.dumps(good).replace('"position": [0.0', '"position": [' + "9" * 400))
    assert parse_pose(json.dumps({**good, "source": "tracker"})).source == "tracker"


def test_keys_and_endpoint_validation():
    assert grasp_key("barrett", "cylinder") == "graspdb/grasp/barrett/cylinder"
    assert pose_key("duck") == "graspdb/pose/duck"
    with pytest.raises(InvalidValueError, match="key expression"):
        grasp_key("bar*", "cylinder")
    with pytest.raises(InvalidValueError, match="tcp/127.0.0.1:7447"):
        make_config(listen=["127.0.0.1:7447"])
    with pytest.raises(InvalidValueError, match="peer, client"):
        make_config(mode="router")


def test_a_pose_travels_between_two_sessions_on_localhost():
    port = _free_port()
    got, arrived = [], threading.Event()
    with open_session(listen=[f"tcp/127.0.0.1:{port}"]) as sub_session, \
            open_session(connect=[f"tcp/127.0.0.1:{port}"]) as pub_session:
        def on_pose(sample):
            got.append(parse_pose(sample.payload.to_bytes()))
            arrived.set()

        sub = sub_session.declare_subscriber(pose_key("cyl"), on_pose)
        pub = pub_session.declare_publisher(pose_key("cyl"))
        sent = make_pose("cyl", [0.1, 0.2, 0.3], [0, 0, 0, 1])
        for _ in range(50):  # the sessions need a moment to discover each other
            pub.put(sent.to_json())
            if arrived.wait(0.1):
                break
        sub.undeclare()
    assert got and got[0] == sent


def _listening() -> set[str]:
    import os

    import psutil

    return {f"{c.laddr.ip}:{c.laddr.port}" for c in psutil.Process(os.getpid()).net_connections("tcp")
            if c.status == psutil.CONN_LISTEN}


def test_sessions_listen_only_where_they_were_told(tmp_path):
    """zenoh's peer default opens tcp/[::]:0 on every interface; a client, a publisher or a
    config file without endpoints must not (issue 16)."""
    from graspdb.runtime.client import GraspClient
    from graspdb.runtime.session import listen_endpoints

    before = _listening()
    with open_session(connect=["tcp/127.0.0.1:1"]) as s:  # a publisher's session
        s.declare_publisher(pose_key("cyl")).put(make_pose("cyl", [0, 0, 0],
                                                           [0, 0, 0, 1]).to_json())
        with GraspClient(connect=["tcp/127.0.0.1:1"]):
            assert _listening() == before
    empty = tmp_path / "empty.json5"
    empty.write_text("{}")
    assert listen_endpoints(make_config(config_file=empty)) == []
    assert listen_endpoints(make_config(config_file=empty,
                                        default_listen=["tcp/127.0.0.1:7447"])) == [
        "tcp/127.0.0.1:7447"]
    own = tmp_path / "own.json5"
    own.write_text('{listen: {endpoints: ["tcp/127.0.0.1:7450"]}}')
    assert listen_endpoints(make_config(config_file=own, default_listen=["tcp/x:1"])) == [
        "tcp/127.0.0.1:7450"]
    port = socket.socket()
    port.bind(("127.0.0.1", 0))
    ep = f"tcp/127.0.0.1:{port.getsockname()[1]}"
    port.close()
    with open_session(listen=[ep]):
        assert _listening() - before == {ep.removeprefix("tcp/")}


def test_the_frame_a_pose_was_measured_in_round_trips_and_is_checked():
    from graspdb.errors import InvalidValueError
    from graspdb.runtime.pose_message import make_pose, parse_pose

    msg = make_pose("cube", [0, 0, 0.1], [0, 0, 0, 1], stamp=5.0, frame_index=41,
                    image="frame_0041.png")
    back = parse_pose(msg.to_json())
    assert back == msg and back.frame_index == 41 and back.image == "frame_0041.png"
    assert "frame_index" not in make_pose("cube", [0, 0, 0], [0, 0, 0, 1]).to_dict()
    for bad in (-1, True, 1.5, 2 ** 64, "3"):
        with pytest.raises(InvalidValueError, match="frame_index"):
            make_pose("cube", [0, 0, 0], [0, 0, 0, 1], frame_index=bad)
    with pytest.raises(InvalidValueError, match="image"):
        make_pose("cube", [0, 0, 0], [0, 0, 0, 1], image="x" * 5000)
