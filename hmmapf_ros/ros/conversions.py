"""Library arrays and fields to ROS 2 messages (the writers), and the readers re-exported.

The only place (with ``nodes/``) where message types are built: ``sensor_msgs/Image`` and
``CompressedImage``, ``CameraInfo``, ``geometry_msgs/PoseStamped``, the 31-DOF
``sensor_msgs/JointState``, ``hmmapf_ros/MarkerSet``, ``std_msgs/Header`` and
``builtin_interfaces/Time``. The readers (message fields to arrays, duck-typed) live in the
library, :mod:`hmmapf_ros.message_fields`, and are importable from here too. Units are SI
throughout; stamps are integer nanoseconds.
"""

import array

import numpy as np

from hmmapf_ros.errors import CalibrationError, ConfigError, EvidenceError
from hmmapf_ros.message_fields import (  # noqa: F401 - re-exported readers
    _compressed_kind, _convert, _dof_names, calibration_key, camera_from_messages,
    camera_info_to_fields,
    compressed_to_image, CONVERTED_ENCODINGS, DECODE_REDUCTIONS, decode_image_msg, ENCODINGS,
    EVIDENCE_MAP_ENCODING, msg_to_evidence_map, msg_to_image, msg_to_joint_positions,
    msg_to_markers, NS_PER_S, pose_to_fields,
    READABLE_ENCODINGS, time_to_ns)

# -- time and header ----------------------------------------------------------------------

def ns_to_time(stamp_ns):
    """Return integer nanoseconds (>= 0) as a ``builtin_interfaces/Time``.

    Raises
    ------
    ConfigError
        For a negative or non-integer stamp, or one beyond ``Time.sec``'s int32 range.
    """
    from builtin_interfaces.msg import Time
    if isinstance(stamp_ns, (bool, np.bool_)) or not isinstance(stamp_ns, (int, np.integer)):
        raise ConfigError(f'a stamp must be integer nanoseconds, got {stamp_ns!r}')
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    if not 0 <= sec < 2**31:
        raise ConfigError(f'a stamp must be in [0, 2^31) s, got {stamp_ns} ns')
    return Time(sec=sec, nanosec=nanosec)


def make_header(stamp_ns, frame_id):
    """Return a ``std_msgs/Header`` of a stamp in nanoseconds and a frame id."""
    from std_msgs.msg import Header
    return Header(stamp=ns_to_time(stamp_ns), frame_id=frame_id)


# -- images --------------------------------------------------------------------------------

def frame_decoder(msg):
    """Return ``decode(reduction) -> (image, encoding, applied)`` of an image message.

    A compressed frame is decoded at the reduced size the evidence allows; a raw one comes
    whole (the extractor resizes it). See :class:`hmmapf_ros.tracking.live.CameraFrame`.
    """
    from sensor_msgs.msg import CompressedImage
    if isinstance(msg, CompressedImage):
        return lambda reduction: (compressed_to_image(msg, 'rgb8', reduction), 'rgb8', reduction)
    return lambda reduction: (*decode_image_msg(msg), 1)


def evidence_map_to_msg(values, stamp_ns=0, frame_id=''):
    """Return a ``sensor_msgs/Image`` (32FC1, little endian) of an evidence map.

    Parameters
    ----------
    values : numpy.ndarray, (H, W) float32 in [0, 1]
        A silhouette or edge map, as :class:`hmmapf_ros.evidence.CameraEvidence` holds it.
    """
    from sensor_msgs.msg import Image
    values = np.asarray(values)
    if values.dtype != np.float32 or values.ndim != 2:
        raise EvidenceError(f'an evidence map must be a 2-D float32 array, got '
                            f'{values.dtype} {values.shape}')
    height, width = values.shape
    msg = Image(header=make_header(stamp_ns, frame_id), height=height, width=width,
                encoding=EVIDENCE_MAP_ENCODING, is_bigendian=0, step=4 * width)
    msg.data = np.ascontiguousarray(values, dtype='<f4').tobytes()
    return msg


