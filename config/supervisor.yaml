# Defaults of the supervisor node (auv_reconfig/nodes/supervisor.py).
/**/supervisor:  # any namespace: a namespaced suite reads the same file
  ros__parameters:
    use_sim_time: false                         # stamps come from /auv/odom; no /clock callback per step
    mission_file: config/missions/tidal_turbine.yaml
    initial_configuration: ''                   # name, configuration YAML, or '' = baseline
    control_rate_hz: 0.0                        # 0: the mission file's control_rate_hz
    task_count: 0                               # 0: every task
    optimizer_wait: 60.0                        # wall s for the service to appear (cold numba compile)
    optimizer_timeout: 60.0                     # wall s for an answer
    parameter_timeout: 10.0                     # wall s for a set_parameters answer
    settle_time: 3.0                            # sim s, >= controller blend_time
    start_tolerance: 0.05                       # m
    settle_speed: 0.003                         # m/s: at rest below this speed ...
    settle_rate: 0.003                          # rad/s: ... and this angular rate
    settle_timeout: 30.0                        # sim s: start anyway (a configuration may never rest)
    angle_tolerance_deg: 0.2                    # deg
    status_rate_hz: 2.0                         # Hz of sim time
    abort_error: 20.0                           # m
    results_file: ""
