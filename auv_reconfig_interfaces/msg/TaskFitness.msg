# Score of one configuration on one task, from a closed-loop simulation.

# Integral of the squared tracking-point position error over the task, m^2 s.
float64 tracking_ise
# Root-mean-square position error of the tracking point, m.
float64 tracking_rms
# Electrical energy drawn by the thrusters over the task, J.
float64 energy
# Fraction of control steps with at least one thruster saturated, 0..1.
float64 saturation
# Weighted, normalised objective (lower is better).
float64 objective
# True when the simulation diverged (the objective then carries a penalty).
bool diverged
# Tracking RMS of the body origin and of the bow point against the desired pose, m.
float64 rms_origin
float64 rms_bow