def image_to_msg(image, encoding=None, stamp_ns=0, frame_id=''):
    """Return a ``sensor_msgs/Image`` of a uint8 image.

    Parameters
    ----------
    image : numpy.ndarray
        (H, W) uint8 (mono8) or (H, W, 3) uint8 (rgb8 unless ``encoding`` says bgr8).
    encoding : str, optional
        ``'rgb8'``, ``'bgr8'`` or ``'mono8'``; the default follows the shape (rgb8 or mono8).
    stamp_ns : int
        Header stamp in nanoseconds.
    frame_id : str
        Header frame, ``'<cam>_optical'`` for camera images.

    Returns
    -------
    sensor_msgs.msg.Image
        With ``step`` = W * channels (rows unpadded).
    """
    from sensor_msgs.msg import Image
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise EvidenceError(f'images must be uint8, got {image.dtype}')
    if encoding is None:
        encoding = 'mono8' if image.ndim == 2 else 'rgb8'
    if encoding not in ENCODINGS:
        raise EvidenceError(f'encoding must be one of {", ".join(ENCODINGS)}, got {encoding!r}')
    channels = ENCODINGS[encoding]
    expected_ndim = 2 if channels == 1 else 3
    if image.ndim != expected_ndim or (channels == 3 and image.shape[2] != 3):
        raise EvidenceError(f'a {encoding} image must have shape '
                            f'{"(H, W)" if channels == 1 else "(H, W, 3)"}, got {image.shape}')
    height, width = image.shape[:2]
    msg = Image(header=make_header(stamp_ns, frame_id), height=height, width=width,
                encoding=encoding, is_bigendian=0, step=width * channels)
    data = array.array('B')
    data.frombytes(np.ascontiguousarray(image).data)     # one copy, into the message
    msg.data = data
    return msg


def image_to_compressed(image, fmt='png', encoding=None, stamp_ns=0, frame_id='',
                        jpeg_quality=95):
    """Return a ``sensor_msgs/CompressedImage`` of a uint8 image.

    Parameters
    ----------
    image : numpy.ndarray
        (H, W) mono8, or (H, W, 3) rgb8 (or bgr8 if ``encoding`` says so).
    fmt : str
        ``'png'`` (lossless) or ``'jpeg'``.
    jpeg_quality : int
        0-100, for jpeg.

    Returns
    -------
    sensor_msgs.msg.CompressedImage
        ``format`` is ``'png'`` or ``'jpeg'``.
    """
    import cv2
    from sensor_msgs.msg import CompressedImage
    kind = _compressed_kind(fmt)
    msg = image_to_msg(image, encoding, stamp_ns, frame_id)  # validates
    bgr = _convert(np.asarray(image), msg.encoding, 'mono8' if msg.encoding == 'mono8'
                   else 'bgr8')
    params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)] if kind == 'jpeg' else []
    ok, buffer = cv2.imencode('.png' if kind == 'png' else '.jpg', bgr, params)
    if not ok:
        raise EvidenceError(f'cannot encode a {image.shape} image as {kind}')
    out = CompressedImage(header=msg.header, format=kind)
    out.data = array.array('B', buffer.tobytes())
    return out


# -- cameras -------------------------------------------------------------------------------

def fields_to_camera_info(fields, stamp_ns=0, frame_id=''):
    """Return a ``sensor_msgs/CameraInfo`` of the fields of :func:`camera_info_to_fields`.

    Parameters
    ----------
    fields : dict
        ``width``, ``height``, ``distortion_model``, ``d``, ``k`` (9), ``r`` (9), ``p`` (12),
        as ``Camera.camera_info_fields()`` returns; optionally ``binning_x``, ``binning_y``
        and ``roi`` (a dict of ``x_offset``, ``y_offset``, ``width``, ``height``,
        ``do_rectify``), as :func:`camera_info_to_fields` returns them (absent: 0, the full
        unbinned image).

    Raises
    ------
    CalibrationError
        For missing fields or arrays of the wrong length.
    """
    from sensor_msgs.msg import CameraInfo
    missing = [k for k in ('width', 'height', 'distortion_model', 'd', 'k', 'r', 'p')
               if k not in fields]
    if missing:
        raise CalibrationError(f'camera_info fields lack {", ".join(missing)}')
    arrays = {}
    for key, size in (('k', 9), ('r', 9), ('p', 12), ('d', None)):
        value = np.asarray(fields[key], dtype=np.float64).reshape(-1)
        if size is not None and value.size != size:
            raise CalibrationError(f'camera_info {key} must have {size} values, '
                                   f'got {value.size}')
        arrays[key] = value
    msg = CameraInfo(header=make_header(stamp_ns, frame_id), width=int(fields['width']),
                     height=int(fields['height']),
                     distortion_model=str(fields['distortion_model']))
    msg.d = array.array('d', arrays['d'].tolist())
    msg.k, msg.r, msg.p = arrays['k'], arrays['r'], arrays['p']
    try:
        msg.binning_x = int(fields.get('binning_x', 0))
        msg.binning_y = int(fields.get('binning_y', 0))
        for key, value in fields.get('roi', {}).items():
            setattr(msg.roi, key, bool(value) if key == 'do_rectify' else int(value))
    except (AttributeError, TypeError, ValueError, AssertionError) as error:
        raise CalibrationError(f'camera_info binning or roi not valid: {error}') from None
    return msg


