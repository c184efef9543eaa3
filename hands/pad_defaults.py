"""Sensible defaults for a fingertip contact from the link's geometry and its last joint.

The pad faces where the finger moves when it closes: for the last revolute joint before the
tip (axis a, pivot o) and the direction t from the pivot to the tip geometry, closing moves
the tip along ±a × t. The sign is the one that leads into the larger side of the finger's
flexion range (fingers flex further than they extend), summed over every joint of the chain
whose axis is parallel to a — not the last joint's range alone, which on some hands is
small, mostly negative or coupled. The contact point is the middle of the distal surface
that faces along that normal.
"""

from __future__ import annotations

import numpy as np
import trimesh

from graspdb.hands.model import Joint


def chain_to(joints: dict[str, Joint], link: str, root: str) -> list[Joint]:
    """Joints from ``root`` down to ``link`` (root first); joints: child link → joint."""
    out, cur = [], link
    while cur != root:
        out.append(joints[cur])
        cur = joints[cur].parent
    return out[::-1]


def _inverse(T: np.ndarray) -> np.ndarray:
    inv = np.eye(4)
    inv[:3, :3] = T[:3, :3].T
    inv[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return inv


def default_pad(chain: list[Joint], mesh: trimesh.Trimesh | None
                ) -> tuple[np.ndarray, np.ndarray] | None:
    """(point, normal) in the tip link's frame, or None without geometry or a joint.

    ``chain``: joints from the palm to the tip link; ``mesh``: geometry in the tip frame."""
    found = closing_directions(chain, mesh)
    return None if found is None else found[:2]


def closing_sign(chain: list[Joint], k: int) -> float:
    """+1 if the finger closes towards positive angles of joint ``chain[k]``, else −1: the
    flexion range on each side, over the chain's joints whose axes are parallel to its axis
    (each read in the convention of chain[k]'s axis), decides."""
    R = np.eye(3)  # chain root → each joint's frame (after its origin), at θ = 0
    frames = []
    for j in chain:
        R = R @ j.origin[:3, :3]
        frames.append(R)
    ref = frames[k] @ chain[k].axis
    plus = minus = 0.0
    for i, j in enumerate(chain):
        if not j.revolute:
            continue
        c = float((frames[i] @ j.axis) @ ref)
        if abs(c) < 0.9:  # a spread or twist joint: not flexion
            continue
        up, down = max(j.upper, 0.0), max(-j.lower, 0.0)
        plus, minus = (plus + up, minus + down) if c > 0 else (plus + down, minus + up)
    return 1.0 if plus >= minus else -1.0


def closing_directions(chain: list[Joint], mesh: trimesh.Trimesh | None):
    """(point, normal, along) in the tip frame: the default pad point and normal, and the
    unit direction from the last joint's pivot towards the tip geometry; or None."""
    k = max((i for i, j in enumerate(chain) if j.revolute), default=None)
    if k is None or mesh is None or len(mesh.vertices) == 0:
        return None
    J = chain[k]
    T = np.eye(4)  # J's child frame → tip frame is the product of the fixed joints after J
    for j in chain[k + 1:]:
        T = T @ j.origin
    to_tip = _inverse(T)
    axis = to_tip[:3, :3] @ J.axis
    pivot = to_tip[:3, 3]
    V = np.asarray(mesh.vertices)
    t = V.mean(axis=0) - pivot
    if np.linalg.norm(t) < 1e-6:
        return None
    t /= np.linalg.norm(t)
    n = np.cross(axis, t)
    if np.linalg.norm(n) < 1e-6:
        return None
    n = closing_sign(chain, k) * n / np.linalg.norm(n)
    # the pad: the part of the distal surface that faces n (within 20°); the surface sample
    # nearest its centre. Sampling the surface (not the vertices) keeps flat faces, which
    # have few vertices, from being outvoted by finely meshed curved ones.
    P, face = trimesh.sample.sample_surface(mesh, 3000, seed=0)
    N = mesh.face_normals[face]
    s = (P - pivot) @ t
    distal = s >= s.min() + 0.3 * (s.max() - s.min())
    facing = distal & (N @ n >= np.cos(np.radians(20.0)))
    if not facing.any():  # no face looks that way: the outermost distal sample
        return np.asarray(P[distal][np.argmax(P[distal] @ n)], float), n, t
    centre = P[facing].mean(axis=0)
    point = P[facing][np.argmin(np.linalg.norm(P[facing] - centre, axis=1))]
    return np.asarray(point, float), n, t
