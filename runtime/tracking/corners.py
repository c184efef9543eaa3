"""Sub-pixel marker corners from the four edges: fit a line to each edge of the black square,
intersect neighbouring lines.

Why: OpenCV's corner refinements are biased on ArUco markers. CORNER_REFINE_NONE and
CONTOUR put corners on the outermost dark pixels (≈ 0.5 px inside the true corner), and
SUBPIX (cv2.cornerSubPix) is built for saddle points, not the L-shaped corner of a dark
square on a light quiet zone: on rendered frames its corners sit 0.1–0.4 px inside, growing
as markers get smaller. That inward bias shrinks the marker and puts it too far away (depth
+1–2 % at 1 m for a 5 cm marker). An edge seen along its whole length is located without
that bias: each edge point is the centroid of the intensity gradient across the edge (exact
for any symmetric blur), and a line through 4–60 of them averages noise away.

Lines are fitted in undistorted pixel coordinates (edges are straight there) and the
intersections are distorted back. A marker whose refined corners move more than
``max_shift_px`` from the detector's keeps the detector's corners (an occluding finger
across an edge, a marker at the image border).
"""

from __future__ import annotations

import numpy as np

_SPAN = (0.12, 0.88)  # part of each edge sampled: away from the corners, where edges meet
_STEP = 0.25  # px, sampling step across an edge


def _edge_points(img: np.ndarray, c: np.ndarray, bits: int) -> list[np.ndarray]:
    """Per edge (TL→TR, TR→BR, BR→BL, BL→TL): (M, 2) sub-pixel points on the outer edge.

    All four edges are sampled in one cv2.remap: M points along each, profiles across it.
    """
    import cv2

    d = np.roll(c, -1, axis=0) - c
    length = np.linalg.norm(d, axis=1)
    t = d / length[:, None]
    n = np.stack([t[:, 1], -t[:, 0]], axis=1)  # outward normals: corners run clockwise (y down)
    # the black border's width across each edge (a foreshortened marker has thin sides): the
    # profile must not reach the code cells inside it
    height = np.mean([np.abs(((np.roll(c, -j, axis=0) - c) * n).sum(axis=1)) for j in (2, 3)],
                     axis=0)
    r = np.clip(0.4 * height / bits, 1.0, 4.0)
    m = int(np.clip(length.max() / 1.5, 4, 60))
    k = int(np.ceil(r.max() / _STEP))
    off = np.linspace(-1.0, 1.0, 2 * k + 1)[None, :] * r[:, None]  # (4, K) px across
    base = c[:, None, :] + np.linspace(*_SPAN, m)[None, :, None] * d[:, None, :]  # (4, M, 2)
    grid = (base[:, :, None, :] + off[:, None, :, None] * n[:, None, None, :]).astype(np.float32)
    prof = cv2.remap(img, grid[..., 0].reshape(4 * m, -1), grid[..., 1].reshape(4 * m, -1),
                     cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(4, m, -1)
    g = np.diff(prof, axis=2)  # dark inside → light outside: positive across the edge
    g = np.clip(g - 0.1 * g.max(axis=2, keepdims=True), 0.0, None)  # ignore noise
    w = g.sum(axis=2)
    ok = w > 1e-3 * np.maximum(w.max(axis=1, keepdims=True), 1e-9)
    mid = (off[:, 1:] + off[:, :-1]) / 2
    e = (g * mid[:, None, :]).sum(axis=2) / np.where(ok, w, 1.0)
    pts = base + e[..., None] * n[:, None, :]
    return [pts[i][ok[i]] for i in range(4)]


def _fit_line(q: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Normal n and offset d of the total-least-squares line n·x = d, one outlier pass."""
    if len(q) < 3:
        return None
    for _ in range(2):
        mu = q.mean(axis=0)
        x = q - mu
        sxx, syy, sxy = (x[:, 0] ** 2).sum(), (x[:, 1] ** 2).sum(), (x[:, 0] * x[:, 1]).sum()
        theta = 0.5 * np.arctan2(2 * sxy, sxx - syy)  # the principal axis of the 2x2 scatter
        n = np.array([-np.sin(theta), np.cos(theta)])
        res = np.abs(x @ n)
        if res.max() <= 0.05:  # px: nothing to reject
            break
        keep = res <= max(3 * 1.4826 * float(np.median(res)), 0.05)
        if keep.all() or keep.sum() < 3:
            break
        q = q[keep]
    return n, float(n @ mu)


def refine_corners(gray: np.ndarray, corners: np.ndarray, bits: int, camera_matrix,
                   dist_coeffs, max_shift_px: float = 1.5) -> np.ndarray:
    """(N, 4, 2) corners refined on their edges.

    ``corners``: (N, 4, 2) from cv2.aruco (TL, TR, BR, BL, pixels); ``bits``: the marker's
    width in cells including its black border (markerSize + 2).
    """
    import cv2

    K = np.asarray(camera_matrix, dtype=float)
    D = np.asarray(dist_coeffs, dtype=float)
    distorted = bool(np.any(D != 0))
    out = np.array(corners, dtype=float)
    h, w = gray.shape[:2]
    for k, c in enumerate(out):
        # only the marker's surroundings, as float: a 1280x720 frame costs 1 ms to convert
        x0, y0 = np.maximum(np.floor(c.min(axis=0)).astype(int) - 6, 0)
        x1, y1 = np.minimum(np.ceil(c.max(axis=0)).astype(int) + 7, [w, h])
        roi = gray[y0:y1, x0:x1].astype(np.float32)
        edges = [q + [x0, y0] for q in _edge_points(roi, c - [x0, y0], bits)]
        if distorted:
            edges = [cv2.undistortPoints(q.reshape(-1, 1, 2), K, D, P=K).reshape(-1, 2)
                     if len(q) else q for q in edges]
        lines = [_fit_line(q) for q in edges]
        if any(line is None for line in lines):
            continue
        new = []
        for i in range(4):  # corner i lies on edge i − 1 (into it) and edge i (out of it)
            (n1, d1), (n2, d2) = lines[i - 1], lines[i]
            A = np.array([n1, n2])
            if abs(np.linalg.det(A)) < 1e-6:
                break
            new.append(np.linalg.solve(A, [d1, d2]))
        if len(new) != 4:
            continue
        new = np.array(new)
        if distorted:  # back to the distorted image: normalised rays → projectPoints
            rays = np.linalg.solve(K, np.c_[new, np.ones(4)].T).T
            new = cv2.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K,
                                    D)[0].reshape(4, 2)
        if np.all(np.isfinite(new)) and np.abs(new - c).max() <= max_shift_px:
            out[k] = new
    return out
