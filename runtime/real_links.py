"""The service check's look at the hand's real links (its URDF/MJCF meshes' samples,
hands/real_geometry.py) against the object surface, as the verifier looks: samples whose
group of 1 cm cells cannot come near the object are left out by a bound (``ball_gaps``),
the others and the dense samples around those near it measured. Object frame, m."""

from __future__ import annotations

import time

import numpy as np

from graspdb.hands.model import HandModel
from graspdb.hands.real_geometry import REFINE_MARGIN
from graspdb.runtime.surface_calls import estimate, lower_bound

REAL_TOL = 9e-4  # m of the real hand geometry inside: the verifier allows 1 mm; 0.1 mm is
# left for the distance estimate (measured within 0.016 mm of the verifier's on 20 Barrett grasps)
FREE_LINK_CLEARANCE = 1e-4  # m the real links without a contact keep outside (the verifier: 0)


def late(deadline: float | None) -> bool:
    """Whether ``deadline`` (time.perf_counter() s; None: none) has passed."""
    return deadline is not None and time.perf_counter() > deadline


CULL_MARGIN = 1e-3  # m beyond REFINE_MARGIN a group's ball must keep to be left out
GRID_SLOPE = 1.5  # a grid's g changes at most this much per m (a distance field: about 1)


def ball_gaps(surface, centres: np.ndarray, radii: np.ndarray,
              engine: str = "auto") -> np.ndarray | None:
    """(C,) m that balls (centres (C, 3), radii (C,)) keep from the object at least, or
    None where the surface gives no such bound: a superquadric's tangent plane at its
    radial projection (a convex body lies behind it), a grid's g less GRID_SLOPE × the
    radius (a distance field's slope is about 1); a GP's g is no distance."""
    kind = getattr(surface, "kind", None)
    if kind == "superquadric":
        # the body lies inside its box (±a, ±b, ±c): the distance to the box is a bound too,
        # and a tenth of the tangent plane's cost (fractional powers); measured on the
        # Barrett's passing samples, it leaves 4 % of the groups for the tangent bound
        half = np.array([surface.a, surface.b, surface.c])
        gap = np.linalg.norm(np.maximum(np.abs(centres) - half, 0.0), axis=1) - radii
        close = gap <= REFINE_MARGIN + CULL_MARGIN
        gap[close] = np.maximum(gap[close], lower_bound(surface, centres[close], engine)
                                - radii[close])
        return gap
    if kind == "sdf_grid":  # its g is its distance estimate
        return estimate(surface, centres, engine) - GRID_SLOPE * radii
    return None


def near_samples(surface, geometry, link_frames: dict, engine: str = "auto",
                 truth=None) -> np.ndarray:
    """(N,) bool over geometry.points(link_frames): the samples whose group's ball
    (HandGeometry.chunks, 1 cm cells) may come within REFINE_MARGIN + CULL_MARGIN of the
    object (``ball_gaps``); the others lie farther than REFINE_MARGIN from it, and the
    check below would not look at them (measured on the Barrett: 95 % of its 24k samples
    at a grasp, half a passing check's time). ``truth`` (runtime.truth_checks.TruthMesh):
    those the mesh may put that near too (farther by the grid's local error bound)."""
    links, centres, radii, owner, label = geometry.chunk_table
    keys = [k for k in geometry.samples if k in link_frames]
    if tuple(keys) != links:  # a subset of the links: every sample stays
        return np.ones(sum(len(geometry.samples[k]) for k in keys), bool)
    R = np.array([link_frames[k][0] for k in links], float).reshape(-1, 3, 3)
    o = np.array([link_frames[k][1] for k in links], float).reshape(-1, 3)
    world = np.einsum("cij,cj->ci", R[owner], centres) + o[owner]
    gap = ball_gaps(surface, world, radii, engine)
    if gap is None:
        return np.ones(len(label), bool)
    if truth is not None:
        gap = gap - truth.local_bound(world, wide=True, engine=engine)
    return (gap <= REFINE_MARGIN + CULL_MARGIN)[label]


def real_penetration(hand: HandModel, surface, geometry, hp, engine: str = "auto",
                     deadline: float | None = None, truth=None) -> tuple[float, bool | None]:
    """(m the contact links' real geometry lies inside, whether that is within REAL_TOL and
    every other link keeps FREE_LINK_CLEARANCE outside) for the hand at ``hp``'s frames;
    (nan, None) when ``deadline`` passed first. ``truth`` (runtime.truth_checks.TruthMesh):
    the coarse samples the mesh may put within REFINE_MARGIN are asked of it, those it does
    put there seed the dense samples (the verifier's seeds), and the dense samples' depths
    the grid cannot vouch for are the mesh's too."""
    # the real links, not the program's spheres: measured, 1 of 26 Allegro samples on the
    # soup can passed everything else and failed the verifier's real penetration
    frames = hp.link_frames
    if late(deadline):
        return float("nan"), None
    near = near_samples(surface, geometry, frames, engine=engine, truth=truth)
    if late(deadline):  # each step below up to a millisecond (a YCB mug's rim)
        return float("nan"), None
    P = geometry.points(frames, where=near)
    sd = np.full(len(near), np.inf)  # the others are farther than REFINE_MARGIN
    sd[near] = estimate(surface, P, engine)
    # links without a contact: the verifier allows none of them inside
    off_tips = ~geometry.on_links(frames, hand.contact_links)
    if late(deadline):
        return float("nan"), None
    if truth is not None:
        # the mesh's distance below REFINE_MARGIN, where the grid's may be wrong about it:
        # exact below it, a bound above it elsewhere, so the seeds below are the mesh's
        # (and these depths, checked against limits below REFINE_MARGIN, the mesh's)
        got = truth.corrected(P, sd[near], REFINE_MARGIN, engine, deadline)
        if got is None:
            return float("nan"), None
        sd[near] = got
    # the dense samples around those near the surface, as the verifier looks (a rim lies
    # deeper than the coarse samples say)
    Q, _, q_tip = geometry.refine(frames, sd < REFINE_MARGIN, hand.contact_links)
    if len(Q):
        if late(deadline):
            return float("nan"), None
        sd_q = estimate(surface, Q, engine)
        if truth is not None:
            # the mesh's depth wherever the grid's leaves it in doubt
            sd_q = truth.corrected(Q, sd_q, np.where(q_tip, -REAL_TOL, FREE_LINK_CLEARANCE),
                                   engine, deadline)
            if sd_q is None:
                return float("nan"), None
        sd = np.concatenate([sd, sd_q])
        off_tips = np.concatenate([off_tips, ~q_tip])
    real = float(max(0.0, -np.min(sd[~off_tips], initial=np.inf)))
    return real, real <= REAL_TOL and np.min(sd[off_tips], initial=np.inf) >= FREE_LINK_CLEARANCE
