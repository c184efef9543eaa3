"""Where a library's hand and object come from, for simulation.

The hand is simulated from its own description file, never from the grasp model's spheres:
the built-in Barrett from the published URDF its kinematics were checked against
(tests/hands/test_reference_barrett.py: same link frames, same joint names), an imported hand
from the file named in the library's stored spec (``spec.hand.file``). The built-in iCub has
no such file: its iKin kinematics differ from the URDF's (other limits, an extra sideways
joint), so it is refused as not simulable rather than simulated with another hand.

Third-party files are found under ``$GRASPDB_SHARED_DATA``, else ``../shared/data`` relative
to the repository root or to the current directory.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from graspdb.errors import GraspdbError

REPO = Path(__file__).resolve().parents[2]

#: built-in hand → (description file under the shared data folder, why it matches)
BUILTIN_DESCRIPTIONS = {
    "barrett": ("hands/barrett_bh280_urdf/bh280.urdf",
                "the published BH8-280 URDF; the built-in model's link frames and joint names "
                "equal it (tests/hands/test_reference_barrett.py)"),
}
#: built-in hands that cannot be simulated, and why
NOT_SIMULABLE = {
    "icub": "the built-in iCub follows iKin's kinematics, which no description file matches "
            "(the iCub URDF has other joint limits and an extra middle-finger joint); import "
            "the URDF with its sidecar (hands/sidecars/icub_right_hand.yaml) to simulate an "
            "iCub",
}


class PhysicsError(GraspdbError):
    """A simulation that cannot be set up (missing file, unknown names, bad library)."""


class NotSimulableError(PhysicsError):
    """A hand without a description file that matches its grasp model."""


def shared_data_root() -> Path:
    """The shared data folder: $GRASPDB_SHARED_DATA, else ../shared/data next to the repo or
    the current directory; a PhysicsError naming every place looked at when none exists."""
    env = os.environ.get("GRASPDB_SHARED_DATA")
    candidates = [Path(env)] if env else []
    candidates += [REPO.parent / "shared" / "data", Path.cwd().parent / "shared" / "data"]
    for c in candidates:
        if c.is_dir():
            return c
    raise PhysicsError("shared data folder not found; looked at "
                       + ", ".join(str(c) for c in candidates)
                       + " (set GRASPDB_SHARED_DATA)")


@dataclass(frozen=True)
class HandSource:
    """The description file a hand is simulated from, and why it is the right one."""

    name: str  # the hand model's name
    file: Path  # URDF or MJCF
    reason: str


def hand_source(hand_name: str, spec: dict) -> HandSource:
    """The description file of a library's hand (spec: the library's stored spec)."""
    doc = spec.get("hand", {}) if isinstance(spec, dict) else {}
    if doc.get("file"):
        path = Path(doc["file"])
        if not path.is_file():
            raise PhysicsError(f"hand file {path} (named by the library's spec) not found; "
                               f"run from the folder the build ran in, or restore the file")
        return HandSource(hand_name, path, "the description file the library was built from")
    builtin = doc.get("builtin", hand_name)
    if builtin in NOT_SIMULABLE:
        raise NotSimulableError(f"hand {builtin!r} is not simulable: {NOT_SIMULABLE[builtin]}")
    if builtin not in BUILTIN_DESCRIPTIONS:
        raise NotSimulableError(
            f"hand {builtin!r} has no description file to simulate; simulable built-ins: "
            f"{', '.join(sorted(BUILTIN_DESCRIPTIONS))}, or any hand imported from a file")
    rel, reason = BUILTIN_DESCRIPTIONS[builtin]
    path = shared_data_root() / rel
    if not path.is_file():
        raise PhysicsError(f"{path}: the {builtin} description file is missing from the "
                           f"shared data folder")
    return HandSource(hand_name, path, reason)
