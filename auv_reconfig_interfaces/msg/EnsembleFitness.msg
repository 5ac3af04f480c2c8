# Score of one configuration over an ensemble of truth plants (the robust objective).
# (The float64 fields come first: the layout is then the same wherever the struct sits,
# which independent CDR readers rely on.)

# The aggregate objective the search minimised (mean + beta * worst, or CVaR).
float64 objective
# Tracking RMS at the tracking point over the members, m.
float64 mean_rms
float64 worst_rms
# Tracking RMS at the bow point, m.
float64 mean_rms_bow
float64 worst_rms_bow
# Thruster energy, J.
float64 mean_energy
float64 worst_energy
# Largest fraction of saturated steps over the members.
float64 worst_saturation
# Number of truth plants (1: the nominal model alone).
uint32 members
# Members on which control was lost (diverged, RMS > 0.1 m, > 50 % saturated, or
# roll / pitch beyond 30 deg).
uint32 lost
