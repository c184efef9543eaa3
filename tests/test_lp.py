"""graspdb/lp.py: small LPs through HiGHS, on problems whose answers are known."""

import numpy as np
import pytest
from scipy.sparse import csr_matrix

from graspdb.lp import solve_lp


def test_a_corner_optimum_with_inequalities_equalities_and_bounds():
    """max x + 2y s.t. x + y ≤ 4, x − y = 1, 0 ≤ x, 0 ≤ y ≤ 1.2: y = 1.2 would need x = 2.2
    (x + y = 3.4 ≤ 4): the optimum is (2.2, 1.2), objective −4.6 (minimising −x − 2y)."""
    r = solve_lp([-1.0, -2.0], [[1.0, 1.0]], [4.0], [[1.0, -1.0]], [1.0],
                 upper=[np.inf, 1.2])
    assert r.ok and r.message == "Optimal"
    np.testing.assert_allclose(r.x, [2.2, 1.2], atol=1e-9)
    assert r.objective == pytest.approx(-4.6, abs=1e-9)


def test_sparse_matrices_give_the_same_answer_as_dense_ones():
    rng = np.random.default_rng(0)
    A = rng.uniform(0, 1, (20, 30)) * (rng.uniform(size=(20, 30)) < 0.3)
    b = A @ rng.uniform(0, 1, 30) + 0.5
    c = -rng.uniform(0, 1, 30)
    dense, sparse = solve_lp(c, A, b, upper=2.0), solve_lp(c, csr_matrix(A), b, upper=2.0)
    assert dense.ok and sparse.ok
    assert dense.objective == pytest.approx(sparse.objective, abs=1e-9)
    assert np.all(A @ dense.x <= b + 1e-9) and np.all((dense.x >= -1e-12) & (dense.x <= 2 + 1e-12))


def test_an_infeasible_lp_says_so_and_a_mismatched_matrix_is_an_error():
    r = solve_lp([1.0], [[1.0]], [-1.0])  # x ≤ −1 with x ≥ 0
    assert not r.ok and r.x is None and np.isnan(r.objective) and "nfeasible" in r.message
    with pytest.raises(ValueError, match="2 columns, the cost 3"):
        solve_lp([1.0, 1.0, 1.0], [[1.0, 1.0]], [1.0])


def test_rows_with_bounds_on_both_sides_give_the_same_answer_as_the_blocks():
    """max x + 2y with x + y ≤ 4, x − y = 1: (2.5, 1.5), through solve_lp's ≤ and = blocks
    and through solve_lp_rows' one matrix with row bounds (−inf ≤ · ≤ 4, 1 ≤ · ≤ 1)."""
    from scipy.sparse import csc_matrix

    from graspdb.lp import solve_lp_rows

    blocks = solve_lp([-1.0, -2.0], [[1.0, 1.0]], [4.0], [[1.0, -1.0]], [1.0])
    rows = solve_lp_rows([-1.0, -2.0], csc_matrix([[1.0, 1.0], [1.0, -1.0]]),
                         [-np.inf, 1.0], [4.0, 1.0])
    assert rows.ok and blocks.ok
    np.testing.assert_allclose(rows.x, [2.5, 1.5], atol=1e-9)
    np.testing.assert_allclose(rows.x, blocks.x, atol=1e-12)
    with pytest.raises(ValueError, match="3 columns, the cost 2"):
        solve_lp_rows([1.0, 1.0], csc_matrix(np.ones((1, 3))), [-np.inf], [1.0])


