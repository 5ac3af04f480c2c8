# RSM-like inspection AUV with four vectorable thrusters: the seed paper's reference
# vehicle class (Vega, Chocron & Benbouzid, Ocean Engineering). The RSM's own
# coefficients are not public; every number below is an assumption stated with its
# basis, sized for a 1.5 m, 60 kg hybrid AUV/ROV.
name: rsm
description: RSM-like 4-thruster AUV, thrusters vectorable about two axes
source: >-
  Assumed. Hull modelled as a 1.5 x 0.5 x 0.4 m ellipsoid; inertia from the
  ellipsoid formula; added mass from slender-body ratios (Fossen 2011, sec. 6.4);
  damping from drag coefficients Cd ~ 0.3 (axial) and ~ 1.0 (transverse) with
  0.5 rho Cd A; thrusters sized like Blue Robotics T200 class units.
mass: 60.0                        # kg
displaced_volume: 0.05877         # m^3: buoyancy 0.5 % above weight (positively buoyant, fail-safe)
rho: 1026.0                       # kg/m^3, sea water
r_g: [0.0, 0.0, 0.08]             # m, CG 8 cm below CB (low battery pack): metacentric restoring in roll and pitch
r_b: [0.0, 0.0, 0.0]              # m, CB at the body origin
inertia: [1.2, 7.2, 7.5]          # kg m^2 about CG: ellipsoid m/5 (b^2 + c^2) etc., semi-axes 0.75, 0.25, 0.2 m
added_mass: [6.0, 55.0, 60.0, 0.1, 4.0, 4.0]       # diag(M_A): -X_udot, -Y_vdot, -Z_wdot, -K_pdot, -M_qdot, -N_rdot
linear_damping: [5.0, 15.0, 20.0, 2.0, 8.0, 8.0]    # -X_u, -Y_v, -Z_w (N s/m), -K_p, -M_q, -N_r (N m s)
quadratic_damping: [24.0, 120.0, 150.0, 1.0, 15.0, 15.0]  # 0.5 rho Cd A per DOF, kg/m (kg m^2 rotational)
bow: [0.75, 0.0, 0.0]             # m, the nose (camera): its tracking error is reported too
control:
  # Bound of the integral action's acceleration (m/s^2 surge..heave, rad/s^2 roll..yaw),
  # against windup on what the thrusters cannot reach. Sized for the worst the
  # uncertainty block allows: the Munk yaw moment (Y_vdot - X_udot) u v of a 0.1 m/s
  # unknown cross current at 0.7 m/s is 3.4 N m, 0.3 rad/s^2 on this hull; a 0.2 rad/s^2
  # bound left a 3 deg heading error (measured).
  integral_limit: [0.3, 0.3, 0.3, 1.0, 1.0, 1.0]
# How far the real vehicle may be from this model (the truth the plant integrates):
# assumed, as the model itself: identified coefficients of small AUVs scatter by
# 10-30 % (added mass, damping), a DVL-based current estimate by ~0.1 m/s.
uncertainty:
  added_mass: 0.2                 # ± relative, each DOF
  linear_damping: 0.2
  quadratic_damping: 0.2
  mass: 0.05                      # ± relative, mass and inertia (trim kept)
  thrust_coefficient: 0.05        # ± relative, each thruster (a calibrated thrust map)
  current_error: [0.1, 0.1, 0.0]  # m/s, ± north, east, down
  sensor_noise:                   # σ at the control rate: USBL/DVL-aided INS class
    position: 0.01                # m
    attitude_deg: 0.2
    velocity: 0.01                # m/s
    angular_rate_deg: 0.2
