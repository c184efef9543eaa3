"""Look up hands by name."""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

from graspdb.errors import UnknownNameError
from hands.barrett import barrett_bh280
from hands.icub import icub_right_hand
from hands.model import HandModel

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
