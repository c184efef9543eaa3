"""Where a library's hand and object come from, for simulation.

The hand is simulated from its own description file, never from the grasp model's spheres:
the built-in Barrett from the published URDF its kinematics were checked against
(tests/hands/test_reference_barrett.py: same link frames, same joint names), an imported hand
from the file named in the library's stored spec (``spec.hand.file``). The built-in iCub has
no such file: its iKin kinematics differ from the URDF's (other limits, an extra sideways
joint), so it is refused as not simulable rather than simulated with another hand.

Third-party files are found as hands.real_geometry finds them: under
``$GRASPDB_SHARED_DATA``, else ``../shared/data`` relative to the repository root or to the
current directory (the verifier measures the real hand geometry from the same files).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from graspdb.errors import GraspdbError
from graspdb.hands.real_geometry import (BUILTIN_DESCRIPTIONS, NOT_DESCRIBED, SharedDataError,
                                 builtin_description)


class PhysicsError(GraspdbError):
    """A simulation that cannot be set up (missing file, unknown names, bad library)."""


class NotSimulableError(PhysicsError):
    """A hand without a description file that matches its grasp model."""


@dataclass(frozen=True)
class HandSource:
    """The description file a hand is simulated from, and why it is the right one."""

    name: str  # the hand model's name
    file: Path  # URDF or MJCF
    reason: str


def hand_source(hand_name: str, spec: dict) -> HandSource:
    """The description file of a library's hand (spec: the library's stored spec)."""
    doc = spec.get("hand", {}) if isinstance(spec, dict) else {}
    doc = doc if isinstance(doc, dict) else {}  # a spec written by hand may name it only
    if doc.get("file"):
        path = Path(doc["file"])
        if not path.is_file():
            raise PhysicsError(f"hand file {path} (named by the library's spec) not found; "
                               f"run from the folder the build ran in, or restore the file")
        return HandSource(hand_name, path, "the description file the library was built from")
    builtin = doc.get("builtin", hand_name)
    if builtin in NOT_DESCRIBED:
        raise NotSimulableError(f"hand {builtin!r} is not simulable: {NOT_DESCRIBED[builtin]}")
    if builtin not in BUILTIN_DESCRIPTIONS:
        raise NotSimulableError(
            f"hand {builtin!r} has no description file to simulate; simulable built-ins: "
            f"{', '.join(sorted(BUILTIN_DESCRIPTIONS))}, or any hand imported from a file")
    try:
        path = builtin_description(builtin)
    except SharedDataError as exc:
        raise PhysicsError(str(exc)) from exc
    return HandSource(hand_name, path, BUILTIN_DESCRIPTIONS[builtin][1])
