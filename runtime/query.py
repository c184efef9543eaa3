"""The grasp query (schema ``graspdb.query/1``): what a motion controller asks for.

One JSON object, UTF-8, sent as the payload of a zenoh get on ``graspdb/grasp/<hand>/<object>``
(docs/service.md has the full description and examples). Every field is optional except
``schema``; an empty payload means ``{"schema": "graspdb.query/1"}`` (tracked pose, one grasp).
Every spatial field is in the query's ``frame`` (default ``"world"``), SI units, quaternions
x y z w (scalar last). Unknown fields are refused, so that a misspelt constraint is not
silently ignored.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from graspdb.errors import GraspdbError, InvalidValueError
from graspdb.validation import (PayloadError, decode_json, finite_number, finite_vector,
                                short_name, unit_quaternion)

QUERY_SCHEMA = "graspdb.query/1"
REPLY_SCHEMA = "graspdb.reply/1"
#: palm-pose distance = ‖Δp‖ + w·angle: 1 rad of palm rotation weighs like 0.1 m of travel
DEFAULT_ROTATION_WEIGHT = 0.1  # m / rad
MAX_N = 64
MAX_QUERY_BYTES = 64 * 1024  # a query is well under 1 KiB; more is a mistake or an attack
_FIELDS = ("schema", "frame", "object_pose", "palm_pose", "support_plane", "approach_cone",
           "n", "seed", "max_pose_age_s", "require_sim", "sample_budget_ms")
MAX_SAMPLE_BUDGET_MS = 1000.0  # a controller that waits longer wants the builder, not this


class QueryError(GraspdbError):
    """A query the service refuses; becomes an error reply ``{"error": {code, message, …}}``.

    code: malformed_json, too_large, schema, invalid_value, unknown_library, no_pose, stale_pose,
    not_validated, no_feasible_grasp, internal.
    """

    def __init__(self, code: str, message: str, **details):
        self.code, self.message, self.details = code, message, details
        super().__init__(message)

    def to_json(self) -> str:
        return json.dumps({"schema": REPLY_SCHEMA,
                           "error": {"code": self.code, "message": self.message,
                                     **self.details}})


def _invalid(exc: InvalidValueError) -> QueryError:
    return QueryError("invalid_value", str(exc), field=exc.field)


def _direction(value, name: str) -> tuple[float, float, float]:
    v = finite_vector(value, name)
    norm = math.sqrt(sum(x * x for x in v))
    if norm < 1e-9:
        raise InvalidValueError(name, list(v), "a non-zero direction (it is normalised)")
    return tuple(x / norm for x in v)


def _fields(doc, name: str, allowed: tuple[str, ...], required: tuple[str, ...]) -> dict:
    if not isinstance(doc, dict):
        raise InvalidValueError(name, doc, f"an object with {', '.join(allowed)}")
    unknown = sorted(set(doc) - set(allowed))
    missing = [k for k in required if k not in doc]
    if unknown or missing:
        raise InvalidValueError(name, f"unknown fields {unknown}" if unknown else
                                f"missing {missing}", f"fields {', '.join(allowed)} "
                                f"({', '.join(required)} required)")
    return doc


@dataclass(frozen=True)
class Pose:
    """A rigid pose in the query's frame: position (3,) m, unit quaternion x y z w.

    For ``object_pose``: object frame → query frame; ``stamp`` (s, Unix epoch) optional, when
    it was measured (the reply then reports its age)."""

    position: tuple[float, float, float]
    quaternion_xyzw: tuple[float, float, float, float]
    stamp: float | None = None

    @classmethod
    def parse(cls, doc, name: str) -> Pose:
        d = _fields(doc, name, ("position_m", "quaternion_xyzw", "stamp"),
                    ("position_m", "quaternion_xyzw"))
        stamp = None if d.get("stamp") is None else finite_number(d["stamp"], f"{name}.stamp")
        return cls(finite_vector(d["position_m"], f"{name}.position_m"),
                   unit_quaternion(d["quaternion_xyzw"], f"{name}.quaternion_xyzw"), stamp)

    def to_dict(self) -> dict:
        d = {"position_m": list(self.position), "quaternion_xyzw": list(self.quaternion_xyzw)}
        return d if self.stamp is None else {**d, "stamp": self.stamp}


@dataclass(frozen=True)
class PalmTarget:
    """The hand's current palm pose (palm frame → query frame): prefer the grasp nearest to it
    by ‖Δp‖ (m) + rotation_weight · angle (rad)."""

    position: tuple[float, float, float]
    quaternion_xyzw: tuple[float, float, float, float]
    rotation_weight: float = DEFAULT_ROTATION_WEIGHT  # m / rad

    @classmethod
    def parse(cls, doc) -> PalmTarget:
        d = _fields(doc, "palm_pose", ("position_m", "quaternion_xyzw",
                                       "rotation_weight_m_per_rad"),
                    ("position_m", "quaternion_xyzw"))
        w = finite_number(d.get("rotation_weight_m_per_rad", DEFAULT_ROTATION_WEIGHT),
                    "palm_pose.rotation_weight_m_per_rad")
        if w < 0:
            raise InvalidValueError("palm_pose.rotation_weight_m_per_rad", w, ">= 0 m/rad")
        return cls(finite_vector(d["position_m"], "palm_pose.position_m"),
                   unit_quaternion(d["quaternion_xyzw"], "palm_pose.quaternion_xyzw"), w)

    def to_dict(self) -> dict:
        return {"position_m": list(self.position), "quaternion_xyzw": list(self.quaternion_xyzw),
                "rotation_weight_m_per_rad": self.rotation_weight}


@dataclass(frozen=True)
class SupportPlane:
    """A plane (point m, unit normal towards the free side) every hand point must stay above:
    palm origin, contact points and collision spheres (surface, not centre), by clearance m."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    clearance: float = 0.0  # m

    @classmethod
    def parse(cls, doc) -> SupportPlane:
        d = _fields(doc, "support_plane", ("point_m", "normal", "clearance_m"),
                    ("point_m", "normal"))
        return cls(finite_vector(d["point_m"], "support_plane.point_m"),
                   _direction(d["normal"], "support_plane.normal"),
                   finite_number(d.get("clearance_m", 0.0), "support_plane.clearance_m"))

    def to_dict(self) -> dict:
        return {"point_m": list(self.point), "normal": list(self.normal),
                "clearance_m": self.clearance}