# Plants beyond that block, for testing only (no search sees them): how a design degrades
# outside what it was tuned for. Identification errors of 30 % in added mass and damping,
# 10 % in mass and in the thrust map, a current estimate off by 0.2 m/s per axis, twice the
# sensor noise, a thrust lag half or twice as long and servos down to a quarter of their
# rated speed (a loaded or worn servo).
stress:
  added_mass: 0.3
  linear_damping: 0.3
  quadratic_damping: 0.3
  mass: 0.1
  thrust_coefficient: 0.1
  current_error: [0.2, 0.2, 0.0]
  sensor_noise:
    position: 0.02
    attitude_deg: 0.4
    velocity: 0.02
    angular_rate_deg: 0.4
  thrust_time_constant: [0.5, 2.0]   # factor range on time_constant
  servo_rate: [0.25, 1.0]            # factor range on max_rate_deg
# Four thrusters reach at most four DOF: weigh surge, sway, heave, yaw; roll and pitch
# are left mostly to the restoring moment.
allocation_weights: [1.0, 1.0, 1.0, 0.3, 0.3, 1.0]
thruster_model:
  max_forward: 40.0               # N at max_speed (T200 class at 16 V gives ~50 N ahead)
  max_reverse: 30.0               # N astern: asymmetric propeller
  max_speed: 380.0                # rad/s propeller speed at full thrust
  time_constant: 0.2              # s, first-order thrust lag (motor + propeller spin-up)
  propeller_diameter: 0.076       # m (T200: 76 mm)
  figure_of_merit_forward: 0.45   # ideal/actual power incl. motor and ESC losses
  figure_of_merit_reverse: 0.35
  max_rate_deg: 60.0              # deg/s orientation servo rate limit
  servo_time_constant: 0.3        # s
thrusters:
  # Stern pair: horizontal in the fixed design (surge and yaw).
  - {name: stern_port, position: [-0.65, -0.2, 0.0], azimuth_deg: [-90, 90], elevation_deg: [-90, 90]}
  - {name: stern_starboard, position: [-0.65, 0.2, 0.0], azimuth_deg: [-90, 90], elevation_deg: [-90, 90]}
  # Bow and stern verticals in the fixed design (heave and pitch).
  - {name: bow_vertical, position: [0.5, 0.0, 0.0], azimuth_deg: [-90, 90], elevation_deg: [-90, 90]}
  - {name: stern_vertical, position: [-0.4, 0.0, 0.0], azimuth_deg: [-90, 90], elevation_deg: [-90, 90]}
baseline: rsm_fixed
configurations:
  rsm_fixed:
    description: the original RSM design, fixed thrusters, no sway authority (under-actuated)
    azimuth_deg: [0, 0, 0, 0]
    elevation_deg: [0, 0, 90, 90]
    kp: [0.4, 0.4, 0.4, 1.0, 1.0, 0.4]   # 1/s^2: natural frequency ~0.63 rad/s
    kd: [1.3, 1.3, 1.3, 2.0, 2.0, 1.3]   # 1/s: damping ratio ~1
    ki: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # 1/s^3: the seed's PD computed torque
    tracking_point: [0.0, 0.0, 0.0]
  vectored_hand:
    description: hand-picked vectored layout, stern pair splayed 30 deg, verticals tilted 45 deg outboard
    azimuth_deg: [-30, 30, 90, -90]
    elevation_deg: [0, 0, 45, 45]
    kp: [0.4, 0.4, 0.4, 1.0, 1.0, 0.4]
    kd: [1.3, 1.3, 1.3, 2.0, 2.0, 1.3]
    ki: [0.13, 0.13, 0.13, 0.0, 0.0, 0.13]  # kp*kd/4: integral action on position and yaw
    tracking_point: [0.0, 0.0, 0.0]
search:
  kp: [0.05, 3.0]                 # 1/s^2
  kd: [0.2, 5.0]                  # 1/s
  ki_ratio: [0.0, 0.5]            # ki / (kp kd): up to half the stability limit
  tracking_point_min: [-0.6, -0.2, -0.2]   # m, within the hull
  tracking_point_max: [0.6, 0.2, 0.2]
