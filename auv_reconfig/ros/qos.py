"""QoS profiles of the suite's topics.

The lockstep loop (odometry, thruster state, reference, wrench, commands) is
reliable with a short queue: a lost message would stall a step until the
simulator's timeout. Setpoints and configuration-like topics are latched
(transient local, depth 1) so a late joiner gets the last one. Status topics
(mission status, /diagnostics, optimizer progress) keep their last 20 messages
for late joiners: the recorder gets what was said before it matched (the
supervisor's first "waiting for the simulator"), and so does a user's echo.
Markers are latched with a short history: a viewer that joins late draws the
scene at once, and a recorder that falls behind for a moment loses none.
"""

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

LOOP_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATUS_QOS = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
VISUAL_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
