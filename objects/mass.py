"""Where an object's weight acts: its mass properties at uniform density.

The object frame's origin is the centroid of the points the loader has (objects/loading.py:
a cloud's, or samples spread evenly over a mesh's surface), the centre of a surface, not of
a volume: a mug's handle and thin wall weigh less than their area says. On the shared YCB
scans the volume's centre of mass lies 0.9–2.6 mm from the origin for the soup
can, mustard bottle, cracker box and banana, 3.9 mm for the power drill, 8.5 mm for the
mug and 17 mm for the Windex bottle. The grasp program, the verifier and the service's
check apply the weight there (its torque about the origin, c × W), as MuJoCo does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class MassProperties:
    """Uniform-density mass properties, object frame, per kg of mass."""

    centre_of_mass: np.ndarray  # (3,) m
    inertia_per_kg: np.ndarray | None  # (3, 3) m², about the centre of mass; None: unknown
    source: str  # in words: what they were computed from


def mesh_mass_properties(mesh) -> MassProperties:
    """The mass properties of a mesh (trimesh.Trimesh, object frame) at uniform density: of
    the mesh itself when it is watertight, else of its convex hull (an open scan has no
    volume of its own; the hull is the solid a gripper would meet)."""
    solid = mesh if mesh.is_watertight and mesh.volume > 0 else mesh.convex_hull
    source = "the mesh's volume at uniform density"
    if solid is not mesh:
        source = "the convex hull of the mesh (not watertight) at uniform density"
    return MassProperties(np.asarray(solid.center_mass, float),
                          np.asarray(solid.moment_inertia, float) / float(solid.mass), source)


def object_centre_of_mass(loaded=None) -> tuple[np.ndarray, str]:
    """(centre of mass (3,) m in the object frame, where it came from) of an object read
    from a file (objects.loading.LoadedObject) or given as a model (``loaded`` None).

    A mesh gives its volume's; a point cloud or a model (a superquadric, symmetric about its
    origin; a stored surface) gives the origin, the best the builder knows without a volume
    (a single view's cloud has none)."""
    if loaded is not None and getattr(loaded, "mesh", None) is not None:
        props = mesh_mass_properties(loaded.mesh)
        return props.centre_of_mass, props.source
    if loaded is not None:
        return np.zeros(3), "the object frame's origin: the centroid of the cloud's points"
    return np.zeros(3), "the object frame's origin (the model's centre)"
