"""Independent numerical checks of a multi-fingered grasp (numpy, scipy's qhull, HiGHS).

These functions deliberately avoid the optimisation stack used to *synthesise*
grasps, so they can serve as an external check of its results. They sit below every
layer: the offline verifier (builder/verify.py) and the service's check of the grasps it
samples (runtime/sample_check.py) use the same ones.
Units are SI throughout: metres, newtons, newton-metres.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dgesdd as _gesdd
from scipy.spatial import ConvexHull, QhullError

from graspdb.lp import solve_lp


WRENCH_DIM = 6  # force (N) and torque (N·m)


def load_wrenches(weight: float, directions, centre_of_mass=None) -> np.ndarray:
    """The physical wrenches (K, 6) of an object's weight along each unit direction (K, 3):
    [force N; torque N·m about the object-frame origin]. The weight acts at the object's
    centre of mass ``centre_of_mass`` (3,) m, object frame (None: at the origin), so its
    torque about the origin is c × (w d): a mug whose centre of mass lies 8.5 mm off its
    frame's origin (the YCB scan) asks the fingers for that torque too."""
    d = np.atleast_2d(np.asarray(directions, float))
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"directions must be (K, 3), got {d.shape}")
    force = float(weight) * d
    c = np.zeros(3) if centre_of_mass is None else np.asarray(centre_of_mass, float)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise ValueError(f"centre_of_mass must be a finite 3-vector (m), got {centre_of_mass!r}")
    return np.hstack([force, np.cross(c, force)])


def friction_cone_edges(normal_in: np.ndarray, mu: float, m: int = 8,
                        hint: np.ndarray | None = None) -> np.ndarray:
    """Unit edges (m, 3) of the m-sided pyramid linearising a Coulomb cone.

    normal_in: (3,) inward contact normal (direction the finger pushes), any
    nonzero length. mu: Coulomb friction coefficient (> 0, finite). Each edge
    makes the angle atan(mu) with the normal; edges are spaced 2*pi/m about it.
    hint: (3,) a direction off the normal; the first edge leans towards it, as the
    grasp program turns its pyramids (builder/program_terms._tangents). Without it the
    turn is the normal's null space's.
    """
    n = np.asarray(normal_in, dtype=float)
    if n.shape != (3,) or not np.all(np.isfinite(n)):
        raise ValueError(f"normal_in must be a finite 3-vector, got {normal_in!r}")
    return friction_cone_edges_many(n[None], mu, m,
                                    None if hint is None else np.asarray(hint, float)[None])[0]


