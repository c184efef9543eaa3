"""GraspClient: ask a running ``graspdb serve`` for grasps, from a motion controller.

    from graspdb.runtime.client import GraspClient

    with GraspClient(connect=["tcp/127.0.0.1:7447"]) as client:
        reply = client.request("barrett", "cylinder",
                               object_pose=([0.4, -0.1, 0.82], [0, 0, 0, 1]),
                               support_plane=([0, 0, 0.75], [0, 0, 1]), n=3)
        g = reply.grasps[0]          # palm pose, joints, contacts, forces: world frame

Arguments are validated here (runtime.query) before anything is sent; an error reply or a
timeout raises ServiceError with the server's message. One client may be shared by threads
(zenoh sessions are thread-safe).
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence

import numpy as np

from graspdb.runtime.query import (DEFAULT_ROTATION_WEIGHT, ApproachCone, PalmTarget, Pose, Query,
                           QueryError, SupportPlane, parse_query)
from graspdb.runtime.reply import Reply, ServiceError, parse_reply
from graspdb.runtime.session import grasp_key, open_session

#: how long a controller should wait before asking again when no service answers (s)
RETRY_AFTER_S = 1.0

__all__ = ["GraspClient", "Reply", "ServiceError", "make_query", "query_document"]


def _items(value, name: str, what: str, n: int, optional: int = 0) -> list:
    """The n (+ up to ``optional``) parts of a tuple argument, or a QueryError naming it."""
    if not isinstance(value, (list, tuple)) or not n <= len(value) <= n + optional:
        raise QueryError("invalid_value", f"invalid {name}: {value!r}; valid: {what}",
                         field=name)
    return list(value) + [None] * (n + optional - len(value))


def query_document(object_pose=None, palm_pose=None, support_plane=None, approach_cone=None,
                   n: int = 1, seed: int | None = None, frame: str = "world",
                   max_pose_age_s: float | None = None, require_sim: bool = False,
                   sample_budget_ms: float | None = None) -> dict:
    """A validated query document (a JSON-able dict) from plain values; each also accepts
    its runtime.query dataclass.

    object_pose: (position (3,) m, quaternion x y z w), object → frame; palm_pose: the same for
    the current palm (optionally a third item, the rotation weight m/rad); support_plane:
    (point (3,) m, normal (3,)) or with a third item, the clearance m; approach_cone:
    (axis (3,), half_angle rad); require_sim: only grasps that held in the physics test
    (`graspdb validate`) in every direction; sample_budget_ms: time the service may spend
    sampling new grasps near palm_pose (None: its default). Raises runtime.query.QueryError (a
    GraspdbError) for what the service would refuse.
    """
    def plain(v):
        try:
            return [float(x) for x in v]
        except (TypeError, ValueError):
            raise QueryError("invalid_value", f"invalid vector {v!r}; valid: a list of "
                             "finite numbers") from None

    n = int(n) if isinstance(n, np.integer) else n  # numpy ints are fine; JSON wants int
    seed = int(seed) if isinstance(seed, np.integer) else seed
    doc: dict = {"schema": "graspdb.query/1", "frame": frame, "n": n}
    if isinstance(object_pose, Pose):
        doc["object_pose"] = object_pose.to_dict()
    elif object_pose is not None:
        p, q = _items(object_pose, "object_pose", "(position, quaternion_xyzw)", 2)
        doc["object_pose"] = {"position_m": plain(p), "quaternion_xyzw": plain(q)}
    if isinstance(palm_pose, PalmTarget):
        doc["palm_pose"] = palm_pose.to_dict()
    elif palm_pose is not None:
        p, q, w = _items(palm_pose, "palm_pose", "(position, quaternion_xyzw[, weight m/rad])",
                         2, 1)
        doc["palm_pose"] = {"position_m": plain(p), "quaternion_xyzw": plain(q),
                            "rotation_weight_m_per_rad": DEFAULT_ROTATION_WEIGHT if w is None
                            else w}
    if isinstance(support_plane, SupportPlane):
        doc["support_plane"] = support_plane.to_dict()
    elif support_plane is not None:
        p, nrm, c = _items(support_plane, "support_plane", "(point, normal[, clearance m])", 2, 1)
        doc["support_plane"] = {"point_m": plain(p), "normal": plain(nrm),
                                "clearance_m": 0.0 if c is None else c}
    if isinstance(approach_cone, ApproachCone):
        doc["approach_cone"] = approach_cone.to_dict()
    elif approach_cone is not None:
        a, half = _items(approach_cone, "approach_cone", "(axis, half_angle_rad)", 2)
        doc["approach_cone"] = {"axis": plain(a), "half_angle_rad": half}
    if seed is not None:
        doc["seed"] = seed
    if max_pose_age_s is not None:
        doc["max_pose_age_s"] = max_pose_age_s
    if require_sim:
        doc["require_sim"] = require_sim
    if sample_budget_ms is not None:
        doc["sample_budget_ms"] = sample_budget_ms
    # the service's own parser: what it would refuse raises its QueryError here, unsent
    parse_query(doc)
    return doc


def make_query(*args, **kw) -> Query:
    """The Query of query_document's arguments (validated)."""
    return parse_query(query_document(*args, **kw))


