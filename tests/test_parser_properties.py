"""Property-based tests (hypothesis) of the three parsers that take untrusted documents: the
service's query, the pose message and the build spec. Whatever JSON or YAML comes in, each
either returns a valid value or raises its own error naming what was wrong — never another
exception (an OverflowError, a RecursionError, a KeyError) — and what it returns survives a
round trip."""

from __future__ import annotations

import json
import math

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from graspdb.errors import GraspdbError
from graspdb.runtime.pose_message import parse_pose
from graspdb.runtime.query import QueryError, parse_query

SETTINGS = settings(max_examples=300, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(),
                    st.integers(min_value=10 ** 300, max_value=10 ** 400), st.booleans())
scalars = st.one_of(st.none(), numbers, st.text(max_size=20))
json_values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=10), inner, max_size=5)),
    max_leaves=20)
vec3 = st.lists(numbers, min_size=0, max_size=4)
quat = st.lists(numbers, min_size=0, max_size=5)


def _dump(doc) -> str:
    # json.dumps writes NaN / Infinity, which strict parsers must refuse as well
    return json.dumps(doc)


query_docs = st.fixed_dictionaries(
    {"schema": st.sampled_from(["graspdb.query/1", "graspdb.query/2", 1])},
    optional={"frame": scalars, "n": numbers, "seed": numbers, "max_pose_age_s": numbers,
              "require_sim": scalars, "sample_budget_ms": numbers,
              "object_pose": st.one_of(json_values, st.fixed_dictionaries(
                  {"position_m": vec3, "quaternion_xyzw": quat}, optional={"stamp": numbers})),
              "palm_pose": st.one_of(json_values, st.fixed_dictionaries(
                  {"position_m": vec3, "quaternion_xyzw": quat},
                  optional={"rotation_weight_m_per_rad": numbers})),
              "support_plane": st.fixed_dictionaries(
                  {"point_m": vec3, "normal": vec3}, optional={"clearance_m": numbers}),
              "approach_cone": st.fixed_dictionaries({"axis": vec3, "half_angle_rad": numbers}),
              "bogus": scalars})


@SETTINGS
@given(query_docs)
def test_a_query_parses_or_is_refused_with_a_code(doc):
    try:
        q = parse_query(_dump(doc))
    except QueryError as exc:
        assert exc.code in ("malformed_json", "schema", "invalid_value", "too_large")
        assert len(exc.message) < 2000  # the payload is not echoed whole
        return
    again = parse_query(q.to_json())
    assert again == q
    assert 1 <= q.n <= 64
    if q.sample_budget_ms is not None:
        assert 0 <= q.sample_budget_ms <= 1000


@SETTINGS
@given(json_values)
def test_any_json_is_a_query_or_a_query_error(doc):
    with pytest.raises(QueryError) if not (isinstance(doc, dict)
                                           and doc.get("schema") == "graspdb.query/1") \
            else _maybe(QueryError):
        parse_query(_dump(doc))


class _maybe:
    """A context that lets ``exc`` through silently and no other exception."""

    def __init__(self, exc):
        self.exc = exc

    def __enter__(self):
        return self

    def __exit__(self, kind, value, tb):
        return kind is not None and issubclass(kind, self.exc)


pose_docs = st.fixed_dictionaries(
    {"schema": st.sampled_from(["graspdb.pose/1", "graspdb.pose/0"]),
     "object": st.one_of(st.text(max_size=30), st.sampled_from(["cube", "a/b", "*"])),
     "frame": scalars, "position": vec3, "quaternion_xyzw": quat, "stamp": numbers},
    optional={"source": scalars, "reprojection_error_px": numbers,
              "markers": st.one_of(json_values, st.lists(st.integers(), max_size=4))})


@SETTINGS
@given(pose_docs)
def test_a_pose_message_parses_or_says_what_is_wrong(doc):
    try:
        msg = parse_pose(_dump(doc))
    except GraspdbError:
        return
    assert all(math.isfinite(v) for v in (*msg.position, *msg.quaternion_xyzw, msg.stamp))
    assert abs(sum(v * v for v in msg.quaternion_xyzw) - 1) < 1e-9
    assert parse_pose(msg.to_json()) == msg


@SETTINGS
@given(st.fixed_dictionaries(
    {"name": scalars, "hands": st.one_of(json_values, st.just(["barrett"])),
     "objects": st.one_of(json_values, st.just(["cylinder"]))},
    optional={"mu": st.one_of(json_values, st.lists(numbers, max_size=3)),
              "weight_ratios": st.lists(numbers, max_size=3), "output": scalars,
              "starts": st.one_of(json_values, st.fixed_dictionaries({"count": numbers})),
              "validate": scalars, "gravity": vec3, "margins": json_values}))
def test_a_spec_loads_or_is_a_spec_error(tmp_path_factory, doc):
    from graspdb.builder.spec import load_spec

    path = tmp_path_factory.mktemp("spec") / "spec.yaml"
    try:
        path.write_text(yaml.safe_dump(doc))
    except (yaml.YAMLError, ValueError, OverflowError):
        return  # not a document YAML can write: nothing to read back
    try:
        spec = load_spec(path)
    except GraspdbError as exc:
        assert len(str(exc)) < 4000
        return
    assert spec.name
