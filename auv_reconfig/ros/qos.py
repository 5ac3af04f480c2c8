"""QoS profiles of the suite's topics.

The lockstep loop (odometry, thruster state, reference, wrench, commands) is
reliable: a lost message would stall a step until the simulator's timeout. Its
publishers keep 250 messages (5 s at 50 Hz): a reliable writer overwrites its
oldest sample once its history is full, acknowledged or not, so with the former
10 a recorder the scheduler left waiting for 11 steps at load 10 lost one
message of every loop topic (a full make mission: 106,833 of 106,845 recorded).
The lockstep consumers are never more than a step behind; only the recorder
uses the depth. Setpoints and configuration-like topics are latched
(transient local, depth 1) so a late joiner gets the last one. Status topics
(mission status, /diagnostics, optimizer progress) keep their last 20 messages
for late joiners: the recorder gets what was said before it matched (the
supervisor's first "waiting for the simulator"), and so does a user's echo.
The composed loop's batches for the recorder (``ros.intraprocess``) keep 1,000
(10 s of batches at most every 0.01 s): only the recorder reads them.
Markers are latched with a short history: a viewer that joins late draws the
scene at once, and a recorder that falls behind for a moment loses none.
"""

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

LOOP_QOS = QoSProfile(depth=250, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATUS_QOS = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
VISUAL_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
BATCH_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
