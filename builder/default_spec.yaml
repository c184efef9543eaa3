# The built-in nightly build of `graspdb build` (no SPEC argument): both built-in hands on
# the paper's cylinder (radius 3 cm, height 12 cm), 42 of the paper's 126 starts, a 2 × 2
# (μ, weight ratio) grid: 336 trials, about a minute on a 2-core machine. The output folder
# is relative to the current directory.
schema: graspdb.build-spec/1
name: default
output: graspdb-build
hands:
  - barrett
  # the iCub's 0.3 N fingertips rarely hold the weight along every axis (5 of 168 trials
  # verify with it), and no description file lets its grasps be simulated
  - {builtin: icub, all_loads: false}
objects:
  - builtin: cylinder
mu: [0.5, 0.9]
weight_ratios: [0.22, 0.44]
starts: {scheme: paper, count: 42}
solver: {max_iter: 600, continuation: true, retry_cold: true, compile: auto}
