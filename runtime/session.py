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


def make_config(listen: Sequence[str] = (), connect: Sequence[str] = (),
                config_file=None, mode: str = "peer", multicast: bool = False,
                default_listen: Sequence[str] = ()):
    """A zenoh.Config. A config file is the base; explicit arguments override it.

    A session listens only where it was told: ``listen``, else the config file's own
    ``listen/endpoints``, else ``default_listen`` (none for clients and publishers;
    zenoh's own peer default would open ``tcp/[::]:0`` on every interface)."""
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
    return config


def open_session(listen: Sequence[str] = (), connect: Sequence[str] = (), config_file=None,
                 mode: str = "peer", multicast: bool = False,
                 default_listen: Sequence[str] = ()):
    """An open zenoh.Session (close it, or use it as a context manager); it listens as
    make_config says: nowhere unless told."""
    import zenoh

    return zenoh.open(make_config(listen, connect, config_file, mode, multicast,
                                  default_listen))


def listen_endpoints(config) -> list[str]:
    """The endpoints a zenoh.Config listens on (what a log line should name)."""
    value = json.loads(config.get_json("listen/endpoints"))
    return list(value.get("peer", []) if isinstance(value, dict) else value)
