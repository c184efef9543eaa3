"""The object-pose message (schema ``graspdb.pose/1``), published on ``graspdb/pose/<object>``.

Any tracker can publish it: graspdb's ArUco tracker, ``graspdb pose publish``, or a bridge
from OptiTrack or Vicon. One JSON object, UTF-8:

    {"schema": "graspdb.pose/1",
     "object": "cylinder",                 # the object's name (a key-expression chunk)
     "frame": "world",                      # the frame the pose is given in
     "position": [0.40, -0.10, 0.82],       # m: object-frame origin in that frame
     "quaternion_xyzw": [0, 0, 0.3827, 0.9239],   # object frame → that frame, unit
     "stamp": 1765700000.123,               # s since the Unix epoch (UTC), when it was seen
     "source": "aruco",                     # who measured it (free text)
     "reprojection_error_px": 0.41,         # optional: RMS over the markers used
     "markers": [3, 7],                     # optional: marker ids used
     "frame_index": 41,                     # optional: which frame of its source (0, 1, …)
     "image": "frame_0041.png"}             # optional: that frame's file (or "camera 0")

A quaternion within 1e-3 of unit length is normalised; anything else is refused, as are
NaN or infinite numbers and unknown schema versions.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field

import numpy as np

from graspdb.errors import InvalidValueError
from graspdb.runtime.session import check_name
from graspdb.validation import (MAX_NAME_CHARS, decode_json, finite_number, finite_vector,
                                short_name, unit_quaternion)

POSE_SCHEMA = "graspdb.pose/1"
MAX_POSE_BYTES = 16 * 1024  # a pose message is a few hundred bytes
_REQUIRED = ("schema", "object", "frame", "position", "quaternion_xyzw", "stamp")


@dataclass(frozen=True)
class PoseMessage:
    object: str
    frame: str
    position: tuple[float, float, float]  # m
    quaternion_xyzw: tuple[float, float, float, float]  # unit
    stamp: float  # s, Unix epoch
    source: str = ""
    reprojection_error_px: float | None = None
    markers: tuple[int, ...] = field(default_factory=tuple)
    frame_index: int | None = None  # the frame of its source the pose was measured in
    image: str = ""  # that frame's file name (or "camera 0")

    def age(self, now: float | None = None) -> float:
        """Seconds since the pose was measured."""
        return (time.time() if now is None else now) - self.stamp

    def matrix(self) -> np.ndarray:
        """4x4 transform object frame → ``frame``."""
        from graspdb.runtime.rotations import quat_to_matrix

        T = np.eye(4)
        T[:3, :3] = quat_to_matrix(np.asarray(self.quaternion_xyzw)[None])[0]
        T[:3, 3] = self.position
        return T

    def to_dict(self) -> dict:
        d = {"schema": POSE_SCHEMA, "object": self.object, "frame": self.frame,
             "position": list(self.position), "quaternion_xyzw": list(self.quaternion_xyzw),
             "stamp": self.stamp, "source": self.source}
        if self.reprojection_error_px is not None:
            d["reprojection_error_px"] = self.reprojection_error_px
        if self.markers:
            d["markers"] = list(self.markers)
        if self.frame_index is not None:
            d["frame_index"] = self.frame_index
        if self.image:
            d["image"] = self.image
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict())


def make_pose(obj: str, position, quaternion_xyzw, frame: str = "world",
              stamp: float | None = None, source: str = "", reprojection_error_px=None,
              markers=(), frame_index: int | None = None, image: str = "") -> PoseMessage:
    """A validated PoseMessage (stamp defaults to now)."""
    check_name("object", obj)
    short_name(frame, "frame")
    for name, text in (("source", source), ("image", image)):
        if not isinstance(text, str) or len(text) > MAX_NAME_CHARS:
            raise InvalidValueError(name, text, f"a string of at most {MAX_NAME_CHARS} "
                                    "characters")
    if frame_index is not None and (isinstance(frame_index, bool) or not isinstance(
            frame_index, int) or not 0 <= frame_index < 2 ** 63):
        raise InvalidValueError("frame_index", frame_index, "an integer 0..2^63-1")
    err = None if reprojection_error_px is None else finite_number(reprojection_error_px,
                                                                   "reprojection_error_px")
    return PoseMessage(obj, frame, finite_vector(list(position), "position", 3),
                       unit_quaternion(list(quaternion_xyzw)),
                       time.time() if stamp is None else finite_number(stamp, "stamp"),
                       str(source), err, tuple(int(m) for m in markers), frame_index,
                       str(image))


def parse_pose(payload) -> PoseMessage:
    """A PoseMessage from a JSON payload (str or bytes); InvalidValueError says what's wrong."""
    if not isinstance(payload, (str, bytes, bytearray)):
        raise InvalidValueError("pose message", type(payload).__name__, "JSON text")
    doc = decode_json(payload, "pose message", MAX_POSE_BYTES)
    if not isinstance(doc, dict):
        raise InvalidValueError("pose message", str(payload)[:80], "a JSON object")
    missing = [k for k in _REQUIRED if k not in doc]
    if missing:
        raise InvalidValueError("pose message", f"missing {missing}",
                                f"an object with {', '.join(_REQUIRED)}")
    if doc["schema"] != POSE_SCHEMA:
        raise InvalidValueError("pose schema", doc["schema"], repr(POSE_SCHEMA))
    markers = doc.get("markers") or ()
    if not isinstance(markers, (list, tuple)) or not all(
            isinstance(m, int) and not isinstance(m, bool) for m in markers):
        raise InvalidValueError("markers", markers, "a list of integer marker ids")
    return make_pose(doc["object"], doc["position"], doc["quaternion_xyzw"], doc["frame"],
                     doc["stamp"], doc.get("source", ""), doc.get("reprojection_error_px"),
                     markers, doc.get("frame_index"), doc.get("image", ""))
