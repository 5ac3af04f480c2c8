# One mission task, fully described, in Fossen's NED world frame (world_ned).
# Units: metres, seconds, radians, metres per second.

string name
# One of: "transit", "survey", "station_keeping".
string kind
# Task length in s. 0 means: derived from the geometry and speed (transit, survey).
float64 duration
# Control (and simulation) step in s.
float64 dt
# Time into the task the request starts from, s (0: its beginning): the rest of a task
# already under way, e.g. after a thruster fault.
float64 start_time

# transit: straight line from start to goal with a smooth speed profile,
# heading along the track. station_keeping: goal is the hold point.
geometry_msgs/Point start
geometry_msgs/Point goal

# survey: helix around center with the heading toward the centre.
geometry_msgs/Point center
float64 radius
float64 turns
# Depth gained over the whole survey (positive = deeper), m.
float64 depth_change
# Polar angle of the first survey point around the centre, rad.
float64 start_angle

# Cruise speed along the path (transit, survey), m/s.
float64 speed
# Heading held during station keeping, rad.
float64 yaw
# Constant ocean current during the task, NED, m/s.
geometry_msgs/Vector3 current