def fields_to_pose_stamped(position, orientation_xyzw, stamp_ns=0, frame_id='world'):
    """Return a ``geometry_msgs/PoseStamped`` of a position (3,) and quaternion xyzw (4,)."""
    from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion
    position = np.asarray(position, dtype=np.float64).reshape(-1)
    q = np.asarray(orientation_xyzw, dtype=np.float64).reshape(-1)
    if position.size != 3 or q.size != 4:
        raise CalibrationError(f'a pose needs a position (3,) and a quaternion (4,), got '
                               f'{position.shape} and {q.shape}')
    return PoseStamped(header=make_header(stamp_ns, frame_id), pose=Pose(
        position=Point(x=position[0], y=position[1], z=position[2]),
        orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])))


def camera_to_messages(camera, stamp_ns=0):
    """Return (CameraInfo, PoseStamped) of a :class:`hmmapf_ros.camera.Camera`.

    The CameraInfo's frame is ``'<name>_optical'``; the pose is that frame's in ``world``.
    """
    info = fields_to_camera_info(camera.camera_info_fields(), stamp_ns,
                                 f'{camera.name}_optical')
    position, orientation = camera.pose_fields()
    return info, fields_to_pose_stamped(position, orientation, stamp_ns, 'world')


# -- body ----------------------------------------------------------------------------------

def joint_state_to_msg(pose, stamp_ns=0, names=None, frame_id=''):
    """Return a ``sensor_msgs/JointState`` of a 31-DOF pose.

    Parameters
    ----------
    pose : array_like
        (31,) float64: radians, and metres for the pelvis translation (indices 3-5).
    names : sequence of str, optional
        The DOF names (default ``hmmapf_ros.body.DOF_NAMES``).
    frame_id : str
        Empty by convention: joint states belong to no frame (robot_state_publisher reads
        them by name).

    Returns
    -------
    sensor_msgs.msg.JointState
        ``velocity`` and ``effort`` empty.
    """
    from sensor_msgs.msg import JointState
    names = _dof_names(names)
    pose = np.asarray(pose, dtype=np.float64).reshape(-1)
    if pose.size != len(names):
        raise ConfigError(f'a pose must have {len(names)} values, got {pose.size}')
    if not np.all(np.isfinite(pose)):
        raise ConfigError('a pose must be finite')
    msg = JointState(header=make_header(stamp_ns, frame_id), name=list(names))
    msg.position = array.array('d', pose.tolist())
    return msg


def markers_to_msg(names, positions, stamp_ns=0, frame_id='world', spread_m=None):
    """Return a ``hmmapf_ros/MarkerSet`` of marker names and positions.

    Parameters
    ----------
    names : sequence of str
        (n,) marker names (the 15 of ``hmmapf_ros.body.MARKER_NAMES``).
    positions : array_like
        (n, 3) float64 metres in ``frame_id``.
    stamp_ns : int
    frame_id : str
    spread_m : array_like, optional
        (n,) float64 metres: the particles' spread per marker
        (``hmmapf_ros.filters.Estimate.marker_spread_m``); None leaves ``spread_m`` empty.
    """
    from geometry_msgs.msg import Point
    from hmmapf_ros.msg import MarkerSet
    positions = np.asarray(positions, dtype=np.float64)
    names = list(names)
    if positions.shape != (len(names), 3):
        raise ConfigError(f'marker positions must have shape ({len(names)}, 3), got '
                          f'{positions.shape}')
    msg = MarkerSet(header=make_header(stamp_ns, frame_id), names=names,
                    positions=[Point(x=x, y=y, z=z) for x, y, z in positions.tolist()])
    if spread_m is not None:
        spread_m = np.asarray(spread_m, dtype=np.float64)
        if spread_m.shape != (len(names),):
            raise ConfigError(f'marker spread must have shape ({len(names)},), got '
                              f'{spread_m.shape}')
        msg.spread_m = spread_m.tolist()
    return msg
