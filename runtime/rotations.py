"""Rotation helpers for the runtime, numpy only; quaternions are (x, y, z, w), batched over rows.

Each conversion is a fixed linear map of products (a matmul), not a dozen column operations:
for one grasp numpy's per-call overhead, not arithmetic, is the cost.
"""

from __future__ import annotations

import numpy as np

from graspdb.errors import InvalidValueError

_TINY = 1e-12  # below this a quaternion or 6-D column is treated as zero (no direction)
_X, _Y, _Z, _W = range(4)


def _quadratic_to_matrix() -> np.ndarray:
    """(16, 9): row-major R from the outer product q qᵀ (flat), homogeneous in q."""
    terms = {  # R[i, j] = Σ coefficient · q_a q_b (for a unit q)
        (0, 0): [(1, _X, _X), (-1, _Y, _Y), (-1, _Z, _Z), (1, _W, _W)],
        (0, 1): [(2, _X, _Y), (-2, _Z, _W)], (0, 2): [(2, _X, _Z), (2, _Y, _W)],
        (1, 0): [(2, _X, _Y), (2, _Z, _W)],
        (1, 1): [(-1, _X, _X), (1, _Y, _Y), (-1, _Z, _Z), (1, _W, _W)],
        (1, 2): [(2, _Y, _Z), (-2, _X, _W)], (2, 0): [(2, _X, _Z), (-2, _Y, _W)],
        (2, 1): [(2, _Y, _Z), (2, _X, _W)],
        (2, 2): [(-1, _X, _X), (-1, _Y, _Y), (1, _Z, _Z), (1, _W, _W)],
    }
    M = np.zeros((4, 4, 9))
    for (i, j), products in terms.items():
        for c, a, b in products:
            if a == b:
                M[a, a, 3 * i + j] += c
            else:  # q qᵀ is symmetric: split 2ab over (a, b) and (b, a)
                M[a, b, 3 * i + j] += c / 2
                M[b, a, 3 * i + j] += c / 2
    return M.reshape(16, 9)


def _matrix_to_candidates() -> tuple[np.ndarray, np.ndarray]:
    """(9, 16) and (16,): Shepperd's four candidates 4·q_i·q (rows) from row-major R."""
    m = lambda i, j: 3 * i + j  # noqa: E731
    rows = [  # candidate i, component: [(sign, entry), …] plus 1 on the diagonal
        [[(1, m(0, 0)), (-1, m(1, 1)), (-1, m(2, 2))], [(1, m(0, 1)), (1, m(1, 0))],
         [(1, m(0, 2)), (1, m(2, 0))], [(1, m(2, 1)), (-1, m(1, 2))]],
        [[(1, m(0, 1)), (1, m(1, 0))], [(-1, m(0, 0)), (1, m(1, 1)), (-1, m(2, 2))],
         [(1, m(1, 2)), (1, m(2, 1))], [(1, m(0, 2)), (-1, m(2, 0))]],
        [[(1, m(0, 2)), (1, m(2, 0))], [(1, m(1, 2)), (1, m(2, 1))],
         [(-1, m(0, 0)), (-1, m(1, 1)), (1, m(2, 2))], [(1, m(1, 0)), (-1, m(0, 1))]],
        [[(1, m(2, 1)), (-1, m(1, 2))], [(1, m(0, 2)), (-1, m(2, 0))],
         [(1, m(1, 0)), (-1, m(0, 1))], [(1, m(0, 0)), (1, m(1, 1)), (1, m(2, 2))]],
    ]
    S, const = np.zeros((9, 16)), np.zeros(16)
    for i, comps in enumerate(rows):
        const[5 * i] = 1.0
        for k, entries in enumerate(comps):
            for sign, e in entries:
                S[e, 4 * i + k] = sign
    return S, const


_Q2R = _quadratic_to_matrix()
_Q2SIXD = _Q2R[:, [0, 3, 6, 1, 4, 7]]  # columns 0 and 1 of R
_R2Q, _R2Q_CONST = _matrix_to_candidates()
_DIAG = np.array([0, 5, 10, 15])
_C2Q = _R2Q[[0, 3, 6, 1, 4, 7, 2, 5, 8]]  # the same from column-major [e1 | e2 | e3]
_CROSS = np.zeros((9, 3))  # (a ⊗ b).flat @ _CROSS = a × b (Levi-Civita)
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _CROSS[3 * _i + _j, _k], _CROSS[3 * _j + _i, _k] = 1.0, -1.0


