"""The service check's force-closure helpers: an upper bound of ε that refuses without
qhull, the reach test of a load (compiled where it can be), and closure with a margin for a
fitted surface's normals (``closure_with_normal_margin``)."""

from __future__ import annotations

import math

import numpy as np

#: degrees a surrogate's normal may be off the true surface's, where the surface
#: approximates one (a mesh's grid, a GP): force closure must hold with every cone narrowed
#: by this much (and to the verifier's 16-sided pyramids: 1.9° at μ 0.5). Measured
#: 2026-12-24 on 200 requests near the iCub's YCB soup can grasps: the accepted samples'
#: normals were 1.5° (median), 3.1° (p90), 5.0° (max) off the mesh's (its 3 mm mean, the
#: verifier's); two, with ε just above ε_min and 1.3–1.8° off, were not force closure with
#: the mesh's normals. This margin refuses both (as 1.0° did); the replies with a sample
#: fell from 79 to 68 of 200 and, on held-out requests, from 127 to 107 of 200. Not a
#: bound: at the stored grasps' own contacts a grid's normal is 8–20° off the mesh's at p99
#: (docs/service.md); closure there rests on a grasp having more than this margin
NORMAL_UNCERTAINTY_DEG = 1.5
TRUTH_SIDES = 16  # the verifier's pyramids with the true normals (builder/verify.py)
HALF_HULL_EPS = 1e-6  # ε a joggled hull must show to prove closure (it is within 6e-9)


def truth_cone_mu(mu: float, delta_deg: float = NORMAL_UNCERTAINTY_DEG,
                  sides: int = TRUTH_SIDES) -> float:
    """μ' of cones that, about any normal within ``delta_deg`` of the surface's, lie inside
    the verifier's ``sides``-sided pyramids at μ about the true normal (those pyramids hold
    the cone of μ cos(π/sides)): closure with pyramids inside them implies the verifier's
    closure with the true normals wherever the surrogate's normals are that close. 0 when
    the verifier's cones are narrower than the margin: no cone is certain then."""
    return math.tan(max(math.atan(mu * math.cos(math.pi / sides)) - math.radians(delta_deg),
                        0.0))


def closure_with_normal_margin(points, normals, mu: float, sides: int, torque_length: float,
                               delta_deg: float | None = None) -> bool:
    """Force closure of contacts at ``points`` (F, 3) m with outward ``normals`` (F, 3), on
    ``sides``-sided pyramids at ``truth_cone_mu(mu, delta_deg)``: closure that still holds
    where every true normal is within delta_deg (default NORMAL_UNCERTAINTY_DEG) of these.
    First the hull of every second edge (qhull, joggled: ε > HALF_HULL_EPS there proves
    it, as that hull lies inside the full one; measured on the Barrett's YCB soup-can
    grasps, 0.28 against 0.47 ms and proof for 110 of 150), else positive spanning on every
    edge (an LP)."""
    from graspdb.quality import (ferrari_canny_epsilon, friction_cone_edges_many,
                                 positively_spans, primitive_wrenches)

    mu_t = truth_cone_mu(mu, NORMAL_UNCERTAINTY_DEG if delta_deg is None else delta_deg)
    if mu_t <= 0:
        return False
    points = np.asarray(points, float)
    w = primitive_wrenches(points, friction_cone_edges_many(-np.asarray(normals, float), mu_t,
                                                            sides), torque_length)
    if sides % 2 == 0 and sides >= 6 and len(points) * sides // 2 > 6:
        half = w.reshape(len(points), sides, 6)[:, ::2].reshape(-1, 6)
        if ferrari_canny_epsilon(half, joggle=True) > HALF_HULL_EPS:
            return True
    return positively_spans(w)


# directions in wrench space for an upper bound of ε (``epsilon_bound``): fixed, so a check
# is repeatable; the axes and 512 spread at random
DIRECTIONS = np.hstack([np.eye(6), -np.eye(6),
                        (lambda u: u / np.linalg.norm(u, axis=0))(
                            np.random.default_rng(0).normal(size=(6, 512)))])


def beyond_reach(engine: str):
    """balance.load_beyond_reach, or its compiled twin (runtime/reach_kernel.py: 0.3 ms of
    numpy's fixed cost per check) where numba is installed and ``engine`` allows."""
    if engine != "numpy":
        try:
            from graspdb.runtime.reach_kernel import load_beyond_reach
        except ModuleNotFoundError:  # no numba
            pass
        else:
            return load_beyond_reach
    from graspdb.balance import load_beyond_reach

    return load_beyond_reach


def epsilon_bound(w: np.ndarray, directions: np.ndarray = DIRECTIONS) -> float:
    """An upper bound of the Ferrari–Canny ε of wrenches w (K, 6) where the origin is
    inside their hull: a ball of radius ε about it reaches along every unit direction u
    (``directions``' columns, (6, M)) no further than the hull, ε ≤ max_k w_k·u. Cheap (30
    µs with DIRECTIONS); measured on the default libraries' samples, it shows ε < ε_min
    for 38–57 % (iCub) and 8–17 % (Barrett) of those that fail, before qhull (2.5 ms) is
    asked. Along a smaller hull's facet normals it bounds a larger one's (the check's
    half and full pyramids)."""
    return float((w @ directions).max(axis=0).min())