def test_a_kept_solver_gives_each_lp_its_own_answer():
    """The per-thread HiGHS instance (lp._solver) cleared between LPs: a feasible LP after
    an infeasible one, and one with other options, answer as each does alone."""
    from graspdb.lp import FAST_OPTIONS, ColumnMatrix, solve_lp_rows
    from scipy.sparse import csc_matrix

    A = csc_matrix([[1.0, 1.0], [1.0, -1.0]])
    first = solve_lp_rows([-1.0, -2.0], A, [-np.inf, 1.0], [4.0, 1.0])
    assert not solve_lp([1.0], [[1.0]], [-1.0]).ok
    again = solve_lp_rows([-1.0, -2.0], A, [-np.inf, 1.0], [4.0, 1.0])
    fast = solve_lp_rows([-1.0, -2.0], ColumnMatrix(A.indptr, A.indices, A.data, A.shape),
                         [-np.inf, 1.0], [4.0, 1.0], options=FAST_OPTIONS)
    for r in (first, again, fast):
        assert r.ok
        np.testing.assert_allclose(r.x, [2.5, 1.5], atol=1e-9)


def test_a_time_limit_stops_an_lp_and_says_so_and_the_next_runs_without_it():
    """No time left: not solved, ``timed_out`` (neither feasible nor infeasible); a second
    of it: solved; and the kept instance's next LP has no limit left over."""
    from graspdb.lp import _SOLVERS, solve_lp_rows
    from scipy.sparse import csc_matrix

    A = csc_matrix([[1.0, 1.0], [1.0, -1.0]])
    args = ([-1.0, -2.0], A, [-np.inf, 1.0], [4.0, 1.0])
    none = solve_lp_rows(*args, time_limit=0.0)
    assert not none.ok and none.timed_out and none.x is None
    assert solve_lp_rows(*args, time_limit=1.0).ok
    after = solve_lp_rows(*args)
    assert after.ok and not after.timed_out
    # HiGHS' clock adds up every LP the kept instance ran: a limit shorter than that sum
    # still gives this LP (some µs) its time
    h = _SOLVERS.by_options[()]
    while h.getRunTime() < 0.01:
        solve_lp_rows(*args)
    assert solve_lp_rows(*args, time_limit=0.005).ok


def test_a_warm_start_gives_the_cold_optimum_and_is_kept_for_its_shape_only():
    """max x + 2y, x − y = 1, x + y ≤ 4 and then ≤ 6: from the first's basis the second's
    optimum is (3.5, 2.5), as cold; an LP of another shape starts cold and keeps its own; an
    infeasible one leaves the kept basis as it was."""
    from scipy.sparse import csc_matrix

    from graspdb.lp import WarmStart, solve_lp_rows

    A = csc_matrix([[1.0, 1.0], [1.0, -1.0]])
    warm = WarmStart()
    first = solve_lp_rows([-1.0, -2.0], A, [-np.inf, 1.0], [4.0, 1.0], warm=warm)
    assert first.ok and warm.shape == (2, 2) and warm.basis is not None
    kept = warm.basis
    second = solve_lp_rows([-1.0, -2.0], A, [-np.inf, 1.0], [6.0, 1.0], warm=warm)
    cold = solve_lp_rows([-1.0, -2.0], A, [-np.inf, 1.0], [6.0, 1.0])
    assert second.ok and warm.basis is not kept
    np.testing.assert_allclose(second.x, [3.5, 2.5], atol=1e-9)
    np.testing.assert_allclose(second.x, cold.x, atol=1e-12)
    # another shape: x + y + z ≤ 3, x = 1, minimise −z
    other = solve_lp_rows([0.0, 0.0, -1.0], csc_matrix([[1.0, 1.0, 1.0], [1.0, 0.0, 0.0]]),
                          [-np.inf, 1.0], [3.0, 1.0], warm=warm)
    assert other.ok and warm.shape == (3, 2)
    np.testing.assert_allclose(other.x, [1.0, 0.0, 2.0], atol=1e-9)
    kept = warm.basis
    infeasible = solve_lp_rows([0.0, 0.0, -1.0], csc_matrix([[1.0, 1.0, 1.0], [1.0, 0.0, 0.0]]),
                               [-np.inf, 5.0], [3.0, 5.0], upper=1.0, warm=warm)
    assert not infeasible.ok and warm.basis is kept
