# The built-in nightly build of `graspdb build` (no SPEC argument): both built-in hands on
# the paper's cylinder (radius 3 cm, height 12 cm), 42 of the paper's 126 starts, a 2 × 2
# (μ, weight ratio) grid: 336 trials, about a minute on a 2-core machine. The output folder
# is relative to the current directory.
schema: graspdb.build-spec/1
name: default
output: graspdb-build
hands:
  # planned to hold its weight along every axis too (builder/margins.py): 100 % of its grasps
  # hold the designed load in MuJoCo and 79 % all six axes (`graspdb validate`, 2026-12-22)
  - {builtin: barrett, all_loads: true}
  # not the iCub: its 0.3 N fingertips rarely can (5 of 168 trials verify with it), and no
  # description file lets its grasps be simulated
  - icub
objects:
  - builtin: cylinder
mu: [0.5, 0.9]
weight_ratios: [0.22, 0.44]
starts: {scheme: paper, count: 42}
solver: {max_iter: 600, continuation: true, retry_cold: true, compile: auto}
