"""The verifier on hand-built grasps whose answer is known analytically."""

import numpy as np
import pytest

from graspdb.builder.margins import Margins
from graspdb.builder.verify import Tolerances, verify_grasp
from graspdb.hands.model import CollisionSphere, Contact, HandModel, Joint
from graspdb.hands.pads import sphere_pad
from graspdb.hands.real_geometry import HandGeometry
from graspdb.hands.transforms import xyz_rpy
from graspdb.objects.superquadric import Superquadric

R = 0.05  # sphere radius, m
SPHERE = Superquadric(R, R, R, 1.0, 1.0, name="sphere")
IDENTITY_POSE = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
# the probe hands' fingertip force limit, N: small enough that the default least normal force
# (0.3 f_max = 0.6 N) sits below the 0.83 N squeeze of equator_forces for a 1 N object
F_MAX = 2.0


def probe_hand(angles_deg, spheres=(), lever=0.04) -> HandModel:
    """One revolute joint per finger, ``lever`` outside the contact, pad facing the centre."""
    joints, contacts = [], []
    for k, a in enumerate(np.radians(angles_deg)):
        out = np.array([np.cos(a), np.sin(a), 0.0])
        tangent = (-np.sin(a), np.cos(a), 0.0)  # so that lifting the object loads the joint
        joints.append(Joint(f"j{k}", "palm", f"f{k}", xyz_rpy(out * (R + lever)),
                            tangent, -1.0, 1.0, 10.0))
        contacts.append(Contact(f"finger{k}", f"f{k}", -out * lever, -out))
    return HandModel("probe", "palm", tuple(joints), tuple(contacts), tuple(spheres), F_MAX)


def equator_forces(angles_deg, weight, mu, tangential_scale=1.0):
    """Normal squeeze plus friction carrying the weight equally (−z gravity)."""
    f = []
    for a in np.radians(angles_deg):
        n_in = -np.array([np.cos(a), np.sin(a), 0.0])
        vertical = tangential_scale * weight / len(angles_deg)
        f.append(1.25 * vertical / mu * n_in + np.array([0, 0, vertical]))
    return np.array(f)


def check(hand, forces, mu=0.5, weight=1.0):
    q = np.zeros(len(hand.dof_names))
    return verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, forces, mu, weight, torque_length=R)


def test_three_contacts_at_120_degrees_are_force_closure_and_hold_the_weight():
    angles = (0, 120, 240)
    v = check(probe_hand(angles), equator_forces(angles, 1.0, 0.5))
    assert v.ok, v.reasons
    assert v.epsilon > 0.05 and v.positively_spans
    assert max(abs(d) for d in v.contact_distance) < 1e-9
    assert v.force_residual < 1e-9
    # each joint carries weight/3 at the lever arm: the LP's minimal Σ|τ| is exactly that
    assert v.balance_lp_feasible
    assert v.balance_torque_sum == pytest.approx(1.0 * 0.04, rel=1e-6)


def test_contacts_all_on_one_side_are_not_force_closure():
    angles = (-20, 0, 20)
    v = check(probe_hand(angles), equator_forces(angles, 1.0, 0.5))
    assert not v.ok
    assert v.epsilon <= 0 and not v.positively_spans
    assert any("force closure" in r for r in v.reasons) and "force_closure" in v.failed


def test_a_penetrating_collision_sphere_is_rejected():
    angles = (0, 120, 240)
    inside = CollisionSphere("f0", (-0.04 - 0.02, 0.0, 0.0), 0.01)  # 2 cm into the object
    v = check(probe_hand(angles, spheres=(inside,)), equator_forces(angles, 1.0, 0.5))
    assert not v.ok and any("penetrates" in r for r in v.reasons)
    assert v.min_clearance == pytest.approx(-(0.02 + 0.01), abs=1e-6)


def test_a_sphere_touching_but_clear_passes():
    angles = (0, 120, 240)
    clear = CollisionSphere("f0", (-0.03, 0.0, 0.0), 0.01)  # 1 cm beyond the contact, r 1 cm
    v = check(probe_hand(angles, spheres=(clear,)), equator_forces(angles, 1.0, 0.5))
    assert v.ok, v.reasons
    assert v.min_clearance == pytest.approx(0.0, abs=1e-6)


