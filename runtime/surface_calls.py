"""The service's surface calls, compiled where they can be: each of a surface's methods the
check asks for (``signed_distance_near``, ``distance_estimate``, ``distance_lower_bound``,
``normal``) is the compiled twin in runtime/surface_kernel.py where numba is installed and
the engine allows, else the surface's own numpy method (the reference). Object frame, m."""

from __future__ import annotations

import numpy as np


def compiled_call(method: str, surface, p, engine: str) -> np.ndarray:
    """surface.<method>(p), or the compiled function of that name in
    runtime/surface_kernel.py where numba is installed and ``engine`` allows ("numpy"
    keeps the surface's own method, the reference)."""
    if engine != "numpy":
        try:
            from graspdb.runtime import surface_kernel
        except ModuleNotFoundError:  # no numba: the surface's own method
            pass
        else:
            return getattr(surface_kernel, method)(surface, p)
    return getattr(surface, method)(p)


def near_distance(surface, p, engine: str = "auto") -> np.ndarray:
    """surface.signed_distance_near(p) (the superquadric's descent compiled: in numpy a
    quarter of a check's time)."""
    return compiled_call("signed_distance_near", surface, p, engine)


def estimate(surface, p, engine: str = "auto") -> np.ndarray:
    """surface.distance_estimate(p) (a grid's and a GP's compiled: a grid's 3.4× quicker)."""
    return compiled_call("distance_estimate", surface, p, engine)


def lower_bound(surface, p, engine: str = "auto") -> np.ndarray:
    """surface.distance_lower_bound(p) of a superquadric (compiled: numpy's fixed cost per
    call is most of it for the few dozen groups the box leaves, 190 against 20 µs)."""
    return compiled_call("distance_lower_bound", surface, p, engine)


def normal(surface, p, engine: str = "auto") -> np.ndarray:
    """surface.normal(p) (a grid's and a GP's compiled: their numpy calls cost 0.2–0.3 ms
    each whatever the points, most of a check on a YCB grid)."""
    return compiled_call("normal", surface, p, engine)
