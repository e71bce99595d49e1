"""What each node declares: its parameters as fields of the settings dataclasses.

:data:`TRACKER_PARAMETERS`, :data:`PLAYER_PARAMETERS` and :data:`RECORDER_PARAMETERS` list
every parameter of the three nodes (:class:`hmmapf_ros.ros.parameters.ParameterSpec`): the
tracker's go into :class:`TrackerNodeSettings` (what only the node needs),
:class:`hmmapf_ros.tracking.live.LiveSettings` (the filter, weighting, evidence and live tracker),
:class:`hmmapf_ros.tracking.scheduler.QueueSettings` and
:class:`hmmapf_ros.ros.sync.SyncSettings`; the player's into
:class:`hmmapf_ros.bags.playback.PlayerSettings`; the recorder's into
:class:`hmmapf_ros.bags.recording.RecorderSettings`. ``config/<node>.yaml`` is generated from
them (``python -m hmmapf_ros.ros.parameters --write``).
"""

from dataclasses import dataclass
import math
from pathlib import Path

import numpy as np

from hmmapf_ros.bags.playback import PlayerSettings, STAMP_MODES
from hmmapf_ros.bags.recording import RecorderSettings
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.filters.apf import FILTER_KINDS
from hmmapf_ros.tracking.live import LiveSettings
from hmmapf_ros.ros.parameters import ParameterSpec
from hmmapf_ros.tracking.scheduler import QueueSettings
from hmmapf_ros.ros.sync import SyncSettings
from hmmapf_ros.tracking import LIMIT_MODES
from hmmapf_ros.tracking.adaptation import ADAPTATION_MODES
from hmmapf_ros.tracking.body_adaptation import BODY_ADAPTATION_MODES

TRANSPORTS = ('auto', 'raw', 'compressed')
INFO_PAIRINGS = ('stamp', 'arrival')
INPUT_MODES = ('images', 'evidence')
#: What an ``evidence`` node publishes for its camera (relative to ``<camera>/``), and what a
#: tracker with ``input_mode: evidence`` reads.
SILHOUETTE_TOPIC = 'hmmapf/silhouette'
EDGES_TOPIC = 'hmmapf/edges'
EVIDENCE_INFO_TOPIC = 'hmmapf/evidence_camera_info'
INIT_MODES = ('auto', 'ground_truth', 'pose')
#: The ``frame_prefix`` that stands for the node's namespace (:func:`resolve_frame_prefix`).
NAMESPACE_PREFIX = 'auto'


def resolve_frame_prefix(frame_prefix, namespace):
    """The prefix of the body's frames: ``frame_prefix``, or from the namespace if 'auto'.

    Parameters
    ----------
    frame_prefix : str
        The ``frame_prefix`` parameter: :data:`NAMESPACE_PREFIX` ('auto'), '' (no prefix) or
        the prefix itself (e.g. 'left/').
    namespace : str
        The node's namespace, e.g. '/', '/left' or '/rig/left'.

    Returns
    -------
    str
        'auto' under '/' gives '', under '/rig/left' 'rig/left/': two trackers in their own
        namespaces publish disjoint frames.
    """
    if frame_prefix != NAMESPACE_PREFIX:
        return frame_prefix
    namespace = namespace.strip('/')
    return f'{namespace}/' if namespace else ''


def check_node_name(name):
    """Raise ConfigError unless ``name`` is a node name, relative or absolute ('' = none)."""
    tokens = (name[1:] if name.startswith('/') else name).split('/')
    if name and not all(_is_token(t) for t in tokens):
        raise ConfigError(f'robot_state_publisher must name a node (tokens of a letter, then '
                          f'letters, digits or _, joined by /, absolute or relative), got '
                          f'{name!r}')


def _is_token(token):
    return bool(token) and token[0].isalpha() and all(c.isalnum() or c == '_' for c in token)


def check_camera_names(names):
    """Raise ConfigError unless ``names`` are distinct relative ROS names (at least one).

    A name is one or more tokens (a letter, then letters, digits or _) joined by '/', so a
    camera's topics ``<name>/image_raw``, ... resolve in the node's namespace:
    ``rig/left`` -> ``rig/left/image_raw``.
    """
    names = list(names)
    if not names:
        raise ConfigError('cameras must name at least one camera')
    if len(set(names)) != len(names):
        raise ConfigError(f'cameras must be distinct, got {names}')
    bad = [n for n in names if not isinstance(n, str) or not all(
        _is_token(t) for t in n.split('/'))]
    if bad:
        raise ConfigError(f'camera names must be relative ROS names: tokens of a letter, then '
                          f'letters, digits or _, joined by / (e.g. rig/left): {bad}')


