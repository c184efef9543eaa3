# Grasp sidecar for the Wonik Allegro right hand MJCF (../shared/data/hands/wonik_allegro_mjcf/right_hand.xml).
# The MJCF gives bodies, hinge axes and ranges, box and capsule collision geoms; it has
# position actuators without force ranges, so the torque limit comes from here.
schema: graspdb.hand-sidecar/1
name: allegro
palm_link: palm                  # palm body frame: fingers extend along +z, palm face towards +x
max_contact_force: 10.0          # N per fingertip (assumed: the datasheet gives no fingertip force)
# plan within μ(1 − 0.3) unless the build spec names margins.friction: its capsule tips and
# box phalanges touch further from the modelled pads than the Barrett's. The 7 YCB meshes at
# their masses, 42 paper starts, μ 0.5 (2026-12-22): 0.1 → 0.3 took the verified grasps from
# 46 to 53; with the MuJoCo controller pushing at the grasp's own contacts (README "Where
# the fingers push") both hold the designed load about equally often, 93 % and 94 %
friction_margin: 0.3
# plan its grasps to hold the weight along ±x, ±y, ±z too unless the build spec names
# margins.all_loads. The 7 YCB meshes at their masses, 42 paper starts, μ 0.5, validated in
# MuJoCo (2026-12-22): 108 grasps of 294 trials without it, 93 % holding the designed load
# and 20 % all six axes; 63 with it, 92 % and 81 %. A trial takes about 1.5 × the time
all_loads: true
torque_limits:
  default: 0.7                   # N·m per joint (Allegro Hand v4 datasheet, max joint torque)
fingers:                         # four contact fingers; contact points and pad normals from the geometry
  - {name: index, link: ff_tip}
  - {name: middle, link: mf_tip}
  - {name: ring, link: rf_tip}
  - {name: thumb, link: th_tip}
collision:
  max_spheres_per_link: 4
  # zero-radius points on the box links' corners, which inscribed spheres leave bare (up
  # to 18.6 mm on the proximal phalanges): with the grid's first solve (builder/presolve.py)
  # the soup can went from 2 to 6 of 12 starts verified against the real geometry, and the
  # paper's cylinder from 0 of 21 to 7 of 12
  outer_points_per_link: 8       # now on the fingertips only: the links below bound theirs
  # links without contacts (the palm aside): 6 spheres holding each whole box instead of 4
  # inscribed ones and 8 outer points; the verifier allows those links no penetration at
  # all. The 7 YCB meshes, 12 paper starts each, μ 0.5, ratio 0.22, paired per start
  # (bench/covers.py, 2026-12-22): 13 → 35 of 84 verified at 0.93 × the CPU, 147 collision
  # points instead of 243
  bounding_spheres_per_link: 6
