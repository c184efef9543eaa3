"""The six-axis strength bound (builder/strength_bound.py): analytic values, an upper bound
that no arrangement of normals beats, and the cells a build refuses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from graspdb.builder.jobs import expand, make_task, refused_cells, library_spec, resolve_hand
from graspdb.builder.margins import AXIS_LOADS, Margins
from graspdb.builder.spec import parse_spec
from graspdb.builder.strength_bound import axis_sum_max, refused, six_axis_bound
from graspdb.builder.verify import Tolerances

SLACK = 6 * (2 / 800) / np.sqrt(2)  # the grid's covering term in axis_sum_max


def held_along_axes(normals: np.ndarray, mu: float) -> np.ndarray:
    """Per axis load (6,), in units of f_max: Σ over fingers of the most a cone of μ about
    each unit normal (F, 3) pushes along that axis."""
    a = np.arctan(mu)
    n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    ang = np.arccos(np.clip(n @ AXIS_LOADS.T, -1, 1)) - a  # (F, 6)
    return np.where(ang < np.pi / 2, np.cos(np.maximum(ang, 0)), 0).sum(axis=0)


def test_frictionless_limit_is_the_body_diagonal():
    # μ → 0: Σ_u max(0, n·u) = |n_x| + |n_y| + |n_z|, largest (√3) along (1, 1, 1)/√3
    h = axis_sum_max(1e-9)
    assert np.sqrt(3) <= h <= np.sqrt(3) + SLACK + 1e-7


def test_at_mu_half_the_face_diagonal_is_the_best_single_normal():
    a = np.arctan(0.5)
    face = 2 * np.cos(np.pi / 4 - a) + 2 * np.sin(a)  # (1, 1, 0)/√2
    axis = 1 + 4 * np.sin(a)  # (0, 0, 1)
    h = axis_sum_max(0.5)
    assert face > axis and face <= h <= face + SLACK + 1e-9


@pytest.mark.parametrize("mu", [0.35, 0.63])
def test_no_arrangement_of_four_normals_beats_the_bound(mu):
    bound = 4 * axis_sum_max(mu) / 6
    rng = np.random.default_rng(7)
    best = 0.0
    for _ in range(12):  # a maximin search over the normals, from random arrangements
        res = minimize(lambda v: -held_along_axes(v.reshape(4, 3), mu).min(),
                       rng.normal(size=12), method="Nelder-Mead",
                       options={"maxiter": 3000, "xatol": 1e-6, "fatol": 1e-9})
        best = max(best, -res.fun)
    assert best <= bound
    # and one arrangement that gets close: the four face diagonals about z
    diag = np.array([[1, 1, 0], [1, -1, 0], [-1, 1, 0], [-1, -1, 0]], float)
    assert held_along_axes(diag, mu).min() <= bound
    assert best >= held_along_axes(diag, mu).min() - 1e-6


def test_the_bound_in_newtons_and_the_verifiers_slack():
    strict = six_axis_bound(4, 10.0, 0.5, 0.3, 0.0, 0.0, 0.0)
    assert strict == pytest.approx(40 * axis_sum_max(0.35) / 6)
    assert six_axis_bound(4, 10.0, 0.5, 0.3) > strict  # the verifier's tolerances widen it
    assert 16.0 < six_axis_bound(4, 10.0, 0.5, 0.3) < 17.6 < six_axis_bound(4, 10.0, 0.9, 0.3)


def test_refused_only_with_all_loads_and_above_the_bound():
    m = Margins(friction=0.3, all_loads=True)
    tol = Tolerances(margins=m)
    cut = refused(4, 10.0, 0.5, 17.6, m, tol)
    assert cut is not None and cut.bound < 17.6
    assert "17.6 N" in cut.reason and "μ 0.5" in cut.reason
    assert cut.to_doc()["weight_N"] == 17.6
    assert refused(4, 10.0, 0.5, 8.8, m, tol) is None
    assert refused(4, 10.0, 0.9, 17.6, m, tol) is None
    off = Margins(friction=0.3, all_loads=False)
    assert refused(4, 10.0, 0.5, 17.6, off, Tolerances(margins=off)) is None
    with pytest.raises(ValueError, match="friction"):
        axis_sum_max(float("nan"))


def test_a_build_solves_no_trial_of_a_refused_cell():
    doc = {"name": "strong", "hands": [{"builtin": "barrett", "all_loads": True}],
           "objects": ["cylinder"], "mu": [0.5], "weight_ratios": [0.22, 0.6],
           "starts": {"count": 2}, "output": "unused"}
    job = expand(parse_spec(doc, Path.cwd(), "(test)"))[0]
    hand = resolve_hand(job.hand)
    heavy = hand.weight_for_ratio(0.6)
    cut = refused_cells(job, hand)
    assert [c.weight for c in cut] == [pytest.approx(heavy)]
    assert library_spec(job, hand)["refused_cells"] == [c.to_doc() for c in cut]
    from graspdb.builder.jobs import resolve_object

    task = make_task(job, hand, resolve_object(job.obj), {})
    assert [t.weight for t in task.trials] == [pytest.approx(hand.weight_for_ratio(0.22))]
    # without all_loads nothing is refused, and the stored spec has no such entry
    doc["hands"] = ["barrett"]
    job = expand(parse_spec(doc, Path.cwd(), "(test)"))[0]
    assert refused_cells(job, hand) == () and "refused_cells" not in library_spec(job, hand)


def test_the_build_records_the_refused_cell_and_says_why(tmp_path, capsys):
    import json

    from graspdb.builder.build import build
    from graspdb.databases import GraspLibrary

    # solved in CasADi's VM (the spec's solver.compile): the all-loads program's gcc run is
    # 90–150 s on a cold cache, and tests/builder/test_compiled.py covers compiling
    doc = {"name": "strong", "hands": [{"builtin": "barrett", "all_loads": True}],
           "objects": ["cylinder"], "mu": [0.5], "weight_ratios": [0.22, 0.6],
           "starts": {"count": 2}, "output": str(tmp_path / "libs"),
           "solver": {"compile": False}}
    spec = parse_spec(doc, tmp_path, "(test)")
    report = build(spec, workers=1, quiet=False)
    said = capsys.readouterr().err
    o = report.libraries[0]
    assert o.status == "built" and o.trials == 2 and len(o.refused_cells) == 1
    assert "not solved: no grasp holds 27 N along all six axes at μ 0.5" in said
    assert "not solved: no grasp holds 27 N" in report.table()
    summary = json.loads((tmp_path / "libs" / "build-summary.json").read_text())
    assert summary["libraries"][0]["refused_cells"][0]["weight_N"] == pytest.approx(27.0)
    with GraspLibrary.open(Path(o.path)) as lib:
        t = lib.trials()
        assert np.allclose(t.weight, 9.9) and len(t.weight) == 2
        assert lib.spec()["refused_cells"][0]["bound_N"] < 27.0
    # the same build again is up to date, and says the same in its summary
    again = build(spec, workers=1, quiet=True)
    assert again.libraries[0].status == "up-to-date"
    assert again.libraries[0].refused_cells == o.refused_cells