@dataclass(frozen=True)
class TrackerNodeSettings:
    """What the tracker node needs beyond the live tracker's settings (its parameters).

    Attributes
    ----------
    cameras : tuple of str
    image_transport : {'auto', 'raw', 'compressed'}
    calibration_file, model_file, body_shape_file : str
        Paths ('' = none: the topics, the shipped unknown-subject model, the default shape).
    init_mode : {'auto', 'ground_truth', 'pose'}
    initial_pose : tuple of 31 float
    camera_timeout_s : float
    publish_visualization, publish_debug_images : bool
    visualization_rate_hz : float
        The visual outputs (the MarkerArray and the debug images) of at most this many sets
        per second of the sets' stamps (:class:`hmmapf_ros.ros.sync.StampRate`); 0: of every
        set. Each costs more than the other outputs, and a viewer needs far fewer than the
        cameras' 30-60 per second.
    moving_cameras : bool
        The cameras move (e.g. on a robot): their extrinsics also come from /tf, of which the
        node keeps only the transforms on the way from each camera's optical frame to the
        world. Off, the node reads /tf_static only and does not take in the /tf stream (the
        body's own 25 frames of every set among it).
    diagnostics_period_s : float
    seed : int
    frame_prefix : str
        Put before every link name of the body's URDF (``robot_description``) and every frame
        the tracker broadcasts, e.g. 'left/'; 'auto': the node's namespace
        (:func:`resolve_frame_prefix`), '' at the root namespace.
    publish_tf : bool
        Broadcast the body's part and marker frames on /tf (ignored with
        ``robot_state_publisher``, which makes the body's TF instead).
    autostart : bool
        The managed (lifecycle) node configures and activates itself at start, as an
        unmanaged node would; off, it waits unconfigured for a lifecycle manager.
    robot_state_publisher : str
        A robot_state_publisher node (its name, resolved in the tracker's namespace): the
        tracker sets its ``robot_description`` parameter to the body's URDF (again when the
        body's size is estimated) and publishes neither ``robot_description`` nor /tf itself,
        so the body's TF comes from one source. '': none.
    world_frame : str
        The frame the cameras' poses are looked up in on TF (and the body is tracked in).
    camera_info_pairing : {'stamp', 'arrival'}
        'stamp': each image is synchronised with the camera_info of the same stamp (within
        the slop). 'arrival': only images are synchronised; each uses the latest camera_info
        of its camera, for drivers that stamp the two differently.
    relearn_background_on_jump : bool
        After a jump in time (a bag looped or replayed, a driver restarted), learn every
        camera's background anew from the next ``background_frames`` frames instead of keeping
        it: for inputs that start with the empty scene each time, so that a tracker started
        while a person was in view (and so learned a wrong background) comes back.
    input_mode : {'images', 'evidence'}
        'images': the tracker reads the cameras' images and computes their evidence itself.
        'evidence': it reads the silhouette and edge maps that one ``evidence`` node per
        camera publishes (``<cam>/hmmapf/silhouette``, ``edges``, ``evidence_camera_info``)
        and only filters.
    """

    cameras: tuple = ('cam0', 'cam1')
    image_transport: str = 'auto'
    calibration_file: str = ''
    model_file: str = ''
    body_shape_file: str = ''
    init_mode: str = 'auto'
    initial_pose: tuple = (0.0,) * 31
    camera_timeout_s: float = 1.0
    publish_visualization: bool = True
    publish_debug_images: bool = False
    visualization_rate_hz: float = 15.0
    moving_cameras: bool = False
    diagnostics_period_s: float = 1.0
    seed: int = 0
    frame_prefix: str = NAMESPACE_PREFIX
    publish_tf: bool = True
    robot_state_publisher: str = ''
    autostart: bool = True
    world_frame: str = 'world'
    camera_info_pairing: str = 'stamp'
    input_mode: str = 'images'
    relearn_background_on_jump: bool = False

    def __post_init__(self):
        object.__setattr__(self, 'cameras', tuple(self.cameras))
        object.__setattr__(self, 'initial_pose', tuple(float(v) for v in self.initial_pose))
        check_camera_names(self.cameras)
        if self.image_transport not in TRANSPORTS:
            raise ConfigError(f'image_transport must be one of {list(TRANSPORTS)}, got '
                              f'{self.image_transport!r}')
        if self.input_mode not in INPUT_MODES:
            raise ConfigError(f'input_mode must be one of {list(INPUT_MODES)}, got '
                              f'{self.input_mode!r}')
        if self.camera_info_pairing not in INFO_PAIRINGS:
            raise ConfigError(f'camera_info_pairing must be one of {list(INFO_PAIRINGS)}, got '
                              f'{self.camera_info_pairing!r}')
        if self.init_mode not in INIT_MODES:
            raise ConfigError(f'init_mode must be one of {list(INIT_MODES)}, got '
                              f'{self.init_mode!r}')
        pose = np.asarray(self.initial_pose, dtype=float)
        if pose.shape != (31,) or not np.all(np.isfinite(pose)):
            raise ConfigError(f'initial_pose must be 31 finite numbers, got {len(pose)} values')
        for name in ('calibration_file', 'model_file', 'body_shape_file'):
            value = getattr(self, name)
            if value and not Path(value).is_file():
                raise ConfigError(f'{name}: no such file {value!r}')
        for name in ('camera_timeout_s', 'diagnostics_period_s'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value) or value <= 0:
                raise ConfigError(f'{name} must be a finite number > 0, got {value!r}')
        rate = self.visualization_rate_hz
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or \
                not math.isfinite(rate) or rate < 0:
            raise ConfigError(f'visualization_rate_hz must be a finite number >= 0, got '
                              f'{rate!r}')
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f'seed must be an integer >= 0, got {self.seed!r}')
        if not isinstance(self.world_frame, str) or not self.world_frame.strip('/') or \
                any(c.isspace() for c in self.world_frame):
            raise ConfigError(f'world_frame must name a frame, got {self.world_frame!r}')
        if not isinstance(self.frame_prefix, str) or any(c.isspace() for c in self.frame_prefix):
            raise ConfigError(f'frame_prefix must be a string without spaces, got '
                              f'{self.frame_prefix!r}')
        if not isinstance(self.robot_state_publisher, str):
            raise ConfigError(f'robot_state_publisher must be a node name, got '
                              f'{self.robot_state_publisher!r}')
        check_node_name(self.robot_state_publisher)


