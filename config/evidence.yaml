# Parameters of the evidence node:
#   ros2 run hmmapf_ros evidence --ros-args --params-file config/evidence.yaml -p camera:=cam0
# Every parameter the node declares, with its default value. The node refuses an out-of-range
# or malformed value with a reason; (read-only) ones cannot change while it runs. Generated from
# hmmapf_ros/ros/node_parameters.py (python -m hmmapf_ros.ros.parameters --write); a test keeps
# the two equal.
/**:
  ros__parameters:
    # The camera this node serves: it reads <camera>/image_raw (or image_raw/compressed) and
    # <camera>/camera_info and publishes <camera>/hmmapf/silhouette and <camera>/hmmapf/edges
    # (32FC1, the evidence resolution) with <camera>/hmmapf/evidence_camera_info (the
    # calibration scaled to it). (read-only)
    camera: 'cam0'
    # "auto": raw images if the camera publishes them, else compressed; or "raw" or
    # "compressed". One of: auto, raw, compressed. (read-only)
    image_transport: 'auto'
    # Image resize factor for the evidence maps (camera model scales with it). Range [0.05,
    # 1.0]. (read-only)
    evidence_scale: 0.5
    # Frames per camera that train its background model before tracking. Range [1, 100000].
    # (read-only)
    background_frames: 30
    # Decode compressed frames at the reduced size the evidence maps allow (a power of 2
    # dividing the image, e.g. 1/2 for evidence_scale 0.5): cheaper than decoding in full and
    # resizing. (read-only)
    decode_reduced: true
    # Largest stamp spread within one synchronised set (s). Range [0.0, 1.0].
    sync_slop_s: 0.005
    # Consecutive messages of one stream at a new time base that make a jump in time (most of
    # the streams at it make one sooner); fewer are stray stamps, dropped and counted in
    # /diagnostics (stamp_outliers). A message stamped 0 is always refused (stamps_refused).
    # Range [1, 100]. (read-only)
    sync_jump_confirm_messages: 3
