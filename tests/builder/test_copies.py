"""builder/copies.py: grasps stored once per cell that are one grasp are counted once."""

from __future__ import annotations

import numpy as np
import pytest

from graspdb.builder.copies import COPY_TOL, copy_groups, distinct_count


def _grasp(rng):
    q = rng.normal(size=4)
    return rng.normal(size=3) * 0.1, q / np.linalg.norm(q), rng.uniform(-1, 1, 7)


def test_copies_within_the_tolerance_are_one_grasp_and_others_are_not():
    rng = np.random.default_rng(0)
    (pa, qa, ta), (pb, qb, tb) = _grasp(rng), _grasp(rng)
    rows = [(pa, qa, ta),  # A
            (pb, qb, tb),  # B
            (pa, -qa, ta),  # A again: −q is the same rotation
            (pa + [COPY_TOL / 3, 0, 0], qa, ta),  # A, moved well within the tolerance
            (pa, qa, ta + [0, 0, 0, 0, 0, 0, 10 * COPY_TOL / 0.01]),  # a joint 10 tol away
            (pa + [3 * COPY_TOL, 0, 0], qa, ta)]  # 3 µm away: another grasp
    p, q, t = (np.array(c) for c in zip(*rows))
    assert copy_groups(p, q, t).tolist() == [0, 1, 0, 0, 2, 3]
    assert distinct_count(p, q, t) == 4


def test_copies_chain_transitively():
    step = 0.8 * COPY_TOL  # each within the tolerance of the next, the ends 4 steps apart
    p = np.array([[i * step, 0.0, 0.0] for i in range(5)])
    q = np.tile([0.0, 0.0, 0.0, 1.0], (5, 1))
    assert copy_groups(p, q, np.zeros((5, 2))).tolist() == [0] * 5


@pytest.mark.parametrize("n", [0, 1])
def test_empty_and_single(n):
    assert distinct_count(np.zeros((n, 3)), np.tile([0, 0, 0, 1.0], (n, 1)),
                          np.zeros((n, 3))) == n
