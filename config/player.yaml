# Parameters of the player node:
#   ros2 run hmmapf_ros player --ros-args --params-file config/player.yaml -p bag:=PATH
# Every parameter the node declares, with its default value. The node refuses an out-of-range
# or malformed value with a reason; (read-only) ones cannot change while it runs. Generated from
# hmmapf_ros/ros/node_parameters.py (python -m hmmapf_ros.ros.parameters --write); a test keeps
# the two equal.
/**:
  ros__parameters:
    # Path of the rosbag2 bag to play: a bag directory (metadata.yaml + .mcap) or a bare .mcap
    # file. A missing, truncated or corrupt bag, or a topic whose type is defined neither in
    # the bag nor in ROS 2 Jazzy nor in hmmapf_ros: exit status 1. Required. (read-only)
    bag: ''
    # Playback speed factor: 2.0 plays twice as fast as recorded. Range [0.001, 1000.0].
    # (read-only)
    rate: 1.0
    # Start this many seconds after the bag's first message. The last message before that
    # point of each transient-local topic (/<cam>/camera_pose, /dataset/description) is still
    # published first. Range [0.0, 1000000000.0]. (read-only)
    start_offset_s: 0.0
    # Play this many seconds of the bag; 0 plays to the end. Range [0.0, 1000000000.0].
    # (read-only)
    duration_s: 0.0
    # Replay from start_offset_s after the end, until Ctrl-C (/clock jumps back each pass).
    # (read-only)
    loop: false
    # Bag topics to play, by their names in the bag (before remap); [] plays all of them.
    # Topics whose message type has no Python class here (its package is not installed) are
    # skipped with a warning unless listed here, which makes them an error. (read-only)
    topics: []
    # Topic renames, each "/from:=/to" (a bag topic to the topic it is published on), e.g.
    # ["/cam0/image_raw:=/left/image_raw"]. (read-only)
    remap: []
    # "recorded": publish header stamps as recorded. "now": restamp the header.stamp of every
    # message with a top-level std_msgs/Header to the current time, one new stamp per recorded
    # stamp, so an image and its camera_info (and all cameras of one instant) still agree. One
    # of: recorded, now. (read-only)
    stamp_mode: 'recorded'
    # Publish /clock (rosgraph_msgs/Clock, best effort) with the bag's log time, for nodes
    # with use_sim_time. The clock follows the bag even with stamp_mode "now". (read-only)
    publish_clock: true
    # Before playing, wait up to this many seconds for at least one subscriber on every image
    # topic (sensor_msgs/Image or CompressedImage), so that a subscriber started together with
    # the player loses no frames; 0 does not wait. Range [0.0, 3600.0]. (read-only)
    wait_for_subscribers_s: 0.0
    # Other published topics (after remapping) that must also have a subscriber before playing
    # (waited for with wait_for_subscribers_s), e.g. a recorder's /ground_truth/markers.
    # (read-only)
    wait_for_topics: []
    # A chunk of the bag that fails its CRC: false stops with exit status 1 naming its byte
    # offset, log time and topics; true skips it with that warning and plays the rest.
    # (read-only)
    skip_corrupt: false
    # Report every recorded stretch of at least this many seconds without a message before
    # playing, and say so when waiting through one; 0 reports none. Range [0.0, 1000000000.0].
    # (read-only)
    max_gap_s: 5.0
    # Play on at once across the gaps of max_gap_s or more instead of waiting them out (/clock
    # still jumps by the gap). (read-only)
    skip_gaps: false
    # A topic that answers each set of images, e.g. /hmmapf/estimate (stamped with its input
    # set): publish the next set only once a message stamped at or after the previous set has
    # come on it, or after pace_timeout_s, so that every set is processed whatever the
    # machine's speed; the time waited delays the rest of the bag. With rate 1000 the bag is
    # played as fast as the answers come. The cameras are silent while the player waits: give
    # the tracker a camera_timeout_s above the longest wait. "" plays with the recorded timing
    # alone. (read-only)
    pace_on_topic: ''
    # With pace_on_topic: the longest wait (s) for an answer before the next set is published
    # anyway. Range [0.001, 3600.0]. (read-only)
    pace_timeout_s: 10.0
