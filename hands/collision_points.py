"""Collision points (spheres with radii) from link geometry, for the program's "outside the
object" constraints and the verifier's penetration check.

Spheres stay spheres and capsules become rows of spheres along their axis. Any other closed
shape (box, cylinder, ellipsoid, mesh) gets inscribed spheres chosen greedily: candidate
centres inside the shape, each with the radius of its distance to the surface (so no sphere
sticks out and forbids a pose the real link allows), and at each step the candidate that
covers most of the not-yet-covered surface samples, until the surface is covered or the
budget is spent. An open mesh, whose inside is undefined, is covered through its convex
hull (slightly fatter than a concave link), and flat geometry through spheres on the
mid-plane of its oriented bounding box.

Inscribed spheres never forbid a pose the real link allows, but leave its faces bare between
them; a link that must not touch the object at all (one that carries no contact) is better
kept out by ``bounding_cover``: spheres whose union contains the whole link, a few mm fatter
than it.
"""

from __future__ import annotations

import numpy as np

from graspdb.hands.description import LinkGeometry

MIN_RADIUS = 0.002  # m: thinner geometry is a marker or a dummy, not a body


def _spread(n_max: int, length: float, r: float) -> int:
    return int(np.clip(np.ceil(max(length - 2 * r, 0.0) / r) + 1, 1, max(n_max, 1)))


def spheres_for(geom: LinkGeometry, max_n: int) -> list[tuple[np.ndarray, float]]:
    """Up to ``max_n`` (centre (3,), radius) in the link frame covering ``geom``."""
    if max_n < 1:
        return []
    if geom.sphere is not None:
        c, r = geom.sphere
        return [(np.asarray(c, float), float(r))]
    if geom.capsule is not None:
        a, b, r = geom.capsule
        n = int(np.clip(np.ceil(np.linalg.norm(b - a) / r) + 1, 2, max(max_n, 2)))
        return [((1 - t) * a + t * b, float(r)) for t in np.linspace(0, 1, n)][:max_n]
    if geom.mesh.is_watertight:
        return inscribed_cover(geom.mesh, max_n)
    try:  # an open mesh has no inside: cover its convex hull, which is closed
        return inscribed_cover(geom.mesh.convex_hull, max_n)
    except Exception:  # qhull fails on flat or degenerate geometry
        return _obb_spheres(geom, max_n)


def inscribed_cover(mesh, max_n: int, n_surface: int = 400, coverage: float = 0.98):
    """Greedy cover of the surface of a closed ``mesh`` by up to ``max_n`` inscribed spheres.

    A surface sample counts as covered when it lies within the sphere's radius plus a
    tolerance of 15 % of that radius (at least 1 mm)."""
    import trimesh

    S, face = trimesh.sample.sample_surface(mesh, n_surface, seed=0)
    N = mesh.face_normals[face]
    thin = float(np.min(mesh.bounding_box_oriented.primitive.extents))
    depths = np.array([0.15, 0.3, 0.5]) * thin
    cand = np.vstack([S - d * N for d in depths] + [mesh.centroid[None]])
    r = trimesh.proximity.signed_distance(mesh, cand)  # + inside
    ok = r >= MIN_RADIUS
    cand, r = cand[ok], r[ok]
    if not len(cand):
        return []
    D = np.linalg.norm(S[None, :, :] - cand[:, None, :], axis=2)
    covers = D <= (r + np.maximum(0.15 * r, 1e-3))[:, None]  # (candidates, samples)
    covered = np.zeros(len(S), bool)
    out = []
    while len(out) < max_n and covered.mean() < coverage:
        gain = (covers & ~covered).sum(axis=1)
        k = int(np.argmax(gain + 1e-3 * r / r.max()))  # ties: the larger sphere
        if gain[k] == 0:
            break
        out.append((cand[k], float(r[k])))
        covered |= covers[k]
    return out


