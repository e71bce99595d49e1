"""The ``tracker`` node (``ros2 run hmmapf_ros tracker``): HMM-APF tracking from ROS topics.

Inputs per camera ``<cam>`` (docs/interfaces.md): ``/<cam>/image_raw`` (or
``/<cam>/image_raw/compressed``), ``/<cam>/camera_info`` and ``/<cam>/camera_pose`` (or a rig
calibration file). Images and camera_info are synchronised by header stamp
(:class:`hmmapf_ros.ros.sync.ApproximateTimeSynchronizer`); each complete set is handed to a
worker thread, which runs :class:`hmmapf_ros.tracking.live.LiveTracker` (background learning, evidence
in threads, one filter step) and publishes the outputs. The executor only takes messages in:
when the worker falls behind, it takes the newest complete set and counts the others as
dropped, so no stale frame is ever queued (parameter ``max_wait_s`` lets an overtaken set wait
that long before it counts as stale).

Outputs: ``/hmmapf/joint_states``, ``/hmmapf/markers``, ``/hmmapf/estimate``,
``/hmmapf/visualization``, ``/hmmapf/debug/<cam>/image`` (when enabled), ``/diagnostics``.
Every output is stamped with its input set's stamp.

A managed (lifecycle) node: configure loads, activate subscribes (``autostart`` does both at
start); ``~/reset`` forgets the track and background, ``~/initial_pose`` starts the track from
a pose (docs/interfaces.md).
"""

from collections import deque
from dataclasses import dataclass, replace
import gc
from pathlib import Path
import sys
import time

import cv2
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
from rcl_interfaces.srv import SetParameters
from rclpy.client import Client
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.service import Service
from rclpy.timer import Timer
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from hmmapf_ros.activity.model_file import ActivityModel
from hmmapf_ros.body import BodyShape, default_body_shape, forward_kinematics
from hmmapf_ros.body.urdf import body_urdf
from hmmapf_ros.camera import matrix_to_quaternion
from hmmapf_ros.camera.rig import load_rig
from hmmapf_ros.camera.transforms import TransformTree
from hmmapf_ros.errors import HmmapfError
from hmmapf_ros.msg import MarkerSet, PoseEstimate
from hmmapf_ros.nodes._startup import spin_node, StartupError, wants_help
from hmmapf_ros.ros import conversions, outputs
from hmmapf_ros.ros.node_parameters import (
    EDGES_TOPIC as EDGES, EVIDENCE_INFO_TOPIC as EVIDENCE_INFO, resolve_frame_prefix,
    SILHOUETTE_TOPIC as SILHOUETTE, TRACKER_PARAMETERS, TrackerNodeSettings)
from hmmapf_ros.ros.parameters import apply_values, declare, refusal, with_value
from hmmapf_ros.ros.qos import (
    camera_input_qos, latched_qos, output_qos, sensor_qos, tf_qos, tf_static_qos)
from hmmapf_ros.ros.sync import ApproximateTimeSynchronizer, StampOffsets, StampRate, \
    SyncSettings, Throttle
from hmmapf_ros.tracking import TrackStatus
from hmmapf_ros.evidence import CameraEvidence
from hmmapf_ros.tracking.live import CameraFrame, evidence_of_maps, LiveSettings, LiveTracker
from hmmapf_ros.tracking.scheduler import QueueSettings, TwoStagePipeline

USAGE = """usage: ros2 run hmmapf_ros tracker [--ros-args --params-file config/tracker.yaml]

Tracks a walking person from synchronised, calibrated camera topics with the HMM-guided
annealed particle filter (or standard APF), publishing /hmmapf/joint_states, /hmmapf/markers,
/hmmapf/estimate, /hmmapf/visualization and /diagnostics. Parameters: config/tracker.yaml.
"""


DATA = Path(__file__).resolve().parents[1] / 'data'
#: The clock of the node's housekeeping timers (transports, camera watchdog, hand-over).
STEADY = Clock(clock_type=ClockType.STEADY_TIME)
GIL_SWITCH_INTERVAL_S = 0.001


@dataclass(frozen=True)
class SetWork:
    """A synchronised set on its way through the pipeline.

    Attributes
    ----------
    evidence : object
        :meth:`LiveTracker.prepare`'s handle (the evidence running in its threads), or the
        SetEvidence of the evidence nodes' maps (``input_mode: evidence``).
    synced : hmmapf_ros.ros.sync.SyncedSet
    messages : dict
        camera -> (image message, Camera), for the debug overlay.
    time_jumps : int
        Jumps back in time seen when the set was prepared (a new one restarts the track).
    resets : int
        Resets asked for (``~/reset``, ``~/initial_pose``) when the set was prepared (a new
        one restarts the track).
    """

    evidence: object
    synced: object
    messages: dict
    time_jumps: int = 0
    resets: int = 0


