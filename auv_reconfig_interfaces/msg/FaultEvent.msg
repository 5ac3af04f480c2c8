# A thruster fault: injected into the simulated plant, detected from measurements, or cleared.

std_msgs/Header header
# Thruster name (as in the vehicle file).
string thruster
# One of: "efficiency" (thrust scaled by `efficiency`, 0 = dead), "stuck" (angles frozen
# where they are), "stuck_at" (angles frozen at `azimuth`, `elevation`), "clear".
string kind
# Remaining thrust fraction, 0..1.
float64 efficiency
# Angles of a stuck thruster, body frame (base_link_frd), rad.
float64 azimuth
float64 elevation
# One of: "injected" (the simulator: ground truth), "detected" (the allocator's
# fault detector, from commanded vs measured thrust and angle), "cleared".
string source
# Control steps from the fault's first effect to its detection (detected only).
uint32 detection_steps
string message
