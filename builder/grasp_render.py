"""Draw one stored grasp in the object frame: the object's surface, the hand's kinematic
skeleton and collision spheres, contacts with their forces and normals (paper Figs. 9, 11).

A library stores the hand model without link meshes, so the hand is drawn from what the
model has: segments between consecutive link frame origins (palm to each finger, joint to
joint, the last link to its fingertip contact or farthest collision sphere) and the
collision spheres themselves, translucent, which are the volume the program keeps out of
the object. The surface is triangulated once per report and reused for every panel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspdb.hands.kinematics import hand_points, quat_to_matrix, to_object_frame
from graspdb.hands.model import HandModel
from graspdb.objects.base import ImplicitSurface
from graspdb.objects.superquadric import Superquadric

OBJECT_COLOUR = (0.55, 0.62, 0.75, 0.30)
SPHERE_COLOUR = (0.95, 0.60, 0.20, 0.22)
PALM_COLOUR = (0.35, 0.35, 0.35, 0.25)
LEGEND = ("object surface (blue-grey), hand skeleton (black: link frame origins, palm "
          "frame to each finger; grey: the palm between the fingers' bases), collision "
          "spheres (orange), contacts (red dots), force on the object (red arrows, length ∝ "
          "force / max contact force), outward surface normals (green), object frame axes "
          "x y z (thin red, green, blue)")


def _spow(x, e):
    return np.sign(x) * np.abs(x) ** e


def _grid_faces(P: np.ndarray, ok: np.ndarray | None = None) -> np.ndarray:
    """Quads of a (nu, nv, 3) grid of points as triangles (T, 3, 3); ``ok`` masks points."""
    a, b, c, d = P[:-1, :-1], P[1:, :-1], P[1:, 1:], P[:-1, 1:]
    tris = np.concatenate([np.stack([a, b, c], -2).reshape(-1, 3, 3),
                           np.stack([a, c, d], -2).reshape(-1, 3, 3)])
    if ok is None:
        return tris
    oa, ob, oc, od = ok[:-1, :-1], ok[1:, :-1], ok[1:, 1:], ok[:-1, 1:]
    keep = np.concatenate([(oa & ob & oc).ravel(), (oa & oc & od).ravel()])
    return tris[keep]


def superquadric_mesh(sq: Superquadric, nu: int = 48, nv: int = 25) -> np.ndarray:
    """The parametric surface (c, s: signed powers of cos, sin):
    x = a c(η)^ε1 c(ω)^ε2, y = b c(η)^ε1 s(ω)^ε2, z = c s(η)^ε1."""
    eta = np.linspace(-np.pi / 2, np.pi / 2, nv)
    omega = np.linspace(-np.pi, np.pi, nu)
    E, W = np.meshgrid(eta, omega)  # (nu, nv)
    ce = _spow(np.cos(E), sq.eps1)
    P = np.stack([sq.a * ce * _spow(np.cos(W), sq.eps2), sq.b * ce * _spow(np.sin(W), sq.eps2),
                  sq.c * _spow(np.sin(E), sq.eps1)], -1)
    return _grid_faces(P)


def radial_mesh(surface: ImplicitSurface, nu: int = 44, nv: int = 24, samples: int = 48,
                bisections: int = 18) -> np.ndarray:
    """Any surface's zero level set, triangulated by its radial parameterisation: along each
    ray of a longitude-latitude grid from the centre, the outermost crossing of g from
    inside to outside (bisected). Exact for star-shaped objects; elsewhere this is the hull
    seen from outside (a mug's inside is lost). Rays without a crossing are left out."""
    centre = np.asarray(getattr(surface, "centre", np.zeros(3)), float)
    axes = np.asarray(getattr(surface, "axes", np.ones(3)), float)
    reach = 1.6 * surface.bounding_radius / float(np.min(axes))  # beyond the object on every ray
    th = np.linspace(0.0, np.pi, nv)
    ph = np.linspace(-np.pi, np.pi, nu)
    T, Ph = np.meshgrid(th, ph)
    d = np.stack([np.sin(T) * np.cos(Ph), np.sin(T) * np.sin(Ph), np.cos(T)], -1).reshape(-1, 3)
    d = d * axes  # rays scaled like the prior ellipsoid: evenly spread over elongated objects
    t = np.linspace(0.0, reach, samples)
    g = surface.g((centre + t[None, :, None] * d[:, None, :]).reshape(-1, 3)).reshape(len(d), -1)
    cross = (g[:, :-1] < 0) & (g[:, 1:] >= 0)
    ok = cross.any(1)
    last = samples - 2 - np.argmax(cross[:, ::-1], axis=1)  # outermost crossing interval
    lo, hi = t[last], t[last + 1]
    for _ in range(bisections):
        mid = 0.5 * (lo + hi)
        inside = surface.g(centre + mid[:, None] * d) < 0
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    P = centre + (0.5 * (lo + hi))[:, None] * d
    return _grid_faces(P.reshape(nu, nv, 3), ok.reshape(nu, nv))


def surface_mesh(surface: ImplicitSurface) -> np.ndarray:
    """Triangles (T, 3, 3) of the object's surface in the object frame."""
    if isinstance(surface, Superquadric):
        return superquadric_mesh(surface)
    return radial_mesh(surface)


_U, _V = np.meshgrid(np.linspace(0, 2 * np.pi, 9), np.linspace(0, np.pi, 6))
_UNIT_SPHERE = _grid_faces(np.stack([np.cos(_U) * np.sin(_V), np.sin(_U) * np.sin(_V),
                                     np.cos(_V)], -1))


@dataclass(frozen=True, eq=False)
class HandGeometry:
    """What is drawn of the hand for one grasp, object frame."""

    segments: np.ndarray  # (S, 2, 3) skeleton segments
    sphere_centres: np.ndarray  # (B, 3)
    sphere_radii: np.ndarray  # (B,)
    palm: np.ndarray  # (3,) palm frame origin
    palm_polygon: np.ndarray  # (P, 3): hull of the palm origin and the fingers' bases, or (0, 3)


def hand_geometry(hand: HandModel, theta, position, quaternion_xyzw) -> HandGeometry:
    """The skeleton and spheres of ``hand`` at joint angles θ (every revolute joint, as in
    /grasps joint_positions) and palm pose (object frame)."""
    q = np.asarray(quaternion_xyzw, float)
    hp = to_object_frame(hand_points(hand, np.asarray(theta, float)),
                         quat_to_matrix(q / np.linalg.norm(q)), np.asarray(position, float))
    origin = {k: np.ravel(p) for k, (_, p) in hp.link_frames.items()}
    segs = [(origin[j.parent], origin[j.child]) for j in hand.joints]
    parents = {j.parent for j in hand.joints}
    tips: dict[str, list] = {}
    for c, p in zip(hand.contacts, hp.contact_points):
        tips.setdefault(c.link, []).append(np.ravel(p))
    for s, p in zip(hand.spheres, hp.sphere_centers):
        tips.setdefault(s.link, []).append(np.ravel(p))
    for link, pts in tips.items():  # end links: on to their farthest contact or sphere
        if link not in parents and link != hand.palm_link:
            far = max(pts, key=lambda x: np.linalg.norm(x - origin[link]))
            segs.append((origin[link], far))
    segs = [s for s in segs if np.linalg.norm(s[1] - s[0]) > 1e-6]
    bases = [origin[hand.palm_link]] + [origin[j.child] for j in hand.joints
                                        if j.parent == hand.palm_link]
    return HandGeometry(np.array(segs).reshape(-1, 2, 3),
                        np.array([np.ravel(c) for c in hp.sphere_centers]).reshape(-1, 3),
                        np.array([s.radius for s in hand.spheres]), origin[hand.palm_link],
                        _plane_hull(np.array(bases)))


def _plane_hull(pts: np.ndarray) -> np.ndarray:
    """The convex hull (in order) of points in their best-fit plane; (0, 3) if degenerate."""
    from scipy.spatial import ConvexHull, QhullError

    pts = np.unique(np.round(pts, 9), axis=0)
    if len(pts) < 3:
        return np.zeros((0, 3))
    c = pts.mean(0)
    _, sv, vt = np.linalg.svd(pts - c)
    if sv[1] < 1e-6:
        return np.zeros((0, 3))
    try:
        hull = ConvexHull((pts - c) @ vt[:2].T)
    except QhullError:
        return np.zeros((0, 3))
    return pts[hull.vertices]


def draw_grasp(ax, surface_tris: np.ndarray, hand: HandModel, theta, position, quaternion,
               contact_points, contact_normals, contact_forces, *, radius: float,
               title: str = "") -> None:
    """Draw one grasp into a 3-D axes (``radius``: the object's bounding radius, m)."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    geo = hand_geometry(hand, theta, position, quaternion)
    spheres = (geo.sphere_centres[:, None, None, :]
               + geo.sphere_radii[:, None, None, None] * _UNIT_SPHERE[None]).reshape(-1, 3, 3)
    faces = np.concatenate([surface_tris, spheres])
    colours = np.array([OBJECT_COLOUR] * len(surface_tris) + [SPHERE_COLOUR] * len(spheres))
    ax.add_collection3d(Poly3DCollection(faces, facecolors=colours, edgecolors="none"))
    if len(geo.palm_polygon):
        ax.add_collection3d(Poly3DCollection([geo.palm_polygon], facecolors=[PALM_COLOUR],
                                             edgecolors=[(0.2, 0.2, 0.2, 0.8)], linewidths=0.8))
    ax.add_collection3d(Line3DCollection(geo.segments, colors="black", linewidths=1.6))
    ax.scatter(*geo.palm, color="black", s=14, marker="s", depthshade=False)
    cp = np.asarray(contact_points, float).reshape(-1, 3)
    n = np.asarray(contact_normals, float).reshape(-1, 3)
    f = np.asarray(contact_forces, float).reshape(-1, 3)
    scale = 0.6 * radius / max(hand.max_contact_force, 1e-9)
    ax.scatter(*cp.T, color="red", s=16, depthshade=False)
    ax.quiver(*cp.T, *(scale * f).T, color="red", linewidths=1.4)
    ax.quiver(*cp.T, *(0.25 * radius * n).T, color="green", linewidths=1.0)
    pts = np.vstack([surface_tris.reshape(-1, 3) if len(surface_tris) else np.zeros((1, 3)),
                     geo.segments.reshape(-1, 3), cp])
    lo, hi = pts.min(0), pts.max(0)
    mid, half = (lo + hi) / 2, float(np.max(hi - lo)) / 2 * 1.02 + 1e-3
    for setlim, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid):
        setlim(c - half, c + half)
    ax.set_box_aspect((1, 1, 1), zoom=1.25)
    # look from beside the palm, turned 60° about z, so the fingers are not behind the palm
    az = np.degrees(np.arctan2(geo.palm[1], geo.palm[0])) + 60.0
    ax.view_init(elev=22, azim=float(az))
    ax.set_axis_off()  # an object-frame triad instead of the axes' boxes
    L = 0.35 * radius
    for k, col in enumerate(("tab:red", "tab:green", "tab:blue")):
        ax.plot(*np.stack([np.zeros(3), L * np.eye(3)[k]], 1), color=col, lw=0.8, alpha=0.6)
    ax.set_title(title, fontsize=8)