@dataclass(frozen=True)
class EvidenceNodeSettings:
    """What the ``evidence`` node needs beyond the evidence settings (its parameters).

    Attributes
    ----------
    camera : str
        The one camera it serves: it reads ``<camera>/image_raw`` (or ``/compressed``) and
        ``<camera>/camera_info`` and publishes ``<camera>/hmmapf/silhouette``,
        ``<camera>/hmmapf/edges`` and ``<camera>/hmmapf/evidence_camera_info``.
    image_transport : {'auto', 'raw', 'compressed'}
    """

    camera: str = 'cam0'
    image_transport: str = 'auto'

    def __post_init__(self):
        check_camera_names([self.camera])
        if self.image_transport not in TRANSPORTS:
            raise ConfigError(f'image_transport must be one of {list(TRANSPORTS)}, got '
                              f'{self.image_transport!r}')


def _tracker(name, path, description, **kw):
    return ParameterSpec(name, TrackerNodeSettings, path, description, **kw)


def _live(name, path, description, **kw):
    return ParameterSpec(name, LiveSettings, path, description, **kw)


TRACKER_PARAMETERS = (
    _tracker('cameras', 'cameras', 'Camera names, relative (e.g. cam0 or rig/left); topics '
             '<cam>/image_raw, <cam>/camera_info, <cam>/camera_pose in the node\'s namespace',
             array_type='string'),
    _tracker('image_transport', 'image_transport', "'raw' (sensor_msgs/Image on "
             "<cam>/image_raw), 'compressed' (sensor_msgs/CompressedImage on "
             "<cam>/image_raw/compressed) or 'auto' (the raw images if anyone publishes them, "
             "else the compressed ones; chosen per camera when its first publisher appears)",
             choices=TRANSPORTS),
    _tracker('calibration_file', 'calibration_file', "Rig YAML (hmmapf_ros/camera_rig) with "
             "every camera's pose and intrinsics; empty: each camera's pose from TF (world_frame "
             '-> its camera_info frame_id), else from its camera_pose topic'),
    _tracker('world_frame', 'world_frame', "The world frame: cameras' poses are looked up in "
             'it on /tf_static (and /tf with moving_cameras)'),
    _tracker('model_file', 'model_file', 'Activity model (.npz); empty: the shipped '
             'unknown-subject walking model'),
    _tracker('body_shape_file', 'body_shape_file', "Body shape YAML; empty: the shipped default "
             "shape, scaled to the person's size at automatic initialisation"),
    _live('filter', 'tracker.filter.kind', "'hmm_apf' (activity-guided) or 'apf' (standard "
          'APF)', choices=FILTER_KINDS),
    _live('n_particles', 'tracker.filter.n_particles', 'Particles per annealing layer (B)',
          range=(2, 20000)),
    _live('n_layers', 'tracker.filter.n_layers', 'Annealing layers (R)', range=(1, 20)),
    _live('survival_rate', 'tracker.filter.survival_rate', 'Target particle survival rate per '
          'layer (Eq. 7)', range=(0.05, 0.95)),
    _live('temperature', 'tracker.filter.temperature', 'HMM temperature rho_T (Eqs. 11-12)',
          range=(0.0, 0.99)),
    _live('crossover_rate', 'tracker.filter.crossover_rate', 'Fraction of particle pairs that '
          'swap a parameter group', range=(0.0, 1.0)),
    _live('noise_scale', 'tracker.filter.noise_scale', 'Multiplier of the learned diffusion '
          'noise P', range=(0.0, 10.0)),
    _live('use_edges', 'tracker.weighting.use_edges', 'Add the edge term to the silhouette term '
          '(Eq. 8)'),
    _live('gamma', 'tracker.weighting.gamma', 'Exponent of the foreground-ratio factor (Eq. 9); '
          '0 = standard weighting', range=(0.0, 50.0)),
    _live('follow_camera_count', 'tracker.weighting.follow_camera_count', 'With one camera, '
          'weigh with monocular_use_edges and monocular_gamma instead of use_edges and gamma '
          "(the paper's monocular weighting); false: use_edges and gamma whatever the rig"),
    _live('monocular_use_edges', 'tracker.weighting.monocular_use_edges', 'use_edges with one '
          'camera (follow_camera_count)'),
    _live('monocular_gamma', 'tracker.weighting.monocular_gamma', 'gamma with one camera '
          '(follow_camera_count)', range=(0.0, 50.0)),
    _live('weighting_threads', 'tracker.weighting.n_threads', 'Threads each layer\'s particles '
          'are weighed on (0: one per CPU the process may use); the result is the same for any '
          'count', range=(0, 64)),
    _live('use_limits', 'tracker.use_limits', "Joint limits in the weighting: 'auto' "
          "(known-subject models), 'on', 'off'", choices=LIMIT_MODES),
    _live('adapt_to_person', 'tracker.adaptation.mode', "Estimate the person's own mean pose "
          "while tracking: 'auto' (unknown-subject models), 'on', 'off'",
          choices=ADAPTATION_MODES),
    _live('adapt_body', 'tracker.body_adaptation.mode', "Refine the body's limb lengths and "
          "girths over each track's first seconds (Eq. 8 over its frames): 'auto' (when the "
          "size is estimated: no body_shape_file), 'on', 'off' (the default: it tracks worse "
          'than the size from the stature alone; docs/tracking.md)',
          choices=BODY_ADAPTATION_MODES),
    _live('crown_above_head_m', 'tracker.initialisation.crown_above_head_m', "How far a "
          "person's crown (the silhouettes' top) rises above the model's head top, metres at "
          "the default shape's size: the body's size is estimated from the stature with it "
          '(no body_shape_file)', range=(0.0, 0.3)),
    _live('reorient_after_deg', 'tracker.reorient_after_deg', "Seed the particles facing the "
          "walk again when the estimate's heading is this far from the walk's direction "
          '(degrees; 180: never)', range=(0.0, 180.0)),
    _live('mirror_fraction', 'tracker.mirror_fraction', 'Fraction of the particles replaced by '
          'their left-right mirror before each step (0: none)', range=(0.0, 0.5)),
    _live('evidence_scale', 'evidence.scale', 'Image resize factor for the evidence maps '
          '(camera model scales with it)', range=(0.05, 1.0)),
    _live('background_frames', 'background_frames', 'Frames per camera that train its '
          'background model before tracking', range=(1, 100000)),
    _live('evidence_threads', 'evidence_threads', 'Worker threads for per-camera evidence',
          range=(1, 32)),
    _live('decode_reduced', 'decode_reduced', 'Decode compressed frames at the reduced size the '
          'evidence maps allow (a power of 2 dividing the image, e.g. 1/2 for evidence_scale '
          '0.5): cheaper than decoding in full and resizing'),
    _tracker('init_mode', 'init_mode', "'auto' (from silhouettes), 'ground_truth' (from "
             "ground_truth/joint_states), 'pose' (from initial_pose)", choices=INIT_MODES),
    _tracker('initial_pose', 'initial_pose', 'The 31-DOF start pose for init_mode pose '
             '(radians, metres)', array_type='double'),
    ParameterSpec('max_wait_s', QueueSettings, 'max_wait_s', 'How long a complete set may wait '
                  'for the filter once a newer set has arrived, before it is dropped (s), so '
                  'that a burst of sets after a stall is caught up; a queue that stands (every '
                  'set waited more than a quarter of this for 0.2 s) is dropped to the newest '
                  'set at once. 0: always go on with the newest set', range=(0.0, 1.0),
                  read_only=False),
    ParameterSpec('sync_slop_s', SyncSettings, 'slop_s', 'Largest stamp spread within one '
                  'synchronised set (s)', range=(0.0, 1.0), read_only=False),
    ParameterSpec('sync_jump_back_s', SyncSettings, 'jump_back_s', 'A stream whose stamps go '
                  'back by more than this (s) has jumped back in time (a bag looped, a driver '
                  'restarted), once sync_jump_confirm_messages of its messages or most streams '
                  'agree; less far back, a message is late and refused', range=(0.01, 3600.0)),
    ParameterSpec('sync_jump_forward_s', SyncSettings, 'jump_forward_s', 'A stream whose stamps '
                  'go forward by more than this (s) has jumped forward in time (a clock set '
                  'forward, a stream back after a long silence), once sync_jump_confirm_messages '
                  'of its messages or most streams agree', range=(0.01, 86400.0)),
    ParameterSpec('sync_jump_confirm_messages', SyncSettings, 'jump_confirm_messages',
                  'Consecutive messages of one stream at a new time base that make a jump in '
                  'time (most of the streams at it make one sooner); fewer are stray stamps, '
                  'dropped and counted in /diagnostics (stamp_outliers). A message stamped 0 is '
                  'always refused (stamps_refused)', range=(1, 100)),
    _tracker('camera_timeout_s', 'camera_timeout_s', 'A camera silent for this long is left '
             'out until it returns (s)', range=(0.05, 600.0), read_only=False),
    _tracker('relearn_background_on_jump', 'relearn_background_on_jump', 'After a jump in '
             'time (a bag looped or replayed, a driver restarted) learn the background anew '
             'from the next background_frames frames instead of keeping it: for inputs that '
             'start with the empty scene each time, so that a tracker started while a person '
             'was in view comes back', read_only=False),
    _tracker('input_mode', 'input_mode', '"images": read the cameras\' images and compute '
             'their evidence here. "evidence": read the silhouette and edge maps of one '
             '`evidence` node per camera (<cam>/hmmapf/silhouette, edges, '
             'evidence_camera_info) and only filter; the evidence parameters are then the '
             "evidence nodes'", choices=INPUT_MODES),
    _tracker('camera_info_pairing', 'camera_info_pairing', '"stamp": each image pairs with '
             'the camera_info of the same stamp (within sync_slop_s; a camera whose camera_info '
             'is stamped further off is warned about, naming the offset, and its images take '
             'its latest camera_info from then on). "arrival": only the '
             'images are synchronised and each uses the latest camera_info of its camera, for '
             'drivers that stamp the two differently', choices=INFO_PAIRINGS),
    _tracker('publish_visualization', 'publish_visualization', 'Publish hmmapf/visualization '
             '(MarkerArray) while it has a subscriber', read_only=False),
    _tracker('publish_debug_images', 'publish_debug_images', 'Publish '
             'hmmapf/debug/<cam>/image with the model overlaid while it has a subscriber',
             read_only=False),
    _tracker('visualization_rate_hz', 'visualization_rate_hz', 'The visual outputs '
             '(hmmapf/visualization, hmmapf/debug/<cam>/image) of at most this many sets per '
             'second of their stamps; 0: of every set', range=(0.0, 1000.0), read_only=False),
    _tracker('moving_cameras', 'moving_cameras', 'The cameras move (e.g. on a robot): also '
             'take their extrinsics from /tf (only the transforms between their optical frames '
             'and world_frame). Off: from /tf_static only, and /tf is not subscribed to'),
    _tracker('diagnostics_period_s', 'diagnostics_period_s', 'Period of /diagnostics (s)',
             range=(0.1, 60.0)),
    _tracker('seed', 'seed', "Seed of the filter's random generator", range=(0, 2**31 - 1)),
    _tracker('frame_prefix', 'frame_prefix', "Prefix of the link names of the body's URDF, "
             "published on robot_description, and of the frames on /tf (e.g. left/); 'auto': "
             "the node's namespace (left/ under /left, none under /); '': none"),
    _tracker('publish_tf', 'publish_tf', "Broadcast the body's part and marker frames on /tf "
             '(world -> <frame_prefix>pelvis, ...); ignored with robot_state_publisher, which '
             'publishes them from robot_description and hmmapf/joint_states', read_only=False),
    _tracker('autostart', 'autostart', 'Configure and activate at start (the tracker is a '
             'lifecycle node); false: wait unconfigured for change_state (configure loads the '
             'model and calibration, activate subscribes to the inputs)'),
    _tracker('robot_state_publisher', 'robot_state_publisher', 'A robot_state_publisher node '
             "(name, resolved in this node's namespace) whose robot_description parameter the "
             "tracker sets to the body's URDF, again when the body's size is estimated; the "
             "tracker then publishes neither robot_description nor /tf. '': none"),
)


