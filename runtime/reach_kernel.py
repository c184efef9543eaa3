"""graspdb/balance.py ``load_beyond_reach`` compiled with numba, for the service's check.

The numpy version makes some 20 array operations over (fingers × directions × 3) arrays: a
fixed 0.25–0.3 ms of a Barrett check, whatever it finds. This one runs the same sums as
loops over one finger and one direction at a time (tests/runtime/test_reach_kernel.py
compares the two). Object frame, SI units.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from graspdb.balance import reach_directions


@njit(cache=True)
def _beyond(p, n_in, tan_mu, f_max, need, D, torque_length):
    """The first row of ``need`` (L, 6) beyond reach along a column of D (6, K), or -1."""
    alpha = math.atan(tan_mu)
    F, L, K = len(p), len(need), D.shape[1]
    for d in range(K):
        uf0, uf1, uf2 = D[0, d], D[1, d], D[2, d]
        ut0, ut1, ut2 = D[3, d], D[4, d], D[5, d]
        reach = 0.0
        for j in range(F):
            # g = u_f + (u_τ × p_j) / torque_length: finger j's force's share of u · wrench
            g0 = uf0 + (ut1 * p[j, 2] - ut2 * p[j, 1]) / torque_length
            g1 = uf1 + (ut2 * p[j, 0] - ut0 * p[j, 2]) / torque_length
            g2 = uf2 + (ut0 * p[j, 1] - ut1 * p[j, 0]) / torque_length
            size = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
            if size == 0.0:
                continue
            c = (g0 * n_in[j, 0] + g1 * n_in[j, 1] + g2 * n_in[j, 2]) / size
            off = math.acos(min(max(c, -1.0), 1.0)) - alpha
            reach += size * math.cos(min(max(off, 0.0), math.pi / 2))
        reach *= f_max
        for k in range(L):
            asked = 0.0
            for r in range(6):
                asked += need[k, r] * D[r, d]
            if asked > reach * (1 + 1e-9) + 1e-8:
                return k
    return -1


def load_beyond_reach(points, inward_normals, mu: float, f_max: float, wrenches,
                      torque_length: float, directions) -> int | None:
    """balance.load_beyond_reach, compiled: the first load (index) found beyond reach or
    None. Where several are, the first direction that finds one decides which is named
    (the numpy version names the lowest index): the check only asks whether any is."""
    need, D = reach_directions(wrenches, torque_length, directions)
    D = np.ascontiguousarray(D)
    k = _beyond(np.ascontiguousarray(points, float), np.ascontiguousarray(inward_normals, float),
                float(mu), float(f_max), need, D, float(torque_length))
    return None if k < 0 else int(k)
