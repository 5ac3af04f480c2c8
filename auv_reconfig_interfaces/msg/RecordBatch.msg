# What a composed loop published since its last batch, serialised, for the recorder: one
# message on the middleware in place of one per topic (the recorder writes each to its
# own topic in the bag; the batch itself is transport, not recorded). Message i was
# published on topics[i] (fully qualified), of type types[i] (pkg/msg/Type), at stamps[i]
# (wall clock, ns since the UNIX epoch); its CDR bytes are data[ends[i - 1]:ends[i]]
# (from 0 for the first).

string[] topics
string[] types
int64[] stamps
uint32[] ends
uint8[] data
