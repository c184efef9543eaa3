"""Zenoh sessions for graspdb's services and clients, configured one way everywhere.

Peer mode by default; endpoints from arguments or a zenoh config file (JSON5, as zenoh
writes them); multicast scouting off unless asked for, so a test or a lab machine talks only
to the endpoints it names. Key expressions are built here too, so the service, its client,
the tracker and any motion-capture bridge agree on them.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from graspdb.errors import InvalidValueError

GRASP_PREFIX = "graspdb/grasp"  # queryable: graspdb/grasp/<hand>/<object>
POSE_PREFIX = "graspdb/pose"  # publications: graspdb/pose/<object>
DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
_NAME = re.compile(r"^[A-Za-z0-9_.\-]+$")  # no '/', '*', '$', '?', '#' in a key chunk
_ENDPOINT = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/.+")


def check_name(kind: str, name: str) -> str:
    """A hand or object name usable as one key-expression chunk."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise InvalidValueError(f"{kind} name", name, "letters, digits, '_', '-' and '.' only "
                                "(it becomes one chunk of a zenoh key expression)")
    return name


def grasp_key(hand: str, obj: str) -> str:
    return f"{GRASP_PREFIX}/{check_name('hand', hand)}/{check_name('object', obj)}"


def pose_key(obj: str) -> str:
    return f"{POSE_PREFIX}/{check_name('object', obj)}"


def _endpoints(field: str, values: Sequence[str]) -> list[str]:
    out = []
    for v in values:
        if not isinstance(v, str) or not _ENDPOINT.match(v):
            raise InvalidValueError(field, v, "a zenoh endpoint such as tcp/127.0.0.1:7447")
        out.append(v)
    return out


def _pem(field: str, path) -> str:
    p = Path(path)
    if not p.is_file():
        raise InvalidValueError(field, str(p), "an existing PEM file")
    return str(p.resolve())


@dataclass(frozen=True)
class Tls:
    """TLS for ``tls/…`` endpoints: ``ca`` (PEM) authenticates the other side; ``cert`` and
    ``key`` (PEM) are this side's certificate — the listener's, and for mutual TLS also
    each connecting client's. ``mutual``: a listener accepts only clients whose
    certificate ``ca`` signed (their certificate's common name is then their identity
    for access control)."""

    ca: str
    cert: str | None = None
    key: str | None = None
    mutual: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "ca", _pem("TLS CA certificate", self.ca))
        if (self.cert is None) != (self.key is None):
            raise InvalidValueError("TLS certificate and key", (self.cert, self.key),
                                    "both (this side's certificate and its private key) or "
                                    "neither")
        if self.cert is not None:
            object.__setattr__(self, "cert", _pem("TLS certificate", self.cert))
            object.__setattr__(self, "key", _pem("TLS private key", self.key))

    def zenoh_json(self, listening: bool) -> dict:
        out: dict = {"root_ca_certificate": self.ca, "enable_mtls": bool(self.mutual)}
        if self.cert is not None:
            out["connect_certificate"], out["connect_private_key"] = self.cert, self.key
            if listening:
                out["listen_certificate"], out["listen_private_key"] = self.cert, self.key
        elif listening:
            raise InvalidValueError("TLS certificate", None, "a certificate and key to listen "
                                    "on a tls/ endpoint")
        return out


@dataclass(frozen=True)
class Access:
    """Who may do what with the service's keys, by the common name of their TLS client
    certificate (needs mutual TLS): ``query``: may query ``graspdb/grasp/**``; ``publish``:
    may publish poses on ``graspdb/pose/**``. Everything else is denied (zenoh access
    control, applied by the session that has it: the service's)."""

    query: tuple[str, ...] = ()
    publish: tuple[str, ...] = ()

    def zenoh_json(self) -> dict:
        rules = [{"id": "query", "messages": ["query", "declare_queryable", "reply"],
                  "flows": ["egress", "ingress"], "permission": "allow",
                  "key_exprs": [f"{GRASP_PREFIX}/**"]},
                 {"id": "publish", "messages": ["put", "declare_subscriber"],
                  "flows": ["egress", "ingress"], "permission": "allow",
                  "key_exprs": [f"{POSE_PREFIX}/**"]}]
        subjects, policies = [], []
        for rule, names in (("query", self.query), ("publish", self.publish)):
            if names:
                subjects.append({"id": f"{rule}-peers", "cert_common_names": list(names)})
                policies.append({"rules": [rule], "subjects": [f"{rule}-peers"]})
        return {"enabled": True, "default_permission": "deny", "rules": rules,
                "subjects": subjects, "policies": policies}


def make_config(listen: Sequence[str] = (), connect: Sequence[str] = (),
                config_file=None, mode: str = "peer", multicast: bool = False,
                default_listen: Sequence[str] = (), tls: Tls | None = None,
                access: Access | None = None):
    """A zenoh.Config. A config file is the base; explicit arguments override it.

    A session listens only where it was told: ``listen``, else the config file's own
    ``listen/endpoints``, else ``default_listen`` (none for clients and publishers;
    zenoh's own peer default would open ``tcp/[::]:0`` on every interface). ``tls``
    configures ``tls/…`` endpoints; ``access`` (with mutual TLS) turns zenoh's access
    control on, denying every peer what it does not grant."""
    import zenoh

    if mode not in ("peer", "client"):
        raise InvalidValueError("zenoh mode", mode, "peer, client")
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise InvalidValueError("zenoh config file", str(path), "an existing JSON5 file")
        try:
            config = zenoh.Config.from_file(str(path))
        except Exception as exc:  # zenoh raises its own error type for a bad file
            raise InvalidValueError("zenoh config file", str(path),
                                    f"a valid zenoh JSON5 config ({exc})") from exc
    else:
        config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast)))
    if listen:
        config.insert_json5("listen/endpoints", json.dumps(_endpoints("listen endpoint", listen)))
    elif config.get_json("listen/endpoints") == zenoh.Config().get_json("listen/endpoints"):
        config.insert_json5("listen/endpoints",
                            json.dumps(_endpoints("listen endpoint", default_listen)))
    if connect:
        config.insert_json5("connect/endpoints",
                            json.dumps(_endpoints("connect endpoint", connect)))
    if tls is not None:
        config.insert_json5("transport/link/tls",
                            json.dumps(tls.zenoh_json(bool(listen_endpoints(config)))))
    if access is not None:
        if tls is None or not tls.mutual:
            raise InvalidValueError("access control", access, "mutual TLS (the peers' "
                                    "certificates name them)")
        config.insert_json5("access_control", json.dumps(access.zenoh_json()))
    return config


def open_session(listen: Sequence[str] = (), connect: Sequence[str] = (), config_file=None,
                 mode: str = "peer", multicast: bool = False,
                 default_listen: Sequence[str] = (), tls: Tls | None = None,
                 access: Access | None = None):
    """An open zenoh.Session (close it, or use it as a context manager); it listens as
    make_config says: nowhere unless told."""
    import zenoh

    return zenoh.open(make_config(listen, connect, config_file, mode, multicast,
                                  default_listen, tls, access))


def listen_endpoints(config) -> list[str]:
    """The endpoints a zenoh.Config listens on (what a log line should name)."""
    value = json.loads(config.get_json("listen/endpoints"))
    return list(value.get("peer", []) if isinstance(value, dict) else value)
