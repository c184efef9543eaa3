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
fingers:                         # the tactile pad of each distal link: (0.0095, 0.045, 0) m of the tip frame, which is
                                 # the distal frame turned 40° about z (the built-in hand's pad)
  - {name: finger1, link: bh_finger_13_link, point: [-0.021648, 0.0405785, 0.0], normal: [0.7660443, 0.6427878, 0.0]}
  - {name: finger2, link: bh_finger_23_link, point: [-0.021648, 0.0405785, 0.0], normal: [0.7660443, 0.6427878, 0.0]}
  - {name: finger3, link: bh_finger_33_link, point: [-0.021648, 0.0405785, 0.0], normal: [0.7660443, 0.6427878, 0.0]}
collision:
  max_spheres_per_link: 6
