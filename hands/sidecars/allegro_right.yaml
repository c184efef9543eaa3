# Grasp sidecar for the Wonik Allegro right hand MJCF (../shared/data/hands/wonik_allegro_mjcf/right_hand.xml).
# The MJCF gives bodies, hinge axes and ranges, box and capsule collision geoms; it has
# position actuators without force ranges, so the torque limit comes from here.
schema: graspdb.hand-sidecar/1
name: allegro
palm_link: palm                  # palm body frame: fingers extend along +z, palm face towards +x
max_contact_force: 10.0          # N per fingertip (assumed: the datasheet gives no fingertip force)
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
  # to 18.6 mm on the proximal phalanges): soup can 2 -> 6, mustard 2 -> 4 of 12 starts
  # verified against the real geometry, with the grid's first solve (builder/presolve.py)
  outer_points_per_link: 8
