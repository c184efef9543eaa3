"""Spreading a subset over a point set."""

from __future__ import annotations

import numpy as np


def farthest_points(P: np.ndarray, n: int, rng) -> list[int]:
    """Indices of n points of P (N, 3) spread by farthest-point sampling from a random first."""
    idx = [int(rng.integers(len(P)))]
    d = np.linalg.norm(P - P[idx[0]], axis=1)
    for _ in range(n - 1):
        idx.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(P - P[idx[-1]], axis=1))
    return idx
