# Defaults of the allocator node (auv_reconfig/nodes/allocator.py).
/**/allocator:  # any namespace: a namespaced suite reads the same file
  ros__parameters:
    vehicle_file: config/vehicles/rsm.yaml
    angle_epsilon: 1.0e-9                       # rad: a larger angle change rebuilds B
