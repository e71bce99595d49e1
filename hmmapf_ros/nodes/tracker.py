"""The ``tracker`` node (``ros2 run hmmapf_ros tracker``): HMM-APF tracking from ROS topics.

Inputs per camera ``<cam>`` (docs/interfaces.md): ``/<cam>/image_raw`` (or
``/<cam>/image_raw/compressed``), ``/<cam>/camera_info`` and ``/<cam>/camera_pose`` (or a rig
calibration file). Images and camera_info are synchronised by header stamp
(:class:`hmmapf_ros.ros.sync.ApproximateTimeSynchronizer`); each complete set is handed to a
worker thread, which runs :class:`hmmapf_ros.live.LiveTracker` (background learning, evidence
in threads, one filter step) and publishes the outputs. The executor only takes messages in:
when the worker falls behind, it takes the newest complete set and counts the others as
dropped, so no stale frame is ever queued (parameter ``max_wait_s`` lets an overtaken set wait
that long before it counts as stale).

Outputs: ``/hmmapf/joint_states``, ``/hmmapf/markers``, ``/hmmapf/estimate``,
``/hmmapf/visualization``, ``/hmmapf/debug/<cam>/image`` (when enabled), ``/diagnostics``.
Every output is stamped with its input set's stamp.
"""

from collections import deque
from pathlib import Path
import gc
import signal
import sys
import threading
import time

import numpy as np

USAGE = """usage: ros2 run hmmapf_ros tracker [--ros-args --params-file config/tracker.yaml]

Tracks a walking person from synchronised, calibrated camera topics with the HMM-guided
annealed particle filter (or standard APF), publishing /hmmapf/joint_states, /hmmapf/markers,
/hmmapf/estimate, /hmmapf/visualization and /diagnostics. Parameters: config/tracker.yaml.
"""

DATA = Path(__file__).resolve().parents[1] / 'data'
GIL_SWITCH_INTERVAL_S = 0.001
STATUS_CODES = {'waiting_for_background': 0, 'no_person': 1, 'initialising': 2,
                'tracking': 3, 'lost': 4}
