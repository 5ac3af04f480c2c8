# Defaults of the simulator node (auv_reconfig/nodes/simulator.py), equal to the code's
# vehicle_file, mission_file: the suite's defaults, not restated here
# (auv_reconfig/core/defaults.py); set one here to override it.
# (a test keeps them so); `ros2 param describe` gives each parameter's meaning and range.
/**/simulator:  # any namespace: a namespaced suite reads the same file
  ros__parameters:
    use_sim_time: false                         # it owns time: it publishes /clock
    initial_pose: [0.0, 0.0, 3.0, 0.0, 0.0, 0.0]  # x, y, z m NED; roll, pitch, yaw rad (no mission)
    initial_configuration: ""                   # empty: the vehicle's baseline
    dt: 0.02                                    # s (50 Hz)
    real_time_factor: 5.0                       # 0 or .inf: as fast as the loop closes
    pace_window: 0.02                           # wall s it may run ahead of the pace (bursts)
    command_timeout: 0.5                        # wall s before a control step counts as missed
    current: [0.0, 0.0, 0.0]                    # m/s NED, planned; the supervisor sets it per task
    # The truth plant (nominal unless changed): a seed draws it from the vehicle file's
    # uncertainty block; otherwise the factors below (truth / nominal).
    perturbation_seed: -1
    truth_added_mass: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    truth_linear_damping: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    truth_quadratic_damping: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    truth_mass: 1.0
    truth_thrust: [1.0]                         # one for all thrusters, or one each
    current_error: [0.0, 0.0, 0.0]              # m/s: true current minus the planned one
    sensor_noise: false                         # the vehicle file's sensor noise on odom
    noise_seed: 0
    wait_for_recorder: false                    # true: the first step waits for the recorder
    recorder_wait: 60.0                         # wall s
    stats_file: ""
    stats_period: 10.0                          # wall s
    visualization_rate_hz: 4.0                  # wall Hz of the vehicle markers (and /tf); 0: none; live