class TrackerNode(LifecycleNode):
    """The tracker node (see the module docstring), a managed (lifecycle) node.

    configure loads the model, body shape and calibration and creates the outputs and the
    ``~/reset`` service; activate subscribes to the inputs (cameras, TF, ground truth,
    ``~/initial_pose``), so the node tracks; deactivate unsubscribes them; cleanup undoes
    configure. With ``autostart`` (the default) the node configures and activates itself at
    start, so ``ros2 run`` behaves as an unmanaged node; a configuration it cannot start with
    then ends the process (exit status 2), as before.
    """

    def __init__(self):
        super().__init__('hmmapf_tracker')
        self._configure_error = None
        self._inputs = []               # what activate creates, deactivate destroys
        self._configured = []           # what configure creates, cleanup destroys
        try:
            self.p = declare(self, TRACKER_PARAMETERS, on_set=self._check_new_value)
        except (ParameterException, ValueError, TypeError) as error:
            raise StartupError(f'bad parameter: {error}') from None
        if self.p['autostart']:
            self.trigger_configure()
            if self._configure_error is not None:
                raise StartupError(self._configure_error)
            self.trigger_activate()

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state):
        """Load the model, shape and calibration; create the outputs (not the inputs)."""
        self._configure_error = None
        try:
            self._setup(self.p)
        except (HmmapfError, OSError, StartupError) as error:
            self._configure_error = str(error)
            self.get_logger().error(f'configure failed: {error}')
            self._undo_setup()
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        """Subscribe to the inputs: the node tracks."""
        self._subscribe_inputs(self.p)
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state):
        """Unsubscribe the inputs: no new set enters (the ones in the pipeline finish)."""
        self._unsubscribe_inputs()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state):
        """Undo configure: stop the worker, forget the track and background, drop outputs."""
        self._undo_setup()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        self._unsubscribe_inputs()
        self.stop()
        return TransitionCallbackReturn.SUCCESS

    def _unsubscribe_inputs(self):
        for entity in self._inputs:
            if isinstance(entity, Timer):
                self.destroy_timer(entity)
            else:
                self.destroy_subscription(entity)
        self._inputs = []
        if hasattr(self, 'transports'):
            self.transports = {}        # auto: chosen again on the next activation

    def _undo_setup(self):
        self._unsubscribe_inputs()
        self.stop()
        for entity in self._configured:
            if isinstance(entity, Timer):
                self.destroy_timer(entity)
            elif isinstance(entity, Service):
                self.destroy_service(entity)
            elif isinstance(entity, Client):
                self.destroy_client(entity)
            else:
                self.destroy_publisher(entity)
        self._configured = []
        for name in ('settings', '_pipeline', 'live'):
            if hasattr(self, name):
                delattr(self, name)

    def _own(self, entity):
        self._configured.append(entity)
        return entity

    def _input(self, entity):
        self._inputs.append(entity)
        return entity

    # ------------------------------------------------------------------ setup
    def _check_new_value(self, spec, value):
        """Refuse what the settings refuse; apply a value the running node can change."""
        if not hasattr(self, 'settings'):
            # start-up, or not configured: configure (_setup) judges the values given
            if hasattr(self, 'p'):
                self.p[spec.name] = value
            return None
        reason = refusal(spec, value, self.settings[spec.root])
        if reason:
            return reason
        self.settings[spec.root] = with_value(self.settings[spec.root], spec.path, value)
        self.p[spec.name] = value
        if spec.name == 'max_wait_s':
            self._pipeline.set_max_wait(float(value))
        if spec.name == 'sync_slop_s':
            self._sync_dirty = True
        if spec.name == 'visualization_rate_hz':
            self._visual_rate = StampRate(float(value))
        return None

    def _setup(self, p):
        roots = (TrackerNodeSettings, LiveSettings, QueueSettings, SyncSettings)
        self.settings = {root: apply_values(root(), TRACKER_PARAMETERS, p) for root in roots}
        node = self.settings[TrackerNodeSettings]
        live = self.settings[LiveSettings]
        # No body shape given: estimate the person's size at automatic initialisation.
        # ground_truth mode waits for the set's ground truth, also after a loss.
        live = replace(live, tracker=replace(
            live.tracker,
            initialisation=replace(live.tracker.initialisation,
                                   estimate_body_scale=not node.body_shape_file),
            auto_initialise=node.init_mode != 'ground_truth',
            auto_reinitialise=node.init_mode != 'ground_truth'))
        self.cameras = list(node.cameras)
        model = ActivityModel.load(node.model_file or str(DATA / 'walk_unknown.npz'))
        shape = (BodyShape.from_yaml(node.body_shape_file) if node.body_shape_file
                 else default_body_shape())
        self.shape = shape
        self.live = LiveTracker(model, shape, live, np.random.default_rng(node.seed))
        self.initial_pose = np.asarray(node.initial_pose, dtype=float)
        self.file_cameras = {}
        if p['calibration_file']:
            rig = load_rig(p['calibration_file'])
            self.file_cameras = {c.name: c for c in rig.cameras}
            missing = [c for c in self.cameras if c not in self.file_cameras]
            if missing:
                raise StartupError(f'calibration_file has no camera {missing}')

        self.poses = {}                 # camera -> latest PoseStamped
        self._info_frames = {}          # camera -> frame_id of its last camera_info used
        self._arrival_cams = set()      # cameras paired by arrival: camera_info off its images
        self.camera_cache = {}          # camera -> (key, Camera)
        self.latest_info = {}           # camera -> CameraInfo (camera_info_pairing 'arrival')
        self._offsets = StampOffsets(0.0)
        self.last_heard = {}            # camera -> monotonic time of the last image
        self.first_image = None         # monotonic time of the first image of any camera
        self.active = list(self.cameras)    # cameras in the synchroniser
        self._sync = None
        self._sync_dirty = True
        self.ground_truth = deque(maxlen=600)   # (stamp_ns, pose)
        self.throttle = Throttle(5.0)
        self.stats = {'sets': 0, 'processed': 0, 'errors': 0, 'time_jumps': 0,
                      'stamps_refused': 0, 'stamp_outliers': 0}
        self._sync_jumps_seen = 0
        self._jumps_handled = 0
        self.in_times = deque(maxlen=300)
        self.out_times = deque(maxlen=300)
        self.latency_s = deque(maxlen=300)
        self.processing_s = deque(maxlen=300)
        self.publish_s = deque(maxlen=300)      # the publish path's CPU time per set
        self.published = {'visualizations': 0, 'debug_images': 0}
        self._visual_rate = StampRate(node.visualization_rate_hz)
        self.last_status = TrackStatus.WAITING_FOR_BACKGROUND
        self._markers_shown = False       # the MarkerArray figure is on screen
        self.last_ess = 0.0
        self.last_problem = ''

        self.transports = {}            # camera -> 'raw' or 'compressed', once subscribed
        self.evidence_input = node.input_mode == 'evidence'
        # Camera extrinsics may come from TF: the optical frames' poses in world_frame. /tf
        # only for moving cameras: it carries this node's own 26 body frames of every set.
        self.tf_tree = TransformTree()
        self._camera_frames = set()     # the optical frames looked up on TF
        self.frame_prefix = resolve_frame_prefix(node.frame_prefix, self.get_namespace())
        self._body_frames = outputs.BodyFrames(self.frame_prefix, node.world_frame)
        self._own_frames = frozenset(self._body_frames.names)
        self._body_markers = outputs.BodyMarkerArray(node.world_frame)
        out = output_qos()
        self.pub_joints = self._own(self.create_publisher(JointState, 'hmmapf/joint_states',
                                                          out))
        self.pub_markers = self._own(self.create_publisher(MarkerSet, 'hmmapf/markers', out))
        self.pub_estimate = self._own(self.create_publisher(PoseEstimate, 'hmmapf/estimate',
                                                            out))
        self.pub_vis = self._own(self.create_publisher(MarkerArray, 'hmmapf/visualization',
                                                       out))
        self.pub_diag = self._own(self.create_publisher(DiagnosticArray, '/diagnostics', out))
        # ~/reset: forget the track and every camera's background (learned anew from the next
        # background_frames frames); ~/initial_pose (an input) starts the track from a pose.
        self._resets = 0                # track resets asked for (the worker acts on them)
        self._resets_handled = 0
        self._given_pose = None         # from ~/initial_pose, until the filter starts from it
        self._own(self.create_service(Trigger, '~/reset', self._on_reset))
        # The body as a URDF for robot_state_publisher and RViz (sent again when the body's
        # size is estimated): latched on robot_description, or handed to robot_state_publisher
        # as its parameter, which then publishes robot_description and the body's TF itself.
        self._description_client = None
        self._description_pending = None        # URDF not yet accepted by the publisher
        self._description_call = None
        if node.robot_state_publisher:
            self._description_client = self._own(self.create_client(
                SetParameters, f'{node.robot_state_publisher}/set_parameters'))
            self._own(self.create_timer(0.5, self._hand_over_description, clock=STEADY))
        else:
            self.pub_description = self._own(self.create_publisher(
                String, 'robot_description', latched_qos()))
            self.pub_tf = self._own(self.create_publisher(TFMessage, '/tf', tf_qos()))
        self._described_shape = None
        self._describe(shape)
        self.pub_debug = {cam: self._own(self.create_publisher(
            Image, f'hmmapf/debug/{cam}/image', out)) for cam in self.cameras}
        self._own(self.create_timer(p['diagnostics_period_s'], self._publish_diagnostics))

        # evidence of set n + 1 overlapping the filter step of set n, and the drop rule
        self._pipeline = TwoStagePipeline(self._prepare, self._finish,
                                          self.settings[QueueSettings], self._on_failure)
        self.get_logger().info(
            f'tracking {p["filter"]} {p["n_particles"]} x {p["n_layers"]} with cameras '
            f'{self.cameras} ' + ('(evidence from the evidence nodes)' if self.evidence_input
                                  else f'({p["image_transport"]}); learning the background '
                                  f'from {p["background_frames"]} frames per camera'))

    def _subscribe_inputs(self, p):
        """Subscribe to every input (activate): cameras, TF, ground truth, ~/initial_pose."""
        # Best effort, so that reliable and best-effort (sensor-data) publishers both match;
        # qos_overrides.<topic>.subscription.* parameters can change it.
        camera_qos = camera_input_qos()
        overrides = QoSOverridingOptions.with_default_policies()
        for cam in self.cameras:
            if self.evidence_input:
                # One evidence node per camera publishes its maps and scaled calibration.
                for topic, kind, name in (('silhouette', Image, SILHOUETTE),
                                          ('edges', Image, EDGES),
                                          ('camera_info', CameraInfo, EVIDENCE_INFO)):
                    self._input(self.create_subscription(
                        kind, f'{cam}/{name}', self._evidence_callback(cam, topic), camera_qos,
                        qos_overriding_options=overrides))
            else:
                if p['image_transport'] != 'auto':
                    self._subscribe_images(cam, p['image_transport'])
                self._input(self.create_subscription(
                    CameraInfo, f'{cam}/camera_info', self._info_callback(cam), camera_qos,
                    qos_overriding_options=overrides))
            self._input(self.create_subscription(
                PoseStamped, f'{cam}/camera_pose', self._pose_callback(cam), latched_qos()))
        self._input(self.create_subscription(TFMessage, '/tf_static', self._on_tf_static,
                                             tf_static_qos()))
        if p['moving_cameras']:
            self._input(self.create_subscription(TFMessage, '/tf', self._on_tf, tf_qos()))
        if p['init_mode'] == 'ground_truth':
            self._input(self.create_subscription(JointState, 'ground_truth/joint_states',
                                                 self._on_ground_truth, sensor_qos()))
        self._input(self.create_subscription(JointState, '~/initial_pose',
                                             self._on_initial_pose, latched_qos()))
        # On the steady clock: with use_sim_time, ROS time stands still until a player sends
        # /clock, and a player waits for the image subscriptions these timers make.
        self._input(self.create_timer(0.25, self._update_active_cameras, clock=STEADY))
        if p['image_transport'] == 'auto' and not self.evidence_input:
            self._choose_transports()
            self._input(self.create_timer(0.25, self._choose_transports, clock=STEADY))

    def _on_reset(self, request, response):
        """~/reset: forget the track and every camera's background."""
        if not self.evidence_input:
            self.live.rig.forget_backgrounds()
        self._resets += 1
        self.ground_truth.clear()
        response.success = True
        response.message = ('track forgotten; ' + ('the evidence nodes keep their backgrounds'
                            if self.evidence_input else 'learning the background anew from the '
                            f'next {self.p["background_frames"]} frames of each camera'))
        self.get_logger().info(f'reset: {response.message}')
        return response

    def _on_initial_pose(self, msg):
        """~/initial_pose: the track starts again from this pose (31 JointState names)."""
        try:
            pose = conversions.msg_to_joint_positions(msg)
        except HmmapfError as error:
            self._warn('initial_pose', f'~/initial_pose ignored: {error}')
            return
        self._given_pose = pose
        self._resets += 1
        self.get_logger().info('initial pose received: the track starts again from it')

    def _describe(self, shape):
        if shape is self._described_shape:
            return
        urdf = body_urdf(shape, self.frame_prefix, world_frame=self.p['world_frame'])
        self._described_shape = shape
        if self._description_client is None:
            self.pub_description.publish(String(data=urdf))
        else:
            self._description_pending = urdf        # the executor's timer sends it

    def _hand_over_description(self):
        # Set robot_state_publisher's robot_description to the newest URDF, once its parameter
        # service is up; retried on this timer until it accepts.
        urdf, call = self._description_pending, self._description_call
        if urdf is None or (call is not None and not call.done()) or \
                not self._description_client.service_is_ready():
            return
        request = SetParameters.Request(parameters=[Parameter(
            'robot_description', Parameter.Type.STRING, urdf).to_parameter_msg()])
        self._description_call = self._description_client.call_async(request)
        self._description_call.add_done_callback(
            lambda future, sent=urdf: self._description_handed_over(future, sent))

    def _description_handed_over(self, future, urdf):
        target = self._description_client.srv_name
        try:
            result = future.result().results[0]
        except Exception as error:  # noqa: BLE001 - a failed call is retried, never fatal
            self._warn('description', f'{target}: robot_description not set: '
                       f'{type(error).__name__}: {error}')
            return
        if not result.successful:
            self._warn('description', f'{target} refused robot_description: {result.reason}')
        elif self._description_pending is urdf:
            self._description_pending = None
            self.get_logger().info(f'robot_description handed to {target}')

    def _subscribe_images(self, cam, transport):
        kind, topic = (Image, f'{cam}/image_raw') if transport == 'raw' else \
            (CompressedImage, f'{cam}/image_raw/compressed')
        self._input(self.create_subscription(
            kind, topic, self._image_callback(cam), camera_input_qos(),
            qos_overriding_options=QoSOverridingOptions.with_default_policies()))
        self.transports[cam] = transport

    def _choose_transports(self):
        # image_transport auto: subscribe to each camera's raw images if anyone publishes
        # them, else to its compressed images, once the first publisher of either is seen;
        # never both, so no frame arrives twice.
        for cam in self.cameras:
            if cam in self.transports:
                continue
            for transport, topic in (('raw', f'{cam}/image_raw'),
                                     ('compressed', f'{cam}/image_raw/compressed')):
                if self.count_publishers(self.resolve_topic_name(topic)) > 0:
                    self._subscribe_images(cam, transport)
                    self.get_logger().info(f'{cam}: receiving {transport} images '
                                           f'({self.resolve_topic_name(topic)})')
                    break

    def stop(self):
        """Stop the worker thread and the evidence threads (if configured)."""
        if hasattr(self, '_pipeline'):
            self._pipeline.stop()
        if hasattr(self, 'live'):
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

    def _evidence_callback(self, cam, topic):
        def callback(msg):
            if topic == 'silhouette':
                self.last_heard[cam] = time.monotonic()
                if self.first_image is None:
                    self.first_image = self.last_heard[cam]
                if cam not in self.active:
                    self._update_active_cameras()
            self._add(cam, topic, msg)
        return callback

    def _info_callback(self, cam):
        def callback(msg):
            if self.p['camera_info_pairing'] == 'arrival' or cam in self._arrival_cams:
                self.latest_info[cam] = msg
                return
            self._add(cam, 'camera_info', msg)
        return callback

    def _pose_callback(self, cam):
        def callback(msg):
            if msg.header.frame_id not in (self.p['world_frame'], ''):
                self._warn(('frame', cam), f'{cam}/camera_pose is in frame '
                           f'{msg.header.frame_id!r}, expected {self.p["world_frame"]!r}: '
                           f'ignored')
                return
            self.poses[cam] = msg
        return callback

    def _on_ground_truth(self, msg):
        try:
            pose = conversions.msg_to_joint_positions(msg)
        except HmmapfError as error:
            self._warn('gt', f'ground_truth/joint_states unusable: {error}')
            return
        self.ground_truth.append((conversions.time_to_ns(msg.header.stamp), pose))

    def _add(self, cam, topic, msg):
        if self._sync_dirty:
            self._rebuild_sync()
        if self._sync is None or cam not in self.active:
            return
        stamp = conversions.time_to_ns(msg.header.stamp)
        synced = self._sync.add(cam, topic, stamp, msg)
        verdict = self._sync.last_verdict
        if verdict.action == 'accept':
            self._offsets.add(cam, topic, stamp)
        self._report_stamps(cam, topic, verdict)
        if self._sync.jumps > self._sync_jumps_seen:
            self._sync_jumps_seen = self._sync.jumps
            self._offsets.reset()
            for (jump_cam, jump_topic), jump_stamp, _ in verdict.released:
                self._offsets.add(jump_cam, jump_topic, jump_stamp)
            self.stats['time_jumps'] += 1
            jump_cam, jump_topic, before, after = self._sync.last_jump
            cause = ('back', 'a bag looped or replayed, a driver restarted, a clock reset') \
                if after < before else ('forward', 'a clock set forward, a stream back after a '
                                        'long silence, a skipped gap')
            relearn = self.p['relearn_background_on_jump'] and not self.evidence_input
            if relearn:
                self.live.rig.forget_backgrounds()
            self.get_logger().warning(
                f'time jumped {cause[0]} on {jump_cam}/{jump_topic}: stamp {after} ns after '
                f'{before} ns ({cause[1]}); starting the synchroniser and the track again ' +
                ('and learning the background anew (relearn_background_on_jump)' if relearn
                 else '(the background is kept)'))
        if synced is None:
            return
        self.stats['sets'] += 1
        now = time.monotonic()
        self.in_times.append(now)
        self._pipeline.submit(synced, synced.stamp_ns, now)

    def _stream_topic(self, cam, topic):
        """The resolved topic name of a synchroniser stream (camera, topic)."""
        name = {'image': f'{cam}/image_raw' if self.transports.get(cam) != 'compressed'
                else f'{cam}/image_raw/compressed', 'camera_info': f'{cam}/camera_info',
                'silhouette': f'{cam}/{SILHOUETTE}', 'edges': f'{cam}/{EDGES}'}[topic]
        if self.evidence_input and topic == 'camera_info':
            name = f'{cam}/{EVIDENCE_INFO}'
        return self.resolve_topic_name(name)

    def _report_stamps(self, cam, topic, verdict):
        """Count and warn (throttled, per topic) of messages the time base refused or
        dropped: stamp 0, or single stray stamps far from their stream's time base."""
        if verdict.action == 'refuse':
            self.stats['stamps_refused'] += 1
            self._warn(('stamp0', cam, topic), f'{self._stream_topic(cam, topic)}: a message '
                       f'stamped 0 refused (never stamped: a second, static publisher on the '
                       f'topic?); {self.stats["stamps_refused"]} so far (stamps_refused)')
        for outlier in verdict.dropped:
            self.stats['stamp_outliers'] += 1
            self._warn(('stray', outlier.camera, outlier.topic),
                       f'{self._stream_topic(outlier.camera, outlier.topic)}: a message '
                       f'stamped {outlier.stamp_ns * 1e-9:.3f} s dropped, '
                       f'{(outlier.stamp_ns - outlier.reference_ns) * 1e-9:+.3f} s from the '
                       f'stream\'s time base: a stray stamp, not a jump in time (that takes '
                       f'sync_jump_confirm_messages consecutive messages of a stream, or most '
                       f'streams); {self.stats["stamp_outliers"]} so far (stamp_outliers)')

    def _rebuild_sync(self):
        self._sync_dirty = False
        self._sync_jumps_seen = 0
        if self.evidence_input:
            topics = ('silhouette', 'edges', 'camera_info')
        else:
            # A camera whose camera_info is stamped off its images contributes its images only
            # (its latest camera_info is used), so that it does not stall the rig's sets.
            topics = {cam: ('image',) if self.p['camera_info_pairing'] == 'arrival' or
                      cam in self._arrival_cams else ('image', 'camera_info')
                      for cam in self.active}
        self._offsets = StampOffsets(self.settings[SyncSettings].slop_s)
        previous = self._sync
        self._sync = (ApproximateTimeSynchronizer(
            self.active, topics, self.settings[SyncSettings]) if self.active else None)
        if previous is not None and self._sync is not None:
            self._sync.time_base.carry_over(previous.time_base)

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
            for cam, offset_ns in self._offsets.mismatched().items():
                self._warn(('info_offset', cam), f'{cam}: camera_info is stamped '
                           f'{offset_ns * 1e-6:+.1f} ms from its image, beyond sync_slop_s '
                           f'({self.settings[SyncSettings].slop_s * 1e3:g} ms): no set of '
                           f'the rig would complete, so {cam}\'s images take its latest '
                           f'camera_info from now on. Fix the driver\'s stamps, or set '
                           f'camera_info_pairing:=arrival (or a larger sync_slop_s)')
                self._arrival_cams.add(cam)
                self._sync_dirty = True
            diag = self._sync.diagnostics()
            if diag.missing or diag.lagging:
                streams = ', '.join(self.resolve_topic_name(f'{c}/{t}')
                                    for c, t in diag.missing + diag.lagging)
                last = {f'{s.camera}/{s.topic}': s.last_stamp_ns for s in diag.streams}
                self._warn('sync', f'synchronised sets do not complete: missing or late '
                           f'{streams}; last stamps seen (ns): {last}')

    # ------------------------------------------------------------------ worker
    def _on_failure(self, stamp_ns, error):
        """A pipeline step failed: count it, say so (throttled); the node goes on."""
        self.stats['errors'] += 1
        if isinstance(error, HmmapfError):
            self._warn('process', f'set at {stamp_ns} ns skipped: {error}')
        else:
            self._warn('process', f'set at {stamp_ns} ns failed: '
                       f'{type(error).__name__}: {error}')

    def _camera(self, cam, info):
        """The camera of a frame: from the calibration file, else the pose of its optical frame
        (camera_info.header.frame_id) in world_frame on TF, else its camera_pose topic."""
        self._check_frame(cam, info.header.frame_id)
        if cam in self.file_cameras:
            return self.file_cameras[cam]
        pose, source = self._tf_pose(info.header.frame_id), 'tf'
        if pose is None:
            pose, source = self.poses.get(cam), 'topic'
        if pose is None:
            topic = self.resolve_topic_name(f'{cam}/camera_pose')
            tf = '/tf_static or /tf' if self.p['moving_cameras'] else \
                '/tf_static (/tf is read with moving_cameras:=true)'
            self._warn(('pose', cam), f'no {topic} yet (transient local) and no transform '
                       f'{self.p["world_frame"]} -> {info.header.frame_id or "(no frame_id)"} '
                       f'on {tf}: {cam} is left out until one arrives')
            return None
        key = (source, conversions.calibration_key(info, pose))
        cached = self.camera_cache.get(cam)
        if cached is None or cached[0] != key:
            cached = (key, conversions.camera_from_messages(cam, info, pose))
            self.camera_cache[cam] = cached
        return cached[1]

    def _check_frame(self, cam, frame_id):
        """Warn (throttled) when a camera's camera_info names another frame than before."""
        before = self._info_frames.get(cam)
        self._info_frames[cam] = frame_id
        if before is None or frame_id == before:
            return
        placed = ('calibration_file places the camera, not its frame' if cam in self.file_cameras
                  else f'the camera is placed by {frame_id or "(no frame_id)"} from now on (TF, '
                  f'else {self.resolve_topic_name(f"{cam}/camera_pose")})')
        self._warn(('frame_id', cam), f'{cam}: camera_info frame_id changed from '
                   f'{before or "(none)"!r} to {frame_id or "(none)"!r}: {placed}')

    def _tf_pose(self, frame_id):
        """PoseStamped of ``frame_id`` in world_frame from the TF tree, or None if unknown."""
        if frame_id:
            self._camera_frames.add(frame_id.lstrip('/'))
        if not frame_id or frame_id.lstrip('/') not in self.tf_tree.frames():
            return None
        try:
            rotation, translation = self.tf_tree.lookup(self.p['world_frame'], frame_id)
        except HmmapfError:
            return None
        return conversions.fields_to_pose_stamped(translation, matrix_to_quaternion(rotation),
                                                  0, self.p['world_frame'])

    def _on_tf_static(self, msg):
        for item in msg.transforms:
            self._set_transform(item)

    def _on_tf(self, msg):
        # moving_cameras: only what can move a camera (the library's rule), never our own frames
        wanted = self.tf_tree.wanted(self._camera_frames)
        for item in msg.transforms:
            if item.child_frame_id not in self._own_frames and wanted(item.child_frame_id):
                self._set_transform(item)

    def _set_transform(self, item):
        t, q = item.transform.translation, item.transform.rotation
        try:
            self.tf_tree.set(item.header.frame_id, item.child_frame_id,
                             [t.x, t.y, t.z], [q.x, q.y, q.z, q.w])
        except HmmapfError as error:
            self._warn(('tf', item.child_frame_id), f'transform {item.header.frame_id} -> '
                       f'{item.child_frame_id} ignored: {error}')

    def _prepare_maps(self, synced):
        """input_mode evidence: the set's evidence of the maps the evidence nodes sent."""
        maps = []
        for cam in self.active:
            items = synced.items.get(cam)
            if items is None:
                continue
            try:
                camera = self._camera(cam, items['camera_info'])    # at the maps' resolution
                if camera is None:
                    continue
                maps.append((cam, CameraEvidence(
                    camera, conversions.msg_to_evidence_map(items['silhouette']),
                    conversions.msg_to_evidence_map(items['edges']))))
            except HmmapfError as error:
                self._warn(('input', cam), f'{cam}: evidence at {synced.stamp_ns} ns '
                           f'skipped: {error}')
        if not maps:
            return None
        return SetWork(evidence_of_maps(synced.stamp_ns, maps), synced, {},
                       self.stats['time_jumps'], self._resets)

    def _prepare(self, synced):
        """Build the set's camera frames and start their evidence; None if none usable."""
        if self.evidence_input:
            return self._prepare_maps(synced)
        frames, messages = [], {}
        for cam in self.active:
            if cam not in synced.items:
                continue
            items = synced.items[cam]
            info = items.get('camera_info', self.latest_info.get(cam))
            if info is None:
                self._warn(('info', cam), f'{cam}: no camera_info yet: frame at '
                           f'{synced.stamp_ns} ns skipped')
                continue
            try:
                camera = self._camera(cam, info)
            except HmmapfError as error:
                self._warn(('input', cam), f'{cam}: frame at {synced.stamp_ns} ns '
                           f'skipped: {error}')
                continue
            if camera is None:
                continue
            frames.append(CameraFrame(camera, None, None, synced.stamp_ns,
                                      decode=conversions.frame_decoder(items['image'])))
            messages[cam] = (items['image'], camera)
        if not frames:
            return None
        return SetWork(self.live.prepare(frames), synced, messages, self.stats['time_jumps'],
                       self._resets)

    def _finish(self, prepared):
        """Run the filter step of a prepared set and publish its outputs."""
        work, synced = prepared.work, prepared.work.synced
        if work.time_jumps > self._jumps_handled:
            # The first set after a jump back: the track starts again (worker thread only).
            self._jumps_handled = work.time_jumps
            self.live.tracker.reset()
        if work.resets > self._resets_handled:
            # ~/reset or ~/initial_pose since the last set (worker thread only)
            self._resets_handled = work.resets
            self.live.tracker.reset()
        result = self.live.finish(work.evidence, initial_pose=self._initial_pose(
            synced.stamp_ns))
        for cam, problem in result.problems:
            self._warn(('input', cam), f'{cam}: frame at {synced.stamp_ns} ns skipped: '
                       f'{problem}')
        # CPU time of this thread: the output work itself, not the waits for the GIL.
        began = time.thread_time()
        self._publish(result, synced.stamp_ns, work.messages)
        self.publish_s.append(time.thread_time() - began)
        now = time.monotonic()
        self.stats['processed'] += 1
        self.out_times.append(now)
        self.processing_s.append(now - prepared.received)
        self.latency_s.append(self.get_clock().now().nanoseconds * 1e-9
                              - synced.stamp_ns * 1e-9)
        self.last_status = result.status

    def _initial_pose(self, stamp_ns):
        tracker = self.live.tracker
        if tracker.filter.initialised:
            self._given_pose = None         # the track has started (from it, if given)
            return None
        if self._given_pose is not None:    # ~/initial_pose, whatever init_mode says
            return self._given_pose
        mode = self.p['init_mode']
        if mode == 'pose':
            return self.initial_pose
        if mode == 'ground_truth' and self.last_status != TrackStatus.WAITING_FOR_BACKGROUND:
            for stamp, pose in reversed(list(self.ground_truth)):   # appended meanwhile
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
        world = self.p['world_frame']
        msg = outputs.pose_estimate(result, stamp_ns, self.live.settings.tracker.filter, world)
        self.pub_estimate.publish(msg)
        gone = result.status in (TrackStatus.NO_PERSON, TrackStatus.LOST)
        if gone and self._markers_shown:
            # No stale figure on screen once the person is gone or the track is lost.
            self.pub_vis.publish(outputs.clear_markers(stamp_ns, world))
            self._markers_shown = False
        if estimate is None:
            return
        self.last_ess = estimate.effective_sample_size
        self.pub_joints.publish(conversions.joint_state_to_msg(estimate.mean_pose, stamp_ns))
        self.pub_markers.publish(msg.markers)
        shape = frame.shape or self.shape        # scaled when the body's size is estimated
        self._describe(shape)
        # The body posed once for both TF and RViz. The visual outputs cost more than the
        # others: they are built only for someone, and at most at visualization_rate_hz.
        visual = not gone and self._visual_rate.due(stamp_ns)
        show = visual and self.p['publish_visualization'] and \
            self.pub_vis.get_subscription_count() > 0
        send_tf = not gone and self.p['publish_tf'] and self._description_client is None
        geometry = forward_kinematics(estimate.mean_pose, shape) if show or send_tf else None
        if send_tf:
            self.pub_tf.publish(self._body_frames.serialize(geometry, stamp_ns))
        if show:
            self.pub_vis.publish(self._body_markers.serialize(geometry, estimate.mean_markers,
                                                              shape, stamp_ns))
            self._markers_shown = True
            self.published['visualizations'] += 1
        debug = [cam for cam in images if visual and self.p['publish_debug_images'] and
                 cam in result.cameras_used and self.pub_debug[cam].get_subscription_count()]
        for cam in debug:
            message, camera = images[cam]
            image, encoding, _ = conversions.frame_decoder(message)(1)    # full size
            self.pub_debug[cam].publish(outputs.debug_overlay(
                image, encoding, camera, estimate, shape, stamp_ns))
            self.published['debug_images'] += 1
        if show or debug:
            self._visual_rate.passed(stamp_ns)

    def _publish_diagnostics(self):
        try:
            self._publish_diagnostics_now()
        except Exception as error:  # noqa: BLE001 - a timer's exception would end the node
            self._warn('diagnostics', f'/diagnostics not published: '
                       f'{type(error).__name__}: {error}')

    def _publish_diagnostics_now(self):
        now = time.monotonic()

        def rate(times):
            recent = [t for t in times if now - t <= 5.0]
            return (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 1 and \
                recent[-1] > recent[0] else 0.0

        # The worker thread appends to these while this timer runs: iterate copies (list() of
        # a deque copies it in one step under the GIL; iterating the deque itself in Python
        # raised "deque mutated during iteration" after 16 minutes of soak).
        out_times, latency_s, processing_s, publish_s = (
            list(self.out_times), list(self.latency_s), list(self.processing_s),
            list(self.publish_s))
        health = outputs.TrackerHealth(
            status=self.last_status, input_rate_hz=rate(list(self.in_times)),
            processing_rate_hz=rate(out_times),
            latency_s=float(np.median(latency_s)) if latency_s else float('nan'),
            processing_latency_s=(float(np.median(processing_s)) if processing_s
                                  else float('nan')),
            publish_s=float(np.median(publish_s)) if publish_s else float('nan'),
            visualizations=self.published['visualizations'],
            debug_images=self.published['debug_images'],
            sets=self.stats['sets'], processed=self.stats['processed'],
            dropped=self._pipeline.dropped, errors=self.stats['errors'],
            time_jumps=self.stats['time_jumps'],
            stamps_refused=self.stats['stamps_refused'],
            stamp_outliers=self.stats['stamp_outliers'],
            effective_sample_size=self.last_ess, cameras=tuple(self.cameras),
            active=tuple(self.active), images_received=bool(self.last_heard),
            images_recent_s=(now - max(self.last_heard.values()) if self.last_heard
                             else float('inf')),
            last_problem=self.last_problem)
        self.pub_diag.publish(outputs.diagnostic_array(
            health, self.get_clock().now().to_msg(), self.get_fully_qualified_name()))


def main(argv=None):
    """Run the tracker node; ``-h``/``--help`` prints the usage."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if wants_help(argv):
        print(USAGE, end='')
        return 0
    # The filter thread runs many short numpy calls holding the GIL; with the default 5 ms
    # switch interval the evidence threads and the executor wait for it in 5 ms slices.
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    # Each camera's evidence already has a thread of its own, beside the filter thread: OpenCV's
    # own worker threads would only contend for the same cores (measured on the 2-core
    # machine: one frame's extraction took 2.8 ms with OpenCV's 2 threads, 1.5 ms with 1).
    cv2.setNumThreads(1)
    # Everything allocated once the node runs (modules, message classes, the model) lives as
    # long as the process: keep it out of the garbage collector's full passes, which otherwise
    # stop every thread for ~15 ms at a time (measured on the 2-core machine).
    return spin_node('tracker', argv, TrackerNode, before_spin=gc.freeze)
