"""A mesh as ground truth for the verifier: signed distance positive outside (trimesh's own
convention is positive inside, so it is flipped here, once)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from objects.base import as_points


@dataclass(frozen=True, eq=False)
class MeshTruth:
    """Signed distance (m) to a watertight mesh in the object frame: < 0 inside."""

    mesh: trimesh.Trimesh
    source: str = ""

    def signed_distance(self, p) -> np.ndarray:
        return -trimesh.proximity.signed_distance(self.mesh, as_points(p))
