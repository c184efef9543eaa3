"""Draw a grasp (hand links, collision spheres, contacts, object surface) with matplotlib."""

from __future__ import annotations

import numpy as np

from hands.kinematics import hand_points_in_object
from hands.model import HandModel
from objects.base import ImplicitSurface


def draw_grasp(ax, hand: HandModel, surface: ImplicitSurface, position, quaternion, q,
               forces=None) -> None:
    """Object surface as a light point cloud, links as lines, spheres as circles, contacts red."""
    hp = hand_points_in_object(hand, position, quaternion, q)
    pts = surface._surface_sample if hasattr(surface, "_surface_sample") else None
    if pts is not None:
        ax.scatter(*pts[::3].T, s=1, c="0.75", alpha=0.3)
    for j in hand.joints:
        a, b = hp.link_frames[j.parent][1], hp.link_frames[j.child][1]
        ax.plot(*np.stack([a, b]).T, c="tab:blue", lw=2)
    for s, c in zip(hand.spheres, hp.sphere_centers):
        u, v = np.mgrid[0:2 * np.pi:12j, 0:np.pi:7j]
        ax.plot_wireframe(c[0] + s.radius * np.cos(u) * np.sin(v),
                          c[1] + s.radius * np.sin(u) * np.sin(v),
                          c[2] + s.radius * np.cos(v), color="tab:green", lw=0.3)
    cp = np.array(hp.contact_points)
    ax.scatter(*cp.T, c="red", s=25)
    if forces is not None:
        f = np.asarray(forces) / max(np.max(np.linalg.norm(forces, axis=1)), 1e-12) * 0.03
        for p, d in zip(cp, f):
            ax.plot(*np.stack([p, p + d]).T, c="red", lw=1.5)
    r = surface.bounding_radius * 1.6
    ax.set_xlim(-r, r), ax.set_ylim(-r, r), ax.set_zlim(-r, r)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)"), ax.set_ylabel("y (m)"), ax.set_zlabel("z (m)")
