"""Draw a hand so a person can check its sidecar by eye: link geometry, fingertip contacts
with their pad normals, the pads' touching parts, and the collision points with their radii,
in the palm frame: three views and a close-up of the first finger's tip."""

from __future__ import annotations

import numpy as np

from graspdb.hands.kinematics import hand_points
from graspdb.hands.model import HandModel

_MAX_FACES = 1500  # per link: enough to recognise a phalanx, few enough to draw quickly


def _decimated(mesh):
    if len(mesh.faces) <= _MAX_FACES:
        return mesh
    try:
        return mesh.simplify_quadric_decimation(face_count=_MAX_FACES)
    except Exception:  # the decimation backend is optional in trimesh: subsample faces
        keep = np.random.default_rng(0).choice(len(mesh.faces), _MAX_FACES, replace=False)
        return mesh.submesh([keep], append=True)


def _pad_points(hand: HandModel, hp) -> np.ndarray:
    """Points (N, 3), palm frame, of every pad's touching part (where contacts may lie)."""
    from graspdb.hands.pad_fit import cap_directions

    out = []
    for c in hand.contacts:
        R, p = (np.asarray(v, float) for v in hp.link_frames[c.link])
        nu = cap_directions(c.pad.rotation, c.pad.half_angle_deg, 300,
                            c.pad.side_half_angle_deg)
        pts = c.pad.support(nu)
        pts = pts[c.pad.on_face(pts)]
        out.append(pts @ R.T + p.ravel())
    return np.vstack(out) if out else np.zeros((0, 3))


def draw_hand(hand: HandModel, link_meshes: dict, out_png, q=None, title: str = "",
              ax_views=((25, 35), (25, 125), (85, -90))) -> dict:
    """Three views at coordinates ``q`` (default: mid-range) and a close-up of the first
    contact finger's tip (1540 × 1320 px); returns what was drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    q = hand.mid_q() if q is None else np.asarray(q, dtype=float)
    hp = hand_points(hand, hand.theta(q))
    tris = []
    for link, mesh in link_meshes.items():
        if link not in hp.link_frames:
            continue
        R, p = hp.link_frames[link]
        m = _decimated(mesh)
        tris.append(np.asarray(m.vertices)[np.asarray(m.faces)] @ np.asarray(R).T + np.ravel(p))
    tris = np.concatenate(tris) if tris else np.zeros((0, 3, 3))
    centres = np.array([np.ravel(c) for c in hp.sphere_centers]).reshape(-1, 3)
    radii = np.array([s.radius for s in hand.spheres])
    contacts = np.array([np.ravel(c) for c in hp.contact_points])
    normals = np.array([np.ravel(n) for n in hp.pad_normals])
    pads = _pad_points(hand, hp)
    pts = np.vstack([tris.reshape(-1, 3), centres, contacts])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid, half = (lo + hi) / 2, float(np.max(hi - lo)) / 2 + 0.01
    fig = plt.figure(figsize=(14, 12))
    u, v = np.mgrid[0:2 * np.pi:10j, 0:np.pi:6j]
    unit = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], -1)
    views = [(e, a, mid, half) for e, a in ax_views]
    if len(contacts):  # the first finger's tip, 3 cm around its pad
        views.append((ax_views[0][0], ax_views[0][1], contacts[0], 0.03))
    for k, (elev, azim, centre, extent) in enumerate(views):
        ax = fig.add_subplot(2, 2, k + 1, projection="3d")
        if len(tris):
            ax.add_collection3d(Poly3DCollection(tris, facecolor=(0.6, 0.6, 0.65, 0.25),
                                                 edgecolor="none"))
        for c, r in zip(centres, radii):
            s = c + r * unit
            ax.plot_wireframe(s[..., 0], s[..., 1], s[..., 2], color="tab:blue", lw=0.3)
        ax.scatter(*pads.T, color="orange", s=1, alpha=0.5, label="pads (touching part)")
        ax.scatter(*contacts.T, color="red", s=25, label="pad middles")
        ax.quiver(*contacts.T, *(0.02 * normals).T, color="red", lw=1.2)
        ax.quiver(0, 0, 0, *(0.05 * np.asarray(hand.palm_normal)), color="green", lw=1.5)
        for setlim, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
            setlim(c - extent, c + extent)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=elev, azim=azim)
        ax.set_xlabel("x (m)"), ax.set_ylabel("y (m)"), ax.set_zlabel("z (m)")
    fig.axes[0].legend(loc="upper left", fontsize=8)
    fig.suptitle(title or f"{hand.name}: links (grey), collision points (blue), pads (orange), "
                          f"pad middles and axes (red), palm normal (green); palm frame "
                          f"{hand.palm_link}; bottom right: {hand.contacts[0].finger}'s tip")
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return {"links": len(link_meshes), "spheres": int(len(radii)),
            "contacts": int(len(contacts)), "triangles": int(len(tris)),
            "pad_points": int(len(pads))}
