"""Built-in Barrett BH8-280 (3 fingers, 4 actuated DOF: spread + 3 flexions).

Kinematic numbers are the public BH8-280 dimensions (the same ones Barrett's ROS description
publishes). Palm frame = the description's ``bh_base_link``: origin at the wrist mounting
face, +z out of the palm (fingers extend along +z at zero angles), finger 3 (the fixed
"thumb") on the −y side. Couplings: distal = 0.3443 × proximal (the breakaway clutch's
fixed ratio, 0.84 / 2.44), and the spread drives fingers 1 and 2 symmetrically.

Torque limit 1.92 N·m per joint and 15 N maximal fingertip force (paper §8.1.1).
"""

from __future__ import annotations

import numpy as np

from graspdb.hands.model import CollisionSphere, Contact, HandModel, Joint, Mimic
from graspdb.hands.pads import FingertipPad, pad_frame
from graspdb.hands.transforms import rot_z, xyz_rpy

DISTAL_RATIO = 0.84 / 2.44  # 0.3443
TAU_MAX = 1.92  # N·m
F_MAX = 15.0  # N
HALF_PI = np.pi / 2

#: the distal link's tip frame is its frame turned 40° about z; its pad faces +x there,
#: tilted 10° towards the tip (the front face of finger_tip.stl has normal (0.985, 0.174))
_TIP_TURN = rot_z(0.698132)[:3, :3]
_PAD_AXIS = _TIP_TURN @ np.array([0.985, 0.174, 0.0]) / np.linalg.norm([0.985, 0.174, 0.0])
_PAD_ALONG = _TIP_TURN @ np.array([0.0, 1.0, 0.0])  # from the knuckle towards the tip
#: the fingertip pad: an ellipsoid grown by 8 mm fitted to the support function of the
#: URDF's finger_tip.stl over the directions within 60° of the pad axis and 25° of the
#: finger's mid-plane (hands.pad_fit.fit_pad; tests/hands/test_pads.py refits it from the
#: shared mesh): 0.47 mm rms, 1.66 mm max, the mesh at most 0.73 mm beyond the pad. Tilted
#: further across the width the finger touches with its side rim, which this ellipsoid
#: does not model (2.6 mm off at 45°), so those contacts are not pad.
#: Contacts stay within the finger's outline, pad-frame y and z of finger_tip.stl's front
#: half less 1 mm (hands.pad_fit.face_extent): a flat face's contact point runs far for a
#: small tilt, and would otherwise leave the real finger. (The front face alone, tip-frame
#: y 0.020–0.051 m, left 3 of 24 cylinder starts converging.)
EXTENT = (-0.03171, 0.03255, -0.01048, 0.01052)
PAD = FingertipPad(np.array([-0.017287, 0.015866, 0.000577]), pad_frame(_PAD_AXIS, _PAD_ALONG),
                   np.array([0.001394, 0.026205, 0.013426]), 0.008, 60.0, 25.0, EXTENT)
#: spheres inscribed in finger_tip.stl (hands.collision_points.inscribed_cover, 4 spheres):
#: inside the real finger, and behind the pad on its side
_DISTAL_SPHERES = (((-0.0352, 0.0334, 0.0066), 0.0055), ((-0.0171, 0.0152, -0.0052), 0.0057),
                   ((-0.0278, 0.0248, 0.0041), 0.0061), ((-0.0349, 0.0339, 0.0039), 0.0057))
