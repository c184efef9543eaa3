"""Grasps placed in the world: frames and quaternion conventions, constraints, ranking.

Expected values are computed independently of runtime/: scipy's Rotation (also x y z w) for
the frames, hands.kinematics forward kinematics for the hand's collision spheres.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from graspdb.hands.kinematics import hand_points, quat_to_matrix, to_object_frame
from graspdb.runtime.query import parse_query
from graspdb.runtime.selection import pose_matrix, rigid_pose, select
from graspdb.runtime.service import GraspService

KEY = "graspdb/grasp/barrett/cylinder"


@pytest.fixture(scope="module")
def service(index):
    return GraspService(index, summary_interval_s=0)  # handle() only: no zenoh here


@pytest.fixture(scope="module")
def lib(index):
    return index.libraries[("barrett", "cylinder")]


@pytest.fixture(scope="module")
def world_points(lib, barrett_grasps):
    """Per stored grasp: (N, P, 3) object-frame hand points and (P,) radii, recomputed."""
    hand = barrett_grasps[0]
    from graspdb.databases import GraspLibrary

    with GraspLibrary.open(lib.path) as f:
        G = f.grasps()
    pts = []
    for p, q, th, c in zip(G.palm_position, G.palm_quaternion_xyzw, G.joint_positions,
                           G.contact_points):
        hp = to_object_frame(hand_points(hand, th), quat_to_matrix(q / np.linalg.norm(q)), p)
        pts.append(np.vstack([p, c, np.array(hp.sphere_centers)]))
    radii = np.r_[np.zeros(1 + len(hand.contacts)), [s.radius for s in hand.spheres]]
    return G, np.array(pts), radii, hand


def split_height(heights) -> float:
    """A height between the grasps' heights near their median, at the widest gap there:
    grasps that rest on the same face share a height up to the solver's tolerance, and a
    plane through such a tie would test rounding, not the selection."""
    h = np.sort(np.asarray(heights, float))
    n = len(h)
    k = n // 4 + int(np.argmax(np.diff(h)[n // 4: max(3 * n // 4, n // 4 + 1)])) + 1
    return 0.5 * float(h[k - 1] + h[k])


def ask(service, **fields) -> dict:
    ok, text = service.handle(KEY, json.dumps({"schema": "graspdb.query/1", **fields}))
    assert ok, text
    return json.loads(text)


def pose_doc(rot: Rotation, t) -> dict:
    return {"position_m": list(map(float, t)), "quaternion_xyzw": rot.as_quat().tolist()}


def test_grasps_in_the_world_are_the_object_pose_applied(service, world_points):
    G, _, _, _ = world_points
    rng = np.random.default_rng(0)
    for k, rot in enumerate(Rotation.random(40, random_state=1)):
        t = rng.uniform(-2, 2, 3)
        q = rot.as_quat() * (-1 if k % 2 else 1)  # q and −q: the same pose
        doc = ask(service, object_pose={"position_m": t.tolist(), "quaternion_xyzw": q.tolist()},
                  n=len(G))
        assert doc["frame"] == "world" and doc["object_pose"]["source"] == "query"
        assert len(doc["grasps"]) == len(G)
        for g in doc["grasps"]:
            i = g["row"]
            palm = rot * Rotation.from_quat(G.palm_quaternion_xyzw[i])
            got = Rotation.from_quat(g["palm_quaternion_xyzw"])
            assert (got.inv() * palm).magnitude() < 1e-9
            assert g["palm_quaternion_xyzw"][3] >= 0
            np.testing.assert_allclose(np.linalg.norm(g["palm_quaternion_xyzw"]), 1, atol=1e-11)
            np.testing.assert_allclose(g["palm_position_m"], rot.apply(G.palm_position[i]) + t,
                                       atol=1e-11)
            tips = np.array([c["point_m"] for c in g["contacts"]])
            np.testing.assert_allclose(tips, rot.apply(G.contact_points[i]) + t, atol=1e-11)
            forces = np.array([c["force_N"] for c in g["contacts"]])
            np.testing.assert_allclose(forces, rot.apply(G.contact_forces[i]), atol=1e-11)
            normals = np.array([c["normal"] for c in g["contacts"]])
            np.testing.assert_allclose(normals, rot.apply(G.contact_normals[i]), atol=1e-11)
            # and back: the world palm pose taken through the inverse object pose
            back = rot.inv() * got
            assert (back.inv() * Rotation.from_quat(G.palm_quaternion_xyzw[i])).magnitude() < 1e-9
            np.testing.assert_allclose(rot.inv().apply(np.array(g["palm_position_m"]) - t),
                                       G.palm_position[i], atol=1e-11)
            assert g["joint_positions_rad"] == dict(zip(G.joint_names,
                                                        G.joint_positions[i].tolist()))
            assert g["origin"] == "stored-verified"


def test_pose_matrix_matches_scipy():
    for rot in Rotation.random(100, random_state=2):
        R, t = pose_matrix([1, 2, 3], rot.as_quat())
        np.testing.assert_allclose(R, rot.as_matrix(), atol=1e-14)


def test_support_plane_removes_exactly_the_grasps_that_cross_it(service, world_points):
    G, pts, radii, _ = world_points
    rng = np.random.default_rng(3)
    seen_partial = 0
    for i, rot in enumerate(Rotation.random(30, random_state=4)):
        t = rng.uniform(-0.5, 0.5, 3)
        normal = rng.normal(size=3)
        normal /= np.linalg.norm(normal)
        # a plane through the object, at a random height along its normal
        point = t + normal * rng.uniform(-0.12, 0.02)
        world = rot.apply(pts.reshape(-1, 3)).reshape(pts.shape) + t
        lowest = ((world - point) @ normal - radii).min(axis=1)
        if i % 2:
            # every other plane sits at the grasps' median height, so it cuts between them
            # whichever grasps the solver found (a random height alone may miss them all)
            # (midway between the two middle heights: no grasp sits on the boundary, where
            # the test's and the service's rounding could disagree)
            shift = split_height(lowest) - 0.004
            point, lowest = point + shift * normal, lowest - shift
        expected = np.flatnonzero(lowest >= 0.004)
        ok, text = service.handle(KEY, json.dumps({
            "schema": "graspdb.query/1", "object_pose": pose_doc(rot, t), "n": 64,
            "support_plane": {"point_m": point.tolist(), "normal": (3 * normal).tolist(),
                              "clearance_m": 0.004}}))
        doc = json.loads(text)
        if len(expected) == 0:
            assert not ok and doc["error"]["code"] == "no_feasible_grasp"
            assert doc["error"]["removed"] == {"support_plane": len(G)}
            assert f"support_plane removes {len(G)} of {len(G)}" in doc["error"]["message"]
            continue
        assert ok
        assert sorted(g["row"] for g in doc["grasps"]) == expected.tolist()
        assert doc["removed"] == {"support_plane": len(G) - len(expected)}
        for g in doc["grasps"]:
            assert g["plane_clearance_m"] == pytest.approx(lowest[g["row"]], abs=1e-12)
        seen_partial += 0 < len(expected) < len(G)
    assert seen_partial >= 15  # the median planes really cut between grasps


def test_a_table_under_the_cylinder_removes_the_grasps_reaching_below_it(service, world_points):
    G, pts, radii, _ = world_points
    # cylinder upright on a table at z = 0.75: its bottom cap (z_o = −0.06) on the table
    t = np.array([0.4, 0.0, 0.81])
    # 1 mm of clearance: a fingertip on the bottom cap touches the table (and would tie with
    # it at the solver's tolerance, 1e-7 m, without one)
    ok, text = service.handle(KEY, json.dumps({
        "schema": "graspdb.query/1", "object_pose": pose_doc(Rotation.identity(), t), "n": 64,
        "support_plane": {"point_m": [0, 0, 0.75], "normal": [0, 0, 1], "clearance_m": 0.001}}))
    doc = json.loads(text)
    below = ((pts[:, :, 2] + t[2] - radii) < 0.751).any(axis=1)
    if below.all():  # every grasp the solver found reaches under the cap: none is left
        assert not ok and doc["error"]["code"] == "no_feasible_grasp"
        assert doc["error"]["removed"] == {"support_plane": len(G)}
    else:
        assert ok and sorted(g["row"] for g in doc["grasps"]) == np.flatnonzero(~below).tolist()
    # a table at the grasps' median lowest height removes some and keeps others, on any set
    lowest_z = (pts[:, :, 2] + t[2] - radii).min(axis=1)
    table = split_height(lowest_z)  # between two grasps
    doc = ask(service, object_pose=pose_doc(Rotation.identity(), t), n=64,
              support_plane={"point_m": [0, 0, table], "normal": [0, 0, 1]})
    below = lowest_z < table
    assert 0 < below.sum() < len(G)
    assert sorted(g["row"] for g in doc["grasps"]) == np.flatnonzero(~below).tolist()


def test_approach_cone_keeps_palm_normals_inside_it(service, world_points):
    G, _, _, hand = world_points
    normal = np.asarray(hand.palm_normal) / np.linalg.norm(hand.palm_normal)
    rot, t = Rotation.from_euler("xyz", [0.3, -0.2, 1.0]), np.array([0.1, 0.2, 0.3])
    palm_normals = (rot * Rotation.from_quat(G.palm_quaternion_xyzw)).apply(normal)
    axis = np.array([0.0, 0.0, -1.0])
    for half in (0.4, 0.9, 1.4, 2.0):
        inside = np.flatnonzero(np.arccos(np.clip(palm_normals @ axis, -1, 1)) <= half)
        ok, text = service.handle(KEY, json.dumps({
            "schema": "graspdb.query/1", "object_pose": pose_doc(rot, t), "n": 64,
            "approach_cone": {"axis": axis.tolist(), "half_angle_rad": half}}))
        doc = json.loads(text)
        if not len(inside):
            assert doc["error"]["code"] == "no_feasible_grasp"
            continue
        assert sorted(g["row"] for g in doc["grasps"]) == inside.tolist()
        assert doc["removed"]["approach_cone"] == len(G) - len(inside)
        assert all(g["approach_angle_rad"] <= half + 1e-12 for g in doc["grasps"])


def test_the_grasp_nearest_to_the_palm_pose_comes_first(service, world_points):
    G, _, _, _ = world_points
    rot, t = Rotation.from_euler("zyx", [0.5, 0.1, -0.3]), np.array([0.3, -0.2, 0.9])
    palms = rot * Rotation.from_quat(G.palm_quaternion_xyzw)
    positions = rot.apply(G.palm_position) + t
    rng = np.random.default_rng(5)
    for k in range(len(G)):
        # the controller's palm near stored grasp k, a little off in position and angle
        target = palms[k] * Rotation.from_rotvec(rng.normal(0, 0.02, 3))
        target_p = positions[k] + rng.normal(0, 0.003, 3)
        w = 0.1
        dist = np.linalg.norm(positions - target_p, axis=1) + w * (palms.inv() * target).magnitude()
        doc = ask(service, object_pose=pose_doc(rot, t),
                  palm_pose={**pose_doc(target, target_p), "rotation_weight_m_per_rad": w})
        assert doc["ranking"] == "palm_distance"
        g = doc["grasps"][0]
        assert g["row"] == int(np.argmin(dist))
        assert g["palm_distance_m"] == pytest.approx(dist.min(), abs=1e-9)
    # exactly at a stored grasp: distance 0, whatever the weight
    doc = ask(service, object_pose=pose_doc(rot, t), n=1,
              palm_pose={**pose_doc(palms[3], positions[3]), "rotation_weight_m_per_rad": 5.0})
    assert doc["grasps"][0]["row"] == 3 and doc["grasps"][0]["palm_distance_m"] < 1e-7


def test_several_grasps_come_from_different_clusters(service, lib):
    pose = pose_doc(Rotation.identity(), [0, 0, 0])
    doc = ask(service, object_pose=pose, n=3)
    assert sorted(g["cluster"] for g in doc["grasps"]) == [0, 1, 2]
    assert doc["ranking"] == "likelihood"
    ll = lib.log_likelihood
    # the best of each cluster, in the order of their best
    best = {c: max(np.flatnonzero(lib.cluster == c), key=lambda i: ll[i]) for c in range(3)}
    assert sorted(g["row"] for g in doc["grasps"]) == sorted(best.values())
    assert doc["grasps"][0]["row"] == int(np.argmax(ll))
    six = ask(service, object_pose=pose, n=6)["grasps"]
    # round robin: each cluster's best, then each cluster's second best (each round in rank
    # order)
    assert sorted(g["cluster"] for g in six[:3]) == sorted(g["cluster"] for g in six[3:]) == [
        0, 1, 2]
    assert all(ll[a["row"]] >= ll[b["row"]] for a in six[:3] for b in six[3:]
               if a["cluster"] == b["cluster"])
    assert len({g["row"] for g in six}) == 6
    for g in six:
        assert g["log_likelihood"] == pytest.approx(ll[g["row"]])


def test_a_seed_draws_reproducibly_among_the_feasible(service, lib):
    pose = pose_doc(Rotation.identity(), [0, 0, 0])
    rows = {s: [g["row"] for g in ask(service, object_pose=pose, seed=s, n=3)["grasps"]]
            for s in range(8)}
    assert rows[3] == [g["row"] for g in ask(service, object_pose=pose, seed=3, n=3)["grasps"]]
    assert len({tuple(r) for r in rows.values()}) > 1
    assert ask(service, object_pose=pose, seed=1)["ranking"] == "seeded_random"


def test_without_a_density_the_ranking_is_by_epsilon(index):
    lib = index.libraries[("barrett", "cylinder_b")]
    assert lib.density is None and lib.ranking == "epsilon"
    sel = select(lib, rigid_pose([0, 0, 0], [0, 0, 0, 1]),
                 parse_query('{"schema": "graspdb.query/1"}'))
    assert sel.rows[0] == int(np.argmax(lib.epsilon))
