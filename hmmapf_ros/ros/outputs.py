"""The tracker node's output messages, built from the live tracker's results.

:func:`pose_estimate` (``hmmapf_ros/PoseEstimate``), :func:`body_markers`
(``visualization_msgs/MarkerArray``: the cones and a stick figure; :func:`clear_markers`
removes them), :func:`transforms` (``tf2_msgs/TFMessage``), :func:`debug_overlay` (a
camera image with the model's outline) and :func:`diagnostic_array`
(``diagnostic_msgs/DiagnosticArray``). Message packages are imported here, so this module is on
the ROS side of the house (docs/architecture.md).
"""

from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, TransformStamped
import numpy as np
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

from hmmapf_ros.body import CONE_NAMES, DOF_NAMES, forward_kinematics, MARKER_NAMES
from hmmapf_ros.camera import matrix_to_quaternion
from hmmapf_ros.msg import PoseEstimate
from hmmapf_ros.render.cone_raster import draw_cone_outlines
from hmmapf_ros.ros import conversions
from hmmapf_ros.tracking import TrackStatus

WORLD_FRAME = 'world'
# marker index pairs of the stick figure (hmmapf_ros.body.MARKER_NAMES order)
STICK_EDGES = ((0, 1), (0, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (1, 8), (8, 9),
               (9, 10), (1, 11), (11, 12), (12, 13), (0, 14))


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
                                                 world_frame)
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
    rgb = image if image.ndim == 3 else np.repeat(image[:, :, None], 3, axis=2)
    if encoding == 'bgr8':
        rgb = rgb[:, :, ::-1]
    rgb = np.ascontiguousarray(rgb)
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
        Jumps back in time in the input stamps (each restarts the synchroniser and the track).
    effective_sample_size : float
    cameras, active : tuple of str
        Every configured camera, and those publishing.
    images_received : bool
    images_recent_s : float
        Seconds since the last image of any camera (inf if none).
    last_problem : str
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
              'sets': str(health.sets), 'processed': str(health.processed),
              'dropped_sets': str(health.dropped), 'errors': str(health.errors),
              'time_jumps': str(health.time_jumps),
              'effective_sample_size': f'{health.effective_sample_size:.2f}',
              'track_status': str(health.status), 'cameras_active': ','.join(health.active),
              'last_problem': health.last_problem}
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    array = DiagnosticArray()
    array.header.stamp = stamp
    array.status = [status]
    return array
