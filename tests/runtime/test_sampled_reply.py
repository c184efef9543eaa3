"""Sampled grasps in the service's replies (runtime/sampled_reply.py, runtime/sampler.py),
through GraspService.handle on a library of real Barrett grasps: what the service returns
as "sampled-verified" is re-checked by the offline verifier (builder/verify.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graspdb.runtime.service import GraspService

KEY = "graspdb/grasp/barrett/cylinder"
OBJECT = {"position_m": [0.4, -0.1, 0.82], "quaternion_xyzw": [0.0, 0.0, 0.3826834, 0.9238795]}


@pytest.fixture(scope="module")
def service(index):
    return GraspService(index, summary_interval_s=0)


def _world_palm(lib, row, shift=(0.0, 0.0, 0.0)):
    """A stored grasp's palm pose, moved by ``shift`` m (object frame), in the world."""
    from graspdb.runtime.selection import rigid_pose

    pose = rigid_pose(OBJECT["position_m"], OBJECT["quaternion_xyzw"])
    p = pose.R @ (lib.palm_position[row] + np.asarray(shift)) + pose.t
    q = pose.L @ lib.palm_quaternion[row]
    return {"position_m": p.tolist(), "quaternion_xyzw": q.tolist()}


def _query(**kw) -> str:
    return json.dumps({"schema": "graspdb.query/1", "object_pose": OBJECT, **kw})


def _offline_verdict(lib, g: dict):
    """The verifier's verdict on a reply grasp, moved back into the object frame."""
    from graspdb.builder.verify import verify_grasp
    from graspdb.databases import GraspLibrary
    from graspdb.runtime.selection import rigid_pose

    pose = rigid_pose(OBJECT["position_m"], OBJECT["quaternion_xyzw"])
    R, t = pose.R, pose.t
    with GraspLibrary.open(lib.path, "r") as f:
        hand, surface = f.hand_model(), f.surface()
    position = R.T @ (np.asarray(g["palm_position_m"]) - t)
    quat = pose.L.T @ np.asarray(g["palm_quaternion_xyzw"])
    theta = np.array([g["joint_positions_rad"][n] for n in hand.joint_names])
    q = hand.q_of(theta)
    pts = np.array([R.T @ (np.asarray(c["point_m"]) - t) for c in g["contacts"]])
    forces = np.array([R.T @ np.asarray(c["force_N"]) for c in g["contacts"]])
    return verify_grasp(hand, surface, position, quat, q, forces, g["check"]["mu"],
                        g["check"]["weight_N"], contact_points=pts)


def test_sampled_grasps_pass_the_offline_verifier(service, index):
    """Asked at stored grasps' own palm poses and 3 mm beside them, the service samples;
    every grasp it returns as sampled-verified passes the verifier at the cell it names,
    and the reply says what the sampler did. Where the palm pose is a stored grasp's own,
    the repaired stored grasp itself passes its check, so some are returned."""
    lib = index.libraries[("barrett", "cylinder")]
    sampled = 0
    for row in range(min(lib.n_grasps, 8)):
        for shift in ((0.0, 0.0, 0.0), (0.003, 0.0, 0.0)):
            ok, text = service.handle(KEY, _query(palm_pose=_world_palm(lib, row, shift), n=4,
                                                  sample_budget_ms=300, seed=row))
            assert ok, text
            doc = json.loads(text)
            s = doc["sampling"]
            assert s["budget_ms"] == 300 and s["drawn"] >= 1
            assert s["truth_mesh"] is False  # a superquadric: no mesh to check on
            assert s["accepted"] <= s["repaired"] <= s["drawn"]
            distances = [g["palm_distance_m"] for g in doc["grasps"]]
            assert distances == sorted(distances)  # one ranking over both kinds
            for g in doc["grasps"]:
                if g["origin"] != "sampled-verified":
                    assert g["origin"] == "stored-verified" and isinstance(g["row"], int)
                    continue
                sampled += 1
                assert g["row"] is None and g["check"]["start"] in ("anchor", "draw")
                assert g["check"]["truth_contact_distance_m"] is None
                v = _offline_verdict(lib, g)
                assert v.ok, v.reasons
    assert sampled >= 1