@dataclass(frozen=True)
class ApproachCone:
    """Allowed approach directions: the palm normal (out of the palm, towards the object),
    rotated into the query frame, within half_angle (rad) of the unit axis."""

    axis: tuple[float, float, float]
    half_angle: float  # rad, in (0, π]

    @classmethod
    def parse(cls, doc) -> ApproachCone:
        d = _fields(doc, "approach_cone", ("axis", "half_angle_rad"), ("axis", "half_angle_rad"))
        half = finite_number(d["half_angle_rad"], "approach_cone.half_angle_rad")
        if not 0 < half <= math.pi:
            raise InvalidValueError("approach_cone.half_angle_rad", half, "0 < angle <= pi rad")
        return cls(_direction(d["axis"], "approach_cone.axis"), half)

    def to_dict(self) -> dict:
        return {"axis": list(self.axis), "half_angle_rad": self.half_angle}


@dataclass(frozen=True)
class Query:
    """A parsed, validated query. object_pose None: use the latest tracked pose."""

    object_pose: Pose | None = None
    palm_pose: PalmTarget | None = None
    support_plane: SupportPlane | None = None
    approach_cone: ApproachCone | None = None
    n: int = 1
    seed: int | None = None
    frame: str = "world"
    max_pose_age_s: float | None = None  # None: the service's --max-pose-age
    require_sim: bool = False  # only grasps that held in the physics test in every direction
    # ms the service may spend sampling new grasps near palm_pose (runtime/sampler.py);
    # None: the service's --sample-budget-ms; 0: stored grasps only
    sample_budget_ms: float | None = None

    def __post_init__(self) -> None:
        if type(self.n) is not int or not 1 <= self.n <= MAX_N:
            raise InvalidValueError("n", self.n, f"an integer 1..{MAX_N}")
        if self.seed is not None and (type(self.seed) is not int or
                                      not 0 <= self.seed < 2 ** 63):
            raise InvalidValueError("seed", self.seed, "null or an integer 0..2^63-1")
        short_name(self.frame, "frame")
        if self.max_pose_age_s is not None and not self.max_pose_age_s > 0:
            raise InvalidValueError("max_pose_age_s", self.max_pose_age_s, "> 0 s or null")
        if not isinstance(self.require_sim, bool):
            raise InvalidValueError("require_sim", self.require_sim, "true or false")
        b = self.sample_budget_ms
        if b is not None and not (isinstance(b, (int, float)) and not isinstance(b, bool)
                                  and 0 <= b <= MAX_SAMPLE_BUDGET_MS):
            raise InvalidValueError("sample_budget_ms", b,
                                    f"null or a number of ms 0..{MAX_SAMPLE_BUDGET_MS:g}")

    def to_dict(self) -> dict:
        d: dict = {"schema": QUERY_SCHEMA, "frame": self.frame, "n": self.n}
        for name in ("object_pose", "palm_pose", "support_plane", "approach_cone"):
            value = getattr(self, name)
            if value is not None:
                d[name] = value.to_dict()
        if self.seed is not None:
            d["seed"] = self.seed
        if self.require_sim:
            d["require_sim"] = True
        if self.max_pose_age_s is not None:
            d["max_pose_age_s"] = self.max_pose_age_s
        if self.sample_budget_ms is not None:
            d["sample_budget_ms"] = self.sample_budget_ms
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict())


