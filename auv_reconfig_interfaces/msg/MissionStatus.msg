# Progress of the mission supervisor, published at a steady rate and on every change.

std_msgs/Header header
string mission
uint32 task_index
uint32 task_count
string task_name
# One of: "waiting", "reconfiguring", "running", and at the end the verdict: "complete",
# "degraded" (a task flew above its tolerance or far above its configuration's test-set
# worst case), "failed" (aborted, or a task above max_task_rms), or "aborted" (refused to
# start).
string state
# Sim time since the current task started, s.
float64 task_time
# Current position error of the tracking point, m.
float64 tracking_error
# Name of the configuration in use.
string configuration
string message