def _player(name, description, **kw):
    return ParameterSpec(name, PlayerSettings, name, description, **kw)


PLAYER_PARAMETERS = (
    _player('bag', 'Path of the rosbag2 bag to play: a bag directory (metadata.yaml + .mcap) '
            'or a bare .mcap file. A missing, truncated or corrupt bag, or a topic whose type '
            'is defined neither in the bag nor in ROS 2 Jazzy nor in hmmapf_ros: exit status 1',
            required=True),
    _player('rate', 'Playback speed factor: 2.0 plays twice as fast as recorded',
            range=(0.001, 1000.0)),
    _player('start_offset_s', "Start this many seconds after the bag's first message. The "
            'last message before that point of each transient-local topic '
            '(/<cam>/camera_pose, /dataset/description) is still published first',
            range=(0.0, 1e9)),
    _player('duration_s', 'Play this many seconds of the bag; 0 plays to the end',
            range=(0.0, 1e9)),
    _player('loop', 'Replay from start_offset_s after the end, until Ctrl-C (/clock jumps back '
            'each pass)'),
    _player('topics', 'Bag topics to play, by their names in the bag (before remap); [] plays '
            'all of them. Topics whose message type has no Python class here (its package is '
            'not installed) are skipped with a warning unless listed here, which makes them '
            'an error', array_type='string'),
    _player('remap', 'Topic renames, each "/from:=/to" (a bag topic to the topic it is '
            'published on), e.g. ["/cam0/image_raw:=/left/image_raw"]', array_type='string'),
    _player('stamp_mode', '"recorded": publish header stamps as recorded. "now": restamp the '
            'header.stamp of every message with a top-level std_msgs/Header to the current '
            'time, one new stamp per recorded stamp, so an image and its camera_info (and all '
            'cameras of one instant) still agree', choices=STAMP_MODES),
    _player('publish_clock', "Publish /clock (rosgraph_msgs/Clock, best effort) with the bag's "
            'log time, for nodes with use_sim_time. The clock follows the bag even with '
            'stamp_mode "now"'),
    _player('wait_for_subscribers_s', 'Before playing, wait up to this many seconds for at '
            'least one subscriber on every image topic (sensor_msgs/Image or CompressedImage), '
            'so that a subscriber started together with the player loses no frames; 0 does '
            'not wait', range=(0.0, 3600.0)),
    _player('wait_for_topics', 'Other published topics (after remapping) that must also have a '
            'subscriber before playing (waited for with wait_for_subscribers_s), e.g. a '
            "recorder's /ground_truth/markers", array_type='string'),
    _player('skip_corrupt', 'A chunk of the bag that fails its CRC: false stops with exit '
            'status 1 naming its byte offset, log time and topics; true skips it with that '
            'warning and plays the rest'),
    _player('max_gap_s', 'Report every recorded stretch of at least this many seconds without '
            'a message before playing, and say so when waiting through one; 0 reports none',
            range=(0.0, 1e9)),
    _player('skip_gaps', 'Play on at once across the gaps of max_gap_s or more instead of '
            'waiting them out (/clock still jumps by the gap)'),
    _player('pace_on_topic', 'A topic that answers each set of images, e.g. /hmmapf/estimate '
            '(stamped with its input set): publish the next set only once a message stamped '
            'at or after the previous set has come on it, or after pace_timeout_s, so that '
            "every set is processed whatever the machine's speed; the time waited delays the "
            'rest of the bag. With rate 1000 the bag is played as fast as the answers come. '
            'The cameras are silent while the player waits: give the tracker a '
            'camera_timeout_s above the longest wait. "" plays with the recorded timing alone'),
    _player('pace_timeout_s', 'With pace_on_topic: the longest wait (s) for an answer before '
            'the next set is published anyway', range=(0.001, 3600.0)),
)

