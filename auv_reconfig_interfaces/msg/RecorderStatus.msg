# The recorder's view of what it records: published (latched) whenever it changes.

std_msgs/Header header
# Bag directory being written.
string bag
# Per recorded topic: its fully qualified name, the publishers the ROS graph shows for it,
# the publishers its subscription is matched with, and the messages written so far.
string[] topics
uint32[] graph_publishers
uint32[] matched_publishers
uint64[] messages
# True when every topic that has publishers has all of them matched: nothing published
# from now on is missed.
bool ready
