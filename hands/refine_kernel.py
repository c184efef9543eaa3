"""The compiled twin (numba) of hands/real_geometry.py's refinement step: the dense samples
around a link's coarse samples near the object, and where they are. numpy's mask, repeat
and index arithmetic cost about 0.1 ms a link and its transform 0.07 ms, a third of the
service check's look at the real links (runtime/real_links.py), for a few thousand points.
Loaded only where numba is installed (the ``sample`` extra); real_geometry falls back to
its numpy otherwise, and tests/hands/test_real_geometry.py compares the two."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def near_points(indptr, indices, rows, dense, R, o):
    """(the sorted union of CSR ``rows``' column indices (M,), those rows of ``dense``
    (n, 3) turned by R (3, 3) and moved by o (3,): (M, 3))."""
    size = dense.shape[0]
    mask = np.zeros(size, np.bool_)
    count = 0
    for r in rows:
        for t in range(indptr[r], indptr[r + 1]):
            c = indices[t]
            if not mask[c]:
                mask[c] = True
                count += 1
    near = np.empty(count, np.int64)
    out = np.empty((count, 3))
    j = 0
    for c in range(size):
        if mask[c]:
            near[j] = c
            x, y, z = dense[c, 0], dense[c, 1], dense[c, 2]
            for a in range(3):
                out[j, a] = R[a, 0] * x + R[a, 1] * y + R[a, 2] * z + o[a]
            j += 1
    return near, out