def parse_query(payload) -> Query:
    """A Query from a JSON payload (str or bytes; empty = defaults) or from the decoded
    object (a dict, as a client builds it), or a QueryError."""
    if isinstance(payload, dict):
        doc = payload
    else:
        if not payload.strip():
            return Query()
        try:
            doc = decode_json(payload, "query", MAX_QUERY_BYTES)
        except PayloadError as exc:
            code = "too_large" if exc.reason == "too_large" else "malformed_json"
            raise QueryError(code, f"the query is not valid JSON ({exc}); expected a JSON "
                             f"object with \"schema\": \"{QUERY_SCHEMA}\"") from None
    if not isinstance(doc, dict):
        raise QueryError("malformed_json", f"the query is a JSON {type(doc).__name__}; "
                         f"expected a JSON object with \"schema\": \"{QUERY_SCHEMA}\"")
    if doc.get("schema") != QUERY_SCHEMA:
        raise QueryError("schema", f"query schema {doc.get('schema')!r}; this service speaks "
                         f"{QUERY_SCHEMA!r}", supported=[QUERY_SCHEMA])
    try:
        _fields(doc, "query", _FIELDS, ("schema",))
        parts = {"object_pose": Pose.parse, "palm_pose": PalmTarget.parse,
                 "support_plane": SupportPlane.parse, "approach_cone": ApproachCone.parse}
        kw = {k: (parse(doc[k], k) if k == "object_pose" else parse(doc[k]))
              for k, parse in parts.items() if doc.get(k) is not None}
        for name in ("max_pose_age_s", "sample_budget_ms"):
            if doc.get(name) is not None:
                kw[name] = finite_number(doc[name], name)
        return Query(n=doc.get("n", 1), seed=doc.get("seed"), frame=doc.get("frame", "world"),
                     require_sim=doc.get("require_sim", False), **kw)
    except InvalidValueError as exc:
        raise _invalid(exc) from None

