# The smallest study worth running: four points, a tiny budget, two short tasks (so
# per-task reconfiguration has a static design to beat). `make test` runs it on a local
# cluster with one and with two workers and checks that both give the same result, bit
# for bit; about a second of computing per point.
name: ci_small
description: stern pair mounted 10 cm further aft or not, in a weak and a fair current
mission: ../missions/tidal_turbine_short.yaml   # relative to this file; its vehicle (rsm.yaml)
tasks: [transit, hub_hover]
seed: 13
budget:
  population: 8
  generations: 4
  ensemble: 2
  validate: none        # no corner check of the answer: it costs more than the search here
  adversarial: 0
  draws: 2              # test set: the block's 128 corners and 2 random plants
compute: [baseline, reconfigured, static, robustness]
axes:
  current_speed: [0.1, 0.3]     # m/s, the hover's current turned neither way
  stern_x:
    thrusters: [stern_port, stern_starboard]
    along: x
    shift: [-0.1, 0.0]          # m: 10 cm aft, or where the vehicle file has them
