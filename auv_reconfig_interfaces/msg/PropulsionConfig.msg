# A propulsive configuration: what the optimizer searches and the supervisor applies.
# Thruster angles are in the body frame (base_link_frd), one entry per thruster, rad.

string name
float64[] azimuth
float64[] elevation
# Computed-torque gains per DOF (surge, sway, heave, roll, pitch, yaw).
# kp in 1/s^2, kd in 1/s.
float64[6] kp
float64[6] kd
# Integral gains per DOF, 1/s^3 (0: the seed's PD computed torque).
float64[6] ki
# Body-fixed point whose error the controller regulates, base_link_frd, m.
geometry_msgs/Point tracking_point
