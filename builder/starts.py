"""Initial palm poses: the paper's 42 orientations × 3 positions (Fig. 8).

The 42 orientations point the palm normal along the 42 vertices of a once-subdivided
icosahedron (uniform over the sphere); the three positions are on the object frame's
diagonal, level with the middle of the object, and above it, each at ``standoff`` beyond the
object's bounding sphere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from graspdb.errors import InvalidValueError

POSITION_NAMES = ("diagonal", "mid_height", "above")


@dataclass(frozen=True)
class Start:
    index: int
    position: tuple[float, float, float]  # m, object frame
    quaternion: tuple[float, float, float, float]  # x y z w, palm frame → object frame
    label: str


def palm_directions() -> np.ndarray:
    """(42, 3) unit vectors spread uniformly over the sphere."""
    return np.asarray(trimesh.creation.icosphere(subdivisions=1).vertices, dtype=float)


def orientation_towards(direction, palm_normal=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Quaternion (x y z w) of the smallest rotation taking the palm normal onto ``direction``."""
    rot, _ = Rotation.align_vectors([direction], [palm_normal])
    return rot.as_quat()


def paper_starts(bounding_radius: float, standoff: float = 0.06,
                 palm_normal=(0.0, 0.0, 1.0), n: int | None = None) -> list[Start]:
    """126 starts (or the first ``n`` of a deterministic interleaving of them)."""
    r = bounding_radius + standoff
    positions = {"diagonal": np.ones(3) / np.sqrt(3) * r, "mid_height": np.array([r, 0, 0]),
                 "above": np.array([0, 0, r])}
    dirs = palm_directions()
    starts = []
    for k, u in enumerate(dirs):  # interleave positions so any prefix covers all three
        for name in POSITION_NAMES:
            starts.append(Start(len(starts), tuple(positions[name]),
                                tuple(orientation_towards(u, palm_normal)), f"{name}/o{k}"))
    return spread_subset(starts, n)


def spread_subset(starts: list[Start], n: int | None) -> list[Start]:
    """Every (len / n)-th of ``starts`` (all of them for None), the first and last kept."""
    if n is None:
        return starts
    if not 1 <= n <= len(starts):
        raise InvalidValueError("number of starts", n, f"1..{len(starts)}")
    idx = np.unique(np.linspace(0, len(starts) - 1, n).round().astype(int))
    return [starts[i] for i in idx]
