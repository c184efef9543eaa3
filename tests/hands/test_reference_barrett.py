"""The built-in Barrett BH8-280 against the published URDF (bh280.urdf, loaded with yourdfpy).

Frame alignment: built-in palm frame == URDF link ``bh_base_link``.

The URDF writes π/2 as ``1.5708`` (and π as ``3.1416``); the built-in model uses exact π/2.
So the raw URDF differs by δ = 1.5708 − π/2 = 3.67e-6 rad per rounded joint origin angle.
``test_frames_match_urdf_exactly`` undoes that rounding (in the XML text, before loading) and
requires agreement to 1e-9; ``test_frames_match_raw_urdf_within_rounding`` compares with the
file as published, within the bound the rounding explains.
"""

from __future__ import annotations

import io
import itertools
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

yourdfpy = pytest.importorskip("yourdfpy")

from graspdb.hands.kinematics import hand_points  # noqa: E402
from graspdb.hands.registry import load_hand  # noqa: E402

URDF = "hands/barrett_bh280_urdf/bh280.urdf"
PALM = "bh_base_link"
DELTA = 1.5708 - math.pi / 2  # the URDF's rounding of π/2


def _load(path, unround: bool):
    text = path.read_text()
    if unround:  # only angles are written this way in this file (checked below)
        text = (text.replace("1.5708", repr(math.pi / 2)).replace("3.1416", repr(math.pi)))
    return yourdfpy.URDF.load(io.BytesIO(text.encode()), load_meshes=False, build_scene_graph=True)


@pytest.fixture(scope="module")
def hand():
    return load_hand("barrett")


@pytest.fixture(scope="module")
def urdf_exact(shared_data):
    return _load(shared_data / URDF, unround=True)


@pytest.fixture(scope="module")
def urdf_raw(shared_data):
    return _load(shared_data / URDF, unround=False)


def _configurations(hand):
    """All 16 corners of the q box plus 8 random interior points (fixed seed)."""
    lo, hi = hand.q_bounds
    corners = [np.where(np.array(bits), hi, lo) for bits in itertools.product((0, 1), repeat=4)]
    rng = np.random.default_rng(280)
    return corners + [rng.uniform(lo, hi) for _ in range(8)]


def _rot_angle(Ra, Rb) -> float:
    return float(Rotation.from_matrix(Ra.T @ Rb).magnitude())


def _frame_errors(hand, urdf, q):
    """Max position (m) and rotation (rad) error over the links both models have."""
    assert hand.dof_names == ("bh_j11_joint", "bh_j12_joint", "bh_j22_joint", "bh_j32_joint")
    urdf.update_cfg({n: float(v) for n, v in zip(hand.dof_names, q)})
    frames = hand_points(hand, hand.theta(q)).link_frames
    dp, dr = 0.0, 0.0
    for link in hand.links:
        T = urdf.get_transform(link, PALM)
        R, p = frames[link]
        dp = max(dp, float(np.linalg.norm(T[:3, 3] - p)))
        dr = max(dr, _rot_angle(R, T[:3, :3]))
    return dp, dr


def test_urdf_actuated_joints_are_the_builtin_dofs(hand, urdf_raw):
    assert sorted(urdf_raw.actuated_joint_names) == sorted(hand.dof_names)
    missing = [link for link in hand.links if link not in urdf_raw.link_map]
    assert not missing, f"built-in links absent from the URDF: {missing}"
    # every revolute URDF joint is modelled (the rest are fixed frames)
    revolute = {j.name for j in urdf_raw.robot.joints if j.type == "revolute"}
    assert revolute == set(hand.joint_names)


def test_unrounding_touches_only_angles(shared_data):
    for line in (shared_data / URDF).read_text().splitlines():
        if "1.5708" in line or "3.1416" in line:
            assert "rpy=" in line or "<limit" in line, line


def test_frames_match_urdf_exactly(hand, urdf_exact):
    for q in _configurations(hand):
        dp, dr = _frame_errors(hand, urdf_exact, q)
        assert dp < 1e-9 and dr < 1e-9, f"q={q}: position error {dp} m, rotation {dr} rad"


def test_frames_match_raw_urdf_within_rounding(hand, urdf_raw):
    # a finger chain crosses at most two rounded π/2 angles (knuckle yaw + flexion roll);
    # the fingers are < 0.16 m long, so positions move by at most 2 δ · 0.16 m
    worst_p, worst_r = 0.0, 0.0
    for q in _configurations(hand):
        dp, dr = _frame_errors(hand, urdf_raw, q)
        worst_p, worst_r = max(worst_p, dp), max(worst_r, dr)
    assert worst_p < 1e-6  # m (observed 4.3e-7)
    assert worst_r < 2 * DELTA  # rad (observed 5.2e-6 = √2 δ)


def test_contact_points_match_urdf(hand, urdf_exact):
    for q in _configurations(hand):
        urdf_exact.update_cfg({n: float(v) for n, v in zip(hand.dof_names, q)})
        hp = hand_points(hand, hand.theta(q))
        for contact, p, n in zip(hand.contacts, hp.contact_points, hp.pad_normals):
            T = urdf_exact.get_transform(contact.link, PALM)
            np.testing.assert_allclose(p, T[:3, :3] @ contact.point + T[:3, 3], atol=1e-9)
            # the pad faces the front face of finger_tip.stl: +x of the URDF's fixed tip
            # frame bh_finger_k4_link (40° turn) tilted 10° towards the tip
            tip = urdf_exact.get_transform(contact.link.replace("3_link", "4_link"), PALM)
            front = np.array([0.985, 0.174, 0.0]) / np.linalg.norm([0.985, 0.174, 0.0])
            np.testing.assert_allclose(n, tip[:3, :3] @ front, atol=1e-9)
            # its middle lies on the front face, 24.9 mm along the tip frame's y
            np.testing.assert_allclose(p, tip[:3, :3] @ [0.00621, 0.0249, 0.00058] + tip[:3, 3],
                                       atol=1e-5)


def test_mimic_multipliers_match_urdf(hand, urdf_raw):
    mimics = {j.name: j.mimic for j in urdf_raw.robot.joints if j.mimic is not None}
    builtin = {j.name: j.mimic for j in hand.revolute_joints if j.mimic is not None}
    assert set(mimics) == set(builtin)
    for name, m in mimics.items():
        assert builtin[name].joint == m.joint
        assert builtin[name].multiplier == pytest.approx(m.multiplier, abs=1e-3)
        assert builtin[name].multiplier == pytest.approx(m.multiplier, rel=1e-9)
        assert builtin[name].offset == pytest.approx(m.offset or 0.0, abs=1e-12)


def test_joint_limits_match_urdf(hand, urdf_raw):
    for j in hand.revolute_joints:
        limit = urdf_raw.joint_map[j.name].limit
        # 1e-5: the URDF's 3.1416 for the spread's π
        assert j.lower == pytest.approx(limit.lower, abs=1e-5), j.name
        assert j.upper == pytest.approx(limit.upper, abs=1e-5), j.name
        if j.mimic is not None:  # the coupled joint reaches its own limit with its master
            master = hand.joint(j.mimic.joint)
            assert j.mimic.multiplier * master.upper == pytest.approx(j.upper, abs=1e-9)
    assert urdf_raw.joint_map["bh_j13_joint"].limit.upper == pytest.approx(0.3443 * 2.44, abs=1e-3)
    lo, hi = hand.q_bounds
    for k, name in enumerate(hand.dof_names):
        limit = urdf_raw.joint_map[name].limit
        assert (lo[k], hi[k]) == pytest.approx((limit.lower, limit.upper), abs=1e-5)
