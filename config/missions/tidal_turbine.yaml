# Tidal-turbine inspection (the seed paper's three-task mission), our numbers.
# A horizontal-axis turbine faces the tidal flow along +x (north); its hub is at
# 50 m north, 14 m deep, rotor radius 4 m. The AUV transits from the launch
# point to the turbine, circles it at 6 m (outside the rotor disk) looking at it,
# then holds close in front of the hub. Positions NED in m; currents NED in m/s.
name: tidal_turbine
vehicle: ../vehicles/rsm.yaml     # relative to this file
control_rate_hz: 20.0             # default control (and simulation) rate of every task
search_rate_hz: 20.0              # the rate every search flies the tasks at (plan and refinements)
tolerance: 0.03                   # m: a task tracked above this RMS makes the mission degraded
turbine:                          # drawn in reports
  hub: [50.0, 0.0, 14.0]
  rotor_radius: 4.0
  axis_deg: 0.0                   # rotor axis heading
  seabed_depth: 30.0
plan:                             # the mission plan, computed before departure (make plan)
  file: ../plans/tidal_turbine.yaml
  population: 64                  # the study's budget (auv-reconfig results): per task the
  generations: 40                 # robust GA on K = 8 plants, best of 3 restarts; one search
  ensemble: 8                     # per contingency (a thruster dead, or stuck at the planned
  restarts: 3                     # angles); every entry scored on the held-out test set
  contingency_restarts: 1
optimizer:                        # live refinements of the plan while the mission flies
  population: 64
  generations: 40
  deadline: 30.0                  # wall s at most; a refinement gets what fits in the task flying
  seed: 7
tasks:
  - name: transit
    kind: transit
    description: from the launch point down to the survey circle, facing the turbine
    start: [0.0, 0.0, 3.0]
    goal: [44.0, 0.0, 12.0]
    speed: 0.7
    current: [0.15, 0.1, 0.0]     # weak flood tide, slightly across track
  - name: survey
    kind: survey
    description: one helical turn around the nacelle at 6 m, camera on the hub
    center: [50.0, 0.0, 12.0]
    radius: 6.0
    turns: 1.0
    depth_change: 2.0
    start_angle_deg: 180.0
    # 0.4 m/s leaves the RSM thrust margin for its uncertainty block: at 0.5 m/s, sideways
    # around the circle, the worst corners (damping +20 %, thrust -5 %, a 0.14 m/s unknown
    # cross current) saturate 20-24 % of steps for any configuration (a GA scored on all
    # 128 corners still tracked 9.6 cm worst); at 0.4 m/s the robust GA holds < 2.5 cm.
    speed: 0.4
    current: [0.1, 0.1, 0.0]
  - name: hub_hover
    kind: station_keeping
    description: approach to 3.5 m in front of the hub and hold for close imaging
    goal: [46.5, 0.0, 14.0]
    yaw_deg: 0.0
    speed: 0.3
    duration: 45.0
    current: [-0.2, 0.15, 0.0]    # turning tide: onto the rotor and across
