"""The tracker node's output messages, built from the live tracker's results.

:func:`pose_estimate` (``hmmapf_ros/PoseEstimate``), :func:`body_markers`
(``visualization_msgs/MarkerArray``: the cones and a stick figure; :func:`clear_markers`
removes them), :func:`transforms` (``tf2_msgs/TFMessage``), :func:`debug_overlay` (a
camera image with the model's outline) and :func:`diagnostic_array`
(``diagnostic_msgs/DiagnosticArray``). Message packages are imported here, so this module is on
the ROS side of the house (docs/architecture.md).

The two outputs of many elements that the node sends per set, the body's 26 TF frames and the
MarkerArray, are built by :class:`BodyFrames` and :class:`BodyMarkerArray` as serialised bytes
from arrays (:class:`hmmapf_ros.ros.serialized.SerializedTemplate`), without a Python loop over
frames, markers or points; :func:`transforms` and :func:`body_markers` build the same messages
element by element and are the reference they are tested against.
"""

from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, TransformStamped
import numpy as np
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

from hmmapf_ros.body import CONE_NAMES, DOF_NAMES, forward_kinematics, MARKER_NAMES
from hmmapf_ros.body.urdf import marker_frame_positions, part_frame_names
from hmmapf_ros.camera import matrices_to_quaternions, matrix_to_quaternion
from hmmapf_ros.msg import PoseEstimate
from hmmapf_ros.render.cone_raster import draw_cone_outlines
from hmmapf_ros.ros import conversions
from hmmapf_ros.ros.serialized import SerializedTemplate
from hmmapf_ros.tracking import TrackStatus