INIT_MODES = ('auto', 'ground_truth', 'pose')
TRANSPORTS = ('auto', 'raw', 'compressed')
# marker index pairs of the stick figure (hmmapf_ros.body.MARKER_NAMES order)
STICK_EDGES = ((0, 1), (0, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (1, 8), (8, 9),
               (9, 10), (1, 11), (11, 12), (12, 13), (0, 14))

# A queue of sets in which every set the worker took within this window had waited more than a
# quarter of max_wait_s is a standing queue (hmmapf_ros.ros.set_queue).
STANDING_WINDOW_S = 0.2

# name: (default, description, range (low, high) or choices, read_only)
PARAMETERS = {
    'cameras': (['cam0', 'cam1'], 'Camera names; topics /<cam>/image_raw, /<cam>/camera_info, '
                '/<cam>/camera_pose', None, True),
    'image_transport': ('auto', "'raw' (sensor_msgs/Image on /<cam>/image_raw), 'compressed' "
                        "(sensor_msgs/CompressedImage on /<cam>/image_raw/compressed) or 'auto' "
                        '(both: whichever a camera publishes)', TRANSPORTS, True),
    'calibration_file': ('', 'Rig YAML (hmmapf_ros/camera_rig) with every camera\'s pose and '
                         'intrinsics, for rigs without camera_pose topics; empty: use the '
                         'topics', None, True),
    'model_file': ('', 'Activity model (.npz); empty: the shipped unknown-subject walking model',
                   None, True),
    'body_shape_file': ('', 'Body shape YAML; empty: the shipped default shape, scaled to the '
                        "person's size at automatic initialisation", None, True),
    'filter': ('hmm_apf', "'hmm_apf' (activity-guided) or 'apf' (standard APF)",
               ('hmm_apf', 'apf'), True),
    'n_particles': (40, 'Particles per annealing layer (B)', (2, 20000), True),
    'n_layers': (5, 'Annealing layers (R)', (1, 20), True),
    'survival_rate': (0.5, 'Target particle survival rate per layer (Eq. 7)', (0.05, 0.95),
                      True),
    'temperature': (0.6, 'HMM temperature rho_T (Eqs. 11-12)', (0.0, 0.99), True),
    'crossover_rate': (0.5, 'Fraction of particle pairs that swap a parameter group',
                       (0.0, 1.0), True),
    'noise_scale': (1.0, 'Multiplier of the learned diffusion noise P', (0.0, 10.0), True),
    'use_edges': (True, 'Add the edge term to the silhouette term (Eq. 8)', None, True),
    'gamma': (0.0, 'Exponent of the foreground-ratio factor (Eq. 9); 0 = standard weighting',
              (0.0, 50.0), True),
    'use_limits': ('auto', "Joint limits in the weighting: 'auto' (known-subject models), "
                   "'on', 'off'", ('auto', 'on', 'off'), True),
    'evidence_scale': (0.5, 'Image resize factor for the evidence maps (camera model scales '
                       'with it)', (0.05, 1.0), True),
    'background_frames': (30, 'Frames per camera that train its background model before '
                          'tracking', (1, 100000), True),
    'evidence_threads': (2, 'Worker threads for per-camera evidence', (1, 32), True),
    'decode_reduced': (True, 'Decode compressed frames at the reduced size the evidence maps '
                       'allow (a power of 2 dividing the image, e.g. 1/2 for evidence_scale '
                       '0.5): cheaper than decoding in full and resizing', None, True),
    'init_mode': ('auto', "'auto' (from silhouettes), 'ground_truth' (from "
                  "/ground_truth/joint_states), 'pose' (from initial_pose)", INIT_MODES, True),
    'initial_pose': ([0.0] * 31, 'The 31-DOF start pose for init_mode pose (radians, metres)',
                     None, True),
    'max_wait_s': (0.1, 'How long a complete set may wait for the filter once a newer set '
                  'has arrived, before it is dropped (s), so that a burst of sets after a '
                  'stall is caught up; a queue that stands (every set waited more than a '
                  'quarter of this for 0.2 s) is dropped to the newest set at once. 0: always '
                  'go on with the newest set', (0.0, 1.0), False),
    'sync_slop_s': (0.005, 'Largest stamp spread within one synchronised set (s)', (0.0, 1.0),
                    False),
    'camera_timeout_s': (1.0, 'A camera silent for this long is left out until it returns (s)',
                         (0.05, 600.0), False),
    'publish_visualization': (True, 'Publish /hmmapf/visualization (MarkerArray) while it has '
                              'a subscriber', None, False),
    'publish_debug_images': (False, 'Publish /hmmapf/debug/<cam>/image with the model '
                             'overlaid while it has a subscriber', None, False),
    'diagnostics_period_s': (1.0, 'Period of /diagnostics (s)', (0.1, 60.0), True),
    'seed': (0, 'Seed of the filter\'s random generator', (0, 2**31 - 1), True),
}


def check_parameter(name, value):
    """Return why a parameter value is refused, or None if it is acceptable.

    Ranges and read-only flags are enforced by the parameter descriptors; this checks what they
    cannot express (choices, names, lengths, files).
    """
    spec = PARAMETERS.get(name)
    if spec is None:
        return None
    limits = spec[2]
    if isinstance(limits, tuple) and limits and isinstance(limits[0], str):
        if value not in limits:
            return f'{name} must be one of {list(limits)}, got {value!r}'
    if name == 'cameras':
        names = list(value)
        if not names:
            return 'cameras must name at least one camera'
        if len(set(names)) != len(names):
            return f'cameras must be distinct, got {names}'
        bad = [n for n in names if not n or not (n[0].isalpha() and
                                                 all(c.isalnum() or c == '_' for c in n))]
        if bad:
            return f'camera names must be valid ROS names (letter, then letters, digits, _): {bad}'
    if name == 'initial_pose':
        pose = np.asarray(list(value), dtype=float)
        if pose.shape != (31,) or not np.all(np.isfinite(pose)):
            return f'initial_pose must be 31 finite numbers, got {len(pose)} values'
    if name in ('calibration_file', 'model_file', 'body_shape_file') and value:
        if not Path(value).is_file():
            return f'{name}: no such file {value!r}'
    return None


def main(argv=None):
    """Run the tracker node; ``-h``/``--help`` prints the usage."""
    args = sys.argv if argv is None else [sys.argv[0]] + list(argv)
    if '-h' in args[1:] or '--help' in args[1:]:
        print(USAGE, end='')
        return 0
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    # The filter thread runs many short numpy calls holding the GIL; with the default 5 ms
    # switch interval the evidence threads and the executor wait for it in 5 ms slices.
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    # Each camera's evidence already has a thread of its own, beside the filter thread: OpenCV's
    # own worker threads would only contend for the same cores (measured on the 2-core
    # machine: one frame's extraction took 2.8 ms with OpenCV's 2 threads, 1.5 ms with 1).
    import cv2
    cv2.setNumThreads(1)
    try:
        rclpy.init(args=args)
    except Exception as error:  # noqa: BLE001 - malformed --ros-args: say so, no traceback
        print(f'tracker: {error}', file=sys.stderr)
        return 2
    node = None
    code = 0
    try:
        node = TrackerNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        # Everything allocated so far (modules, message classes, the model) lives as long as
        # the process: keep it out of the garbage collector's full passes, which otherwise
        # stop every thread for ~15 ms at a time (measured on the 2-core machine).
        gc.freeze()
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as error:
        print(f'tracker: {error}', file=sys.stderr)
        code = 2
    finally:
        # A second Ctrl-C must not interrupt the clean-up with a traceback.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if node is not None:
            node.stop()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


class StartupError(Exception):
    """The node cannot start: a parameter or file is unusable."""


def _make_node_class():
    """Define the node class (rclpy is imported only when the node runs)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import Point
    from rcl_interfaces.msg import (
        FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)
    from rclpy.exceptions import ParameterException
    from rclpy.node import Node
    from sensor_msgs.msg import CameraInfo, CompressedImage, Image, JointState
    from geometry_msgs.msg import PoseStamped
    from visualization_msgs.msg import Marker, MarkerArray

    from hmmapf_ros.activity.model_file import ActivityModel
    from hmmapf_ros.body import (
        BodyShape, CONE_NAMES, default_body_shape, DOF_NAMES, forward_kinematics, MARKER_NAMES)
    from hmmapf_ros.camera import matrix_to_quaternion
    from hmmapf_ros.errors import HmmapfError
    from hmmapf_ros.evidence import EvidenceSettings
    from hmmapf_ros.filters import FilterSettings
    from hmmapf_ros.filters.initialisation import InitialisationSettings
    from hmmapf_ros.likelihood import WeightingSettings
    from hmmapf_ros.live import CameraFrame, LiveSettings, LiveTracker
    from hmmapf_ros.msg import PoseEstimate
    from hmmapf_ros.render.cone_raster import draw_cone_outlines
    from hmmapf_ros.ros import conversions
    from hmmapf_ros.ros.qos import latched_qos, output_qos, sensor_qos
    from hmmapf_ros.ros.set_queue import SetQueue
    from hmmapf_ros.ros.sync import ApproximateTimeSynchronizer, SyncSettings, Throttle
    from hmmapf_ros.threads import name_native_thread
    from hmmapf_ros.tracking import TrackerSettings

    class TrackerNode(Node):
        """The tracker node (see the module docstring)."""

        def __init__(self):
            super().__init__('hmmapf_tracker')
            # Registered before declaring, so values from a params file are checked too.
            self.add_on_set_parameters_callback(self._on_set_parameters)
            try:
                for name, (default, description, limits, read_only) in PARAMETERS.items():
                    descriptor = ParameterDescriptor(description=description,
                                                     read_only=read_only)
                    if isinstance(limits, tuple) and limits and not isinstance(limits[0], str):
                        if isinstance(default, bool):
                            pass
                        elif isinstance(default, int):
                            descriptor.integer_range = [IntegerRange(
                                from_value=limits[0], to_value=limits[1], step=0)]
                        else:
                            descriptor.floating_point_range = [FloatingPointRange(
                                from_value=float(limits[0]), to_value=float(limits[1]),
                                step=0.0)]
                    if isinstance(limits, tuple) and limits and isinstance(limits[0], str):
                        descriptor.additional_constraints = f'one of {list(limits)}'
                    self.declare_parameter(name, default, descriptor)
            except (ParameterException, ValueError, TypeError) as error:
                raise StartupError(f'bad parameter: {error}') from None
            p = {name: self.get_parameter(name).value for name in PARAMETERS}
            self.p = p
            try:
                self._setup(p)
            except (HmmapfError, OSError) as error:
                raise StartupError(str(error)) from None

        # ------------------------------------------------------------------ setup
        def _on_set_parameters(self, parameters):
            for parameter in parameters:
                reason = check_parameter(parameter.name, parameter.value)
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
            for parameter in parameters:
                if hasattr(self, 'p') and parameter.name in self.p:
                    self.p[parameter.name] = parameter.value
                    if parameter.name == 'max_wait_s' and hasattr(self, '_queue'):
                        with self._condition:
                            self._queue.max_wait_s = float(parameter.value)
                    if parameter.name == 'sync_slop_s':
                        self._sync_dirty = True
            return SetParametersResult(successful=True)

        def _setup(self, p):
            self.cameras = list(p['cameras'])
            model_path = p['model_file'] or str(DATA / 'walk_unknown.npz')
            model = ActivityModel.load(model_path)
            shape = (BodyShape.from_yaml(p['body_shape_file']) if p['body_shape_file']
                     else default_body_shape())
            self.shape = shape
            tracker_settings = TrackerSettings(
                filter=FilterSettings(kind=p['filter'], n_particles=p['n_particles'],
                                      n_layers=p['n_layers'], survival_rate=p['survival_rate'],
                                      temperature=p['temperature'],
                                      crossover_rate=p['crossover_rate'],
                                      noise_scale=p['noise_scale']),
                weighting=WeightingSettings(use_edges=p['use_edges'], gamma=p['gamma']),
                use_limits=p['use_limits'],
                # no body shape given: estimate the person's size at automatic initialisation
                initialisation=InitialisationSettings(
                    estimate_body_scale=not p['body_shape_file']),
                # ground_truth mode waits for the set's ground truth, also after a loss
                auto_initialise=p['init_mode'] != 'ground_truth',
                auto_reinitialise=p['init_mode'] != 'ground_truth')
            settings = LiveSettings(background_frames=p['background_frames'],
                                    evidence_threads=p['evidence_threads'],
                                    decode_reduced=p['decode_reduced'],
                                    evidence=EvidenceSettings(scale=p['evidence_scale']),
                                    tracker=tracker_settings)
            self.live = LiveTracker(model, shape, settings, np.random.default_rng(p['seed']))
            self.initial_pose = np.asarray(p['initial_pose'], dtype=float)
            self.file_cameras = {}
            if p['calibration_file']:
                from hmmapf_ros.render.rig import load_rig
                rig = load_rig(p['calibration_file'])
                self.file_cameras = {c.name: c for c in rig.cameras}
                missing = [c for c in self.cameras if c not in self.file_cameras]
                if missing:
                    raise StartupError(f'calibration_file has no camera {missing}')

            self.poses = {}                 # camera -> latest PoseStamped
            self.camera_cache = {}          # camera -> (key, Camera)
            self.last_heard = {}            # camera -> monotonic time of the last image
            self.first_image = None         # monotonic time of the first image of any camera
            self.active = list(self.cameras)    # cameras in the synchroniser
            self._sync = None
            self._sync_dirty = True
            self.ground_truth = deque(maxlen=600)   # (stamp_ns, pose)
            self.throttle = Throttle(5.0)
            self.stats = {'sets': 0, 'processed': 0, 'errors': 0}
            self.in_times = deque(maxlen=300)
            self.out_times = deque(maxlen=300)
            self.latency_s = deque(maxlen=300)
            self.processing_s = deque(maxlen=300)
            self.last_status = 'waiting_for_background'
            self.last_ess = 0.0
            self.last_problem = ''

            sub_qos = sensor_qos()
            for cam in self.cameras:
                if p['image_transport'] in ('raw', 'auto'):
                    self.create_subscription(Image, f'/{cam}/image_raw',
                                             self._image_callback(cam), sub_qos)
                if p['image_transport'] in ('compressed', 'auto'):
                    self.create_subscription(CompressedImage, f'/{cam}/image_raw/compressed',
                                             self._image_callback(cam), sub_qos)
                self.create_subscription(CameraInfo, f'/{cam}/camera_info',
                                         self._info_callback(cam), sub_qos)
                self.create_subscription(PoseStamped, f'/{cam}/camera_pose',
                                         self._pose_callback(cam), latched_qos())
            if p['init_mode'] == 'ground_truth':
                self.create_subscription(JointState, '/ground_truth/joint_states',
                                         self._on_ground_truth, sub_qos)
            out = output_qos()
            self.pub_joints = self.create_publisher(JointState, '/hmmapf/joint_states', out)
            from hmmapf_ros.msg import MarkerSet
            self.pub_markers = self.create_publisher(MarkerSet, '/hmmapf/markers', out)
            self.pub_estimate = self.create_publisher(PoseEstimate, '/hmmapf/estimate', out)
            self.pub_vis = self.create_publisher(MarkerArray, '/hmmapf/visualization', out)
            self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', out)
            self.pub_debug = {cam: self.create_publisher(Image, f'/hmmapf/debug/{cam}/image',
                                                         out) for cam in self.cameras}
            self.create_timer(p['diagnostics_period_s'], self._publish_diagnostics)
            self.create_timer(0.25, self._update_active_cameras)

            # complete sets waiting for the evidence stage, and the drop rule
            self._queue = SetQueue(p['max_wait_s'], STANDING_WINDOW_S)
            self._prepared = None        # a set whose evidence runs or waits for the filter
            self._condition = threading.Condition()
            self._running = True
            self._worker = threading.Thread(target=self._work, name='tracker-worker',
                                            daemon=True)
            self._worker.start()
            self.get_logger().info(
                f'tracking {p["filter"]} {p["n_particles"]} x {p["n_layers"]} with cameras '
                f'{self.cameras} ({p["image_transport"]}); learning the background from '
                f'{p["background_frames"]} frames per camera')

        def stop(self):
            """Stop the worker thread and the evidence threads."""
            if not hasattr(self, '_condition'):
                return
            with self._condition:
                self._running = False
                self._condition.notify_all()
            self._worker.join(timeout=10.0)
            self.live.close()

        # ------------------------------------------------------------------ inputs
        def _warn(self, key, message):
            # One throttle per kind of problem: a different problem on the same camera is
            # logged at once, the same one at most every few seconds.
            key = (key, ''.join(c for c in message if not c.isdigit()))
            if self.throttle.ready(time.monotonic(), key):
                self.get_logger().warning(message)
            self.last_problem = message

        def _image_callback(self, cam):
            def callback(msg):
                self.last_heard[cam] = time.monotonic()
                if self.first_image is None:
                    self.first_image = self.last_heard[cam]
                if cam not in self.active:
                    self._update_active_cameras()     # back at once, not at the next tick
                self._add(cam, 'image', msg)
            return callback

        def _info_callback(self, cam):
            def callback(msg):
                self._add(cam, 'camera_info', msg)
            return callback

        def _pose_callback(self, cam):
            def callback(msg):
                if msg.header.frame_id not in ('world', ''):
                    self._warn(('frame', cam), f'{cam}/camera_pose is in frame '
                               f'{msg.header.frame_id!r}, expected "world": ignored')
                    return
                self.poses[cam] = msg
            return callback

        def _on_ground_truth(self, msg):
            try:
                pose = conversions.msg_to_joint_positions(msg)
            except HmmapfError as error:
                self._warn('gt', f'/ground_truth/joint_states unusable: {error}')
                return
            self.ground_truth.append((conversions.time_to_ns(msg.header.stamp), pose))

        def _add(self, cam, topic, msg):
            if self._sync_dirty:
                self._rebuild_sync()
            if self._sync is None or cam not in self.active:
                return
            stamp = conversions.time_to_ns(msg.header.stamp)
            synced = self._sync.add(cam, topic, stamp, msg)
            if synced is None:
                return
            self.stats['sets'] += 1
            self.in_times.append(time.monotonic())
            item = (synced, time.monotonic())
            with self._condition:
                self._queue.add(item, item[1], item[1])
                # If the evidence stage is free, start this set's evidence now, in the
                # evidence threads, while the worker may still be filtering the last set.
                self._start_next_evidence()
                self._condition.notify()

        def _start_next_evidence(self):
            # Called with the condition held: if no set's evidence is running or waiting for
            # the filter, start the oldest pending set's.
            while self._prepared is None and len(self._queue):
                item = self._queue.pop()
                self._prepared = self._guarded(self._prepare, item, item[0].stamp_ns)

        def _rebuild_sync(self):
            self._sync_dirty = False
            self._sync = (ApproximateTimeSynchronizer(
                self.active, ('image', 'camera_info'),
                SyncSettings(slop_s=self.p['sync_slop_s'])) if self.active else None)

        def _update_active_cameras(self):
            # Every camera starts active; one that has sent no image for camera_timeout_s (or
            # none since the first image of any camera) is left out until it publishes again.
            # Before any image arrives there is nothing to judge by.
            if self.first_image is None:
                return
            now = time.monotonic()
            timeout = self.p['camera_timeout_s']
            heard = [c for c in self.cameras
                     if now - self.last_heard.get(c, self.first_image) <= timeout]
            if heard != self.active:
                gone = sorted(set(self.active) - set(heard))
                back = sorted(set(heard) - set(self.active))
                if gone:
                    self.get_logger().warning(
                        f'camera(s) {gone} stopped publishing (nothing for {timeout} s): '
                        f'tracking with {heard or "no camera"}')
                if back:
                    self.get_logger().info(f'camera(s) {back} publishing again')
                self.active = heard
                self._sync_dirty = True
            elif self._sync is not None:
                diag = self._sync.diagnostics()
                if diag.missing or diag.lagging:
                    streams = ', '.join(f'/{c}/{t}' for c, t in diag.missing + diag.lagging)
                    last = {f'{s.camera}/{s.topic}': s.last_stamp_ns for s in diag.streams}
                    self._warn('sync', f'synchronised sets do not complete: missing or late '
                               f'{streams}; last stamps seen (ns): {last}')

        # ------------------------------------------------------------------ worker
        def _work(self):
            # Two-stage pipeline: a set's evidence (evidence threads) starts as soon as it
            # arrives if no other set's evidence is waiting to be filtered; the worker filters
            # and publishes. So the filter step of set n overlaps the evidence of set n + 1.
            # Sets that arrive meanwhile wait in the SetQueue, which drops those that a newer
            # set has overtaken once they are stale (max_wait_s, or at once while the queue
            # stands). If the prepared set is stale when the worker takes it and a newer one
            # waits, the worker is behind: it drops it and goes on with the oldest waiting set
            # (measured: filtering stale sets anyway doubled the median latency).
            name_native_thread()             # 'tracker-worker' in top -H and /proc
            while True:
                with self._condition:
                    while self._running and self._prepared is None:
                        self._condition.wait(timeout=0.5)
                    if not self._running:
                        return
                    current, self._prepared = self._prepared, None
                    now = time.monotonic()
                    while current is not None and self._queue.take_over(current[2], now):
                        item = self._queue.pop()
                        current = self._guarded(self._prepare, item, item[0].stamp_ns)
                    if current is not None:
                        self._queue.taken(current[2], now)
                    # The next set's evidence overlaps this set's filter step.
                    self._start_next_evidence()
                if current is not None:
                    self._guarded(self._finish, current, current[1].stamp_ns)

        def _guarded(self, step, item, stamp):
            """Run one pipeline step; a failure is counted and logged, never raised."""
            try:
                return step(item)
            except HmmapfError as error:
                self.stats['errors'] += 1
                self._warn('process', f'set at {stamp} ns skipped: {error}')
            except Exception as error:  # noqa: BLE001 - the node must keep running
                self.stats['errors'] += 1
                self._warn('process', f'set at {stamp} ns failed: '
                           f'{type(error).__name__}: {error}')
            return None

        def _camera(self, cam, info):
            if cam in self.file_cameras:
                return self.file_cameras[cam]
            pose = self.poses.get(cam)
            if pose is None:
                self._warn(('pose', cam), f'no /{cam}/camera_pose yet (transient local): '
                           f'{cam} is left out until it arrives')
                return None
            key = (tuple(info.k), tuple(info.d), info.width, info.height,
                   pose.pose.position.x, pose.pose.position.y, pose.pose.position.z,
                   pose.pose.orientation.x, pose.pose.orientation.y, pose.pose.orientation.z,
                   pose.pose.orientation.w)
            cached = self.camera_cache.get(cam)
            if cached is None or cached[0] != key:
                cached = (key, conversions.camera_from_messages(cam, info, pose))
                self.camera_cache[cam] = cached
            return cached[1]

        @staticmethod
        def _decoder(msg):
            # A compressed frame is decoded at the reduced size the evidence allows; a raw one
            # comes whole (the extractor resizes it).
            if isinstance(msg, CompressedImage):
                return lambda reduction: (
                    conversions.compressed_to_image(msg, 'rgb8', reduction), 'rgb8', reduction)
            return lambda reduction: (conversions.msg_to_image(msg), msg.encoding, 1)

        def _prepare(self, item):
            """Build the set's camera frames and start their evidence; None if none usable."""
            synced, received = item
            frames, messages = [], {}
            for cam in self.active:
                if cam not in synced.items:
                    continue
                items = synced.items[cam]
                try:
                    camera = self._camera(cam, items['camera_info'])
                except HmmapfError as error:
                    self._warn(('input', cam), f'{cam}: frame at {synced.stamp_ns} ns '
                               f'skipped: {error}')
                    continue
                if camera is None:
                    continue
                frames.append(CameraFrame(camera, None, None, synced.stamp_ns,
                                          decode=self._decoder(items['image'])))
                messages[cam] = (items['image'], camera)
            if not frames:
                return None
            return self.live.prepare(frames), synced, received, messages

        def _finish(self, item):
            """Run the filter step of a prepared set and publish its outputs."""
            prepared, synced, received, messages = item
            initial = self._initial_pose(synced.stamp_ns)
            result = self.live.finish(prepared, initial_pose=initial)
            for cam, problem in result.problems:
                self._warn(('input', cam), f'{cam}: frame at {synced.stamp_ns} ns skipped: '
                           f'{problem}')
            self._publish(result, synced.stamp_ns, messages)
            now = time.monotonic()
            self.stats['processed'] += 1
            self.out_times.append(now)
            self.processing_s.append(now - received)
            self.latency_s.append(self.get_clock().now().nanoseconds * 1e-9
                                  - synced.stamp_ns * 1e-9)
            self.last_status = result.status

        def _initial_pose(self, stamp_ns):
            tracker = self.live.tracker
            if tracker.filter.initialised:
                return None
            mode = self.p['init_mode']
            if mode == 'pose':
                return self.initial_pose
            if mode == 'ground_truth' and self.last_status != 'waiting_for_background':
                for stamp, pose in reversed(self.ground_truth):
                    if abs(stamp - stamp_ns) <= max(int(self.p['sync_slop_s'] * 1e9), 1):
                        return pose
                if self.ground_truth:   # empty-room frames come before any ground truth
                    self._warn('gt', f'no /ground_truth/joint_states at {stamp_ns} ns to '
                               f'initialise from yet')
            return None

        # ------------------------------------------------------------------ outputs
        def _publish(self, result, stamp_ns, images):
            frame = result.frame
            estimate = None if frame is None else frame.estimate
            msg = PoseEstimate()
            msg.header = conversions.make_header(stamp_ns, 'world')
            msg.status = STATUS_CODES[result.status]
            msg.reinitialisations = 0 if frame is None else frame.reinitialisations
            fs = self.live.settings.tracker.filter
            msg.filter, msg.n_particles, msg.n_layers = fs.kind, fs.n_particles, fs.n_layers
            msg.n_cameras = len(result.cameras_used)
            timing = dict(result.timing_s)
            if estimate is not None:
                msg.joint_names = list(DOF_NAMES)
                msg.joint_positions = estimate.mean_pose.tolist()
                msg.best_joint_positions = estimate.best_pose.tolist()
                msg.markers = conversions.markers_to_msg(MARKER_NAMES, estimate.mean_markers,
                                                         stamp_ns)
                msg.best_markers = conversions.markers_to_msg(MARKER_NAMES,
                                                              estimate.best_markers, stamp_ns)
                msg.effective_sample_size = estimate.effective_sample_size
                msg.best_log_weight = float(estimate.best_log_weight)
                msg.mean_log_weight = float(estimate.mean_log_weight)
                msg.annealing_betas = estimate.betas.tolist()
                msg.hmm_state = int(estimate.hmm_state)
                timing.update({f'filter/{k}': v for k, v in estimate.timing_s.items()})
                self.last_ess = estimate.effective_sample_size
            else:
                msg.hmm_state = -1
            msg.timing_names = list(timing)
            msg.timing_s = [float(v) for v in timing.values()]
            self.pub_estimate.publish(msg)
            if estimate is None:
                return
            self.pub_joints.publish(conversions.joint_state_to_msg(estimate.mean_pose,
                                                                   stamp_ns))
            self.pub_markers.publish(msg.markers)
            # The visual outputs are built only for someone: they cost more than the others.
            shape = frame.shape or self.shape        # scaled when the body's size is estimated
            if self.p['publish_visualization'] and self.pub_vis.get_subscription_count() > 0:
                self.pub_vis.publish(self._visualization(estimate, shape, stamp_ns))
            if self.p['publish_debug_images']:
                for cam, (message, camera) in images.items():
                    if cam not in result.cameras_used or \
                            self.pub_debug[cam].get_subscription_count() == 0:
                        continue
                    image, encoding, _ = self._decoder(message)(1)    # full size
                    rgb = image if image.ndim == 3 else np.repeat(image[:, :, None], 3, axis=2)
                    if encoding == 'bgr8':
                        rgb = rgb[:, :, ::-1]
                    rgb = np.ascontiguousarray(rgb)
                    draw_cone_outlines(rgb, estimate.mean_pose, shape, camera,
                                       colour=(0, 255, 0), thickness=2)
                    self.pub_debug[cam].publish(conversions.image_to_msg(
                        rgb, 'rgb8', stamp_ns, f'{cam}_optical'))

        def _visualization(self, estimate, shape, stamp_ns):
            header = conversions.make_header(stamp_ns, 'world')
            geometry = forward_kinematics(estimate.mean_pose, shape)
            lengths = shape.cone_axis_lengths_m
            out = MarkerArray()
            for i, name in enumerate(CONE_NAMES):
                m = Marker(header=header, ns='hmmapf_cones', id=i, type=Marker.CYLINDER,
                           action=Marker.ADD)
                rotation = geometry.R_world_part[0, i]
                centre = geometry.t_world_part[0, i] + rotation[:, 2] * (0.5 * lengths[i])
                m.pose.position.x, m.pose.position.y, m.pose.position.z = map(float, centre)
                q = matrix_to_quaternion(rotation)
                (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
                 m.pose.orientation.w) = map(float, q)
                radius = float(np.mean(shape.radii_m[i]))
                m.scale.x = 2 * radius * float(shape.scales[i, 0])
                m.scale.y = 2 * radius * float(shape.scales[i, 1])
                m.scale.z = abs(float(lengths[i]))
                m.color.r, m.color.g, m.color.b, m.color.a = 0.2, 0.6, 1.0, 0.6
                out.markers.append(m)
            stick = Marker(header=header, ns='hmmapf_skeleton', id=0, type=Marker.LINE_LIST,
                           action=Marker.ADD)
            stick.scale.x = 0.02
            stick.color.r, stick.color.g, stick.color.b, stick.color.a = 1.0, 0.8, 0.1, 1.0
            for a, b in STICK_EDGES:
                for index in (a, b):
                    x, y, z = map(float, estimate.mean_markers[index])
                    stick.points.append(Point(x=x, y=y, z=z))
            out.markers.append(stick)
            return out

        def _publish_diagnostics(self):
            now = time.monotonic()

            def rate(times):
                recent = [t for t in times if now - t <= 5.0]
                return (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 1 and \
                    recent[-1] > recent[0] else 0.0

            status = DiagnosticStatus(name='hmmapf_tracker: tracking',
                                      hardware_id='hmmapf_ros')
            in_rate, out_rate = rate(self.in_times), rate(self.out_times)
            latency = np.median(self.latency_s) if self.latency_s else float('nan')
            processing = np.median(self.processing_s) if self.processing_s else float('nan')
            level, message = DiagnosticStatus.OK, self.last_status
            if self.last_status in ('no_person', 'initialising', 'lost',
                                    'waiting_for_background'):
                level = DiagnosticStatus.WARN
            if len(self.active) < len(self.cameras):
                level = DiagnosticStatus.WARN
                message += f'; cameras missing: {sorted(set(self.cameras) - set(self.active))}'
            if self.last_heard and in_rate == 0.0 and now - max(self.last_heard.values()) < 2.0:
                level = DiagnosticStatus.ERROR
                message = 'images arrive but no synchronised set completes'
            if not self.last_heard:
                level, message = DiagnosticStatus.WARN, 'no images received yet'
            status.level, status.message = level, message
            values = {'input_rate_hz': f'{in_rate:.2f}', 'processing_rate_hz': f'{out_rate:.2f}',
                      'latency_ms': f'{latency * 1000:.1f}',
                      'processing_latency_ms': f'{processing * 1000:.1f}',
                      'sets': str(self.stats['sets']), 'processed': str(self.stats['processed']),
                      'dropped_sets': str(self._queue.dropped),
                      'errors': str(self.stats['errors']),
                      'effective_sample_size': f'{self.last_ess:.2f}',
                      'track_status': self.last_status,
                      'cameras_active': ','.join(self.active),
                      'last_problem': self.last_problem}
            status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
            array = DiagnosticArray()
            array.header.stamp = self.get_clock().now().to_msg()
            array.status = [status]
            self.pub_diag.publish(array)

    return TrackerNode


def TrackerNode():  # noqa: N802 - a factory that looks like the class it builds
    """Create the tracker node (rclpy must be initialised)."""
    return _make_node_class()()