def test_no_sampling_without_palm_pose_budget_or_with_require_sim(service, index):
    lib = index.libraries[("barrett", "cylinder")]
    palm = _world_palm(lib, 0)
    for q in (_query(sample_budget_ms=50), _query(palm_pose=palm),
              _query(palm_pose=palm, sample_budget_ms=0)):
        ok, text = service.handle(KEY, q)
        assert ok and "sampling" not in json.loads(text)
        assert all(g["origin"] == "stored-verified" for g in json.loads(text)["grasps"])
    # require_sim: a sample was never simulated; this library has no /physics either
    ok, text = service.handle(KEY, _query(palm_pose=palm, sample_budget_ms=50,
                                          require_sim=True))
    assert not ok and json.loads(text)["error"]["code"] == "not_validated"


@pytest.mark.parametrize("bad", [-1, 1000.5, "5", True, float("inf"), [5]])
def test_a_bad_budget_is_refused_with_the_valid_range(service, bad):
    payload = json.dumps({"schema": "graspdb.query/1", "object_pose": OBJECT,
                          "sample_budget_ms": bad}) if bad != float("inf") else \
        '{"schema": "graspdb.query/1", "sample_budget_ms": 1e999}'
    ok, text = service.handle(KEY, payload)
    err = json.loads(text)["error"]
    assert not ok and err["code"] == "invalid_value" and "sample_budget_ms" in err["message"]


def test_a_library_without_density_is_served_stored_only(service, index):
    lib = index.libraries[("barrett", "cylinder_b")]
    ok, text = service.handle("graspdb/grasp/barrett/cylinder_b",
                              _query(palm_pose=_world_palm(lib, 0), sample_budget_ms=50))
    assert ok and "sampling" not in json.loads(text)


def test_the_client_parses_sampled_grasps(service, index):
    from graspdb.runtime.reply import parse_reply

    lib = index.libraries[("barrett", "cylinder")]
    for row in range(lib.n_grasps):
        ok, text = service.handle(KEY, _query(palm_pose=_world_palm(lib, row), n=2,
                                              sample_budget_ms=300))
        reply = parse_reply(text)
        assert reply.sampling is not None and reply.sampling["drawn"] >= 1
        new = [g for g in reply.grasps if g.origin == "sampled-verified"]
        if new:
            g = new[0]
            assert g.row is None and g.check["mu"] == pytest.approx(0.5)
            assert g.fingertip_forces.shape == (3, 3)
            return
    pytest.fail("no sampled grasp in any reply at the stored grasps' own palm poses")


def test_the_budget_counts_from_the_querys_arrival(service, index):
    """A query that arrived longer ago than its budget (it waited for a worker) samples
    nothing and says how long it waited; one that has just arrived samples as before."""
    import time

    from graspdb.runtime.query import parse_query
    from graspdb.runtime.sampled_reply import sample_for_query
    from graspdb.runtime.selection import rigid_pose

    lib = index.libraries[("barrett", "cylinder")]
    q = parse_query(_query(palm_pose=_world_palm(lib, 0), sample_budget_ms=40))
    pose = rigid_pose(OBJECT["position_m"], OBJECT["quaternion_xyzw"])
    found, stats = sample_for_query(service._samplers, lib, pose, q, 0.0,
                                    arrived=time.monotonic() - 0.05)
    assert found == [] and stats["drawn"] == 0 and stats["waited_ms"] >= 50
    found, stats = sample_for_query(service._samplers, lib, pose, q, 0.0,
                                    arrived=time.monotonic())
    assert stats["waited_ms"] < 40 and stats["drawn"] >= 1
