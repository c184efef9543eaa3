# Grasp sidecar for the iCub right hand URDF (../shared/data/hands/icub_right_hand_urdf/icub_right_hand.urdf).
# The URDF has every phalanx as an independent joint and placeholder efforts (50000);
# the tendon couplings of the real hand (iKin's motor → joint map) and the limits come from here.
schema: graspdb.hand-sidecar/1
name: icub_urdf
palm_link: r_hand_dh_frame       # iKin's hand frame: fingers along +x, palm face towards +z
palm_normal: [0, 0, 1]
max_contact_force: 0.3           # N per fingertip (paper §4.2)
torque_limits:
  all: 0.0215                    # N·m per joint (paper §4.2)
fingers:                         # pad centre of the fingertip cap, pad towards +z of the tip frame
  - {name: thumb, link: r_hand_thumb_tip, point: [-0.006, 0.0, 0.006], normal: [0, 0, 1]}
  - {name: index, link: r_hand_index_tip, point: [-0.006, 0.0, 0.006], normal: [0, 0, 1]}
  - {name: middle, link: r_hand_middle_tip, point: [-0.006, 0.0, 0.006], normal: [0, 0, 1]}
couplings:                       # one motor drives the two distal phalanges of each finger
  r_hand_thumb_3_joint: {follows: r_hand_thumb_2_joint}
  r_hand_index_3_joint: {follows: r_hand_index_2_joint}
  r_hand_middle_3_joint: {follows: r_hand_middle_2_joint}
  r_hand_ring_0_joint: {follows: r_hand_index_0_joint, multiplier: -1.0}    # abduction spreads all
  r_hand_little_0_joint: {follows: r_hand_index_0_joint, multiplier: -1.0}
joint_limits:
  r_hand_thumb_0_joint: [0.174533, 1.570796]   # iKin: 10°..90°
held:                            # ring and little curled out of a precision grasp (as the built-in)
  r_hand_middle_0_joint: 0.0     # a sideways joint the real middle finger does not have
  r_hand_ring_1_joint: 0.785398
  r_hand_ring_2_joint: 0.785398
  r_hand_ring_3_joint: 0.785398
  r_hand_little_1_joint: 0.785398
  r_hand_little_2_joint: 0.785398
  r_hand_little_3_joint: 0.785398
collision:
  max_spheres_per_link: 4