def test_forces_outside_the_friction_cone_are_rejected():
    angles = (0, 120, 240)
    f = equator_forces(angles, 1.0, 0.5)
    f[:, :2] *= 0.5  # halve the squeeze: tangential/normal = 1.6 μ
    v = check(probe_hand(angles), f)
    assert not v.ok and v.max_friction_ratio == pytest.approx(1.6, rel=1e-6)


def test_unbalanced_forces_and_torque_limits_are_caught():
    angles = (0, 120, 240)
    v = check(probe_hand(angles), equator_forces(angles, 1.0, 0.5), weight=2.0)
    assert not v.ok and any("unbalanced" in r for r in v.reasons)
    weak = probe_hand(angles)
    weak = HandModel("weak", "palm", tuple(
        Joint(j.name, j.parent, j.child, j.origin, j.axis, j.lower, j.upper, 1e-4)
        for j in weak.joints), weak.contacts, (), F_MAX)
    v = check(weak, equator_forces(angles, 1.0, 0.5))
    assert not v.ok and v.max_torque_ratio > 1


def test_a_contact_off_the_surface_is_rejected():
    hand = probe_hand((0, 120, 240), lever=0.04)
    q = np.zeros(3)
    moved = (0.004, 0.0, 0.0)  # shift the whole hand 4 mm: contacts leave the sphere
    v = verify_grasp(hand, SPHERE, moved, IDENTITY_POSE[1], q,
                     equator_forces((0, 120, 240), 1.0, 0.5), 0.5, 1.0, torque_length=R)
    assert not v.ok and any("off the surface" in r for r in v.reasons)


def test_margins_reject_forces_at_the_cone_edge_a_finger_that_barely_pushes_and_a_low_epsilon():
    angles = (0, 120, 240)
    hand, q = probe_hand(angles), np.zeros(3)
    f = equator_forces(angles, 1.0, 0.5) * np.array([0.8 / 0.95, 0.8 / 0.95, 1.0])  # 0.95 μ
    strict, none = Tolerances(), Tolerances(margins=Margins(0.0, 0.0, 0.0))
    v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R, tol=strict)
    assert v.failed == ("friction",) and v.max_friction_ratio == pytest.approx(0.95, rel=1e-6)
    assert verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R,
                        tol=none).ok
    # a 0.1 N object: each finger squeezes 0.083 N, under the least 0.3 × 2 N
    light = equator_forces(angles, 0.1, 0.5)
    v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, light, 0.5, 0.1, torque_length=R)
    assert v.failed == ("normal_force",)
    assert v.min_normal_force == pytest.approx(1.25 * 0.1 / 3 / 0.5, rel=1e-9)
    v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, equator_forces(angles, 1.0, 0.5), 0.5,
                     1.0, torque_length=R, tol=Tolerances(margins=Margins(epsilon_min=0.5)))
    assert v.failed == ("epsilon_margin",) and 0 < v.epsilon < 0.5


def rolling_probe(angles_deg, r=0.01, lever=0.04) -> HandModel:
    """probe_hand with round fingertips of radius r touching the sphere at the equator."""
    base = probe_hand(angles_deg, lever=lever)
    contacts = []
    for c, a in zip(base.contacts, np.radians(angles_deg)):
        out = np.array([np.cos(a), np.sin(a), 0.0])
        contacts.append(Contact.on_pad(c.finger, c.link, sphere_pad(-out * (lever - r), r, -out)))
    return HandModel("rolling", "palm", base.joints, tuple(contacts), (), F_MAX)


def test_a_contact_must_be_where_its_round_pad_touches():
    angles = (0, 120, 240)
    hand, q = rolling_probe(angles), np.zeros(3)
    f = equator_forces(angles, 1.0, 0.5)
    pts = np.array([R * np.array([np.cos(a), np.sin(a), 0.0]) for a in np.radians(angles)])
    v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R,
                     contact_points=pts)
    assert v.ok, v.reasons
    assert max(v.pad_distance) < 1e-12 and max(v.pad_angle_deg) < 1e-6
    # 2 mm along the sphere: still on the object, but not where the fingertip touches it
    turn = 0.002 / R
    moved = pts.copy()
    moved[0] = R * np.array([np.cos(turn), np.sin(turn), 0.0])
    v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R,
                     contact_points=moved)
    assert "pad_contact" in v.failed and "contact_distance" not in v.failed
    assert v.pad_distance[0] > 1e-3


