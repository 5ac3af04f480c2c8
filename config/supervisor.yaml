# Defaults of the supervisor node (auv_reconfig/nodes/supervisor.py), equal to the code's.
# mission_file, control_rate_hz: the suite's defaults, not restated here
# (auv_reconfig/core/defaults.py); set one here to override it.
/**/supervisor:  # any namespace: a namespaced suite reads the same file
  ros__parameters:
    use_sim_time: true
    vehicle_file: ''                            # '' = the mission's vehicle
    plan_file: ''                               # '' = the mission's own plan
    initial_configuration: ''                   # name, configuration YAML, or '' = baseline
    task_count: 0                               # 0: every task
    lookahead: true                             # refine task k+1's plan while task k flies
    lookahead_tolerance: 0.5                    # m
    lookahead_margin: 0.7                       # share of the task's remaining wall time
    max_deadline: 30.0                          # wall s a refinement may take at most
    real_time_factor: 5.0                       # the simulator's pace (0 or .inf: unknown)
    ensemble: 0                                 # 0: the optimizer's default
    beta: 0.0                                   # 0: the optimizer's default
    faults: ['']                                # '<thruster>[=<kind>[:<value>]]@<task>:<s>'
    optimizer_grace: 10.0                       # wall s after a request's deadline
    parameter_timeout: 10.0                     # wall s for a set_parameters answer
    settle_time: 1.5                            # sim s, >= controller blend_time
    start_tolerance: 0.05                       # m
    settle_speed: 0.02                          # m/s: at rest below this speed ...
    settle_rate: 0.02                           # rad/s: ... and this yaw rate
    settle_timeout: 30.0                        # sim s: start anyway
    transfer_accel: 0.1                         # m/s^2: a new tracking point to the start
    angle_tolerance_deg: 0.5                    # deg
    status_rate_hz: 2.0                         # Hz of sim time
    abort_error: 20.0                           # m: above, the mission failed
    max_task_rms: 0.5                           # m: above, the mission failed
    degrade_factor: 2.0                         # x the test-set worst RMS: above, degraded
    wait_for_recorder: false                    # the bring-up sets it when it records
    recorder_wait: 60.0                         # wall s
    results_file: ''
    optimizer_node: optimizer                   # peers, relative to this namespace
    controller_node: controller
    simulator_node: simulator
    allocator_node: allocator
    visualization_rate_hz: 4.0                  # wall Hz of the mission markers; 0: none
