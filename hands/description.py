"""What a hand description file (URDF, MJCF) says, before the sidecar adds what it lacks.

A ``HandDescription`` is the file's kinematic tree as ``hands.model.Joint`` objects (fixed
joints kept, efforts ``inf`` where the file gives none) and each link's geometry as
triangle meshes in that link's frame, tagged collision or visual. The importers
(``urdf_loader``, ``mjcf_loader``) produce it; ``hands.assemble`` turns it plus a sidecar
into the ``HandModel`` the synthesis core uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from graspdb.hands.model import Joint


@dataclass(frozen=True, eq=False)
class LinkGeometry:
    """One geometric element of a link, meshed, in the link frame (m)."""

    link: str
    kind: str  # "sphere", "capsule", "cylinder", "box", "ellipsoid" or "mesh"
    mesh: trimesh.Trimesh
    collision: bool  # collision geometry (True) or visual only (False)
    sphere: tuple[tuple[float, float, float], float] | None = None  # (centre, r) of a sphere
    capsule: tuple[np.ndarray, np.ndarray, float] | None = None  # (end a, end b, r)


@dataclass(frozen=True, eq=False)
class HandDescription:
    """A description file's tree and geometry; ``notes`` say what the import changed."""

    name: str
    source: str  # the file it came from
    format: str  # "urdf" or "mjcf"
    root: str
    joints: tuple[Joint, ...]
    geometry: tuple[LinkGeometry, ...]
    notes: tuple[str, ...] = ()

    @property
    def links(self) -> tuple[str, ...]:
        return (self.root,) + tuple(j.child for j in self.joints)

    def joint(self, name: str) -> Joint | None:
        return next((j for j in self.joints if j.name == name), None)

    def link_geometry(self, link: str, collision: bool | None = None) -> list[LinkGeometry]:
        """Geometry of ``link``; ``collision`` True/False selects a kind, None gives all."""
        return [g for g in self.geometry
                if g.link == link and (collision is None or g.collision == collision)]

    def link_mesh(self, link: str) -> trimesh.Trimesh | None:
        """The link's collision geometry as one mesh (its visual geometry when it has no
        collision geometry), or None for a link without any."""
        parts = self.link_geometry(link, True) or self.link_geometry(link, False)
        if not parts:
            return None
        return trimesh.util.concatenate([g.mesh for g in parts])


def pose_matrix(pos, quat_wxyz=(1.0, 0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4 transform from a position and a w-x-y-z quaternion (the order MuJoCo uses)."""
    from scipy.spatial.transform import Rotation

    w, x, y, z = (float(v) for v in quat_wxyz)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
    T[:3, 3] = np.asarray(pos, dtype=float)
    return T
