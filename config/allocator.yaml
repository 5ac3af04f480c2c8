# Defaults of the allocator node (auv_reconfig/nodes/allocator.py), equal to the code's.
# vehicle_file: the suite's defaults, not restated here
# (auv_reconfig/core/defaults.py); set one here to override it.
/**/allocator:  # any namespace: a namespaced suite reads the same file
  ros__parameters:
    use_sim_time: true
    angle_epsilon: 1.0e-9                       # rad: a larger angle change rebuilds B
    fault_detection: true                       # commanded vs measured thrust and angle
    detection_window: 10                        # control steps of thrust history
    efficiency_threshold: 0.7                   # below: degraded (below 0.1: dead)
