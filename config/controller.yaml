# Defaults of the controller node (auv_reconfig/nodes/controller.py), equal to the code's:
# vehicle_file: the suite's defaults, not restated here
# (auv_reconfig/core/defaults.py); set one here to override it.
# the rsm_fixed configuration's gains; the supervisor changes them live at each task change.
/**/controller:  # any namespace: a namespaced suite reads the same file
  ros__parameters:
    use_sim_time: true
    kp: [0.4, 0.4, 0.4, 1.0, 1.0, 0.4]          # 1/s^2 (surge, sway, heave, roll, pitch, yaw)
    kd: [1.3, 1.3, 1.3, 2.0, 2.0, 1.3]          # 1/s
    ki: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]          # 1/s^3, each below kp*kd
    tracking_point: [0.0, 0.0, 0.0]             # m, body FRD
    current: [0.0, 0.0, 0.0]                    # m/s NED estimate; the supervisor sets it per task
    blend_time: 0.5                             # sim s over which a change is blended in
    command_wait: 0.2                           # wall s for the previous step's command