RECORDER_PARAMETERS = (
    ParameterSpec('out', RecorderSettings, 'out', 'The bag directory to create (must not '
                  'exist)', required=True),
    ParameterSpec('topics', RecorderSettings, 'topics', 'Topics to record: "/topic" (type from '
                  'the graph) or "/topic:pkg/msg/Type"', array_type='string', required=True),
    ParameterSpec('duration_s', RecorderSettings, 'duration_s', 'Seconds to record; 0 records '
                  'until interrupted', range=(0.0, 1e9)),
    ParameterSpec('flush_period_s', RecorderSettings, 'storage.flush_period_s', 'A chunk whose '
                  'first message is this many seconds old is written out and synced: a '
                  'recorder killed at any moment loses at most this (plus 0.1 s); 0 writes '
                  'chunks only when full', range=(0.0, 3600.0)),
    ParameterSpec('chunk_bytes', RecorderSettings, 'storage.chunk_bytes', 'Uncompressed bytes at '
                  'which a chunk is written out', range=(1024, 1 << 30)),
)

_BY_NAME = {spec.name: spec for spec in TRACKER_PARAMETERS}
EVIDENCE_PARAMETERS = (
    ParameterSpec('camera', EvidenceNodeSettings, 'camera', 'The camera this node serves: it '
                  'reads <camera>/image_raw (or image_raw/compressed) and <camera>/camera_info '
                  'and publishes <camera>/hmmapf/silhouette and <camera>/hmmapf/edges (32FC1, '
                  'the evidence resolution) with <camera>/hmmapf/evidence_camera_info (the '
                  'calibration scaled to it)'),
    ParameterSpec('image_transport', EvidenceNodeSettings, 'image_transport', '"auto": raw '
                  'images if the camera publishes them, else compressed; or "raw" or '
                  '"compressed"', choices=TRANSPORTS),
    *(_BY_NAME[name] for name in ('evidence_scale', 'background_frames', 'decode_reduced',
                                  'sync_slop_s', 'sync_jump_confirm_messages')),
)

_PREAMBLE = '''Parameters of the {node} node:
  ros2 run hmmapf_ros {node} --ros-args --params-file config/{node}.yaml{extra}
Every parameter the node declares, with its default value. The node refuses an out-of-range
or malformed value with a reason; (read-only) ones cannot change while it runs. Generated from
hmmapf_ros/ros/node_parameters.py (python -m hmmapf_ros.ros.parameters --write); a test keeps
the two equal.'''

NODE_TABLES = {
    'tracker': (TRACKER_PARAMETERS, _PREAMBLE.format(node='tracker', extra=''), 'tracker.yaml'),
    'player': (PLAYER_PARAMETERS, _PREAMBLE.format(node='player', extra=' -p bag:=PATH'),
               'player.yaml'),
    'recorder': (RECORDER_PARAMETERS, _PREAMBLE.format(
        node='recorder', extra=' -p out:=DIR -p topics:="[/a]"'), 'recorder.yaml'),
    'evidence': (EVIDENCE_PARAMETERS, _PREAMBLE.format(node='evidence', extra=' -p camera:=cam0'),
                 'evidence.yaml'),
}
