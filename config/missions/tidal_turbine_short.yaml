# The tidal-turbine inspection in a minute: the same turbine and vehicle, three short
# tasks (about 20 s each) - the last metres of the approach, a quarter of the survey
# circle, a short hold in front of the hub. For trying the suite quickly, and the small
# design study that CI runs (config/studies/ci_small.yaml).
name: tidal_turbine_short
vehicle: ../vehicles/rsm.yaml     # relative to this file
control_rate_hz: 20.0
turbine:
  hub: [50.0, 0.0, 14.0]
  rotor_radius: 4.0
  axis_deg: 0.0
  seabed_depth: 30.0
search_rate_hz: 20.0
tolerance: 0.03
plan:                             # the study's budget, as the full mission's
  file: ../plans/tidal_turbine_short.yaml
optimizer:
  population: 64
  generations: 40
  deadline: 30.0
  seed: 7
tasks:
  - name: transit
    kind: transit
    description: the last metres down to the survey circle, facing the turbine
    start: [40.0, 0.0, 11.0]
    goal: [44.0, 0.0, 12.0]
    speed: 0.4
    current: [0.15, 0.1, 0.0]
  - name: survey
    kind: survey
    description: a quarter of the helical turn around the nacelle at 6 m, camera on the hub
    center: [50.0, 0.0, 12.0]
    radius: 6.0
    turns: 0.25
    depth_change: 0.5
    start_angle_deg: 180.0
    speed: 0.4
    current: [0.1, 0.1, 0.0]
  - name: hub_hover
    kind: station_keeping
    description: approach to 3.5 m beside the hub and hold for close imaging
    goal: [50.0, -3.5, 12.5]
    yaw_deg: 90.0
    speed: 0.3
    duration: 20.0
    current: [-0.2, 0.15, 0.0]