def friction_cone_edges_many(normals_in: np.ndarray, mu: float, m: int = 8,
                             hints: np.ndarray | None = None) -> np.ndarray:
    """``friction_cone_edges`` for F normals (F, 3) (and hints (F, 3)) at once: (F, m, 3),
    each row's pyramid the same as that function gives it (to the last bit; the service's
    check builds 3–4 pyramids per grasp, and one call costs what one normal did)."""
    n = np.asarray(normals_in, dtype=float)
    if n.ndim != 2 or n.shape[1] != 3 or not np.all(np.isfinite(n)):
        raise ValueError(f"normals_in must be finite (F, 3), got shape {n.shape}")
    norm = np.sqrt(np.einsum("fi,fi->f", n, n))
    if np.any(norm <= 1e-12):
        raise ValueError(f"normal_in must be nonzero (norm > 1e-12), got norms {norm}")
    if not (np.isfinite(mu) and mu > 0):
        raise ValueError(f"mu must be finite and > 0, got {mu}")
    if int(m) != m or m < 3:
        raise ValueError(f"m must be an integer >= 3, got {m}")
    n = n / norm[:, None]
    if hints is not None:
        h = np.asarray(hints, float).reshape(n.shape)
        t1 = h - np.einsum("fi,fi->f", h, n)[:, None] * n
        t1 /= np.sqrt(np.einsum("fi,fi->f", t1, t1))[:, None]
        t2 = _cross(n, t1)
    else:
        t1, t2 = np.empty_like(n), np.empty_like(n)
        for k, v in enumerate(n):
            # the normal's null space as scipy.linalg.null_space finds it (its SVD's last
            # two right singular vectors; LAPACK's gesdd, called directly: a fifteenth of
            # the time) gives a basis without a hint that could be parallel to the normal
            vh = _gesdd(v[None], compute_uv=1, full_matrices=1)[2]
            t1[k], t2[k] = vh[1], vh[2]
        # right-handed (t1, t2, n) for determinism
        flip = np.einsum("fi,fi->f", _cross(t1, t2), n) < 0
        t2[flip] = -t2[flip]
    phi = 2.0 * np.pi * np.arange(int(m)) / int(m)
    edges = n[:, None] + mu * (np.cos(phi)[None, :, None] * t1[:, None]
                               + np.sin(phi)[None, :, None] * t2[:, None])
    return edges / np.sqrt(np.einsum("fmi,fmi->fm", edges, edges))[..., None]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a × b for (N, 3) arrays (np.cross costs these small arrays 20 µs)."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                     a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def primitive_wrenches(
    points: np.ndarray, edges: np.ndarray, torque_length: float
) -> np.ndarray:
    """Primitive contact wrenches (F*m, 6): rows [l, (p x l) / torque_length].

    points: (F, 3) contact positions in the object frame [m]. edges: (F, m, 3)
    unit cone edges [N per unit coefficient]. torque_length [m] > 0 makes
    torques commensurate with forces. Positive spanning and the sign of the
    Ferrari-Canny epsilon are invariant to it (it is an invertible linear map
    of wrench space); only epsilon's magnitude depends on it.
    """
    p = np.asarray(points, dtype=float)
    e = np.asarray(edges, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or e.ndim != 3 or e.shape[::2] != (p.shape[0], 3):
        raise ValueError(f"need points (F,3), edges (F,m,3); got {p.shape}, {e.shape}")
    if not (np.isfinite(torque_length) and torque_length > 0):
        raise ValueError(f"torque_length must be finite and > 0 m, got {torque_length}")
    torques = np.cross(p[:, None, :], e) / torque_length
    return np.concatenate([e, torques], axis=2).reshape(-1, WRENCH_DIM)


def _check_wrenches(wrenches: np.ndarray) -> np.ndarray:
    w = np.asarray(wrenches, dtype=float)
    if w.ndim != 2 or w.shape[1] != WRENCH_DIM or not np.all(np.isfinite(w)):
        raise ValueError(f"wrenches must be a finite (K, 6) array, got shape {w.shape}")
    return w


def ferrari_canny_epsilon(wrenches: np.ndarray, joggle: bool = False) -> float:
    """Ferrari-Canny Q1 (L1) epsilon of primitive wrenches (K, 6).

    Radius of the largest origin-centred ball inside conv(wrenches), via qhull.
    Returns min over facets of -offset (qhull facet normals are unit and
    outward), i.e. the signed origin-to-facet distance: > 0 iff the origin is
    strictly inside, <= 0 if it is on the boundary or outside. Returns 0.0 if
    the wrenches do not span R^6 (rank < 6 or qhull reports a degenerate, flat
    input), since then no ball fits.

    joggle: qhull's "QJ" (the input moved by a few ulps, every facet a simplex)
    instead of its default exact merging ("Qx" in 6-D). Measured on all 4105
    stored grasps of the full nightly bench (8 YCB meshes, Barrett, iCub,
    Allegro), μ's pyramids: 0.49× the time with 8 sides (1.67 against 3.39 ms),
    0.54× with 16, and the epsilon at most 5.5e-10 and 5.4e-9 from the exact
    one. The verifier keeps the exact hull; the service's check, which compares
    with an ε_min of 2e-3, joggles.
    """
    return epsilon_and_facets(wrenches, joggle)[0]


def epsilon_and_facets(wrenches: np.ndarray, joggle: bool = False
                       ) -> tuple[float, np.ndarray | None]:
    """(ferrari_canny_epsilon, the hull's unit outward facet normals (M, 6)), the normals
    None where there is no hull (ε 0). Along a facet's normal u the hull reaches ε_u (its
    distance); a larger set of wrenches reaches max_k w_k·u there, and its ε is at most
    that: the service's check bounds the full pyramids' ε by the half pyramids' facets."""
    w = _check_wrenches(wrenches)
    if w.shape[0] <= WRENCH_DIM or np.linalg.matrix_rank(w) < WRENCH_DIM:
        return 0.0, None
    try:
        hull = ConvexHull(w, qhull_options="QJ") if joggle else ConvexHull(w)
    except QhullError:
        # Linear rank 6 but affinely flat: the origin cannot be interior.
        return 0.0, None
    normals, offsets = hull.equations[:, :-1], hull.equations[:, -1]
    # Normals are unit already; renormalising guards against merged facets.
    length = np.linalg.norm(normals, axis=1)
    return float(np.min(-offsets / length)), normals / length[:, None]


def positively_spans(wrenches: np.ndarray, tol: float = 1e-9) -> bool:
    """True iff the wrenches (K, 6) positively span R^6 (force closure).

    Test: rank 6 and some strictly positive combination sum_i c_i w_i = 0
    (equivalent to c_i >= 1 after scaling). Solved with HiGHS as
    max s s.t. sum c = 1, c_i >= s, W^T c = 0; positive spanning iff s > tol.
    Independent of qhull, so it cross-checks ferrari_canny_epsilon.
    """
    w = _check_wrenches(wrenches)
    lengths = np.linalg.norm(w, axis=1)
    if np.any(lengths == 0.0):
        w = w[lengths > 0.0]
        lengths = lengths[lengths > 0.0]
    if w.shape[0] <= WRENCH_DIM:
        return False
    # Positive row scaling preserves positive spanning and fixes LP conditioning.
    w = w / lengths[:, None]
    sv = np.linalg.svd(w, compute_uv=False)
    if sv[WRENCH_DIM - 1] <= tol * sv[0]:
        return False
    k = w.shape[0]
    # Variables x = [c (K), s]; minimise -s.
    cost = np.zeros(k + 1)
    cost[-1] = -1.0
    a_eq = np.vstack([np.hstack([w.T, np.zeros((WRENCH_DIM, 1))]),
                      np.hstack([np.ones((1, k)), np.zeros((1, 1))])])
    b_eq = np.concatenate([np.zeros(WRENCH_DIM), [1.0]])
    a_ub = np.hstack([-np.eye(k), np.ones((k, 1))])  # s - c_i <= 0
    res = solve_lp(cost, a_ub, np.zeros(k), a_eq, b_eq)
    return bool(res.ok and -res.objective > tol)