def _quaternion_rows(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 4:
        raise InvalidValueError("quaternion_xyzw", f"shape {q.shape}", "(N, 4) as x, y, z, w")
    return q


def _quadratic(q, entries: np.ndarray) -> np.ndarray:
    """(N, len(entries)) entries of R (row-major indices) of (N, 4) non-zero quaternions."""
    q = _quaternion_rows(q)
    qq = (q[:, :, None] * q[:, None, :]).reshape(q.shape[0], 16)
    norm2 = qq[:, _DIAG].sum(axis=1)
    if not np.all(np.isfinite(norm2)) or np.any(norm2 < _TINY ** 2):
        raise InvalidValueError("quaternion_xyzw", "zero or non-finite rows",
                                "finite, non-zero rows")
    return (qq @ entries) / norm2[:, None]


def quat_to_matrix(q) -> np.ndarray:
    """(N, 3, 3) rotation matrices of (N, 4) non-zero quaternions (x, y, z, w).

    q and −q give the same R bit for bit: R is a function of the products q_a q_b only.
    """
    return _quadratic(q, _Q2R).reshape(-1, 3, 3)


def _candidates_to_quat(cand: np.ndarray) -> np.ndarray:
    """(N, 4) xyzw, w ≥ 0, from (N, 16) Shepperd candidates (row i: 4·q_i·q)."""
    # the candidate with the largest 4·q_i² (≥ 1 for a rotation): no small divisor near 180°
    best = cand[:, _DIAG].argmax(axis=1)
    q = cand.reshape(-1, 4, 4)[np.arange(cand.shape[0]), best]
    q *= np.copysign(1.0 / np.sqrt((q * q).sum(axis=1)), q[:, _W])[:, None]
    return q


def matrix_to_quat(R) -> np.ndarray:
    """(N, 4) unit quaternions (x, y, z, w) with w ≥ 0 of (N, 3, 3) rotation matrices."""
    R = np.asarray(R, dtype=float)
    return _candidates_to_quat(R.reshape(R.shape[0], 9) @ _R2Q + _R2Q_CONST)


def matrix_to_sixd(R) -> np.ndarray:
    """(N, 6) continuous representation (Zhou et al. 2019): columns 0 and 1 of R, stacked."""
    R = np.asarray(R, dtype=float)
    return np.concatenate([R[:, :, 0], R[:, :, 1]], axis=1)


def quat_to_sixd(q) -> np.ndarray:
    """(N, 6) = matrix_to_sixd(quat_to_matrix(q)), without computing the third column."""
    return _quadratic(q, _Q2SIXD)


def _sixd_to_columns(six: np.ndarray) -> np.ndarray:
    """(N, 9) [e1 | e2 | e3], the columns of R, by Gram–Schmidt of (N, 6)."""
    a, b = six[:, 0:3], six[:, 3:6]
    na2 = (a * a).sum(axis=1)
    if (na2 < _TINY ** 2).any():
        raise InvalidValueError("rotation 6-D features", "a zero first column", "non-zero columns")
    b = b - ((a * b).sum(axis=1) / na2)[:, None] * a
    nb2 = (b * b).sum(axis=1)
    if (nb2 < _TINY ** 2 * na2).any():
        raise InvalidValueError("rotation 6-D features", "parallel columns", "independent columns")
    e1 = a / np.sqrt(na2)[:, None]
    e2 = b / np.sqrt(nb2)[:, None]
    e3 = (e1[:, :, None] * e2[:, None, :]).reshape(-1, 9) @ _CROSS
    return np.concatenate([e1, e2, e3], axis=1)


def sixd_to_matrix(six) -> np.ndarray:
    """(N, 3, 3) rotations from (N, 6) vectors by Gram–Schmidt (any non-degenerate pair works)."""
    return _sixd_to_columns(np.asarray(six, dtype=float)).reshape(-1, 3, 3).transpose(0, 2, 1)


def sixd_to_quat(six) -> np.ndarray:
    """(N, 4) xyzw, w ≥ 0, of the Gram–Schmidt rotations of (N, 6) vectors."""
    return _candidates_to_quat(_sixd_to_columns(np.asarray(six, dtype=float)) @ _C2Q + _R2Q_CONST)
