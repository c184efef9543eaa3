"""A surface from the document its ``to_dict()`` wrote (libraries, model files, work units).

Each kind's module is imported only when a document of that kind is read, so a reader of,
say, a superquadric library does not load the GP or the grid code.
"""

from __future__ import annotations

from collections.abc import Mapping

from graspdb.errors import UnknownNameError
from graspdb.objects.base import ImplicitSurface


def _gp(d: Mapping) -> ImplicitSurface:
    from graspdb.objects.gp import GPSurface

    return GPSurface.from_dict(d)


def _grid(d: Mapping) -> ImplicitSurface:
    from graspdb.objects.sdf_grid import GridSDF

    return GridSDF.from_dict(d)


def _superquadric(d: Mapping) -> ImplicitSurface:
    from graspdb.objects.superquadric import Superquadric

    return Superquadric(*(float(d[k]) for k in Superquadric.PARAM_NAMES),
                        name=d.get("name", "superquadric"))


READERS = {"gp": _gp, "sdf_grid": _grid, "superquadric": _superquadric}
SURFACE_KINDS = tuple(sorted(READERS))


def surface_from_dict(d: Mapping) -> ImplicitSurface:
    """The surface that ``to_dict()`` described; an unknown ``kind`` is refused with the
    valid ones (malformed entries raise KeyError, TypeError or ValueError)."""
    kind = d.get("kind") if isinstance(d, Mapping) else None
    if kind not in READERS:
        raise UnknownNameError("surface kind", kind, SURFACE_KINDS)
    return READERS[kind](d)
