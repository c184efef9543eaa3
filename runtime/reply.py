"""The grasp reply (schema ``graspdb.reply/1``) as frozen dataclasses, for clients.

The service writes the reply as JSON (runtime/service.py, docs/service.md); parse_reply turns
it into a Reply whose arrays are read-only numpy arrays, all in the reply's ``frame``.
An error reply becomes a ServiceError carrying the server's code and message.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from graspdb.errors import GraspdbError
from graspdb.runtime.query import REPLY_SCHEMA


class ServiceError(GraspdbError):
    """The service refused a query (an error reply), or no reply came in time.

    code: the server's error code (runtime.query.QueryError), or "no_service" (nothing
    serves the key: zenoh ended the query at once), "timeout" (no reply in time) or
    "bad_reply"; the first two carry ``details["retry_after_s"]``;
    details: the rest of the server's error object (e.g. ``known``, ``removed``).
    """

    def __init__(self, code: str, message: str, details: Mapping | None = None):
        self.code, self.message = code, message
        self.details = MappingProxyType(dict(details or {}))
        super().__init__(f"{message} [{code}]")


def _array(v, shape) -> np.ndarray:
    a = np.array(v, dtype=float).reshape(shape)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Contact:
    """One fingertip contact: point (3,) m, outward surface normal (3,), the force the finger
    should apply on the object (3,) N; all in the reply's frame."""

    finger: str
    point: np.ndarray
    normal: np.ndarray
    force: np.ndarray


@dataclass(frozen=True, eq=False)
class WorldGrasp:
    """A verified grasp in the reply's frame (palm frame → that frame): a stored one, or
    one the service sampled and checked (``origin`` "sampled-verified", ``row`` None,
    ``check`` its figures: the cell μ and weight it was checked in, contact distance,
    clearance, ε, where it started).

    The ``*_distance``, ``plane_clearance`` (m) and ``approach_angle`` (rad) fields are set
    only when the query gave a palm pose, a support plane or an approach cone."""

    row: int | None  # row of the library's /grasps; None for a sampled grasp
    origin: str  # "stored-verified" or "sampled-verified"
    cluster: int
    palm_position: np.ndarray  # (3,) m
    palm_quaternion_xyzw: np.ndarray  # (4,) unit, w ≥ 0
    joint_positions: Mapping[str, float]  # rad, by joint name
    contacts: tuple[Contact, ...]
    torque_objective: float | None  # N·m, Σ|τ|
    epsilon: float | None  # Ferrari–Canny ε
    log_likelihood: float | None  # density score of the grasp's features
    palm_distance: float | None = None
    palm_position_distance: float | None = None
    palm_angle_distance: float | None = None
    plane_clearance: float | None = None
    approach_angle: float | None = None
    check: Mapping | None = None  # a sampled grasp's check figures

    @property
    def fingertip_positions(self) -> np.ndarray:
        """(F, 3) m."""
        return np.array([c.point for c in self.contacts]).reshape(-1, 3)

    @property
    def fingertip_forces(self) -> np.ndarray:
        """(F, 3) N, desired forces on the object, for a force controller."""
        return np.array([c.force for c in self.contacts]).reshape(-1, 3)

    def palm_matrix(self) -> np.ndarray:
        """(4, 4) palm frame → reply frame."""
        from graspdb.runtime.rotations import quat_to_matrix

        T = np.eye(4)
        T[:3, :3] = quat_to_matrix(self.palm_quaternion_xyzw[None])[0]
        T[:3, 3] = self.palm_position
        return T


@dataclass(frozen=True)
class PoseSource:
    """Which object pose the grasps were placed with: "query" or "tracked", its age (s; None
    for a query pose without a stamp), frame, position (3,) m, quaternion x y z w."""

    source: str
    age_s: float | None
    frame: str
    position: tuple[float, ...]
    quaternion_xyzw: tuple[float, ...]
    stamp: float | None = None
    tracker: str | None = None


@dataclass(frozen=True, eq=False)
class Reply:
    """A parsed reply; ``document`` is the JSON object as received."""

    hand: str
    object: str
    frame: str
    object_pose: PoseSource
    n_stored: int
    n_feasible: int
    removed: Mapping[str, int]
    ranking: str
    grasps: tuple[WorldGrasp, ...]
    server_time_us: float
    document: Mapping
    sampling: Mapping | None = None  # what the service drew, repaired, rejected, accepted


def _grasp(d: Mapping) -> WorldGrasp:
    cs = d["contacts"]
    # one (F, 3, 3) array, viewed per contact: a numpy call per vector costs more than parsing
    a = _array([[c["point_m"], c["normal"], c["force_N"]] for c in cs], (len(cs), 3, 3))
    contacts = tuple(Contact(c["finger"], a[k, 0], a[k, 1], a[k, 2]) for k, c in enumerate(cs))
    return WorldGrasp(
        None if d["row"] is None else int(d["row"]), d["origin"], int(d["cluster"]), _array(d["palm_position_m"], 3),
        _array(d["palm_quaternion_xyzw"], 4), MappingProxyType(dict(d["joint_positions_rad"])),
        contacts, d["torque_objective_Nm"], d["epsilon"], d["log_likelihood"],
        d.get("palm_distance_m"), d.get("palm_position_distance_m"),
        d.get("palm_angle_distance_rad"), d.get("plane_clearance_m"),
        d.get("approach_angle_rad"),
        None if d.get("check") is None else MappingProxyType(dict(d["check"])))


def parse_reply(text) -> Reply:
    """A Reply from the service's JSON; ServiceError for an error document or a bad one."""
    try:
        doc = json.loads(text)
    except ValueError as exc:
        raise ServiceError("bad_reply", f"the reply is not JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("schema") != REPLY_SCHEMA:
        raise ServiceError("bad_reply", f"the reply is not a {REPLY_SCHEMA} document: "
                           f"{str(text)[:120]}")
    if "error" in doc:
        err = dict(doc["error"])
        raise ServiceError(str(err.pop("code", "unknown")), str(err.pop("message", "")), err)
    try:
        p = doc["object_pose"]
        pose = PoseSource(p["source"], p.get("age_s"), p["frame"], tuple(p["position_m"]),
                          tuple(p["quaternion_xyzw"]), p.get("stamp"), p.get("tracker"))
        return Reply(doc["hand"], doc["object"], doc["frame"], pose, int(doc["n_stored"]),
                     int(doc["n_feasible"]), MappingProxyType(dict(doc["removed"])),
                     doc["ranking"], tuple(_grasp(g) for g in doc["grasps"]),
                     float(doc["server_time_us"]), MappingProxyType(doc),
                     None if doc.get("sampling") is None else MappingProxyType(doc["sampling"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise ServiceError("bad_reply", f"the reply lacks or garbles {exc}") from None
