"""Built-in iCub right hand: thumb, index and middle make contact; ring and little are held.

Finger chains are the standard iCub DH tables of iKin (``iCubFinger``): per link
(A, D, α, offset), T = Rz(θ + offset)·Tz(D)·Tx(A)·Rx(α), and a fixed palm → finger transform
H0. Palm frame = iKin's hand frame (= ``r_hand_dh_frame`` of the iCub URDF): fingers extend
along +x, the palm's inner face is the z ≈ 0 plane facing +z (fingers flex towards +z), the
thumb sits on the −y side.

Couplings (iKin's motor → joint map): thumb distal joints each take half of one motor, as do
the index and middle distal joints; the ring and little abduction follows the index; ring and
little flexions are held curled (``HELD_CURL``) so they stay out of a precision grasp.
Torque limit 21.5 N·mm per joint and 0.3 N maximal fingertip force (paper §4.2).
"""

from __future__ import annotations

import numpy as np

from graspdb.hands.model import CollisionSphere, Contact, HandModel, Joint, Mimic
from graspdb.hands.pads import sphere_pad
from graspdb.hands.transforms import dh_tail, rot_z

TAU_MAX = 0.0215  # N·m
F_MAX = 0.3  # N
HELD_CURL = np.deg2rad(45.0)  # 30–60° gave 12–15 verified of 42 starts, 80° gave 6
_DEG = np.pi / 180.0
_HALF_PI = np.pi / 2

# finger: (H0 rows, [(A, D, alpha, offset, lo_deg, hi_deg, role)]) — role: "free", "held:<rad>",
# or "mimic:<joint>" (multiplier 1)
_H0 = {
    "thumb": [[0.478469, 0.063689, -0.875792, -0.024029759],
              [-0.878095, 0.039246, -0.476873, -0.01193433],
              [0.004, 0.997198, 0.074703, -0.00168926]],
    "index": [[0.898138, 0.439714, 0.0, 0.00245549],
              [-0.43804, 0.89472, 0.087156, -0.025320433],
              [0.038324, -0.078278, 0.996195, -0.010973325]],
    "middle": [[1.0, 0.0, 0.0, 0.0178], [0.0, 0.0, -1.0, -0.00830233], [0.0, 1.0, 0.0, -0.0118]],
    "ring": [[0.9998, 0.0192, 0.0, 0.001569230], [0.0191, -0.9960, 0.0872, 0.007158757],
             [0.0017, -0.0871, -0.9962, -0.011458935]],
    "little": [[0.9998, 0.0192, 0.0, -0.00042147], [0.0191, -0.9960, 0.0872, 0.0232755],
               [0.0017, -0.0871, -0.9962, -0.00956329]],
}
_HELD = f"held:{HELD_CURL}"
_LINKS = {
    "thumb": [(0.0, 0.0, -_HALF_PI, 0.0, 10, 90, "free"),
              (0.0210, 0.0056, 0.0, 0.0, 0, 0, "held:0.0"),
              (0.0260, 0.0, 0.0, 0.0, 0, 90, "free"),
              (0.0220, 0.0, 0.0, 0.0, 0, 90, "free"),
              (0.0168, 0.0, -_HALF_PI, 0.0, 0, 90, "mimic:thumb_3")],
    "index": [(0.0148, 0.0, _HALF_PI, 0.0, 0, 20, "free"),
              (0.0259, 0.0, 0.0, 0.0, 0, 90, "free"),
              (0.0220, 0.0, 0.0, 0.0, 0, 90, "free"),
              (0.0168, 0.0, -_HALF_PI, 0.0, 0, 90, "mimic:index_2")],
    "middle": [(0.0285, 0.0, 0.0, 0.0, 0, 90, "free"),
               (0.0240, 0.0, 0.0, 0.0, 0, 90, "free"),
               (0.0168, 0.0, -_HALF_PI, 0.0, 0, 90, "mimic:middle_1")],
    "ring": [(0.0148, 0.0, -_HALF_PI, -20 * _DEG, 0, 20, "mimic:index_0"),
             (0.0259, 0.0, 0.0, 0.0, 0, 90, _HELD),
             (0.0220, 0.0, 0.0, 0.0, 0, 90, _HELD),
             (0.0168, 0.0, -_HALF_PI, 0.0, 0, 90, _HELD)],
    "little": [(0.0148, 0.0, -_HALF_PI, -20 * _DEG, 0, 20, "mimic:index_0"),
               (0.0219, 0.0, 0.0, 0.0, 0, 90, _HELD),
               (0.0190, 0.0, 0.0, 0.0, 0, 90, _HELD),
               (0.0168, 0.0, -_HALF_PI, 0.0, 0, 90, _HELD)],
}
PALM = "r_hand"
CONTACT_FINGERS = ("thumb", "index", "middle")
#: the fingertip as a sphere of 6 mm centred 6 mm behind the tip frame origin, touching on
#: its pad side (+z) within 60° of the pad's middle: the contact rolls over it to where the
#: object's normal opposes the sphere's (rolling contact, hands.pads).
_CAP_RADIUS = 0.006
PAD = sphere_pad((-_CAP_RADIUS, 0.0, 0.0), _CAP_RADIUS, (0.0, 0.0, 1.0), half_angle_deg=60.0)
_PHALANX_RADIUS = 0.0055


def _chain(finger: str) -> tuple[list[Joint], list[CollisionSphere]]:
    H0 = np.vstack([np.array(_H0[finger]), [0.0, 0.0, 0.0, 1.0]])
    joints, spheres, parent, origin = [], [], PALM, H0
    for k, (a, d, alpha, offset, lo, hi, role) in enumerate(_LINKS[finger]):
        name, child = f"{finger}_{k}", f"{finger}_link{k}"
        held = float(role.split(":")[1]) if role.startswith("held") else None
        mimic = Mimic(role.split(":")[1]) if role.startswith("mimic") else None
        joints.append(Joint(name, parent, child, origin @ rot_z(offset), (0, 0, 1),
                            lo * _DEG, hi * _DEG, TAU_MAX, mimic=mimic, held_at=held))
        if a > 0.02 or (k == len(_LINKS[finger]) - 1):
            # phalanx from this frame's origin to (a, 0, d); the distal one keeps clear of the pad
            frac = 0.25 if k == len(_LINKS[finger]) - 1 else 0.5
            r = 0.0045 if frac < 0.5 else _PHALANX_RADIUS
            spheres.append(CollisionSphere(child, (frac * a, 0.0, frac * d), r))
        parent, origin = child, dh_tail(a, d, alpha)
    joints.append(Joint(f"{finger}_tip_joint", parent, f"{finger}_tip", origin))
    return joints, spheres


def icub_right_hand() -> HandModel:
    joints, spheres = [], []
    for finger in _H0:
        j, s = _chain(finger)
        joints += j
        spheres += s
    # inner palm face at z ≈ 0 (the palm mesh spans x −0.07..0.03, y −0.04..0.03, z −0.04..0)
    spheres += [CollisionSphere(PALM, (x, y, -0.010), 0.010)
                for x in (-0.045, -0.022, 0.0) for y in (-0.02, 0.0, 0.02)]
    contacts = tuple(Contact.on_pad(f, f"{f}_tip", PAD) for f in CONTACT_FINGERS)
    return HandModel(
        name="icub", palm_link=PALM, joints=tuple(joints), contacts=contacts,
        spheres=tuple(spheres), max_contact_force=F_MAX,
        description="iCub right hand (iKin DH), palm frame = iKin hand frame = r_hand_dh_frame")
