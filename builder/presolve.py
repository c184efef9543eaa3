"""A first solve on a smoothed object for the programs on mesh grids (objects/sdf_grid.py).

IPOPT stalls on a mesh's sharp features (a can's rims, a box's edges): most grid solves of
the Allegro ran to the 600-iteration cap, while the same hand converged on a rounded
superquadric of the same shape. And the outer points that keep a box link's corners out of
the object (hands.collision_points.outer_points, zero-radius collision points) cost an
SDF evaluation each per iteration. So a trial on a grid is solved in two stages:

1. from the start, on the grid smoothed by a Gaussian of ``sigma`` nodes, with the
   inscribed spheres only (the hand without its zero-radius points): a smooth, cheaper
   program that converges far more often;
2. the real program (the raw grid, every collision point) from that answer, a close start.
   Its solution is the trial's, verified as any other (the true mesh, the hand's real
   geometry), so every stored grasp solves the real program; the first stage's time and
   iterations are the trial's ``attempts``.

Measured with bench/real_objects.py (``--models grid grid-direct``; 12 paper starts on each
of the soup can, mustard bottle, cracker box and banana meshes, μ 0.5, ratio 0.22, verified
against the mesh and the real geometry; README "Two stages on a grid"): verified of 48, two
stages against the raw grid alone, Allegro (8 outer points per link) 15 against 9, Barrett
15 against 9, iCub 8 against 2; the iCub's trials take about twice as long, the others'
about as long.

That was on payload cells. On force closure alone (weight 0, FRoGGeR's task; 2026-12-25,
``bench/solver_options.py --task closure``, the same four meshes, facing starts) the real
program straight from the start verified a quarter fewer trials for half the CPU: per
verified grasp 0.57–0.73 × the CPU on the Allegro, 0.68 × on the Barrett and 0.81 × on the
iCub, which lost almost half its grasps (README, on FRoGGeR's task). So a cell
with no payload takes no first stage (``ProgramOptions.presolve_unloaded``, the spec's
``solver.presolve_unloaded``, false by default); on the payload cells (half as many
verified without it) every cold start takes both.
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache

from graspdb.hands.model import HandModel

#: the smoothing of the first stage, in grid nodes (≈ 2–3 mm on the YCB meshes' 48³ grids)
PRESOLVE_SIGMA = 1.0


@lru_cache(maxsize=16)
def inscribed_only(hand: HandModel) -> HandModel:
    """``hand`` without its zero-radius collision points (itself when it has none)."""
    kept = tuple(s for s in hand.spheres if s.radius > 0)
    return hand if len(kept) == len(hand.spheres) else dataclasses.replace(hand, spheres=kept)


@lru_cache(maxsize=16)
def _smoothed(surface, sigma: float):
    return surface.smoothed(sigma)


def first_stage(hand: HandModel, surface, sigma: float):
    """(hand, surface) of the first stage, or None where there is none: a surface that is
    not a grid, or ``sigma`` 0."""
    if sigma <= 0 or getattr(surface, "kind", None) != "sdf_grid":
        return None
    return inscribed_only(hand), _smoothed(surface, float(sigma))
