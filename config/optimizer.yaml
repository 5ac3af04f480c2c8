# Defaults of the optimizer node (auv_reconfig/nodes/optimizer.py). The GA budget comes
# with each request (the mission file's optimizer block).
/**/optimizer:  # any namespace: a namespaced suite reads the same file
  ros__parameters:
    use_sim_time: true
    vehicle_file: config/vehicles/rsm.yaml
    threads: 2                                  # numba threads (measured: the loop keeps RTF 5, 0 missed)
    algorithm: ga                               # ga or nsga2
    w_track: 1.0
    w_energy: 0.5
    cache: true
