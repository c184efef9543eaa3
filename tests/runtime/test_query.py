"""The query schema: defaults, round trips, normalisation, and what is refused."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from graspdb.runtime.client import make_query, query_document
from graspdb.runtime.query import MAX_N, Query, QueryError, parse_query


def test_an_empty_payload_is_the_default_query():
    assert parse_query("") == parse_query(b"  ") == Query()
    q = parse_query('{"schema": "graspdb.query/1"}')
    assert (q.object_pose, q.n, q.seed, q.frame) == (None, 1, None, "world")


def test_a_full_query_survives_to_json_and_back():
    q = make_query(([0.4, -0.1, 0.8], [0, 0, 0, 2 ** -0.5 * math.sqrt(2)]),
                   ([0.4, 0, 1.0], [1, 0, 0, 0], 0.2), ([0, 0, 0.7], [0, 0, 5], 0.01),
                   ([0, 0, -1], 1.0), n=np.int64(4), seed=np.int64(9), max_pose_age_s=0.3)
    assert q.support_plane.normal == (0.0, 0.0, 1.0)  # normalised
    assert q.palm_pose.rotation_weight == 0.2 and q.n == 4 and q.seed == 9
    assert parse_query(q.to_json()) == q
    assert json.loads(q.to_json())["schema"] == "graspdb.query/1"


def test_a_near_unit_quaternion_is_normalised():
    q = parse_query(json.dumps({"schema": "graspdb.query/1", "object_pose": {
        "position_m": [0, 0, 0], "quaternion_xyzw": [0, 0, 0, 1.0005]}}))
    assert q.object_pose.quaternion_xyzw == (0.0, 0.0, 0.0, 1.0)


@pytest.mark.parametrize("fields, needle", [
    ({"object_pose": {"position_m": [0, 0], "quaternion_xyzw": [0, 0, 0, 1]}},
     "object_pose.position_m"),
    ({"object_pose": {"position_m": [0, 0, "1"], "quaternion_xyzw": [0, 0, 0, 1]}},
     "3 finite numbers"),
    ({"object_pose": {"position_m": [0, 0, True], "quaternion_xyzw": [0, 0, 0, 1]}},
     "3 finite numbers"),
    ({"object_pose": {"position_m": [0, 0, 0]}}, "missing ['quaternion_xyzw']"),
    ({"object_pose": {"position_m": [0, 0, 0], "quaternion_xyzw": [0, 0, 0, 0.9]}},
     "its length is 0.9"),
    ({"palm_pose": {"position_m": [0, 0, 0], "quaternion_xyzw": [0, 0, 0, 1],
                    "rotation_weight_m_per_rad": -1}}, ">= 0 m/rad"),
    ({"approach_cone": {"axis": [0, 0, 1], "half_angle_rad": 0}}, "0 < angle <= pi"),
    ({"support_plane": {"point_m": [0, 0, 0], "normal": [0, 0, 1], "clearance_m": math.inf}},
     "support_plane.clearance_m"),
    ({"n": MAX_N + 1}, f"integer 1..{MAX_N}"),
    ({"n": 2.0}, "integer 1..64"),
    ({"seed": -1}, "seed"),
    ({"max_pose_age_s": 0}, "> 0 s"),
    ({"frame": ""}, "frame"),
    ({"hand": "barrett"}, "unknown fields ['hand']"),
])
def test_invalid_fields_are_named(fields, needle):
    with pytest.raises(QueryError) as e:
        parse_query(json.dumps({"schema": "graspdb.query/1", **fields}))
    assert e.value.code == "invalid_value" and needle in e.value.message, e.value.message


def test_the_client_checks_before_sending():
    with pytest.raises(QueryError, match="invalid vector"):
        query_document(object_pose=([0, 0, None], [0, 0, 0, 1]))
    with pytest.raises(QueryError, match="object_pose"):
        query_document(object_pose=[1, 2, 3])
    doc = query_document(support_plane=(np.zeros(3), np.array([0, 0, 1.0])))
    assert doc["support_plane"] == {"point_m": [0, 0, 0], "normal": [0, 0, 1],
                                    "clearance_m": 0.0}


HUGE = "9" * 400  # an integer beyond float's range: JSON allows it, float() overflows


@pytest.mark.parametrize("fields, field", [
    (f'"max_pose_age_s": {HUGE}', "max_pose_age_s"),
    (f'"object_pose": {{"position_m": [{HUGE}, 0, 0], "quaternion_xyzw": [0, 0, 0, 1]}}',
     "object_pose.position_m"),
    (f'"support_plane": {{"point_m": [0, 0, 0], "normal": [0, 0, 1], "clearance_m": {HUGE}}}',
     "support_plane.clearance_m"),
    (f'"object_pose": {{"position_m": [0, 0, 0], "quaternion_xyzw": [0, 0, 0, {HUGE}]}}',
     "object_pose.quaternion_xyzw"),
])
def test_a_400_digit_number_is_an_invalid_value_with_a_short_message(fields, field):
    with pytest.raises(QueryError) as err:
        parse_query('{"schema": "graspdb.query/1", ' + fields + "}")
    assert err.value.code == "invalid_value" and err.value.details["field"] == field
    assert HUGE not in err.value.message and len(err.value.message) < 400  # cut, not echoed


@pytest.mark.parametrize("payload, code, needle", [
    (b'{"schema": "graspdb.query/1", "frame": "' + b"w" * 70_000 + b'"}', "too_large",
     "at most 65536 bytes"),
    ("[" * 5000 + "]" * 5000, "malformed_json", "nested too deeply"),
    (b'{"schema": "graspdb.query/1", "frame": "\xff"}', "malformed_json", "UTF-8"),
    ('{"schema": "graspdb.query/1", "frame": "' + "w" * 300 + '"}', "invalid_value",
     "at most 256 characters"),
])
def test_hostile_payloads_get_a_clean_error_code(payload, code, needle):
    """Each was an internal error, a silent replacement or an echo of the whole payload."""
    with pytest.raises(QueryError) as err:
        parse_query(payload)
    assert err.value.code == code and needle in err.value.message, err.value.message
    assert len(err.value.message) < 1000
