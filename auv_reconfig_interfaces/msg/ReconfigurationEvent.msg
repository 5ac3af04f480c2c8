# One reconfiguration decision of the supervisor: what it asked, what it got, what it applied.

std_msgs/Header header
string task_name
uint32 task_index
# Why: "task_change" (hold and ask), "look_ahead" (asked while the previous task flew),
# "fault" (a thruster failed: re-allocation, then re-optimisation of the rest of the task)
# or "cache".
string trigger
# False when the optimizer failed, timed out or was absent; the old configuration stays.
bool success
bool applied
string message
PropulsionConfig old_config
PropulsionConfig new_config
# Predicted score of both configurations on the coming task (optimizer's rollout).
TaskFitness predicted_old
TaskFitness predicted_new
# ... and over the ensemble of truth plants the search used.
EnsembleFitness predicted_old_ensemble
EnsembleFitness predicted_new_ensemble
# Relative objective reduction predicted by the optimizer, (old - new) / old.
float64 predicted_gain
# Wall time from request to answer as seen by the supervisor, s.
float64 latency
uint32 generations
uint32 evaluations
bool cached
# Sim time from the end of the previous task (or the fault) to the start of this
# configuration's flight, s.
float64 interruption
