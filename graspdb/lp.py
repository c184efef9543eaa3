"""Small linear programs through HiGHS' own Python interface (highspy).

The grasp checks solve many small LPs (graspdb/quality.py: a few hundred variables each, one
to a few per grasp checked). For those, scipy's ``linprog`` spends more time checking and
converting its arguments than HiGHS spends solving: measured on the service's check of the
default Barrett library's grasps (7 loads, 728 variables), 18 ms per LP of which HiGHS' run
was 6 ms. Here the matrices go to HiGHS as they are (column-wise sparse): ``solve_lp``
takes them as ≤ and = blocks, ``solve_lp_rows`` as one CSC matrix with row bounds, for a
caller that lays its matrix out itself (balance.gravity_balance_loads).

    minimise cᵀx  subject to  A_ub x ≤ b_ub,  A_eq x = b_eq,  lower ≤ x ≤ upper
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

# Tighter than HiGHS' 1e-7 default so equilibrium residuals stay well below 1e-6; no
# presolve, whose setup costs these small LPs more than it saves (the service's check of the
# default Barrett library's 107 grasps: 35 → 28 ms per check, the same 106 pass)
OPTIONS = {"primal_feasibility_tolerance": 1e-9, "dual_feasibility_tolerance": 1e-9,
           "presolve": "off"}


@dataclass(frozen=True)
class LpResult:
    """ok: HiGHS found an optimum; x (n,) and objective then, else None and nan."""

    ok: bool
    x: np.ndarray | None
    objective: float
    message: str
    timed_out: bool = False  # stopped at its time limit: neither feasible nor not


def solve_lp(cost, a_ub=None, b_ub=None, a_eq=None, b_eq=None, lower=0.0,
             upper=np.inf) -> LpResult:
    """The LP above; matrices dense or scipy sparse, bounds scalars or (n,) (±inf for
    none)."""
    from scipy.sparse import csc_matrix, issparse, vstack

    c = np.asarray(cost, float)
    n = len(c)
    blocks, lo_rows, hi_rows = [], [], []
    if a_ub is not None and np.shape(a_ub)[0]:
        blocks.append(a_ub)
        hi_rows.append(np.asarray(b_ub, float))
        lo_rows.append(np.full(len(hi_rows[-1]), -np.inf))
    if a_eq is not None and np.shape(a_eq)[0]:
        blocks.append(a_eq)
        hi_rows.append(np.asarray(b_eq, float))
        lo_rows.append(hi_rows[-1])
    if not blocks:
        A = csc_matrix((0, n))
    elif any(issparse(b) for b in blocks):
        A = csc_matrix(vstack([csc_matrix(b) for b in blocks]))
    else:  # dense rows: stacked by numpy and converted once (scipy's vstack costs more)
        A = csc_matrix(np.vstack([np.asarray(b, float) for b in blocks]))
    return solve_lp_rows(c, A, np.concatenate(lo_rows) if lo_rows else np.zeros(0),
                         np.concatenate(hi_rows) if hi_rows else np.zeros(0), lower, upper)


# HiGHS options the service's sample check adds (runtime/sample_check.py): its LPs without
# HiGHS' scaling take 0.6–0.4 of the time (Barrett 2.77 → 1.89 ms, Allegro 4.31 → 1.65 ms a
# 7-load LP), and were feasible exactly where the scaled ones were (301 of 301 LPs from
# four libraries' samples, optima within 1e-13); the builder's verifier keeps OPTIONS
FAST_OPTIONS = {"simplex_scale_strategy": 0}


@dataclass(frozen=True, eq=False)
class ColumnMatrix:
    """A sparse matrix (m, n) in HiGHS' column-wise layout: column j's row indices
    ``indices[indptr[j]:indptr[j + 1]]`` (ascending) and values ``data`` there. What
    ``solve_lp_rows`` reads of a scipy CSC matrix, without scipy's checks and conversions
    (for the many small LPs of the service's check)."""

    indptr: np.ndarray  # (n + 1,) int32
    indices: np.ndarray  # (nnz,) int32
    data: np.ndarray  # (nnz,) float
    shape: tuple[int, int]

    @property
    def nnz(self) -> int:
        return len(self.data)


class WarmStart:
    """A simplex basis kept between LPs of one shape, for ``solve_lp_rows`` to start the
    next one from (``basis``: HiGHS' HighsBasis, or None). An LP of another shape starts
    cold and keeps its own. The service's check keeps one per stored grasp: a candidate
    slid from a stored grasp has nearly its LP, so starting from the basis of the last
    candidate's optimum takes 28 simplex iterations instead of 97 and 0.68 × the time
    (the 7-load LPs of 243 Barrett checks, before their axis loads were certificates,
    each started from its stored grasp's; the same optima). Not locked: one per caller."""

    __slots__ = ("shape", "basis")

    def __init__(self) -> None:
        self.shape: tuple[int, int] | None = None
        self.basis = None


_SOLVERS = threading.local()  # one HiGHS instance per thread and options


def _solver(highspy, options: dict | None):
    """A HiGHS instance with OPTIONS (and ``options``) set and no model, kept per thread:
    a new instance and its options cost 0.12 ms, a twelfth of a 7-load LP's solve, and its
    model is cleared before each LP (the same statuses and optima: 764 of the service's
    Barrett LPs solved both ways)."""
    key = tuple(sorted((options or {}).items()))
    kept = getattr(_SOLVERS, "by_options", None)
    if kept is None:
        kept = _SOLVERS.by_options = {}
    h = kept.get(key)
    if h is None:
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        for name, value in {**OPTIONS, **(options or {})}.items():
            h.setOptionValue(name, value)
        kept[key] = h
    else:
        h.clearModel()  # the options stay; the model, its basis and solution go
    return h


def solve_lp_rows(cost, A, row_lower, row_upper, lower=0.0, upper=np.inf,
                  options: dict | None = None, time_limit: float | None = None,
                  warm: WarmStart | None = None) -> LpResult:
    """minimise cᵀx subject to row_lower ≤ A x ≤ row_upper, lower ≤ x ≤ upper, with A a
    scipy CSC matrix (m, n) or a ColumnMatrix as it is (equal bounds make a row an
    equality). ``options``: HiGHS options over OPTIONS (e.g. FAST_OPTIONS).
    ``time_limit`` (s): HiGHS stops there and the result says ``timed_out`` (the service's
    check keeps a query's budget: tests/test_lp.py). ``warm``: the simplex starts from its
    basis when it was kept for an LP of this shape, and keeps this one's optimal basis."""
    import highspy

    c = np.ascontiguousarray(cost, float)
    n = len(c)
    if A.shape[1] != n:
        raise ValueError(f"constraint matrices have {A.shape[1]} columns, the cost {n}")
    h = _solver(highspy, options)
    # the model as arrays in one call: setting a HighsLp's fields converts each array
    # element by element (the service's check, 7-load LPs of the default Barrett library:
    # 3.66 → 2.23 ms per LP, the same optima)
    passed = h.passModel(n, A.shape[0], A.nnz, int(highspy.MatrixFormat.kColwise),
                         int(highspy.ObjSense.kMinimize), 0.0, c,
                         np.ascontiguousarray(np.broadcast_to(np.asarray(lower, float), (n,))),
                         np.ascontiguousarray(np.broadcast_to(np.asarray(upper, float), (n,))),
                         np.ascontiguousarray(row_lower, float),
                         np.ascontiguousarray(row_upper, float), np.asarray(A.indptr, np.int32),
                         np.asarray(A.indices, np.int32), np.ascontiguousarray(A.data, float),
                         np.zeros(n, np.int32))  # every column continuous
    if passed == highspy.HighsStatus.kError:  # e.g. a lower bound above its upper one
        return LpResult(False, None, float("nan"), "HiGHS refused the model")
    shape = (n, A.shape[0])
    if warm is not None and warm.basis is not None and warm.shape == shape:
        h.setBasis(warm.basis)
    if time_limit is not None:
        if not time_limit > 0:
            return LpResult(False, None, float("nan"), "no time left", timed_out=True)
        # HiGHS measures its limit on the instance's run clock, which every LP the kept
        # instance ran adds to (clearModel does not reset it)
        h.setOptionValue("time_limit", h.getRunTime() + float(time_limit))
    try:
        h.run()
    finally:
        if time_limit is not None:  # the kept instance's other LPs run without it
            h.setOptionValue("time_limit", float("inf"))
    status = h.getModelStatus()
    message = h.modelStatusToString(status)
    if status != highspy.HighsModelStatus.kOptimal:
        return LpResult(False, None, float("nan"), message,
                        timed_out=status == highspy.HighsModelStatus.kTimeLimit)
    if warm is not None:
        warm.shape, warm.basis = shape, h.getBasis()
    return LpResult(True, np.array(h.getSolution().col_value, float),
                    float(h.getInfo().objective_function_value), message)
