# Defaults of the optimizer node (auv_reconfig/nodes/optimizer.py), equal to the code's.
# A request's 0 in population, generations, deadline, ensemble or beta means these.
/**/optimizer:  # any namespace: a namespaced suite reads the same file
  ros__parameters:
    use_sim_time: true
    vehicle_file: config/vehicles/rsm.yaml
    threads: 2                                  # numba threads (0: all cores)
    nice: 10                                    # OS priority increment of the search
    algorithm: ga                               # ga or nsga2
    w_track: 1.0
    w_energy: 0.5
    population: 64
    generations: 40
    max_deadline: 30.0                          # wall s; a request with deadline 0 gets this
    ensemble: 8                                 # truth plants per candidate (1: nominal only)
    beta: 1.0                                   # J = mean + beta * worst
    aggregate: mean_worst                       # or cvar
    sampling: lhs                               # Latin hypercube over the uncertainty block
    validate: corners                           # answer: best elite on plants + every corner
    cache: true
