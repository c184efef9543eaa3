"""The built-in iCub right hand against iKin's DH tables (YAML) and the pyCub URDF.

Joint map: built-in joint ``<finger>_<k>`` is DH link k of that finger in the YAML
(``thumb_1`` is iKin's blocked dummy link, held at 0); built-in link ``<finger>_tip`` is the
final DH frame. The palm frame is iKin's hand frame = the URDF's ``r_hand_dh_frame``.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from graspdb.hands.icub import HELD_CURL
from graspdb.hands.kinematics import hand_points
from graspdb.hands.registry import load_hand

FINGERS = ("thumb", "index", "middle", "ring", "little")
DH_YAML = "hands/icub_right_hand_urdf/ikin_icub_right_fingers.yaml"


@pytest.fixture(scope="module")
def hand():
    return load_hand("icub")


@pytest.fixture(scope="module")
def dh(shared_data):
    return yaml.safe_load((shared_data / DH_YAML).read_text())["fingers"]


def dh_forward(finger_dh: dict, angles) -> np.ndarray:
    """Independent standard-DH chain: H0 · Π Rz(θ_i + offset_i)·Tz(D_i)·Tx(A_i)·Rx(α_i)."""
    T = np.array(finger_dh["H0"], dtype=float)
    for link, th in zip(finger_dh["links"], angles, strict=True):
        t = th + link["offset"]
        ct, st = np.cos(t), np.sin(t)
        ca, sa = np.cos(link["alpha"]), np.sin(link["alpha"])
        A, D = link["A"], link["D"]
        T = T @ np.array([[ct, -st * ca, st * sa, A * ct],
                          [st, ct * ca, -ct * sa, A * st],
                          [0.0, sa, ca, D],
                          [0.0, 0.0, 0.0, 1.0]])
    return T


def _finger_angles(hand, theta, finger, n_links):
    return [theta[hand.joint_names.index(f"{finger}_{k}")] for k in range(n_links)]


def _random_thetas(hand, dh, n=12, seed=7):
    """θ with every joint drawn independently inside its YAML DH bounds (no couplings)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        th = np.zeros(len(hand.joint_names))
        for finger in FINGERS:
            for k, link in enumerate(dh[finger]["links"]):
                lo, hi = np.deg2rad(link["min_deg"]), np.deg2rad(link["max_deg"])
                th[hand.joint_names.index(f"{finger}_{k}")] = rng.uniform(lo, hi)
        out.append(th)
    return out


def test_joints_and_limits_follow_the_dh_table(hand, dh):
    for finger in FINGERS:
        links = dh[finger]["links"]
        names = [n for n in hand.joint_names if n.startswith(finger + "_")]
        assert names == [f"{finger}_{k}" for k in range(len(links))]
        for k, link in enumerate(links):
            j = hand.joint(f"{finger}_{k}")
            assert np.rad2deg([j.lower, j.upper]) == pytest.approx(
                [link["min_deg"], link["max_deg"]], abs=1e-9), j.name
            if "blocked_at" in link:
                assert j.held_at == pytest.approx(link["blocked_at"], abs=1e-12)


@pytest.mark.parametrize("coupled", [False, True], ids=["independent-theta", "theta-of-q"])
def test_fingertip_frames_match_dh(hand, dh, coupled):
    if coupled:  # through the couplings: ring/little held, thumb_1 blocked
        rng = np.random.default_rng(3)
        lo, hi = hand.q_bounds
        thetas = [hand.theta(rng.uniform(lo, hi)) for _ in range(8)] + [hand.theta(lo),
                                                                         hand.theta(hi)]
    else:
        thetas = _random_thetas(hand, dh)
    for theta in thetas:
        hp = hand_points(hand, theta)
        for finger in FINGERS:
            links = dh[finger]["links"]
            T = dh_forward(dh[finger], _finger_angles(hand, theta, finger, len(links)))
            R, p = hp.link_frames[f"{finger}_tip"]
            np.testing.assert_allclose(p, T[:3, 3], rtol=0, atol=1e-9, err_msg=finger)
            np.testing.assert_allclose(R, T[:3, :3], rtol=0, atol=1e-9, err_msg=finger)
        for contact, p in zip(hand.contacts, hp.contact_points):
            finger = contact.finger
            T = dh_forward(dh[finger], _finger_angles(hand, theta, finger,
                                                      len(dh[finger]["links"])))
            np.testing.assert_allclose(p, T[:3, :3] @ contact.point + T[:3, 3], atol=1e-9)