class GraspClient:
    """A zenoh session (peer mode, multicast scouting off unless asked) to a grasp service."""

    def __init__(self, connect: Sequence[str] = ("tcp/127.0.0.1:7447",), listen=(),
                 config_file=None, mode: str = "peer", multicast: bool = False, session=None,
                 tls=None):
        """``tls``: a runtime.session.Tls for tls/ endpoints (its cert and key: this client's
        certificate, for a service that requires mutual TLS)."""
        self._owns = session is None
        self.connect = tuple(connect)
        self.session = session if session is not None else open_session(
            listen, connect, config_file, mode, multicast, (), tls)

    def close(self) -> None:
        if self._owns and self.session is not None:
            self.session.close()
        self.session = None

    def __enter__(self) -> GraspClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def request_text(self, hand: str, obj: str, payload: str, timeout: float = 1.0) -> str:
        """The reply JSON for a raw query payload; ServiceError on an error reply or timeout."""
        key = grasp_key(hand, obj)
        t0 = time.monotonic()
        for reply in self.session.get(key, payload=payload, timeout=timeout):
            if reply.ok is not None:
                return reply.ok.payload.to_string()
            parse_reply(reply.err.payload.to_string())  # raises the server's ServiceError
            raise ServiceError("bad_reply", f"an error reply on {key} without an error "
                               "document: " + reply.err.payload.to_string()[:120])
        waited = time.monotonic() - t0
        if waited < 0.5 * timeout:
            # zenoh ended the get at once: no queryable matched, nothing is serving the key
            raise ServiceError("no_service", f"no grasp service answers on {key} (zenoh found "
                               f"no queryable in {waited * 1e3:.0f} ms; connect "
                               f"{list(self.connect)}): is `graspdb serve` running with this "
                               f"library? Retry in {RETRY_AFTER_S:g} s",
                               {"retry_after_s": RETRY_AFTER_S})
        raise ServiceError("timeout", f"no reply on {key} within {timeout:g} s: is `graspdb "
                           f"serve` running and reachable (connect {list(self.connect)})? "
                           f"Retry in {RETRY_AFTER_S:g} s", {"retry_after_s": RETRY_AFTER_S})

    def request(self, hand: str, obj: str, object_pose=None, palm_pose=None,
                support_plane=None, approach_cone=None, n: int = 1, seed: int | None = None,
                timeout: float = 1.0, frame: str = "world",
                max_pose_age_s: float | None = None, require_sim: bool = False,
                sample_budget_ms: float | None = None) -> Reply:
        """Grasps of ``hand`` for ``obj`` in ``frame`` (see query_document for the
        arguments); without object_pose the service uses the object's latest tracked pose."""
        doc = query_document(object_pose, palm_pose, support_plane, approach_cone, n, seed,
                             frame, max_pose_age_s, require_sim, sample_budget_ms)
        return parse_reply(self.request_text(hand, obj, json.dumps(doc), timeout))
