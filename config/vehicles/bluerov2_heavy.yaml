# BlueROV2 Heavy (8 x T200), a published, fully actuated vehicle.
name: bluerov2_heavy
description: Blue Robotics BlueROV2 Heavy, 8 fixed thrusters (4 vectored horizontal, 4 vertical)
source: >-
  Rigid-body, added-mass and damping coefficients from von Benzon et al., "An
  open-source benchmark simulator: control of a BlueROV2 underwater robot",
  J. Mar. Sci. Eng. 10(12):1898, 2022 (identified values, Table 2). Thruster
  layout from Blue Robotics' Heavy frame drawing (ArduSub "vectored 6DOF" frame);
  thrust limits from the T200 datasheet at 16 V.
mass: 13.5                        # kg
displaced_volume: 0.01329         # m^3: buoyancy 1 % above weight (assumed trim; slightly positive)
rho: 1026.0
r_g: [0.0, 0.0, 0.02]             # m
r_b: [0.0, 0.0, 0.0]
inertia: [0.26, 0.23, 0.37]       # kg m^2
added_mass: [6.36, 7.12, 18.68, 0.189, 0.135, 0.222]
linear_damping: [13.7, 0.0, 33.0, 0.0, 0.8, 0.0]
quadratic_damping: [141.0, 217.0, 190.0, 1.19, 0.47, 1.5]
allocation_weights: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
bow: [0.23, 0.0, 0.0]             # m, the front camera
control:
  integral_limit: [0.5, 0.5, 0.5, 1.0, 1.0, 1.0]   # m/s^2, rad/s^2
# Identified coefficients (von Benzon et al.) with the spread typical of such fits (assumed).
uncertainty:
  added_mass: 0.2
  linear_damping: 0.2
  quadratic_damping: 0.2
  mass: 0.05
  thrust_coefficient: 0.1
  current_error: [0.1, 0.1, 0.0]
  sensor_noise: {position: 0.01, attitude_deg: 0.2, velocity: 0.01, angular_rate_deg: 0.2}
stress:                           # beyond that block, for testing only (see rsm.yaml)
  added_mass: 0.3
  linear_damping: 0.3
  quadratic_damping: 0.3
  mass: 0.1
  thrust_coefficient: 0.15
  current_error: [0.2, 0.2, 0.0]
  sensor_noise: {position: 0.02, attitude_deg: 0.4, velocity: 0.02, angular_rate_deg: 0.4}
  thrust_time_constant: [0.5, 2.0]
  servo_rate: [0.25, 1.0]
thruster_model:
  max_forward: 51.5               # N, T200 at 16 V
  max_reverse: 40.2               # N
  max_speed: 380.0                # rad/s
  time_constant: 0.1              # s
  propeller_diameter: 0.076       # m
  figure_of_merit_forward: 0.45
  figure_of_merit_reverse: 0.35
  max_rate_deg: 1.0               # fixed mounts; rate kept small and bounds are a single value
  servo_time_constant: 1.0
thrusters:
  - {name: t1, position: [0.156, -0.111, 0.085], azimuth_deg: [135, 135], elevation_deg: [0, 0]}
  - {name: t2, position: [0.156, 0.111, 0.085], azimuth_deg: [-135, -135], elevation_deg: [0, 0]}
  - {name: t3, position: [-0.156, -0.111, 0.085], azimuth_deg: [45, 45], elevation_deg: [0, 0]}
  - {name: t4, position: [-0.156, 0.111, 0.085], azimuth_deg: [-45, -45], elevation_deg: [0, 0]}
  - {name: t5, position: [0.12, -0.218, 0.0], azimuth_deg: [0, 0], elevation_deg: [90, 90]}
  - {name: t6, position: [0.12, 0.218, 0.0], azimuth_deg: [0, 0], elevation_deg: [-90, -90]}
  - {name: t7, position: [-0.12, -0.218, 0.0], azimuth_deg: [0, 0], elevation_deg: [-90, -90]}
  - {name: t8, position: [-0.12, 0.218, 0.0], azimuth_deg: [0, 0], elevation_deg: [90, 90]}
baseline: heavy
configurations:
  heavy:
    description: the stock Heavy frame
    azimuth_deg: [135, -135, 45, -45, 0, 0, 0, 0]
    elevation_deg: [0, 0, 0, 0, 90, -90, -90, 90]
    kp: [0.5, 0.5, 0.5, 1.0, 1.0, 0.5]
    kd: [1.4, 1.4, 1.4, 2.0, 2.0, 1.4]
    ki: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    tracking_point: [0.0, 0.0, 0.0]
search:
  kp: [0.05, 3.0]
  kd: [0.2, 5.0]
  ki_ratio: [0.0, 0.5]
  tracking_point_min: [-0.2, -0.1, -0.1]
  tracking_point_max: [0.2, 0.1, 0.1]
