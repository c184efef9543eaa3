# Grasp sidecar for the Barrett BH8-280 URDF (../shared/data/hands/barrett_bh280_urdf/bh280.urdf).
# The URDF carries the kinematics, limits, the distal <mimic> (0.3443) and the spread mimic;
# this file adds what it lacks for grasping.
schema: graspdb.hand-sidecar/1
name: barrett_urdf
palm_link: bh_base_link          # +z out of the palm; the URDF's base_link/hand_base_link are dropped
palm_normal: [0, 0, 1]
max_contact_force: 15.0          # N per fingertip (paper §8.1.1)
torque_limits:
  all: 1.92                      # N·m per joint (paper §8.1.1); the URDF's effort 30 is the motor's stall figure
fingers:                         # each distal link's pad: fitted to finger_tip.stl facing the pad's axis (the distal
                                 # frame's +x turned 50° about z: 40° to the tip frame, 10° more to the front face),
                                 # as the built-in hand's (hands/barrett.py), contacts kept within the finger's outline
  - {name: finger1, link: bh_finger_13_link, normal: [0.642709, 0.766438, 0.0],
     pad: {half_angle_deg: 60, side_half_angle_deg: 25, edge_radius: 0.008}}
  - {name: finger2, link: bh_finger_23_link, normal: [0.642709, 0.766438, 0.0],
     pad: {half_angle_deg: 60, side_half_angle_deg: 25, edge_radius: 0.008}}
  - {name: finger3, link: bh_finger_33_link, normal: [0.642709, 0.766438, 0.0],
     pad: {half_angle_deg: 60, side_half_angle_deg: 25, edge_radius: 0.008}}
collision:
  max_spheres_per_link: 6
