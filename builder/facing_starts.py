"""Starts that face the object: the paper's 42 palm orientations, each aimed at the object.

The paper's starts (builder/starts.py) put the palm at three fixed points beyond the bounding
sphere and turn it along 42 directions spread over the sphere, so for most of them the palm
faces away from the object and IPOPT spends its first hundreds of iterations bringing it
round (most of a mesh trial's time, issue 14). Here each of the 42 directions u is the palm
normal, pointing into the object, and the palm sits on the line through an aim point along
u, ``standoff`` beyond the object's outermost surface crossing on that line. The three aim
points of a direction are the object's centre and two points along its longest axis (made
normal to u), so the three starts of one orientation touch different parts of an elongated
object, as the paper's three positions do. Same count (126), same orientations.
"""

from __future__ import annotations

import numpy as np

from graspdb.builder.starts import Start, orientation_towards, palm_directions, spread_subset
from graspdb.errors import InvalidValueError

AIM_NAMES = ("centre", "axis_plus", "axis_minus")
AIM_FRACTION = 0.5  # of the half-extent along the longest axis: well inside the object
_GRID = 24  # samples per axis of the inside test that gives the object's axes
_RAY_STEP = 0.002  # m: the outermost crossing is found to this step


def object_axes(surface) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centre (3,), axes (3, 3) rows longest first, half-extents (3,)) m, object frame, of
    the points inside the surface (g < 0) on a grid over its bounding sphere."""
    r = float(surface.bounding_radius)
    t = np.linspace(-r, r, _GRID)
    P = np.stack(np.meshgrid(t, t, t, indexing="ij"), axis=-1).reshape(-1, 3)
    P = P[np.linalg.norm(P, axis=1) <= r]
    inside = P[np.asarray(surface.g(P)) < 0]
    if len(inside) < 4:
        raise InvalidValueError("object for facing starts", surface.name,
                                "a surface with an inside (g < 0) larger than its grid's step "
                                f"{2 * r / (_GRID - 1) * 1e3:.1f} mm")
    centre = inside.mean(axis=0)
    _, _, vt = np.linalg.svd(inside - centre, full_matrices=False)
    proj = (inside - centre) @ vt.T
    half = 0.5 * (proj.max(axis=0) - proj.min(axis=0))
    return centre, vt, half


def outermost_crossing(surface, aim: np.ndarray, u: np.ndarray) -> float:
    """t (m) of the outermost point aim − t·u with g ≤ 0 (the last surface the palm meets
    coming in along u); where the line misses the object, of its point nearest it (least g)."""
    r = float(surface.bounding_radius)
    t = np.arange(-2 * r, 2 * r + _RAY_STEP, _RAY_STEP)
    g = np.asarray(surface.g(aim[None] - t[:, None] * u[None]))
    inside = np.nonzero(g <= 0)[0]
    return float(t[inside[-1]] if len(inside) else t[int(np.argmin(g))])


def facing_starts(surface, standoff: float = 0.06, palm_normal=(0.0, 0.0, 1.0),
                  n: int | None = None) -> list[Start]:
    """126 starts (or a spread ``n`` of them, as ``paper_starts`` picks): palm normal along
    each of the 42 directions, aimed at the centre and at ±AIM_FRACTION of the longest
    half-axis, ``standoff`` m beyond the outermost surface on that line (object frame)."""
    centre, axes, half = object_axes(surface)
    starts = []
    for k, u in enumerate(palm_directions()):
        u = u / np.linalg.norm(u)
        quat = tuple(orientation_towards(u, palm_normal))
        # the longest axis made normal to u (the second where u runs along the first)
        a = axes[0] - (axes[0] @ u) * u
        if np.linalg.norm(a) < 0.3:
            a = axes[1] - (axes[1] @ u) * u
        a = a / np.linalg.norm(a) * AIM_FRACTION * half[0]
        for name, aim in zip(AIM_NAMES, (centre, centre + a, centre - a)):
            t = outermost_crossing(surface, aim, u)
            pos = aim - (t + standoff) * u
            starts.append(Start(len(starts), tuple(map(float, pos)), quat,
                                f"facing/{name}/o{k}"))
    return spread_subset(starts, n)
