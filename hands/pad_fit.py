"""Fit a fingertip pad (hands.pads) to a link's real geometry, and say how far off it is.

A convex body is fixed by its support function h(ν) = max_x x·ν. The pad's is
h_pad(ν) = centre·ν + ‖A Rᵀν‖ + ρ, so fitting centre and A to the mesh's own support
function over the pad's directions (those within the half angle of the pad axis) makes the
pad touch a plane of normal −ν exactly where the real finger would, up to the residual.
The mesh's support is taken over its convex hull, which is what a convex object meets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspdb.hands.pads import FingertipPad, pad_frame

EDGE_RADIUS = 0.001  # m: ρ, the rim's rounding; the ellipsoid takes the rest of the shape
FACE_INSET = 0.001  # m: a contact stays this far inside the finger's outline
# m: the least semi-axis of a round tip's ellipsoid (ρ fitted too). The exact fit of a
# capsule is a segment (semi-axes ≈ 0) grown by ρ, whose contact point runs along the side
# by 7 mm for 0.6° of tilt: the program's contact is then all but undetermined, and IPOPT
# did not converge (Allegro on the cylinder, 8 starts: 0 converged; with 2 mm, 6, the tip
# 0.8 mm off its capsule at most). Spheres are unaffected (a 2 mm sphere grown by ρ − 2 mm).
MIN_ROUND_SEMI_AXIS = 0.002
MIN_SEMI_AXIS = 1e-4  # m: a pad with a given edge radius (a flat face: the user's shape)


def cap_directions(axis_pad_frame_rotation: np.ndarray, half_angle_deg: float,
                   n: int = 600, side_half_angle_deg: float = 90.0) -> np.ndarray:
    """Unit directions (≤ n, 3), link frame, evenly spread within the half angle of the pad
    axis (column 0 of the rotation) and the side half angle of its x-y plane."""
    k = np.arange(n) + 0.5
    cos_b = np.cos(np.radians(half_angle_deg))
    z = 1 - (1 - cos_b) * k / n  # uniform in area on the cap
    phi = np.pi * (3 - np.sqrt(5)) * k
    r = np.sqrt(1 - z ** 2)
    local = np.stack([z, r * np.cos(phi), r * np.sin(phi)], axis=1)  # pad frame, x = axis
    local = local[np.abs(local[:, 2]) <= np.sin(np.radians(side_half_angle_deg)) + 1e-12]
    return local @ axis_pad_frame_rotation.T


@dataclass(frozen=True)
class PadFit:
    """A fitted pad and its support-function error against the real geometry (m)."""

    pad: FingertipPad
    max_error: float  # max |h_pad − h_mesh| over the cap's directions
    rms_error: float
    inside: float  # m: how far the real geometry reaches beyond the pad (max h_mesh − h_pad)
    thickened: bool = False  # a round tip's ellipsoid held at MIN_ROUND_SEMI_AXIS


def support_error(pad: FingertipPad, vertices: np.ndarray, n: int = 600) -> np.ndarray:
    """h_pad(ν) − h_mesh(ν) (n,) over the pad's directions: > 0 where the pad sticks out
    of the real finger, < 0 where the finger reaches beyond the pad."""
    nu = cap_directions(pad.rotation, pad.half_angle_deg, n, pad.side_half_angle_deg)
    h_mesh = np.max(nu @ np.asarray(vertices, float).T, axis=1)
    h_pad = np.sum(pad.support(nu) * nu, axis=1)
    return h_pad - h_mesh


def face_extent(vertices: np.ndarray, centre, R, inset: float = FACE_INSET):
    """(y_min, y_max, z_min, z_max) m, pad frame about ``centre``: the finger's front half
    (pad-frame x ≥ the centre's) across and along, less ``inset`` at each side."""
    local = (np.asarray(vertices, float) - centre) @ R
    front = local[local[:, 0] >= 0.0]
    if len(front) < 3:
        front = local
    (y0, z0), (y1, z1) = front[:, 1:].min(axis=0), front[:, 1:].max(axis=0)
    ins_y, ins_z = min(inset, (y1 - y0) / 4), min(inset, (z1 - z0) / 4)
    return (float(y0 + ins_y), float(y1 - ins_y), float(z0 + ins_z), float(z1 - ins_z))


def fit_pad(mesh, axis, along=None, half_angle_deg: float = 75.0,
            edge_radius: float | None = EDGE_RADIUS, side_half_angle_deg: float = 90.0,
            min_semi_axis: float | None = None) -> PadFit:
    """The pad (link frame) that best matches ``mesh`` (a trimesh in the link frame) on the
    side that faces ``axis``; ``along`` orients the pad frame (towards the tip).
    ``edge_radius`` None fits ρ too (a round tip: a capsule's end, a sphere).
    ``min_semi_axis`` (m) bounds the ellipsoid's semi-axes from below; None:
    MIN_ROUND_SEMI_AXIS when ρ is fitted, else MIN_SEMI_AXIS."""
    from scipy.optimize import least_squares

    R = pad_frame(axis, along)
    V = np.asarray(mesh.convex_hull.vertices, float)
    nu = cap_directions(R, half_angle_deg, 600, side_half_angle_deg)
    h_mesh = np.max(nu @ V.T, axis=1)
    local = nu @ R  # pad frame
    extent = np.ptp(V @ R, axis=0) / 2
    rho0 = EDGE_RADIUS if edge_radius is None else edge_radius

    def residual(x):
        c, a = x[:3], x[3:6]
        rho = x[6] if edge_radius is None else edge_radius
        return nu @ c + np.linalg.norm(local * a, axis=1) + rho - h_mesh

    if min_semi_axis is None:
        min_semi_axis = MIN_ROUND_SEMI_AXIS if edge_radius is None else MIN_SEMI_AXIS
    x0 = np.concatenate([V.mean(axis=0), np.maximum(extent - rho0, min_semi_axis)])
    lo = np.concatenate([np.full(3, -np.inf), np.full(3, min_semi_axis)])
    hi = np.concatenate([np.full(3, np.inf), np.full(3, 0.199)])
    if edge_radius is None:
        x0, lo, hi = np.append(x0, rho0), np.append(lo, 5e-4), np.append(hi, 0.05)
    sol = least_squares(residual, x0, bounds=(lo, hi), x_scale=1e-3)
    rho = float(sol.x[6]) if edge_radius is None else edge_radius
    pad = FingertipPad(sol.x[:3], R, sol.x[3:6], rho, half_angle_deg, side_half_angle_deg,
                       face_extent(V, sol.x[:3], R))
    err = support_error(pad, V)
    thickened = (min_semi_axis >= MIN_ROUND_SEMI_AXIS
                 and pad.semi_axes.min() <= min_semi_axis * (1 + 1e-6))
    return PadFit(pad, float(np.max(np.abs(err))), float(np.sqrt(np.mean(err ** 2))),
                  float(max(-np.min(err), 0.0)), thickened)
