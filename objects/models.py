"""Saved object models: a fitted GP (or any surface with to_dict) as a JSON file, with the
frame and source it came from, so a later run rebuilds g from the file alone."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from graspdb.errors import GraspdbError, UnknownNameError
from graspdb.objects.base import ImplicitSurface
from graspdb.objects.documents import surface_from_dict
from graspdb.objects.gp import GPSurface, box_prior

SCHEMA = "graspdb.object-model/1"


class ObjectModelError(GraspdbError):
    """A model file that is missing, malformed or of an unknown kind."""


def gp_from_file(path, scale: float = 1.0, viewpoint=None, cloud_points: int = 4000):
    """Load a cloud or mesh file and fit its GP: (GPSurface, LoadedObject).

    A cloud of more than ``cloud_points`` points is fitted on that many voxel means of it
    (objects/cloud_reduce.py; the loader's ``repairs`` say so).

    A single-view cloud's GP uses the completion prior that the loader found. A mesh also
    says which side is inside: its GP gets labelled points along the normals and in the
    empty parts of the prior's ellipsoid (objects/off_surface.py), and the centre is
    labelled inside only if the mesh contains it."""
    from graspdb.objects.loading import load_object_file, object_name

    loaded = load_object_file(path, scale=scale, viewpoint=viewpoint, cloud_points=cloud_points)
    return _fit_gp(loaded, object_name(path)), loaded


def _fit_gp(loaded, name: str) -> GPSurface:
    from graspdb.objects.gp_fit import fit_gp_surface

    sv = loaded.single_view
    if sv is not None:
        return fit_gp_surface(loaded.points, name=name,
                              prior=(sv.prior_centre, sv.prior_axes),
                              interior=(sv.interior, sv.interior_labels))
    if loaded.mesh is not None:
        return fit_gp_surface(loaded.points, name=name,
                              **mesh_labels(loaded.mesh, loaded.points))
    return fit_gp_surface(loaded.points, name=name)


def surface_from_file(path, scale: float = 1.0, viewpoint=None, surface: str = "auto",
                      name: str | None = None):
    """(program surface, LoadedObject) of a cloud or mesh file, the file read once.

    ``surface``: "grid", the tricubic signed-distance grid of the mesh itself (no GP fit) or,
    for a cloud, of its GP (objects/sdf_fit.py); "gp", the fitted GP; "auto", the grid for a
    mesh and the GP for a cloud. ``name`` names a grid (default objects.loading.object_name,
    which also names a GP, as gp_from_file does)."""
    from graspdb.objects.loading import load_object_file, object_name
    from graspdb.objects.sdf_fit import FILE_SURFACES, grid_for_mesh, grid_from_surface

    if surface not in FILE_SURFACES:
        raise ObjectModelError(f"surface {surface!r}; valid: {', '.join(FILE_SURFACES)}")
    loaded = load_object_file(path, scale=scale, viewpoint=viewpoint)
    if surface == "gp" or (surface == "auto" and loaded.mesh is None):
        return _fit_gp(loaded, object_name(path)), loaded
    name, source = name or object_name(path), {"file": str(path), "scale": scale}
    if loaded.mesh is not None:  # the mesh's own distance: no GP needed
        return grid_for_mesh(loaded.mesh, name, source=source), loaded
    return grid_from_surface(_fit_gp(loaded, object_name(path)), name, source=source), loaded


def mesh_labels(mesh, points: np.ndarray) -> dict:
    """fit_gp_surface arguments that a watertight mesh provides: the prior ellipsoid of the
    training points' box, labelled off-surface and carving points, and whether the centre
    is inside."""
    from graspdb.objects.off_surface import mesh_carving_points, mesh_off_surface_points

    centre, axes = box_prior(points)
    near = mesh_off_surface_points(mesh, centre, axes)
    carve = mesh_carving_points(mesh, centre, axes)
    return {"prior": (centre, axes),
            "interior": (np.vstack([near[0], carve[0]]), np.concatenate([near[1], carve[1]])),
            "centre_inside": bool(mesh.contains(centre[None])[0])}


def save_model(surface: ImplicitSurface, path, file_to_object=None, source: str = "") -> None:
    doc = {"schema": SCHEMA, "source": source, "surface": surface.to_dict(),
           "file_to_object": None if file_to_object is None else np.asarray(
               file_to_object).tolist()}
    Path(path).write_text(json.dumps(doc))


def resolve_surface(*, builtin: str | None = None, superquadric=None, model=None, file=None,
                    scale: float = 1.0, viewpoint=None, surface: str = "auto",
                    name: str | None = None):
    """(program surface, LoadedObject or None) of an object given one way: a built-in name,
    superquadric parameters (a b c in m, ε1 ε2), a saved model file or a cloud/mesh
    ``file`` (see surface_from_file); the one place the CLI and the build spec resolve
    objects."""
    if file is not None:
        return surface_from_file(file, scale, viewpoint, surface, name)
    if model is not None:
        return load_model(model), None
    if superquadric is not None:
        from graspdb.objects.superquadric import Superquadric

        return Superquadric(*superquadric, **({"name": name} if name else {})), None
    from graspdb.objects.registry import load_object

    return load_object(builtin), None


def load_model(path) -> ImplicitSurface:
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ObjectModelError(f"{path}: not a readable object model ({exc})") from exc
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise ObjectModelError(f"{path}: schema {doc.get('schema') if isinstance(doc, dict) else None!r}; "
                               f"valid: {SCHEMA!r} (written by `graspdb object fit`)")
    s = doc.get("surface")
    try:
        return surface_from_dict(s if isinstance(s, dict) else {})
    except UnknownNameError as exc:
        raise ObjectModelError(f"{path}: {exc}") from exc
    except (KeyError, TypeError, ValueError) as exc:
        kind = s.get("kind") if isinstance(s, dict) else None
        raise ObjectModelError(f"{path}: malformed {kind} model ({exc})") from exc
