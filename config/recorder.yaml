# Parameters of the recorder node:
#   ros2 run hmmapf_ros recorder --ros-args --params-file config/recorder.yaml -p out:=DIR -p topics:="[/a]"
# Every parameter the node declares, with its default value. The node refuses an out-of-range
# or malformed value with a reason; (read-only) ones cannot change while it runs. Generated from
# hmmapf_ros/ros/node_parameters.py (python -m hmmapf_ros.ros.parameters --write); a test keeps
# the two equal.
/**:
  ros__parameters:
    # The bag directory to create (must not exist). Required. (read-only)
    out: ''
    # Topics to record: "/topic" (type from the graph) or "/topic:pkg/msg/Type". Required.
    # (read-only)
    topics: []
    # Seconds to record; 0 records until interrupted. Range [0.0, 1000000000.0]. (read-only)
    duration_s: 0.0
    # A chunk whose first message is this many seconds old is written out and synced: a
    # recorder killed at any moment loses at most this (plus 0.1 s); 0 writes chunks only when
    # full. Range [0.0, 3600.0]. (read-only)
    flush_period_s: 1.0
    # Uncompressed bytes at which a chunk is written out. Range [1024, 1073741824].
    # (read-only)
    chunk_bytes: 1048576
