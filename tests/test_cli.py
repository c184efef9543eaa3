"""The command line: a real synthesis run, JSON output, and clear errors for bad input."""

import json

import numpy as np

import pytest

from graspdb.cli import main


def test_synth_json_reports_every_field_another_program_needs(capsys):
    assert main(["synth", "--hand", "barrett", "--starts", "2", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["hand"]["name"] == "barrett" and doc["object"]["name"] == "cylinder"
    assert doc["summary"]["trials"] == 2 and len(doc["grasps"]) == 2
    g = doc["grasps"][0]
    assert len(g["palm_quaternion_xyzw"]) == 4 and len(g["palm_position_m"]) == 3
    assert set(g["joint_positions_rad"]) == set(doc["hand"]["joints"][i]["name"]
                                                for i in range(len(doc["hand"]["joints"]))
                                                if doc["hand"]["joints"][i]["axis"])
    assert len(g["contacts"]) == 3 and len(g["contacts"][0]["force_N"]) == 3
    for key in ("epsilon", "verified", "verdict", "torque_objective_Nm", "joint_torques_Nm"):
        assert key in g
    assert g["solver"]["iterations"] > 0 and g["solver"]["solve_time_s"] > 0
    assert doc["margins"]["friction"] == 0.1  # a built-in hand: the build default
    assert doc["margins"]["all_loads"] is False  # no --all-loads and no sidecar to say it


def test_synth_plans_within_the_friction_margin_it_is_given(capsys, monkeypatch):
    from graspdb.builder.synth import program_for

    # the margin shapes the program's cones, so it is a program of its own: solved in
    # CasADi's VM here rather than compiled (45 s of gcc on a cold cache); the process's
    # programs are dropped after, so that no later test is handed this VM one
    monkeypatch.setenv("GRASPDB_COMPILE", "0")
    try:
        assert main(["synth", "--hand", "barrett", "--starts", "6", "--mu", "0.5",
                     "--friction-margin", "0.3", "--json"]) == 0
    finally:
        program_for.cache_clear()
    doc = json.loads(capsys.readouterr().out)
    assert doc["margins"]["friction"] == 0.3
    # the forces of the solves that converged keep inside μ(1 − m_μ) (how many converge
    # differs between CPUs; that the program's cones are these is
    # tests/builder/test_program.py's, solve-free)
    converged = [g for g in doc["grasps"] if g["solver"]["success"]]
    if not converged:  # said, rather than passing on nothing
        pytest.skip(f"none of the {len(doc['grasps'])} solves converged on this CPU: no "
                    "forces to hold to the cone")
    for g in converged:
        for c in g["contacts"]:
            f, n = np.array(c["force_N"]), np.array(c["normal"])
            fn = -f @ n  # normals point out of the object, forces into it
            assert np.linalg.norm(f + fn * n) <= 0.5 * 0.7 * fn * (1 + 1e-2) + 1e-6


def test_synth_text_output_names_the_verdict(capsys):
    assert main(["synth", "--hand", "barrett", "--starts", "1"]) == 0
    out = capsys.readouterr().out
    assert "VERIFIED" in out or "REJECTED" in out
    assert "starts gave a verified grasp" in out


@pytest.mark.parametrize("argv, needle", [
    (["synth", "--hand", "shadow"], "valid: barrett, icub"),
    (["synth", "--object", "teapot"], "valid: box, cylinder, ellipsoid, sphere"),
    (["synth", "--mu", "0"], "0 < mu"),
    (["synth", "--mu", "nan"], "0 < mu"),
    (["synth", "--weight", "-1"], "weight >= 0"),
    (["synth", "--starts", "500"], "1..126"),
    (["synth", "--friction-margin", "1.5"], "0.0 <= friction <= 0.9"),
    # the Barrett's 3 × 15 N cannot hold 40 N along all six axes at μ 0.5 (strength_bound)
    (["synth", "--hand", "barrett", "--mu", "0.5", "--weight", "40", "--all-loads"],
     "no grasp holds 40 N along all six axes at μ 0.5"),
    (["synth", "--superquadric", "0.03", "0.03", "0.06", "3", "1"], "0.1 <= eps <= 1.9"),
])
def test_bad_input_gets_a_clear_error_not_a_traceback(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


def test_synth_with_continuation_reports_the_requested_trial(capsys):
    assert main(["synth", "--hand", "barrett", "--starts", "1", "--mu", "0.3",
                 "--weight", "20", "--continuation", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["summary"]["trials"] == 1
    g = doc["grasps"][0]
    assert g["trial"] == {"mu": 0.3, "weight_N": 20.0, "gravity_object_frame": [0.0, 0.0, -1.0]}