def test_the_real_hand_geometry_inside_the_object_is_rejected():
    angles = (0, 120, 240)
    hand, q, f = probe_hand(angles), np.zeros(3), equator_forces(angles, 1.0, 0.5)
    # link f0's frame sits 9 cm out on +x: a sample 3 cm towards the centre is 1 cm outside
    # the sphere (5 cm), one 4 cm in is on it (the contact), one 4.3 cm in is 3 mm inside
    clear = HandGeometry("probe", {"f0": np.array([[-0.03, 0.0, 0.0], [-0.04, 0.0, 0.0]])})
    inside = HandGeometry("probe", {"f0": np.array([[-0.03, 0.0, 0.0], [-0.043, 0.0, 0.0]])})
    v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R,
                     geometry=clear)
    assert v.ok and v.real_penetration == 0.0 and v.real_geometry == "probe"
    v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R,
                     geometry=inside)
    assert v.failed == ("real_penetration",)
    assert v.real_penetration == pytest.approx(0.003, abs=1e-6)
    assert "3.00 mm inside the object (deepest: link f0)" in v.reasons[0]


def test_a_link_without_a_contact_may_not_enter_the_object_at_all():
    """0.5 mm of real geometry inside passes on a fingertip link (up to 1 mm, its pad is in
    contact there) and fails on the palm, which carries no contact."""
    angles = (0, 120, 240)
    hand, q, f = probe_hand(angles), np.zeros(3), equator_forces(angles, 1.0, 0.5)
    tip = HandGeometry("probe", {"f0": np.array([[-0.0405, 0.0, 0.0]]),  # x = 49.5 mm
                                 "palm": np.array([[0.0, 0.0, 0.0505]])})
    palm = HandGeometry("probe", {"f0": np.array([[-0.03, 0.0, 0.0]]),
                                  "palm": np.array([[0.0, 0.0, 0.0495]])})
    v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R,
                     geometry=tip)
    assert v.ok and v.real_penetration == pytest.approx(5e-4, abs=1e-9)
    v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R,
                     geometry=palm)
    assert v.failed == ("real_penetration",)
    assert "link palm, which carries no contact, is 0.50 mm inside" in v.reasons[0]
    relaxed = Tolerances(real_penetration_free_link=1e-3)
    assert verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R,
                        geometry=palm, tol=relaxed).ok


def test_the_fingertip_is_searched_densely_around_its_samples_near_the_object():
    """A flat fingertip face 1.5 mm into the sphere at its middle, whose only sample on that
    face sits 8 mm off the middle (0.84 mm deep: the sphere falls away): the coarse samples
    alone pass it; with the fingertip's mesh the dense samples around that one find it
    deeper than 1 mm and it fails."""
    import trimesh

    angles = (0, 120, 240)
    hand, q, f = probe_hand(angles), np.zeros(3), equator_forces(angles, 1.0, 0.5)
    face = -0.0415  # link f0's frame: the sphere's surface is at −0.04 on its axis
    tip = trimesh.creation.box((0.01, 0.03, 0.03)).apply_translation([face + 0.005, 0, 0])
    samples = {"f0": np.array([[-0.03, 0.0, 0.0], [face, 0.008, 0.0]])}
    coarse = HandGeometry("probe", samples)
    v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R,
                     geometry=coarse)
    assert v.ok and v.real_penetration == pytest.approx(R - np.hypot(0.0485, 0.008), abs=1e-9)
    dense = HandGeometry("probe", samples, {"f0": (tip.vertices, tip.faces)})
    v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R,
                     geometry=dense)
    assert v.failed == ("real_penetration",)
    assert 1.2e-3 < v.real_penetration <= 1.5e-3 + 1e-9


