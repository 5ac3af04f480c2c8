# Defaults of the optimizer node (auv_reconfig/nodes/optimizer.py), equal to the code's.
# vehicle_file, population, generations: the suite's defaults, not restated here
# (auv_reconfig/core/defaults.py); set one here to override it.
# A request's 0 in population, generations, deadline, ensemble or beta means these.
/**/optimizer:  # any namespace: a namespaced suite reads the same file
  ros__parameters:
    use_sim_time: true
    threads: 2                                  # numba threads (0: all cores)
    nice: 10                                    # OS priority increment of the search
    algorithm: ga                               # ga or nsga2
    w_track: 1.0
    w_energy: 0.5
    max_deadline: 30.0                          # wall s: caps every search (deadline 0 = none: this)
    ensemble: 8                                 # truth plants per candidate (1: nominal only)
    beta: 1.0                                   # J = mean + beta * worst
    aggregate: mean_worst                       # or cvar
    sampling: lhs                               # Latin hypercube over the uncertainty block
    validate: corners                           # answer: best elite on plants + every corner
    cache: true
