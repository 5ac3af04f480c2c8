# Live-view node defaults (auv_reconfig/nodes/live.py): the suite's topics on a Foxglove
# WebSocket server. The topics default to every suite topic (auv_reconfig/graph/names.py);
# give `topics:` here ('name:pkg/msg/Type' entries) to relay others.
/**/live:  # any namespace
  ros__parameters:
    use_sim_time: false
    host: 127.0.0.1               # loopback only: the view is for this machine
    port: 8765                    # ws://localhost:8765 (0: any free port, logged)