#: the proximal links and the spread knuckles carry no contact, so they must not touch the
#: object at all: each is kept out by spheres whose union contains its whole mesh (finger.stl,
#: knucke.stl; hands.collision_points.bounding_cover, 6 spheres, 0.5 mm margin, radii then
#: rounded up; tests/hands/test_collision_points.py checks the shared meshes lie inside).
#: Three inscribed spheres on the proximal links, and none on the knuckles, let the
#: proximal's inner face (link-frame y 13-15 mm) and the knuckles 1-6 mm into YCB objects
#: in most grasps the real-geometry check rejected. The union is 3-6 mm fatter than the
#: link on its back and sides, which those links need not touch anything with.
PROXIMAL_COVER = (
    ((-0.0695, 0.0029, 0.0008), 0.0146),
    ((-0.0523, 0.0031, 0.0008), 0.0161),
    ((-0.0377, 0.0035, 0.0007), 0.0169),
    ((-0.0228, 0.0013, 0.0007), 0.0168),
    ((-0.0021, -0.0049, 0.0007), 0.0162),
    ((0.0011, 0.0044, 0.0009), 0.0160),
)
KNUCKLE_COVER = (
    ((-0.0521, 0.0000, 0.0126), 0.0214),
    ((-0.0519, 0.0000, 0.0367), 0.0215),
    ((-0.0295, 0.0000, 0.0323), 0.0200),
    ((-0.0269, 0.0000, 0.0113), 0.0211),
    ((-0.0023, 0.0000, 0.0038), 0.0195),
    ((-0.0021, 0.0000, 0.0212), 0.0196),
)


def _finger(k: int, base: np.ndarray, spread: Joint | None) -> list[Joint]:
    """Proximal + distal joints of finger k (1..3), mounted at ``base`` (knuckle or palm)."""
    parent = f"bh_finger_{k}1_link" if spread is not None else "bh_base_link"
    prox = Joint(f"bh_j{k}2_joint", parent, f"bh_finger_{k}2_link", base, (0, 0, -1),
                 0.0, 2.44, TAU_MAX)
    dist = Joint(f"bh_j{k}3_joint", prox.child, f"bh_finger_{k}3_link",
                 xyz_rpy((-0.069936, 0.003, 0.0)), (0, 0, -1), 0.0, 0.84, TAU_MAX,
                 mimic=Mimic(prox.name, DISTAL_RATIO))
    return ([spread] if spread is not None else []) + [prox, dist]


def barrett_bh280() -> HandModel:
    j11 = Joint("bh_j11_joint", "bh_base_link", "bh_finger_11_link",
                xyz_rpy((0.025, 0.0, 0.0415), (0, 0, -HALF_PI)), (0, 0, -1), 0.0, np.pi, TAU_MAX)
    j21 = Joint("bh_j21_joint", "bh_base_link", "bh_finger_21_link",
                xyz_rpy((-0.025, 0.0, 0.0415), (0, 0, -HALF_PI)), (0, 0, 1), 0.0, np.pi, TAU_MAX,
                mimic=Mimic("bh_j11_joint", 1.0))
    knuckle = xyz_rpy((-0.05, 0.0, 0.0339), (HALF_PI, 0, 0))
    joints = (_finger(1, knuckle, j11) + _finger(2, knuckle, j21)
              + _finger(3, xyz_rpy((0.0, -0.05, 0.0754), (HALF_PI, 0, HALF_PI)), None))
    contacts = tuple(Contact.on_pad(f"finger{k}", f"bh_finger_{k}3_link", PAD)
                     for k in (1, 2, 3))
    spheres = []
    for k in (1, 2, 3):
        # proximal link runs along −x of its frame (0.07 m), ~25 mm thick
        spheres += [CollisionSphere(f"bh_finger_{k}2_link", c, r) for c, r in PROXIMAL_COVER]
        if k < 3:  # finger 3 is mounted on the palm, without a knuckle
            spheres += [CollisionSphere(f"bh_finger_{k}1_link", c, r) for c, r in KNUCKLE_COVER]
        spheres += [CollisionSphere(f"bh_finger_{k}3_link", c, r) for c, r in _DISTAL_SPHERES]
    # palm face at z ≈ 0.077 m: a 2 × 3 grid of spheres just under it
    spheres += [CollisionSphere("bh_base_link", (x, y, 0.060), 0.017)
                for x in (-0.022, 0.022) for y in (-0.035, 0.0, 0.028)]
    return HandModel(
        name="barrett", palm_link="bh_base_link", joints=tuple(joints), contacts=contacts,
        spheres=tuple(spheres), max_contact_force=F_MAX,
        description="Barrett BH8-280, palm frame = bh_base_link (+z out of the palm)")
