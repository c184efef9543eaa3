"""Trial records: the library checks what a writer hands it against its column schema, and
refuses a bad record whole (nothing reaches the journal or the file)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graspdb.databases import GraspLibrary, LibraryError
from graspdb.databases.records import GRASP_FIELDS, TRIAL_FIELDS, TrialRecord
from graspdb.hands import load_hand
from graspdb.objects.registry import load_object

HAND = load_hand("barrett")
J, F = len(HAND.joint_names), len(HAND.contacts)
FINGERS = tuple(c.finger for c in HAND.contacts)


def trial_values(verified: bool = True) -> dict:
    return {
        "start_index": 3, "start_label": "diagonal/o3", "initial_palm_position": [0.1, 0, 0],
        "initial_palm_quaternion_xyzw": [0, 0, 0, 1], "mu": 0.5, "weight": 2.0,
        "gravity": [0, 0, -1], "torque_length": 0.05, "status": "Solve_Succeeded",
        "success": True, "iterations": 40, "solve_time_s": 0.02, "attempts_time_s": 0.0,
        "attempts_iterations": 0, "constraint_violation": 1e-9, "normalised_objective": 0.1,
        "palm_position": [0.09, 0, 0], "palm_quaternion_xyzw": [0, 0, 0, 1],
        "joint_positions": [0.5] * J, "verified": verified,
        "failed_checks": "" if verified else "balance", "epsilon": 0.01,
        "verdict_json": json.dumps({"ok": verified})}


def grasp_values() -> dict:
    return {
        "palm_position": [0.09, 0, 0], "palm_quaternion_xyzw": [0, 0, 0, 1],
        "joint_positions": [0.5] * J, "contact_points": np.zeros((F, 3)).tolist(),
        "contact_normals": np.tile([1.0, 0, 0], (F, 1)).tolist(),
        "contact_forces": np.ones((F, 3)).tolist(), "joint_torques": [0.1] * J,
        "torque_objective": 0.4, "normalised_objective": 0.1, "epsilon": 0.01, "mu": 0.5,
        "weight": 2.0}


def record(trial=None, grasp="default", **kw) -> TrialRecord:
    trial = trial_values() if trial is None else trial
    grasp = grasp_values() if grasp == "default" else grasp
    return TrialRecord(kw.get("hand", HAND.name), HAND.joint_names, FINGERS, trial, grasp)


@pytest.fixture
def lib(tmp_path):
    with GraspLibrary.create(tmp_path / "r.h5", HAND, load_object("cylinder"), {}, {}) as lib:
        yield lib


def test_the_fields_are_the_columns_less_those_the_library_fills():
    assert {c.name for c in TRIAL_FIELDS} >= {"mu", "verdict_json"}
    assert not {"key", "grasp"} & {c.name for c in TRIAL_FIELDS}
    assert not {"trial", "cluster"} & {c.name for c in GRASP_FIELDS}


def test_a_good_record_round_trips(lib):
    assert lib.append_trial(record(), "k0") == 0
    bad = trial_values(verified=False)
    assert lib.append_trial(record(bad, None), "k1") == 1
    lib.checkpoint()
    t, g = lib.trials(), lib.grasps()
    assert list(t.key) == ["k0", "k1"] and list(t.grasp) == [0, -1]
    assert len(g) == 1 and g.trial[0] == 0 and g.cluster[0] == -1
    np.testing.assert_array_equal(g.contact_forces[0], np.ones((F, 3)))
    assert lib.verdict(0) == {"ok": True}


def _bad(field_table: str, name: str, value):
    trial, grasp = trial_values(), grasp_values()
    target = trial if field_table == "trial" else grasp
    if value is KeyError:
        del target[name]
    else:
        target[name] = value
    return record(trial, grasp)


@pytest.mark.parametrize("table, name, value, expect", [
    ("trial", "mu", KeyError, "missing ['mu']"),
    ("trial", "colour", "red", "unknown ['colour']"),
    ("trial", "gravity", [0, -1], "gravity has shape (2,); valid: (3,)"),
    ("trial", "mu", float("nan"), "mu holds NaN or infinity"),
    ("trial", "weight", 10 ** 400, "weight is beyond a float's range"),
    ("trial", "success", "yes", "success is 'yes'; valid: true or false"),
    ("trial", "iterations", 4.5, "iterations is 4.5; valid: an integer"),
    ("trial", "status", 3, "status is int; valid: a str"),
    ("grasp", "contact_points", np.zeros((F + 1, 3)).tolist(), f"valid: ({F}, 3) (F, 3)"),
    ("grasp", "contact_forces", np.full((F, 3), np.nan).tolist(),
     "contact_forces holds NaN or infinity; valid: finite numbers (N)"),
    ("grasp", "joint_positions", ["a"] * J, "joint_positions is not numeric"),
    ("grasp", "palm_quaternion_xyzw", [0, 0, 0, 2], "not a unit quaternion"),
])
def test_a_bad_record_is_refused_whole(lib, table, name, value, expect):
    with pytest.raises(LibraryError) as err:
        lib.append_trial(_bad(table, name, value), "bad")
    assert expect in str(err.value), str(err.value)
    assert not lib.completed_keys()  # nothing journaled
    assert lib.append_trial(record(), "good") == 0  # and the library still takes good ones


def test_verified_and_grasp_must_agree(lib):
    with pytest.raises(LibraryError, match="grasp values exactly for a verified trial"):
        lib.append_trial(record(trial_values(verified=True), None), "a")
    with pytest.raises(LibraryError, match="grasp values exactly for a verified trial"):
        lib.append_trial(record(trial_values(verified=False)), "b")


def test_a_failed_solve_may_leave_its_figures_non_finite(lib):
    t = trial_values(verified=False)
    t.update(constraint_violation=float("inf"), epsilon=float("nan"),
             palm_position=[float("nan")] * 3)
    assert lib.append_trial(record(t, None), "diverged") == 0


def test_append_trial_takes_records_only(lib):
    with pytest.raises(LibraryError, match="TrialRecord"):
        lib.append_trial({"mu": 0.5}, "x")
    with pytest.raises(LibraryError, match="grasp of hand 'icub'"):
        lib.append_trial(record(hand="icub"), "y")
