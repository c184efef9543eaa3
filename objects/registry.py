"""Named built-in objects."""

from __future__ import annotations

from collections.abc import Callable

from graspdb.errors import UnknownNameError
from graspdb.objects.base import ImplicitSurface
from graspdb.objects.superquadric import Superquadric, cylinder

BUILTIN_OBJECTS: dict[str, Callable[[], ImplicitSurface]] = {
    "cylinder": cylinder,  # the paper's: radius 3 cm, height 12 cm
    "sphere": lambda: Superquadric(0.035, 0.035, 0.035, 1.0, 1.0, name="sphere"),
    "box": lambda: Superquadric(0.03, 0.045, 0.06, 0.2, 0.2, name="box"),
    "ellipsoid": lambda: Superquadric(0.03, 0.04, 0.06, 1.0, 1.0, name="ellipsoid"),
}


def load_object(name: str) -> ImplicitSurface:
    if name not in BUILTIN_OBJECTS:
        raise UnknownNameError("object", name, BUILTIN_OBJECTS)
    return BUILTIN_OBJECTS[name]()
