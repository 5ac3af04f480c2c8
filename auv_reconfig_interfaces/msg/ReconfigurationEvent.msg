# One reconfiguration decision of the supervisor: what it asked, what it got, what it applied.

std_msgs/Header header
string task_name
uint32 task_index
# Why: "task_change" (the task's configuration applied at the task change),
# "look_ahead" (a refinement asked for while the previous task flew), "fault" (a thruster
# failed: the plan's contingency, then a refinement of the rest of the task).
string trigger
# What flies (or was asked about): "plan" (the mission plan's configuration), "refined"
# (a live refinement that beat it on the same plants), "contingency" (the plan's answer
# to this thruster fault), "current".
string source
# False when the optimizer failed, timed out or was absent (the plan flies).
bool success
bool applied
string message
# Objectives on the same plants at the flying rate: the baseline (plan or contingency) and
# the refinement (NaN when there was no answer).
float64 baseline_objective
float64 refined_objective
# Control steps from a fault's detection to the contingency's application (fault only).
int32 steps_to_apply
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
