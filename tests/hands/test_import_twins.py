"""The shared hands imported with the project's sidecars: the Barrett and iCub agree with
their built-in twins, and every sidecar yields a valid, n-finger model."""

from pathlib import Path

import numpy as np
import pytest

from graspdb.hands.kinematics import hand_points
from graspdb.hands.pad_fit import cap_directions
from graspdb.hands.registry import load_hand, load_hand_files

SIDECARS = Path(__file__).resolve().parents[2] / "hands" / "sidecars"
FILES = {"barrett_bh280": "hands/barrett_bh280_urdf/bh280.urdf",
         "icub_right_hand": "hands/icub_right_hand_urdf/icub_right_hand.urdf",
         "allegro_right": "hands/wonik_allegro_mjcf/right_hand.xml"}


#: the MJCF's fingertip capsules (size 0.012 0.01 at z 0.019; the thumb's 0.012 0.008 at 0.035)
CAPSULE_ENDS = {"ff_tip": (0.009, 0.029), "mf_tip": (0.009, 0.029), "rf_tip": (0.009, 0.029),
                "th_tip": (0.027, 0.043)}


def imported(shared_data, name):
    return load_hand_files(shared_data / FILES[name], SIDECARS / f"{name}.yaml")


def test_barrett_twin_fingertips_agree_exactly(shared_data):
    a, b = load_hand("barrett"), imported(shared_data, "barrett_bh280").model
    assert sorted(a.dof_names) == sorted(b.dof_names)  # the same joints, in file order
    perm = [a.dof_names.index(n) for n in b.dof_names]  # q of b from q of a
    np.testing.assert_allclose(np.vstack(a.q_bounds)[:, perm], np.vstack(b.q_bounds),
                               atol=1e-5)  # the URDF writes π as 3.1416
    assert set(a.tau_max) == set(b.tau_max) == {1.92}
    rng = np.random.default_rng(0)
    for q in [a.q_bounds[0], a.q_bounds[1]] + [rng.uniform(*a.q_bounds) for _ in range(20)]:
        pa, pb = hand_points(a, a.theta(q)), hand_points(b, b.theta(q[perm]))
        # the URDF's 1.5708 for π/2 tilts frames by 3.7e-6 rad (see test_reference_barrett.py);
        # both pads are fitted to finger_tip.stl, the imported one with its own pad frame
        # (from the joint towards the mesh's centroid), so their middles differ a little
        np.testing.assert_allclose(pa.contact_points, pb.contact_points, atol=2e-4)
        np.testing.assert_allclose(pa.pad_normals, pb.pad_normals, atol=1e-5)


def test_icub_twin_fingertips_agree_within_the_known_model_gap(shared_data):
    """iKin (built-in) and the pyCub URDF differ by documented millimetres (phalanx lengths,
    joint placement: see test_reference_icub.py) and the URDF's index abduction is zero where
    iKin's is 20°; with that offset the contacts agree within 5 mm everywhere."""
    a, b = load_hand("icub"), imported(shared_data, "icub_right_hand").model
    assert len(a.dof_names) == len(b.dof_names) == 8
    shift = np.zeros(8)
    shift[b.dof_names.index("r_hand_index_0_joint")] = -np.deg2rad(20.0)
    rng = np.random.default_rng(0)
    worst = 0.0
    for q in [rng.uniform(*a.q_bounds) for _ in range(40)]:
        pa, pb = hand_points(a, a.theta(q)), hand_points(b, b.theta(q + shift))
        worst = max(worst, float(np.max(np.linalg.norm(
            np.array(pa.contact_points) - np.array(pb.contact_points), axis=1))))
        np.testing.assert_allclose(pa.pad_normals, pb.pad_normals, atol=0.05)
    assert worst < 5e-3, f"{worst * 1e3:.2f} mm"


@pytest.mark.parametrize("name, fingers", [("barrett_bh280", 3), ("icub_right_hand", 3),
                                           ("allegro_right", 4)])
def test_shared_sidecars_give_valid_models(shared_data, name, fingers):
    hand = imported(shared_data, name)
    m = hand.model
    assert len(m.contacts) == fingers
    # spheres, and the zero-radius outer points a sidecar may ask for (the Allegro's)
    assert len(m.spheres) > 10 and all(0.002 <= s.radius < 0.1 or s.radius == 0.0
                                       for s in m.spheres)
    assert sum(s.radius > 0 for s in m.spheres) > 10
    # no collision sphere of a contact link covers its own contact point
    hp = hand_points(m, m.theta(m.mid_q()))
    for c, p in zip(m.contacts, hp.contact_points):
        for s, centre in zip(m.spheres, hp.sphere_centers):
            if s.link == c.link:
                assert np.linalg.norm(np.ravel(centre) - np.ravel(p)) >= s.radius - 1e-9
    assert np.all(np.isfinite(m.tau_max)) and np.all(m.tau_max < 10)


def test_allegro_pads_default_from_geometry_face_the_palm_side(shared_data):
    """The Allegro sidecar gives no contact points: each finger's pad is fitted to its
    fingertip capsule (radius 12 mm, axis along z), on the side the finger closes towards
    (+x): within 1 mm of the capsule (its ellipsoid kept 2 mm thick, hands/pad_fit.py),
    and its middle lies on the capsule's surface."""
    hand = imported(shared_data, "allegro_right")
    for c in hand.model.contacts:
        assert c.normal @ [1, 0, 0] > 0.99
        assert abs(np.hypot(c.point[0], c.point[1]) - 0.012) < 1e-3
        assert c.pad.radius + c.pad.semi_axes.min() == pytest.approx(0.012, abs=1e-3)
        # every touching direction lands on the capsule: radius 12 mm about its axis segment
        nu = cap_directions(c.pad.rotation, c.pad.half_angle_deg, 200)
        pts = c.pad.support(nu)
        z = np.clip(pts[:, 2], *sorted(CAPSULE_ENDS[c.link]))
        radial = np.linalg.norm(pts - np.c_[np.zeros((len(z), 2)), z], axis=1)
        np.testing.assert_allclose(radial, 0.012, atol=1e-3)
    assert sum("pad fitted" in n and "kept 2 mm thick" in n for n in hand.notes) == 4
