"""Look up hands by name."""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

from graspdb.errors import UnknownNameError
from graspdb.hands.barrett import barrett_bh280
from graspdb.hands.icub import icub_right_hand
from graspdb.hands.model import HandModel

BUILTIN_HANDS: dict[str, Callable[[], HandModel]] = {
    "barrett": barrett_bh280,
    "icub": icub_right_hand,
}


@lru_cache(maxsize=None)
def load_hand(name: str) -> HandModel:
    """A built-in hand by name (models are immutable, so one instance is shared)."""
    if name not in BUILTIN_HANDS:
        raise UnknownNameError("hand", name, BUILTIN_HANDS)
    return BUILTIN_HANDS[name]()


@lru_cache(maxsize=None)
def _imported(description: str, sidecar: str, stamp: tuple):
    from graspdb.hands.assemble import import_hand

    return import_hand(description, sidecar)


def load_hand_files(description, sidecar):
    """An ImportedHand from a URDF/MJCF file and its sidecar (cached while both files are
    unchanged, so a program built for it is reused)."""
    from pathlib import Path

    from graspdb.hands.sidecar import SidecarError

    paths = [Path(description).resolve(), Path(sidecar).resolve()]
    for p in paths:
        if not p.is_file():
            raise SidecarError(f"{p}: no such file")
    stamp = tuple(p.stat().st_mtime_ns for p in paths)
    return _imported(str(paths[0]), str(paths[1]), stamp)


def resolve_hand(name: str | None = None, hand_file=None, sidecar=None) -> HandModel:
    """A built-in hand by name, or one imported from a description file and its sidecar
    (the sidecar alone when it names its ``description``)."""
    if sidecar is None and hand_file is None:
        return load_hand(name)
    if sidecar is None:
        from graspdb.hands.sidecar import SidecarError

        raise SidecarError(f"{hand_file}: a description file needs its grasp sidecar "
                           f"(--sidecar); see docs/adding-a-hand.md")
    if hand_file is None:
        from graspdb.hands.sidecar import SidecarError

        hand_file = description_file(None, sidecar)
        if hand_file is None:
            raise SidecarError(f"{sidecar}: names no description file; give the URDF/MJCF "
                               f"file too, or add `description:` to the sidecar")
    return load_hand_files(hand_file, sidecar).model


def description_file(hand_file=None, sidecar=None):
    """The URDF/MJCF file of a hand given as (file, sidecar): the file, else the one the
    sidecar names; None for a built-in (neither given) or a sidecar that names none."""
    if hand_file is not None or sidecar is None:
        return hand_file
    from graspdb.hands.sidecar import load_sidecar

    return load_sidecar(sidecar).description