WORLD_FRAME = 'world'
# marker index pairs of the stick figure (hmmapf_ros.body.MARKER_NAMES order)
STICK_EDGES = ((0, 1), (0, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (1, 8), (8, 9),
               (9, 10), (1, 11), (11, 12), (12, 13), (0, 14))
_STICK_INDEX = np.array(STICK_EDGES, dtype=np.intp).reshape(-1)
CONE_COLOUR = (0.2, 0.6, 1.0, 0.6)
STICK_COLOUR = (1.0, 0.8, 0.1, 1.0)
STICK_WIDTH_M = 0.02


def pose_estimate(result, stamp_ns, filter_settings, world_frame=WORLD_FRAME):
    """The PoseEstimate of one processed set.

    Parameters
    ----------
    result : hmmapf_ros.tracking.live.LiveResult
    stamp_ns : int
        The set's stamp.
    filter_settings : hmmapf_ros.filters.FilterSettings
    world_frame : str
        The world frame the estimate is in.

    Returns
    -------
    hmmapf_ros.msg.PoseEstimate
    """
    frame = result.frame
    estimate = None if frame is None else frame.estimate
    msg = PoseEstimate()
    msg.header = conversions.make_header(stamp_ns, world_frame)
    msg.status = TrackStatus(result.status).code
    msg.reinitialisations = 0 if frame is None else frame.reinitialisations
    msg.filter = filter_settings.kind
    msg.n_particles, msg.n_layers = filter_settings.n_particles, filter_settings.n_layers
    msg.n_cameras = len(result.cameras_used)
    timing = dict(result.timing_s)
    if estimate is not None:
        msg.joint_names = list(DOF_NAMES)
        msg.joint_positions = estimate.mean_pose.tolist()
        msg.best_joint_positions = estimate.best_pose.tolist()
        msg.markers = conversions.markers_to_msg(MARKER_NAMES, estimate.mean_markers, stamp_ns,
                                                 world_frame, estimate.marker_spread_m)
        msg.best_markers = conversions.markers_to_msg(MARKER_NAMES, estimate.best_markers,
                                                      stamp_ns, world_frame)
        msg.effective_sample_size = estimate.effective_sample_size
        msg.best_log_weight = float(estimate.best_log_weight)
        msg.mean_log_weight = float(estimate.mean_log_weight)
        msg.annealing_betas = estimate.betas.tolist()
        msg.hmm_state = int(estimate.hmm_state)
        timing.update({f'filter/{k}': v for k, v in estimate.timing_s.items()})
    else:
        msg.hmm_state = -1
    msg.timing_names = list(timing)
    msg.timing_s = [float(v) for v in timing.values()]
    return msg


def body_markers(estimate, shape, stamp_ns, frame=WORLD_FRAME, geometry=None):
    """The estimate as RViz markers: one cylinder per cone and a stick figure of the markers.

    Parameters
    ----------
    estimate : hmmapf_ros.filters.Estimate
    shape : hmmapf_ros.body.BodyShape
    stamp_ns : int
    frame : str
    geometry : hmmapf_ros.body.BodyGeometry, optional
        The posed mean pose, if already computed (else it is, here).

    Returns
    -------
    visualization_msgs.msg.MarkerArray
    """
    header = conversions.make_header(stamp_ns, frame)
    if geometry is None:
        geometry = forward_kinematics(estimate.mean_pose, shape)
    lengths = shape.cone_axis_lengths_m
    out = MarkerArray()
    for i, _name in enumerate(CONE_NAMES):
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
        m.color.r, m.color.g, m.color.b, m.color.a = CONE_COLOUR
        out.markers.append(m)
    stick = Marker(header=header, ns='hmmapf_skeleton', id=0, type=Marker.LINE_LIST,
                   action=Marker.ADD)
    stick.scale.x = STICK_WIDTH_M
    stick.color.r, stick.color.g, stick.color.b, stick.color.a = STICK_COLOUR
    for a, b in STICK_EDGES:
        for index in (a, b):
            x, y, z = map(float, estimate.mean_markers[index])
            stick.points.append(Point(x=x, y=y, z=z))
    out.markers.append(stick)
    return out


def transforms(frames, stamp_ns, parent=WORLD_FRAME):
    """A tf2_msgs/TFMessage of ``(frame, R, t)`` poses in ``parent``.

    Parameters
    ----------
    frames : sequence of (str, numpy.ndarray (3, 3), numpy.ndarray (3,))
        E.g. :func:`hmmapf_ros.body.urdf.part_frames`.
    stamp_ns : int
    parent : str

    Returns
    -------
    tf2_msgs.msg.TFMessage
    """
    header = conversions.make_header(stamp_ns, parent)
    out = TFMessage()
    for name, rotation, translation in frames:
        item = TransformStamped(header=header, child_frame_id=name)
        (item.transform.translation.x, item.transform.translation.y,
         item.transform.translation.z) = map(float, translation)
        (item.transform.rotation.x, item.transform.rotation.y, item.transform.rotation.z,
         item.transform.rotation.w) = map(float, matrix_to_quaternion(rotation))
        out.transforms.append(item)
    return out


def _stamps(stamp_ns, count):
    """(sec, nanosec) arrays of ``count`` headers stamped ``stamp_ns`` (validated)."""
    stamp = conversions.ns_to_time(stamp_ns)
    return np.full(count, stamp.sec, dtype=np.int64), np.full(count, stamp.nanosec,
                                                               dtype=np.int64)


def _header(sec, nanosec, frame):
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header
    return Header(stamp=Time(sec=int(sec), nanosec=int(nanosec)), frame_id=frame)


class BodyFrames:
    """The body's 26 frames (:func:`hmmapf_ros.body.urdf.part_frames`) as a serialised TFMessage.

    Equal to :func:`transforms` of the same frames; built from arrays, with no Python loop
    over the frames.

    Parameters
    ----------
    prefix : str
        The frame_prefix of every child frame.
    parent : str
        The world frame, every transform's header.frame_id.
    """

    def __init__(self, prefix='', parent=WORLD_FRAME):
        self.names = part_frame_names(prefix)
        self.parent = parent
        n = len(self.names)
        self._template = SerializedTemplate(self._build, {
            'sec': ((n,), 'i4'), 'nanosec': ((n,), 'u4'), 'transform': ((n, 7), 'f8')})
        self._sec, self._nanosec = np.zeros(n, np.int32), np.zeros(n, np.uint32)
        # (x, y, z, qx, qy, qz, qw) per frame; the marker frames are aligned with the world.
        self._transform = np.zeros((n, 7))
        self._transform[len(CONE_NAMES):, 6] = 1.0

    def _build(self, sec, nanosec, transform):
        out = TFMessage()
        for name, s, ns, (x, y, z, qx, qy, qz, qw) in zip(self.names, sec, nanosec,
                                                          transform.tolist()):
            item = TransformStamped(header=_header(s, ns, self.parent), child_frame_id=name)
            t, q = item.transform.translation, item.transform.rotation
            t.x, t.y, t.z = x, y, z
            q.x, q.y, q.z, q.w = qx, qy, qz, qw
            out.transforms.append(item)
        return out

    def serialize(self, geometry, stamp_ns):
        """The TFMessage of a posed body, serialised (for ``Publisher.publish``).

        Parameters
        ----------
        geometry : hmmapf_ros.body.BodyGeometry
            The posed mean pose (:func:`hmmapf_ros.body.forward_kinematics`).
        stamp_ns : int

        Returns
        -------
        bytes
        """
        stamp = conversions.ns_to_time(stamp_ns)
        self._sec[:], self._nanosec[:] = stamp.sec, stamp.nanosec
        parts = len(CONE_NAMES)           # part_frame_arrays' order: the parts, the markers
        values = self._transform
        values[:parts, :3] = geometry.t_world_part[0]
        values[:parts, 3:] = matrices_to_quaternions(geometry.R_world_part[0])
        values[parts:, :3] = marker_frame_positions(geometry)
        return self._template.fill(sec=self._sec, nanosec=self._nanosec, transform=values)


class BodyMarkerArray:
    """:func:`body_markers` as a serialised MarkerArray, built from arrays.

    The 10 cones (their poses and sizes) and the 28 points of the stick figure are written
    into the bytes with one numpy assignment each; no Python loop over cones or points.

    Parameters
    ----------
    frame : str
        Every marker's header.frame_id.
    """

    def __init__(self, frame=WORLD_FRAME):
        self.frame = frame
        n = len(CONE_NAMES)
        self._template = SerializedTemplate(self._build, {
            'sec': ((n + 1,), 'i4'), 'nanosec': ((n + 1,), 'u4'), 'pose': ((n, 7), 'f8'),
            'scale': ((n, 3), 'f8'), 'points': ((len(_STICK_INDEX), 3), 'f8')})

    def _build(self, sec, nanosec, pose, scale, points):
        out = MarkerArray()
        for i, (s, ns, (x, y, z, qx, qy, qz, qw), (sx, sy, sz)) in enumerate(zip(
                sec[:-1], nanosec[:-1], pose.tolist(), scale.tolist())):
            m = Marker(header=_header(s, ns, self.frame), ns='hmmapf_cones', id=i,
                       type=Marker.CYLINDER, action=Marker.ADD)
            m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z
            (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
             m.pose.orientation.w) = qx, qy, qz, qw
            m.scale.x, m.scale.y, m.scale.z = sx, sy, sz
            m.color.r, m.color.g, m.color.b, m.color.a = CONE_COLOUR
            out.markers.append(m)
        stick = Marker(header=_header(sec[-1], nanosec[-1], self.frame), ns='hmmapf_skeleton',
                       id=0, type=Marker.LINE_LIST, action=Marker.ADD)
        stick.scale.x = STICK_WIDTH_M
        stick.color.r, stick.color.g, stick.color.b, stick.color.a = STICK_COLOUR
        stick.points = [Point(x=x, y=y, z=z) for x, y, z in points.tolist()]
        out.markers.append(stick)
        return out

    def serialize(self, geometry, markers, shape, stamp_ns):
        """The MarkerArray of a posed body, serialised (for ``Publisher.publish``).

        Parameters
        ----------
        geometry : hmmapf_ros.body.BodyGeometry
            The posed mean pose.
        markers : numpy.ndarray, shape (15, 3)
            The estimate's mean markers (``Estimate.mean_markers``).
        shape : hmmapf_ros.body.BodyShape
        stamp_ns : int

        Returns
        -------
        bytes
        """
        rotations = geometry.R_world_part[0]
        lengths = np.asarray(shape.cone_axis_lengths_m, dtype=np.float64)
        # Each cylinder is centred halfway along its cone's axis (local z).
        centres = geometry.t_world_part[0] + rotations[:, :, 2] * (0.5 * lengths)[:, None]
        diameters = 2.0 * np.mean(shape.radii_m, axis=1)
        scale = np.stack([diameters * shape.scales[:, 0], diameters * shape.scales[:, 1],
                          np.abs(lengths)], axis=1)
        sec, nanosec = _stamps(stamp_ns, len(CONE_NAMES) + 1)
        return self._template.fill(
            sec=sec, nanosec=nanosec, scale=scale,
            pose=np.concatenate([centres, matrices_to_quaternions(rotations)], axis=1),
            points=np.asarray(markers, dtype=np.float64)[_STICK_INDEX])


def clear_markers(stamp_ns, frame=WORLD_FRAME):
    """A MarkerArray that deletes every marker shown (DELETEALL): the track is gone."""
    out = MarkerArray()
    out.markers.append(Marker(header=conversions.make_header(stamp_ns, frame),
                              action=Marker.DELETEALL))
    return out


def debug_overlay(image, encoding, camera, estimate, shape, stamp_ns):
    """A camera's full-size image (rgb8) with the estimate's cone outlines drawn in green.

    Parameters
    ----------
    image : numpy.ndarray
        (H, W, 3) or (H, W), as decoded.
    encoding : str
        'rgb8', 'bgr8' or 'mono8'.
    camera : hmmapf_ros.camera.Camera
    estimate : hmmapf_ros.filters.Estimate
    shape : hmmapf_ros.body.BodyShape
    stamp_ns : int

    Returns
    -------
    sensor_msgs.msg.Image
    """
    # A copy to draw on: a decoded raw frame is a view of its message's data.
    if image.ndim == 2:
        rgb = np.repeat(image[:, :, None], 3, axis=2)
    else:
        rgb = np.array(image[:, :, ::-1] if encoding == 'bgr8' else image, order='C')
    draw_cone_outlines(rgb, estimate.mean_pose, shape, camera, colour=(0, 255, 0), thickness=2)
    return conversions.image_to_msg(rgb, 'rgb8', stamp_ns, f'{camera.name}_optical')


@dataclass(frozen=True)
class TrackerHealth:
    """What /diagnostics reports of the tracker node (rates in Hz, times in seconds).

    Attributes
    ----------
    status : str
        The last track status.
    input_rate_hz, processing_rate_hz : float
    latency_s, processing_latency_s : float
        Medians (NaN before any output).
    sets, processed, dropped, errors : int
    time_jumps : int
        Jumps in time (back, or far forward) in the input stamps, confirmed by several
        messages (each restarts the synchroniser and the track).
    stamps_refused : int
        Input messages stamped 0 (never stamped), refused.
    stamp_outliers : int
        Input messages dropped as single stray stamps, far from their stream's time base.
    effective_sample_size : float
    cameras, active : tuple of str
        Every configured camera, and those publishing.
    images_received : bool
    images_recent_s : float
        Seconds since the last image of any camera (inf if none).
    last_problem : str
    publish_s : float
        Median CPU time of a set's publish path (every output built and sent, on the thread
        that sends them; NaN before any).
    visualizations, debug_images : int
        MarkerArrays and debug images published (they are only for someone, and at most at
        ``visualization_rate_hz``).
    """

    status: str
    input_rate_hz: float
    processing_rate_hz: float
    latency_s: float
    processing_latency_s: float
    sets: int
    processed: int
    dropped: int
    errors: int
    time_jumps: int
    effective_sample_size: float
    cameras: tuple
    active: tuple
    images_received: bool
    images_recent_s: float
    last_problem: str
    publish_s: float = float('nan')
    visualizations: int = 0
    debug_images: int = 0
    stamps_refused: int = 0
    stamp_outliers: int = 0


def diagnostic_array(health, stamp, node_name='/hmmapf_tracker'):
    """The tracker's DiagnosticArray: level, message and key values of a TrackerHealth.

    The status is named ``'<node_name>: tracking'`` (the node's fully qualified name), so the
    trackers of several namespaces stay apart in a diagnostics aggregator.

    Levels: WARN while not tracking or with a camera missing or before any image; ERROR when
    images arrive (within the last 2 s) but no synchronised set completes.
    """
    status = DiagnosticStatus(name=f'{node_name}: tracking', hardware_id='hmmapf_ros')
    level, message = DiagnosticStatus.OK, str(health.status)
    if health.status != TrackStatus.TRACKING:
        level = DiagnosticStatus.WARN
    missing = sorted(set(health.cameras) - set(health.active))
    if missing:
        level = DiagnosticStatus.WARN
        message += f'; cameras missing: {missing}'
    if health.images_received and health.input_rate_hz == 0.0 and \
            health.images_recent_s < 2.0:
        level = DiagnosticStatus.ERROR
        message = 'images arrive but no synchronised set completes'
    if not health.images_received:
        level, message = DiagnosticStatus.WARN, 'no images received yet'
    status.level, status.message = level, message
    values = {'input_rate_hz': f'{health.input_rate_hz:.2f}',
              'processing_rate_hz': f'{health.processing_rate_hz:.2f}',
              'latency_ms': f'{health.latency_s * 1000:.1f}',
              'processing_latency_ms': f'{health.processing_latency_s * 1000:.1f}',
              'publish_ms': f'{health.publish_s * 1000:.2f}',
              'visualizations_published': str(health.visualizations),
              'debug_images_published': str(health.debug_images),
              'sets': str(health.sets), 'processed': str(health.processed),
              'dropped_sets': str(health.dropped), 'errors': str(health.errors),
              'time_jumps': str(health.time_jumps),
              'stamps_refused': str(health.stamps_refused),
              'stamp_outliers': str(health.stamp_outliers),
              'effective_sample_size': f'{health.effective_sample_size:.2f}',
              'track_status': str(health.status), 'cameras_active': ','.join(health.active),
              'last_problem': health.last_problem}
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    array = DiagnosticArray()
    array.header.stamp = stamp
    array.status = [status]
    return array