def test_couplings_follow_ikin_motor_map(hand):
    rng = np.random.default_rng(11)
    lo, hi = hand.q_bounds
    for q in [lo, hi] + [rng.uniform(lo, hi) for _ in range(10)]:
        th = dict(zip(hand.joint_names, hand.theta(q)))
        assert th["thumb_4"] == pytest.approx(th["thumb_3"], abs=1e-15)  # m10/2, m10/2
        assert th["index_3"] == pytest.approx(th["index_2"], abs=1e-15)  # m12/2, m12/2
        assert th["middle_2"] == pytest.approx(th["middle_1"], abs=1e-15)  # m14/2, m14/2
        assert th["ring_0"] == pytest.approx(th["index_0"], abs=1e-15)  # (abd_max − m7)/3
        assert th["little_0"] == pytest.approx(th["index_0"], abs=1e-15)
        assert th["thumb_1"] == 0.0  # iKin's blocked dummy link
        for finger in ("ring", "little"):
            for k in (1, 2, 3):
                assert th[f"{finger}_{k}"] == pytest.approx(HELD_CURL, abs=1e-12)
    # the optimiser's variables: one per iKin motor that drives a contact finger
    assert set(hand.dof_names) == {"thumb_0", "thumb_2", "thumb_3", "index_0", "index_1",
                                   "index_2", "middle_0", "middle_1"}


# --- frame alignment with the pyCub URDF -------------------------------------------------
# The URDF's middle finger has an extra sideways joint r_hand_middle_0 (held at 0 here); its
# flexion joints r_hand_middle_1..3 are DH links 0..2. Two documented differences remain:
#   * the proximal phalanx is 0.0258 m in the URDF but A = 0.0285 m in iKin (2.7 mm longer),
#   * the first flexion axis sits 0.73 mm (y) and 0.2 mm (z) apart, in the palm frame.
# At the zero configuration these put the tips 2.80 mm apart; the test checks that this is
# *all* of the difference, at several flexions, and that the tip orientations agree exactly.

def _urdf_middle(urdf, a0, a1):
    cfg = {n: 0.0 for n in urdf.actuated_joint_names}
    cfg.update({"r_hand_middle_1_joint": float(a0), "r_hand_middle_2_joint": float(a1),
                "r_hand_middle_3_joint": float(a1)})
    urdf.update_cfg(cfg)
    return (urdf.get_transform("r_hand_middle_tip", "r_hand_dh_frame"),
            urdf.get_transform("r_hand_middle_1", "r_hand_dh_frame"))


def test_middle_fingertip_matches_urdf_in_r_hand_dh_frame(hand, dh, shared_data):
    yourdfpy = pytest.importorskip("yourdfpy")
    urdf = yourdfpy.URDF.load(str(shared_data / "hands/icub_right_hand_urdf/icub_right_hand.urdf"),
                              load_meshes=False, build_scene_graph=True)
    names = hand.joint_names

    def builtin(a0, a1):
        theta = np.zeros(len(names))
        theta[names.index("middle_0")] = a0
        theta[[names.index("middle_1"), names.index("middle_2")]] = a1
        return hand_points(hand, theta).link_frames

    tip_urdf, _ = _urdf_middle(urdf, 0.0, 0.0)
    tip_builtin = builtin(0.0, 0.0)["middle_tip"][1]
    gap = np.linalg.norm(tip_builtin - tip_urdf[:3, 3])
    assert gap < 5e-3, f"middle tips {gap * 1e3:.2f} mm apart at the zero configuration"

    a_urdf = urdf.joint_map["r_hand_middle_2_joint"].origin[0, 3]
    a_ikin = dh["middle"]["links"][0]["A"]
    assert (a_urdf, a_ikin) == pytest.approx((0.0258, 0.0285), abs=1e-9)
    for a0 in (0.0, 0.4, 0.9, 1.5):
        for a1 in (0.0, 0.8, 1.5):
            frames = builtin(a0, a1)
            tip_u, base_u = _urdf_middle(urdf, a0, a1)
            R_tip, p_tip = frames["middle_tip"]
            np.testing.assert_allclose(R_tip, tip_u[:3, :3], atol=1e-9)  # same axes, signs
            R0, p0 = frames["middle_link0"]  # first flexion joint, phalanx along its +x
            base_offset = p0 - base_u[:3, 3]
            np.testing.assert_allclose(base_offset * 1e3, [0.0, -0.732, -0.2], atol=1e-3)
            explained = base_offset + R0[:, 0] * (a_ikin - a_urdf)
            np.testing.assert_allclose(p_tip - tip_u[:3, 3], explained, atol=1e-9)
