# Parameters of the tracker node:
#   ros2 run hmmapf_ros tracker --ros-args --params-file config/tracker.yaml
# Every parameter the node declares, with its default value. The node refuses an out-of-range
# or malformed value with a reason; (read-only) ones cannot change while it runs. Generated from
# hmmapf_ros/ros/node_parameters.py (python -m hmmapf_ros.ros.parameters --write); a test keeps
# the two equal.
/**:
  ros__parameters:
    # Camera names, relative (e.g. cam0 or rig/left); topics <cam>/image_raw,
    # <cam>/camera_info, <cam>/camera_pose in the node's namespace. (read-only)
    cameras: [cam0, cam1]
    # 'raw' (sensor_msgs/Image on <cam>/image_raw), 'compressed' (sensor_msgs/CompressedImage
    # on <cam>/image_raw/compressed) or 'auto' (the raw images if anyone publishes them, else
    # the compressed ones; chosen per camera when its first publisher appears). One of: auto,
    # raw, compressed. (read-only)
    image_transport: 'auto'
    # Rig YAML (hmmapf_ros/camera_rig) with every camera's pose and intrinsics; empty: each
    # camera's pose from TF (world_frame -> its camera_info frame_id), else from its
    # camera_pose topic. (read-only)
    calibration_file: ''
    # The world frame: cameras' poses are looked up in it on /tf_static (and /tf with
    # moving_cameras). (read-only)
    world_frame: 'world'
    # Activity model (.npz); empty: the shipped unknown-subject walking model. (read-only)
    model_file: ''
    # Body shape YAML; empty: the shipped default shape, scaled to the person's size at
    # automatic initialisation. (read-only)
    body_shape_file: ''
    # 'hmm_apf' (activity-guided) or 'apf' (standard APF). One of: hmm_apf, apf. (read-only)
    filter: 'hmm_apf'
    # Particles per annealing layer (B). Range [2, 20000]. (read-only)
    n_particles: 40
    # Annealing layers (R). Range [1, 20]. (read-only)
    n_layers: 5
    # Target particle survival rate per layer (Eq. 7). Range [0.05, 0.95]. (read-only)
    survival_rate: 0.5
    # HMM temperature rho_T (Eqs. 11-12). Range [0.0, 0.99]. (read-only)
    temperature: 0.6
    # Fraction of particle pairs that swap a parameter group. Range [0.0, 1.0]. (read-only)
    crossover_rate: 0.5
    # Multiplier of the learned diffusion noise P. Range [0.0, 10.0]. (read-only)
    noise_scale: 1.0
    # Add the edge term to the silhouette term (Eq. 8). (read-only)
    use_edges: true
    # Exponent of the foreground-ratio factor (Eq. 9); 0 = standard weighting. Range [0.0,
    # 50.0]. (read-only)
    gamma: 0.0
    # With one camera, weigh with monocular_use_edges and monocular_gamma instead of use_edges
    # and gamma (the paper's monocular weighting); false: use_edges and gamma whatever the
    # rig. (read-only)
    follow_camera_count: true
    # use_edges with one camera (follow_camera_count). (read-only)
    monocular_use_edges: false
    # gamma with one camera (follow_camera_count). Range [0.0, 50.0]. (read-only)
    monocular_gamma: 5.0
    # Threads each layer's particles are weighed on (0: one per CPU the process may use); the
    # result is the same for any count. Range [0, 64]. (read-only)
    weighting_threads: 0
    # Joint limits in the weighting: 'auto' (known-subject models), 'on', 'off'. One of: auto,
    # on, off. (read-only)
    use_limits: 'auto'
    # Estimate the person's own mean pose while tracking: 'auto' (unknown-subject models),
    # 'on', 'off'. One of: auto, on, off. (read-only)
    adapt_to_person: 'auto'
    # Refine the body's limb lengths and girths over each track's first seconds (Eq. 8 over
    # its frames): 'auto' (when the size is estimated: no body_shape_file), 'on', 'off' (the
    # default: it tracks worse than the size from the stature alone; docs/tracking.md). One
    # of: auto, on, off. (read-only)
    adapt_body: 'off'
    # How far a person's crown (the silhouettes' top) rises above the model's head top, metres
    # at the default shape's size: the body's size is estimated from the stature with it (no
    # body_shape_file). Range [0.0, 0.3]. (read-only)
    crown_above_head_m: 0.09
    # Seed the particles facing the walk again when the estimate's heading is this far from
    # the walk's direction (degrees; 180: never). Range [0.0, 180.0]. (read-only)
    reorient_after_deg: 40.0
    # Fraction of the particles replaced by their left-right mirror before each step (0:
    # none). Range [0.0, 0.5]. (read-only)
    mirror_fraction: 0.0
    # Image resize factor for the evidence maps (camera model scales with it). Range [0.05,
    # 1.0]. (read-only)
    evidence_scale: 0.5
    # Frames per camera that train its background model before tracking. Range [1, 100000].
    # (read-only)
    background_frames: 30
    # Worker threads for per-camera evidence. Range [1, 32]. (read-only)
    evidence_threads: 2
    # Decode compressed frames at the reduced size the evidence maps allow (a power of 2
    # dividing the image, e.g. 1/2 for evidence_scale 0.5): cheaper than decoding in full and
    # resizing. (read-only)
    decode_reduced: true
    # 'auto' (from silhouettes), 'ground_truth' (from ground_truth/joint_states), 'pose' (from
    # initial_pose). One of: auto, ground_truth, pose. (read-only)
    init_mode: 'auto'
    # The 31-DOF start pose for init_mode pose (radians, metres). (read-only)
    initial_pose: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # How long a complete set may wait for the filter once a newer set has arrived, before it
    # is dropped (s), so that a burst of sets after a stall is caught up; a queue that stands
    # (every set waited more than a quarter of this for 0.2 s) is dropped to the newest set at
    # once. 0: always go on with the newest set. Range [0.0, 1.0].
    max_wait_s: 0.1
    # Largest stamp spread within one synchronised set (s). Range [0.0, 1.0].
    sync_slop_s: 0.005
    # A stream whose stamps go back by more than this (s) has jumped back in time (a bag
    # looped, a driver restarted), once sync_jump_confirm_messages of its messages or most
    # streams agree; less far back, a message is late and refused. Range [0.01, 3600.0].
    # (read-only)
    sync_jump_back_s: 0.5
    # A stream whose stamps go forward by more than this (s) has jumped forward in time (a
    # clock set forward, a stream back after a long silence), once sync_jump_confirm_messages
    # of its messages or most streams agree. Range [0.01, 86400.0]. (read-only)
    sync_jump_forward_s: 10.0
    # Consecutive messages of one stream at a new time base that make a jump in time (most of
    # the streams at it make one sooner); fewer are stray stamps, dropped and counted in
    # /diagnostics (stamp_outliers). A message stamped 0 is always refused (stamps_refused).
    # Range [1, 100]. (read-only)
    sync_jump_confirm_messages: 3
    # A camera silent for this long is left out until it returns (s). Range [0.05, 600.0].
    camera_timeout_s: 1.0
    # After a jump in time (a bag looped or replayed, a driver restarted) learn the background
    # anew from the next background_frames frames instead of keeping it: for inputs that start
    # with the empty scene each time, so that a tracker started while a person was in view
    # comes back.
    relearn_background_on_jump: false
    # "images": read the cameras' images and compute their evidence here. "evidence": read the
    # silhouette and edge maps of one `evidence` node per camera (<cam>/hmmapf/silhouette,
    # edges, evidence_camera_info) and only filter; the evidence parameters are then the
    # evidence nodes'. One of: images, evidence. (read-only)
    input_mode: 'images'
    # "stamp": each image pairs with the camera_info of the same stamp (within sync_slop_s; a
    # camera whose camera_info is stamped further off is warned about, naming the offset, and
    # its images take its latest camera_info from then on). "arrival": only the images are
    # synchronised and each uses the latest camera_info of its camera, for drivers that stamp
    # the two differently. One of: stamp, arrival. (read-only)
    camera_info_pairing: 'stamp'
    # Publish hmmapf/visualization (MarkerArray) while it has a subscriber.
    publish_visualization: true
    # Publish hmmapf/debug/<cam>/image with the model overlaid while it has a subscriber.
    publish_debug_images: false
    # The visual outputs (hmmapf/visualization, hmmapf/debug/<cam>/image) of at most this many
    # sets per second of their stamps; 0: of every set. Range [0.0, 1000.0].
    visualization_rate_hz: 15.0
    # The cameras move (e.g. on a robot): also take their extrinsics from /tf (only the
    # transforms between their optical frames and world_frame). Off: from /tf_static only, and
    # /tf is not subscribed to. (read-only)
    moving_cameras: false
    # Period of /diagnostics (s). Range [0.1, 60.0]. (read-only)
    diagnostics_period_s: 1.0
    # Seed of the filter's random generator. Range [0, 2147483647]. (read-only)
    seed: 0
    # Prefix of the link names of the body's URDF, published on robot_description, and of the
    # frames on /tf (e.g. left/); 'auto': the node's namespace (left/ under /left, none under
    # /); '': none. (read-only)
    frame_prefix: 'auto'
    # Broadcast the body's part and marker frames on /tf (world -> <frame_prefix>pelvis, ...);
    # ignored with robot_state_publisher, which publishes them from robot_description and
    # hmmapf/joint_states.
    publish_tf: true
    # Configure and activate at start (the tracker is a lifecycle node); false: wait
    # unconfigured for change_state (configure loads the model and calibration, activate
    # subscribes to the inputs). (read-only)
    autostart: true
    # A robot_state_publisher node (name, resolved in this node's namespace) whose
    # robot_description parameter the tracker sets to the body's URDF, again when the body's
    # size is estimated; the tracker then publishes neither robot_description nor /tf. '':
    # none. (read-only)
    robot_state_publisher: ''