def test_a_link_without_a_contact_is_searched_densely_too():
    """The palm's flat face 0.3 mm into the sphere at its pole, its one sample there 8 mm
    off the pole (0.34 mm outside): the coarse samples pass it; with the palm's mesh the
    dense samples around that one find it inside, which a link without a contact may not
    be."""
    import trimesh

    angles = (0, 120, 240)
    hand, q, f = probe_hand(angles), np.zeros(3), equator_forces(angles, 1.0, 0.5)
    face = R - 3e-4
    palm = trimesh.creation.box((0.03, 0.03, 0.01)).apply_translation([0, 0, face + 0.005])
    samples = {"palm": np.array([[0.008, 0.0, face], [0.0, 0.0, face + 0.01]])}
    v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R,
                     geometry=HandGeometry("probe", samples))
    assert v.ok and v.real_penetration == 0.0
    v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R,
                     geometry=HandGeometry("probe", samples, {"palm": (palm.vertices,
                                                                        palm.faces)}))
    assert v.failed == ("real_penetration",) and "link palm, which carries no contact" in \
        v.reasons[0]
    # the dense samples within 3 mm of that one reach 5 mm off the pole: 0.05 mm inside
    assert 3e-5 < v.real_penetration <= R - np.hypot(0.005, face) + 1e-9


def test_a_contact_off_its_real_fingertip_is_rejected():
    """The pad is a model of the fingertip: with the link's real mesh at hand, each contact
    must lie on it (within 2 mm); a fingertip mesh 5 mm short of the contact fails."""
    import trimesh

    angles = (0, 120, 240)
    hand, q, f = probe_hand(angles), np.zeros(3), equator_forces(angles, 1.0, 0.5)
    samples = {"f0": np.array([[-0.03, 0.0, 0.0]])}
    for shift, ok in ((0.0, True), (0.005, False)):
        tip = trimesh.creation.box((0.02, 0.01, 0.01))  # its −x face at the contact (−0.04)
        tip.apply_translation([-0.03 + shift, 0.0, 0.0])
        geo = HandGeometry("probe", samples, {"f0": (tip.vertices, tip.faces)})
        v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R,
                         geometry=geo)
        assert v.ok == ok and v.real_contact_distance[0] == pytest.approx(shift, abs=1e-9)
        assert np.isnan(v.real_contact_distance[1])  # f1 has no mesh here: not measured
        assert ok or v.failed == ("real_contact",)


def test_closure_is_also_checked_with_the_true_surfaces_normals():
    """With a mesh as the truth, the model's normals are compared with the mesh's and force
    closure is tested with the mesh's: the sphere's own mesh agrees (ε as the model's); a
    slab whose top face holds the three contacts (every true normal +z, all pushing down) is
    refused on both counts, and the same sphere turned inside out (normals inward, as a GP
    across a thin wall can make them) by the angle (flipping every normal keeps closure)."""
    import trimesh

    from graspdb.objects.mesh_truth import MeshTruth

    angles = (0, 120, 240)
    hand, q, f = probe_hand(angles), np.zeros(3), equator_forces(angles, 1.0, 0.5)
    ball = trimesh.creation.icosphere(5, R)
    v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R,
                     truth=MeshTruth(ball))
    assert v.ok, v.reasons
    assert max(v.truth_normal_angle_deg) < 1.0
    assert v.truth_epsilon == pytest.approx(v.epsilon, rel=0.05)
    slab = trimesh.creation.box((0.3, 0.3, 0.02)).apply_translation([0, 0, -0.01])
    v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R,
                     truth=MeshTruth(slab))
    assert {"truth_normal", "truth_force_closure"} <= set(v.failed)
    np.testing.assert_allclose(v.truth_normal_angle_deg, 90.0, atol=1e-6)
    inside_out = ball.copy()
    inside_out.invert()
    truth = MeshTruth(inside_out)
    np.testing.assert_allclose(truth.normal([[R, 0, 0]]), [[-1, 0, 0]], atol=1e-3)
    v = verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, f, 0.5, 1.0, torque_length=R,
                     truth=truth)
    assert "truth_normal" in v.failed and min(v.truth_normal_angle_deg) > 179.0


