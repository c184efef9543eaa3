"""Single-view clouds: detect them, find the viewing direction, and place the prior behind.

A camera sees the front of an object only. The cloud is then a shell, and its bounding box
(which the GP's prior ellipsoid would otherwise use) holds only the front part of the
object's depth: the completed surface comes out flattened. This module measures how much
of the sphere of directions around the cloud is covered by points (a closed scan covers it
all, a shell about half), finds the direction the camera looked along, and gives a prior
ellipsoid whose depth behind the visible front is that of the object's narrower lateral
extent: exact for a cylinder seen from its side, a plausible guess for anything convex.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspdb.objects.gp import box_prior, fibonacci_sphere
from graspdb.objects.sampling import farthest_points  # the same spreading as the GP fit

SINGLE_VIEW_COVERAGE = 0.8  # below this fraction of covered directions a cloud is a shell
_CONE_DEG = 20.0  # a direction is covered when a point lies within this angle of it
_N_DIRECTIONS = 200


@dataclass(frozen=True, eq=False)
class SingleView:
    """How a single-view cloud was completed (object frame, metres)."""

    view_direction: np.ndarray  # (3,) unit, from the camera towards the object
    coverage: float  # fraction of directions around the cloud with points in them
    source: str  # "viewpoint" (given by the file or the caller) or "estimated"
    prior_centre: np.ndarray  # (3,) centre of the prior ellipsoid
    prior_axes: np.ndarray  # (3,) its half-extents
    interior: np.ndarray  # (k, 3) points just behind and in front of the visible surface
    interior_labels: np.ndarray  # (k,) their g labels (−δ/a behind, +δ/a in front)

    def describe(self) -> str:
        v = ", ".join(f"{x:+.2f}" for x in self.view_direction)
        return (f"single-view cloud ({self.coverage:.0%} of directions covered): view "
                f"direction ({v}) {self.source}; unseen side completed by a prior ellipsoid "
                f"of half-extents {np.round(self.prior_axes * 1e3, 1).tolist()} mm")


def direction_coverage(points: np.ndarray) -> float:
    """Fraction of directions from the bounding-box centre that have a point within
    20° of them: 1 for a closed scan, about 0.5–0.7 for one view."""
    centre = (points.min(axis=0) + points.max(axis=0)) / 2
    u = points - centre
    u = u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    best = np.max(fibonacci_sphere(_N_DIRECTIONS) @ u.T, axis=1)
    return float(np.mean(best > np.cos(np.radians(_CONE_DEG))))


def estimate_view_direction(points: np.ndarray) -> np.ndarray:
    """The camera's viewing direction (towards the object) from the shell's shape alone.

    The shell is thinnest along the view, so that is the axis; its sign comes from the rim:
    a convex object's silhouette lies behind the part nearest the camera, so depth grows
    with the distance from the shell's middle. A flat face seen head-on has no rim and
    leaves the sign to chance: give a viewpoint for such clouds.
    """
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    axis = vt[2]
    depth = (points - c) @ axis
    lateral = (points - c) @ vt[:2].T
    lateral -= (lateral.min(axis=0) + lateral.max(axis=0)) / 2
    radius = np.linalg.norm(lateral / np.maximum(np.ptp(lateral, axis=0) / 2, 1e-9), axis=1)
    corr = np.corrcoef(depth, radius)[0, 1]
    return axis if corr >= 0 else -axis


def completion_prior(points: np.ndarray, view_direction: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(centre, half-extents) of an axis-aligned prior ellipsoid for a shell seen along
    ``view_direction`` (object frame): laterally the bounding box; in depth, from the
    visible front, at least as deep as the narrower lateral extent."""
    v = np.asarray(view_direction, float)
    k = int(np.argmax(np.abs(v)))  # the frame axis nearest the view
    centre, axes = box_prior(points)
    s = np.sign(v[k])
    u = s * points[:, k]  # depth, growing away from the camera
    lateral = [axes[i] for i in range(3) if i != k]
    half_depth = max((u.max() - u.min()) / 2, min(lateral))
    centre = centre.copy()
    axes = axes.copy()
    centre[k] = s * (u.min() + half_depth)
    axes[k] = half_depth
    return centre, axes


def complete_single_view(points: np.ndarray, viewpoint: np.ndarray | None = None
                         ) -> SingleView | None:
    """A SingleView for a shell-like cloud (object frame), or None for a closed one.

    ``viewpoint``: the camera position in the object frame, when known."""
    cov = direction_coverage(points)
    if cov >= SINGLE_VIEW_COVERAGE and viewpoint is None:
        return None
    if viewpoint is not None:
        v = points.mean(axis=0) - np.asarray(viewpoint, float)
        v, source = v / np.linalg.norm(v), "from the viewpoint"
    else:
        v, source = estimate_view_direction(points), "estimated from the shell's rim"
    centre, axes = completion_prior(points, v)
    inner, labels = interior_points(points, v, axes)
    return SingleView(v, cov, source, centre, axes, inner, labels)


def interior_points(points: np.ndarray, view_direction: np.ndarray, axes: np.ndarray,
                    n: int = 40, k: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Points a little behind and in front of the visible surface, along its normal at n
    spread-out points: (2n, 3) points and their (2n,) labels.

    One inside point at the centre cannot hold a GP to a shell: where the visible points lie
    inside the prior ellipsoid the residual is positive and spreads into the object, and the
    zero level set grows lobes. Points at depth δ under the surface, labelled with the
    value −δ/a that the prior's scale gives (a: its half-extent along the view), fix the sign
    of g on both sides of what was seen. Normals: local PCA over k neighbours, turned to face
    the camera; δ is a fifth of the narrowest half-extent.
    """
    from scipy.spatial import cKDTree

    v = np.asarray(view_direction, float)
    idx = farthest_points(points, min(n, len(points)), np.random.default_rng(0))
    _, nbr = cKDTree(points).query(points[idx], k=min(k, len(points)))
    Q = points[nbr] - points[nbr].mean(axis=1, keepdims=True)
    normals = np.linalg.eigh(np.einsum("nki,nkj->nij", Q, Q))[1][:, :, 0]
    normals *= -np.sign(normals @ v)[:, None]  # outward = towards the camera
    delta = 0.2 * float(np.min(axes))
    a_view = float(np.abs(v) @ axes)
    # and as many just in front, labelled +δ/a: without them the front keeps its lobes
    off = np.vstack([points[idx] - delta * normals, points[idx] + delta * normals])
    return off, np.repeat([-delta / a_view, delta / a_view], len(idx))
