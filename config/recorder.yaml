# Recorder node defaults (auv_reconfig/nodes/recorder.py).
# The topics default to every suite topic (auv_reconfig/graph/names.py, the one list);
# give `topics:` here to record others. An entry is 'name' (subscribed once a publisher
# shows its type) or 'name:pkg/msg/Type' (subscribed at start-up, so nothing published
# later is missed); relative names resolve in the recorder's namespace.
/**/recorder:  # any namespace: a namespaced suite reads the same file
  ros__parameters:
    use_sim_time: false           # wall time: log times are receive times (rosbag2's rule)
    output: ''                    # bag directory to create; '' = runs/<UTC timestamp>/bag
    record_all: false             # also record every other topic that appears
    batched: false                # the composed loop's per-step topics from its batches
                                  # (record_batch); auv-reconfig mission --composed sets it
    discovery_period: 0.2         # s between graph polls
    queue_depth: 1000             # messages of subscription history per topic
    take_period: 0.01             # s: after a message, take what came meanwhile in one go
    chunk_size: 262144            # bytes (uncompressed) per MCAP chunk: the most a kill -9 loses
    flush_interval: 1.0           # s: a chunk is closed at least this often
    fsync: true                   # sync the file after every chunk
    mission_file: ''              # stored in the bag as mission.yaml
    vehicle_file: ''              # stored as vehicle.yaml; '' = the mission's vehicle