def test_the_true_distance_is_asked_only_where_the_grid_says_it_can_matter(monkeypatch):
    """On a grid fitted to a mesh the verifier asks the mesh (its slowest query) only for the
    collision spheres that can be the nearest and the real-geometry samples that can be
    inside, by the grid's error bound: the verdicts and figures are the same as with every
    point asked, a sphere 2 mm inside is still caught, and far points are not asked."""
    import trimesh

    import graspdb.builder.verify as verify
    from graspdb.objects.mesh_truth import MeshTruth
    from graspdb.objects.sdf_fit import grid_from_mesh

    ball = trimesh.creation.icosphere(4, R)
    grid = grid_from_mesh(ball, "ball", n=24)
    bound = verify.truth_query_bound(grid, MeshTruth(ball))
    assert 0 < bound < 0.02
    assert verify.truth_query_bound(SPHERE, MeshTruth(ball)) is None  # no error bound known
    assert verify.truth_query_bound(grid, None) is None

    class Counting(MeshTruth):
        asked = 0

        def signed_distance(self, p):
            Counting.asked += len(np.atleast_2d(p))
            return super().signed_distance(p)

    angles = (0, 120, 240)
    f = equator_forces(angles, 1.0, 0.5)
    far = [CollisionSphere("palm", (0.0, 0.0, z), 0.01) for z in (0.12, 0.16, 0.2, 0.24)]
    samples = {"palm": np.array([[0.0, 0.0, z] for z in np.linspace(0.09, 0.3, 40)])}
    results = {}
    for depth in (-0.004, 0.002):  # the first sphere 4 mm out / 2 mm in
        near = CollisionSphere("palm", (0.0, 0.0, R + 0.01 - depth), 0.01)
        hand = probe_hand(angles, spheres=(near, *far))
        geo = HandGeometry("probe", {"palm": np.vstack([samples["palm"],
                                                        [[0.0, 0.0, R - depth]]])})
        for mode in ("bounded", "every point"):
            if mode == "every point":
                monkeypatch.setattr(verify, "truth_query_bound", lambda s, t: None)
            Counting.asked = 0
            v = verify_grasp(hand, grid, *IDENTITY_POSE, np.zeros(3), f, 0.5, 1.0,
                             torque_length=R, truth=Counting(ball), geometry=geo)
            results[depth, mode] = (v.failed, v.truth_min_clearance, v.real_penetration,
                                    Counting.asked)
            monkeypatch.undo()
    for depth in (-0.004, 0.002):
        a, b = results[depth, "bounded"], results[depth, "every point"]
        assert a[0] == b[0] and a[1] == pytest.approx(b[1], abs=1e-12) \
            and a[2] == pytest.approx(b[2], abs=1e-12)
        assert a[3] < b[3]  # the far spheres and samples were not asked
    assert "truth_penetration" in results[0.002, "bounded"][0]
    assert "truth_penetration" not in results[-0.004, "bounded"][0]
    assert results[0.002, "bounded"][2] == pytest.approx(0.002, abs=2e-4)


def test_the_weight_acts_at_the_centre_of_mass():
    """A 1 N object whose centre of mass lies 1 cm towards finger 0: its weight's torque about
    the origin, c × W = (0, 0.01, 0) N·m, is balanced when finger 0 lifts 0.2 N more than the
    others (vertical shares 0.467, 0.267, 0.267 N). The equal shares that hold the weight at
    the origin leave 0.01 N·m / L = 0.2 unbalanced once the weight acts at c."""
    angles, mu, c = (0, 120, 240), 0.5, (0.01, 0.0, 0.0)
    hand, q = probe_hand(angles), np.zeros(3)
    shares = np.array([1.4, 0.8, 0.8]) / 3
    f = np.array([[0.0, 0.0, s] for s in shares])
    for k, a in enumerate(np.radians(angles)):  # one squeeze for all: radial, no torque
        f[k, :2] = -1.25 * shares[0] / mu * np.array([np.cos(a), np.sin(a)])

    def at(forces, com):
        return verify_grasp(hand, SPHERE, *IDENTITY_POSE, q, forces, mu, 1.0,
                            torque_length=R, centre_of_mass=com)

    offset = at(f, c)
    assert offset.ok, offset.reasons
    assert offset.force_residual < 1e-9
    assert not at(f, None).ok  # these forces tip an object whose weight acts at the origin
    equal = equator_forces(angles, 1.0, mu)
    assert at(equal, None).ok
    wrong = at(equal, c)
    assert not wrong.ok and "balance" in wrong.failed
    assert wrong.force_residual == pytest.approx(0.01 / R, rel=1e-9)