def _obb_spheres(geom: LinkGeometry, max_n: int):
    box = geom.mesh.bounding_box_oriented
    T, ext = np.asarray(box.primitive.transform), np.asarray(box.primitive.extents)
    order = np.argsort(ext)[::-1]  # largest first
    r = float(ext[order[2]] / 2)
    n1 = _spread(max_n, ext[order[0]], r)
    n2 = _spread(max(max_n // n1, 1), ext[order[1]], r)
    out = []
    for u in np.linspace(-1, 1, n1) if n1 > 1 else [0.0]:
        for v in np.linspace(-1, 1, n2) if n2 > 1 else [0.0]:
            local = np.zeros(3)
            local[order[0]] = u * max(ext[order[0]] / 2 - r, 0.0)
            local[order[1]] = v * max(ext[order[1]] / 2 - r, 0.0)
            out.append((T[:3, :3] @ local + T[:3, 3], r))
    return out


def behind_pad(spheres, point: np.ndarray, normal: np.ndarray):
    """Spheres of a contact link that lie wholly behind the pad's tangent plane: the others
    would forbid the very contact the pad is meant to make."""
    return [(c, r) for c, r in spheres if float((point - c) @ normal) >= r]


def link_spheres(parts: list[LinkGeometry], max_per_link: int, scale: float = 1.0):
    """Spheres for one link's geometry parts, at most ``max_per_link`` in all."""
    if not parts or max_per_link < 1:
        return []
    share = max(max_per_link // len(parts), 1)
    out = []
    for g in parts:
        out += [(c, r * scale) for c, r in spheres_for(g, share) if r >= MIN_RADIUS]
    return out[:max_per_link]


def off_pad(pad, clear_deg: float = 15.0):
    """A ``keep`` rule for a fingertip's outer points: where its surface faces at least
    ``clear_deg`` beyond the touching part of its ``pad`` (hands.pads.FingertipPad: its
    half angle and side angle), i.e. on the finger's sides and back. The pad touches only
    where the surface faces within those angles, so these points leave its contacts free."""
    def keep(P, N):
        return pad.tilt_excess_deg(N) >= clear_deg
    return keep


def outer_points(parts: list[LinkGeometry], spheres, max_points: int,
                 spacing: float = 0.004, slack: float = 5e-4, keep=None):
    """Zero-radius collision points on the link's collision surface where its inscribed
    ``spheres`` leave it uncovered (a box's corners and edges), up to ``max_points``,
    spread by farthest-point sampling. Inscribed spheres never forbid a pose the real
    link allows, but let those corners into the object (measured: Allegro phalanges 1.8–3.7
    mm inside the soup can); these points keep them out, at one surface evaluation each.
    ``keep(points (N, 3), outward normals (N, 3)) -> (N,) bool`` restricts where they may
    lie (a fingertip's: away from its pad, see ``off_pad``)."""
    import trimesh

    if max_points < 1 or not parts:
        return []
    meshes = [g.mesh for g in parts if g.mesh is not None and len(g.mesh.faces)]
    if not meshes:
        return []
    mesh = trimesh.util.concatenate(meshes)
    n = int(np.clip(mesh.area / spacing ** 2, 50, 5000))
    P, face = trimesh.sample.sample_surface(mesh, n, seed=0)
    normals = np.vstack([mesh.face_normals[face], mesh.vertex_normals])
    P = np.vstack([P, mesh.vertices])  # a box's corners are vertices: exact candidates
    if keep is not None:
        P = P[keep(P, normals)]
    if spheres and len(P):
        C = np.array([c for c, _ in spheres])
        R = np.array([r for _, r in spheres])
        gap = np.min(np.linalg.norm(P[:, None, :] - C[None], axis=2) - R[None], axis=1)
        P = P[gap > slack]
    if not len(P):
        return []
    # the bare samples nearest the bounding box's corners first (corners stick out most),
    # then the farthest from those picked
    corners = np.asarray(mesh.bounding_box_oriented.vertices)
    pick = list(dict.fromkeys(int(np.argmin(np.linalg.norm(P - c, axis=1))) for c in corners))
    pick = pick[:max_points]
    d = np.min(np.linalg.norm(P[:, None] - P[pick][None], axis=2), axis=1)
    while len(pick) < min(max_points, len(P)):
        k = int(np.argmax(d))
        if d[k] <= 0:
            break
        pick.append(k)
        d = np.minimum(d, np.linalg.norm(P - P[k], axis=1))
    return [(P[k].copy(), 0.0) for k in pick]


def bounding_cover(mesh, n: int, margin: float = 5e-4, n_surface: int = 8000, seed: int = 0):
    """``n`` spheres (centre (3,), radius) whose union contains the closed ``mesh``: every
    surface sample and vertex lies within ``margin`` m of the boundary inside some sphere,
    so the link cannot reach into the object without a sphere doing so first. Centres
    start from k-means of points inside the mesh; each then moves to the middle of the
    bounding box of the surface samples nearest it, which lowers the largest radius, and
    the cover with the smallest largest radius is kept. Each radius is the distance to the
    farthest of its samples, plus ``margin`` (the gap between samples)."""
    import trimesh
    from scipy.cluster.vq import kmeans2

    S, _ = trimesh.sample.sample_surface(mesh, n_surface, seed=seed)
    S = np.vstack([S, mesh.vertices])
    rng = np.random.default_rng(seed)
    lo, hi = mesh.bounds
    inside = rng.uniform(lo, hi, size=(20 * n_surface, 3))
    inside = inside[mesh.contains(inside)]
    if len(inside) < n:
        raise ValueError(f"bounding_cover: {len(inside)} interior samples for {n} spheres; "
                         f"the mesh encloses (almost) no volume")
    C, _ = kmeans2(inside, n, seed=seed, minit="++")
    best = None
    for _ in range(30):
        D = np.linalg.norm(S[:, None, :] - C[None], axis=2)
        a = np.argmin(D, axis=1)
        used = np.unique(a)
        R = np.array([D[a == i, i].max() for i in used])
        if best is None or R.max() < best[1].max():
            best = (C[used].copy(), R)
        C = np.array([(S[a == i].min(axis=0) + S[a == i].max(axis=0)) / 2 for i in used])
    return [(c, float(r + margin)) for c, r in zip(*best)]


def bounding_link_spheres(parts: list[LinkGeometry], n_per_link: int):
    """About ``n_per_link`` spheres whose union holds every part of one link: a sphere as it
    is, a capsule as a row of spheres grown to leave no waist, a mesh by ``bounding_cover``
    (an open mesh through its convex hull); what the spheres and capsules leave of the
    budget is shared between the meshes, at least one sphere each."""
    out, meshes = [], []
    for g in parts:
        if g.sphere is not None:
            out.append((np.asarray(g.sphere[0], float), float(g.sphere[1])))
        elif g.capsule is not None:
            # spheres_for's row along the axis, each grown so that the union has no waist
            # between neighbours: radius √(r² + (s/2)²) for centres s apart
            row = spheres_for(g, max(n_per_link, 2))  # a row has both ends
            s = float(np.linalg.norm(row[1][0] - row[0][0]))
            out += [(c, float(np.hypot(r, s / 2))) for c, r in row]
        elif g.mesh is not None and len(g.mesh.faces):
            meshes.append(g.mesh if g.mesh.is_watertight else g.mesh.convex_hull)
    share = max((n_per_link - len(out)) // max(len(meshes), 1), 1)
    for m in meshes:
        out += bounding_cover(m, share)
    return out
