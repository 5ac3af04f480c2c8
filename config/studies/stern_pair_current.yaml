# A designer's question: where along the hull to mount the RSM's stern pair, and how
# far out from the centreline, for the tidal-turbine inspection in currents from weak to
# strong? Every point flies the whole mission: the fixed design, the per-task robust
# reconfiguration and the best static configuration, each scored on the held-out test
# set. `make study` runs it (about half an hour on a 2-core machine).
name: stern_pair_current
description: where to mount the stern pair, in currents from weak to strong
mission: ../missions/tidal_turbine.yaml   # relative to this file; its vehicle (rsm.yaml)
seed: 2026
budget:
  population: 48
  generations: 30
  ensemble: 4           # K truth plants per candidate (Latin hypercube over the block)
  validate: corners     # the answer checked on every corner of the block
  elite: 4
  adversarial: 2        # worst corners added at 2/3 of the run
  draws: 8              # test set: the block's 128 corners and 8 random plants
compute: [baseline, reconfigured, static, robustness]
axes:
  current_speed: [0.1, 0.2, 0.3]   # m/s: every task's current, its direction kept
  stern_x:                          # the pair moved aft (-) or forward (+) along the hull
    thrusters: [stern_port, stern_starboard]
    along: x
    shift: [-0.1, 0.0, 0.1]         # m
  stern_spread:                     # the pair moved outboard, away from the centreline
    thrusters: [stern_port, stern_starboard]
    along: outboard
    shift: [0.0, 0.05]              # m
  seed: [0, 1]                      # two replicates: the GA's own spread, the noise floor
