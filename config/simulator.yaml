# Defaults of the simulator node (auv_reconfig/nodes/simulator.py); `ros2 param describe`
# gives each parameter's meaning and range.
/**/simulator:  # any namespace: a namespaced suite reads the same file
  ros__parameters:
    vehicle_file: config/vehicles/rsm.yaml      # relative to the package share dir
    mission_file: ""                            # set: start on the first task's start pose
    initial_pose: [0.0, 0.0, 3.0, 0.0, 0.0, 0.0]  # x, y, z m NED; roll, pitch, yaw rad
    initial_configuration: ""                   # empty: the vehicle's baseline
    dt: 0.05                                    # s (20 Hz, the mission file's rate)
    real_time_factor: 5.0                       # 0 or .inf: as fast as the loop closes
    command_timeout: 0.5                        # wall s before a control step counts as missed
    current: [0.0, 0.0, 0.0]                    # m/s NED; the supervisor sets it per task
    stats_file: ""
    stats_period: 10.0                          # wall s
