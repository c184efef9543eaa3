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

from hands.model import CollisionSphere, Contact, HandModel, Joint, Mimic
from hands.transforms import rot_z, xyz_rpy

DISTAL_RATIO = 0.84 / 2.44  # 0.3443
TAU_MAX = 1.92  # N·m
F_MAX = 15.0  # N
HALF_PI = np.pi / 2

#: pad of the distal link, in the distal link frame (pad faces +x of the tip frame, which is
#: the distal frame turned 40° about z; the tactile pad spans y = 0.022..0.057 m there)
_TIP_TURN = rot_z(0.698132)[:3, :3]
_PAD_POINT = _TIP_TURN @ np.array([0.0095, 0.045, 0.0])
_PAD_NORMAL = _TIP_TURN @ np.array([1.0, 0.0, 0.0])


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
    contacts = tuple(Contact(f"finger{k}", f"bh_finger_{k}3_link", _PAD_POINT, _PAD_NORMAL)
                     for k in (1, 2, 3))
    spheres = []
    for k in (1, 2, 3):
        # proximal link runs along −x of its frame (0.07 m), ~25 mm thick
        spheres += [CollisionSphere(f"bh_finger_{k}2_link", (x, 0.001, 0.0), 0.0125)
                    for x in (-0.018, -0.040, -0.060)]
        # distal link, behind the pad (pad plane at x = 0.0095 of the tip frame)
        spheres += [CollisionSphere(f"bh_finger_{k}3_link", _TIP_TURN @ np.array([-0.002, y, 0.0]),
                                    0.0105) for y in (0.012, 0.030)]
    # palm face at z ≈ 0.077 m: a 2 × 3 grid of spheres just under it
    spheres += [CollisionSphere("bh_base_link", (x, y, 0.060), 0.017)
                for x in (-0.022, 0.022) for y in (-0.035, 0.0, 0.028)]
    return HandModel(
        name="barrett", palm_link="bh_base_link", joints=tuple(joints), contacts=contacts,
        spheres=tuple(spheres), max_contact_force=F_MAX,
        description="Barrett BH8-280, palm frame = bh_base_link (+z out of the palm)")
