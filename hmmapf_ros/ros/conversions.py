"""Conversions between ROS 2 messages and the library's arrays and fields.

The only place (with ``nodes/``) where message types meet numpy: images (``sensor_msgs/Image``
rgb8, bgr8 and mono8 with any row ``step``; ``sensor_msgs/CompressedImage`` png and jpeg),
``sensor_msgs/CameraInfo`` and ``geometry_msgs/Pose`` fields (as produced and consumed by
:class:`hmmapf_ros.camera.Camera`), the 31-DOF ``sensor_msgs/JointState``,
``hmmapf_ros/MarkerSet`` and ``builtin_interfaces/Time``. Units are SI throughout; stamps are
integer nanoseconds.
"""

import array

import numpy as np

from hmmapf_ros.errors import CalibrationError, ConfigError, EvidenceError

ENCODINGS = {'rgb8': 3, 'bgr8': 3, 'mono8': 1}
NS_PER_S = 1_000_000_000


# -- time and header ----------------------------------------------------------------------

def time_to_ns(stamp):
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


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
    msg.data = array.array('B', np.ascontiguousarray(image).tobytes())
    return msg


def _convert(image, encoding, desired):
    if desired is None or desired == encoding:
        return image
    if desired not in ENCODINGS:
        raise EvidenceError(f'desired encoding must be one of {", ".join(ENCODINGS)}, '
                            f'got {desired!r}')
    import cv2
    codes = {('bgr8', 'rgb8'): cv2.COLOR_BGR2RGB, ('rgb8', 'bgr8'): cv2.COLOR_RGB2BGR,
             ('mono8', 'rgb8'): cv2.COLOR_GRAY2RGB, ('mono8', 'bgr8'): cv2.COLOR_GRAY2BGR,
             ('rgb8', 'mono8'): cv2.COLOR_RGB2GRAY, ('bgr8', 'mono8'): cv2.COLOR_BGR2GRAY}
    return cv2.cvtColor(image, codes[(encoding, desired)])


def msg_to_image(msg, desired_encoding=None):
    """Return the pixels of a ``sensor_msgs/Image`` as a numpy array.

    Parameters
    ----------
    msg : sensor_msgs.msg.Image
        rgb8, bgr8 or mono8, rows ``step`` bytes apart (``step`` >= width * channels).
    desired_encoding : str, optional
        Convert to ``'rgb8'``, ``'bgr8'`` or ``'mono8'``; None keeps the message's encoding.

    Returns
    -------
    numpy.ndarray
        (H, W, 3) or (H, W) uint8, a copy (C-contiguous) independent of the message.

    Raises
    ------
    EvidenceError
        For another encoding, or a ``step`` or data length that does not fit the size.
    """
    encoding = msg.encoding
    if encoding not in ENCODINGS:
        raise EvidenceError(f'image encoding must be one of {", ".join(ENCODINGS)}, '
                            f'got {encoding!r}')
    channels = ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise EvidenceError(f'image size must be positive, got {width}x{height}')
    row = width * channels
    if step < row:
        raise EvidenceError(f'image step {step} is less than width * channels = {row}')
    data = np.frombuffer(msg.data, dtype=np.uint8)
    # The last row needs only `row` bytes, not a whole `step`.
    needed = step * (height - 1) + row
    if data.size < needed:
        raise EvidenceError(f'a {width}x{height} {encoding} image with step {step} needs '
                            f'{needed} bytes of data, got {data.size}')
    rows = np.lib.stride_tricks.as_strided(data, shape=(height, row), strides=(step, 1))
    shape = (height, width) if channels == 1 else (height, width, 3)
    image = np.ascontiguousarray(rows).reshape(shape)
    return _convert(image, encoding, desired_encoding)


def _compressed_kind(fmt):
    text = fmt.lower()
    if 'png' in text:
        return 'png'
    if 'jpeg' in text or 'jpg' in text:
        return 'jpeg'
    raise EvidenceError(f'compressed image format must be png or jpeg, got {fmt!r}')


DECODE_REDUCTIONS = (1, 2, 4, 8)
"""The factors by which :func:`compressed_to_image` can shrink an image while decoding it."""


def compressed_to_image(msg, desired_encoding='rgb8', reduction=1):
    """Decode a ``sensor_msgs/CompressedImage`` (png or jpeg).

    Parameters
    ----------
    msg : sensor_msgs.msg.CompressedImage
        ``format`` ``'png'``, ``'jpeg'`` or image_transport's ``'rgb8; png compressed bgr8'``
        style.
    desired_encoding : str
        ``'rgb8'`` (default), ``'bgr8'`` or ``'mono8'``.
    reduction : {1, 2, 4, 8}
        Deliver the image at 1/reduction of its size in each axis. A JPEG is decoded by the
        reduced inverse DCT (OpenCV's ``IMREAD_REDUCED_*``), which costs less than decoding it
        whole; a PNG is decoded whole and shrunk by area averaging (``cv2.INTER_AREA``). An
        image whose sides do not divide by the factor comes out ``ceil(side / reduction)``
        pixels wide or high.

    Returns
    -------
    numpy.ndarray
        (H, W, 3) or (H, W) uint8.

    Raises
    ------
    EvidenceError
        For another format, data that does not decode, or a reduction not in
        :data:`DECODE_REDUCTIONS`.
    """
    import cv2
    kind = _compressed_kind(msg.format)
    data = np.frombuffer(msg.data, dtype=np.uint8)
    if desired_encoding not in ENCODINGS:
        raise EvidenceError(f'desired encoding must be one of {", ".join(ENCODINGS)}, '
                            f'got {desired_encoding!r}')
    if isinstance(reduction, bool) or reduction not in DECODE_REDUCTIONS:
        raise EvidenceError(f'decode reduction must be one of {DECODE_REDUCTIONS}, '
                            f'got {reduction!r}')
    # (OpenCV shrinks a reduced PNG by bilinear sampling, which aliases at 1/4 and 1/8.)
    flag = _reduced_flags(cv2)[desired_encoding == 'mono8'][
        reduction if kind == 'jpeg' else 1]
    image = cv2.imdecode(data, flag) if data.size else None
    if image is None:
        raise EvidenceError(f'compressed image ({msg.format}, {data.size} bytes) does not '
                            f'decode: corrupt or truncated data')
    if kind != 'jpeg' and reduction > 1:
        size = (-(-image.shape[1] // reduction), -(-image.shape[0] // reduction))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    return _convert(image, 'mono8' if image.ndim == 2 else 'bgr8', desired_encoding)


def _reduced_flags(cv2):
    """{is_mono: {reduction: imdecode flag}}."""
    return {False: {1: cv2.IMREAD_COLOR, 2: cv2.IMREAD_REDUCED_COLOR_2,
                    4: cv2.IMREAD_REDUCED_COLOR_4, 8: cv2.IMREAD_REDUCED_COLOR_8},
            True: {1: cv2.IMREAD_GRAYSCALE, 2: cv2.IMREAD_REDUCED_GRAYSCALE_2,
                   4: cv2.IMREAD_REDUCED_GRAYSCALE_4, 8: cv2.IMREAD_REDUCED_GRAYSCALE_8}}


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

def camera_info_to_fields(msg):
    """Return the fields of a ``sensor_msgs/CameraInfo`` as Camera uses them.

    Returns
    -------
    dict
        ``width``, ``height`` (int), ``distortion_model`` (str), ``d`` (n,), ``k`` (9,),
        ``r`` (9,), ``p`` (12,) float64 arrays (row-major).
    """
    return {'width': int(msg.width), 'height': int(msg.height),
            'distortion_model': str(msg.distortion_model),
            'd': np.asarray(msg.d, dtype=np.float64).copy(),
            'k': np.asarray(msg.k, dtype=np.float64).copy(),
            'r': np.asarray(msg.r, dtype=np.float64).copy(),
            'p': np.asarray(msg.p, dtype=np.float64).copy()}


def fields_to_camera_info(fields, stamp_ns=0, frame_id=''):
    """Return a ``sensor_msgs/CameraInfo`` of the fields of :func:`camera_info_to_fields`.

    Parameters
    ----------
    fields : dict
        ``width``, ``height``, ``distortion_model``, ``d``, ``k`` (9), ``r`` (9), ``p`` (12),
        as ``Camera.camera_info_fields()`` returns.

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
    return msg


def pose_to_fields(pose):
    """Return a ``geometry_msgs/Pose`` (or PoseStamped) as (position (3,), orientation_xyzw (4,)).

    Returns
    -------
    tuple of numpy.ndarray
        Metres and a unit quaternion (x, y, z, w), float64.
    """
    pose = getattr(pose, 'pose', pose)
    position = np.array([pose.position.x, pose.position.y, pose.position.z], dtype=np.float64)
    q = pose.orientation
    return position, np.array([q.x, q.y, q.z, q.w], dtype=np.float64)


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


def camera_from_messages(name, camera_info, pose):
    """Return a :class:`hmmapf_ros.camera.Camera` of a CameraInfo and its camera_pose.

    Parameters
    ----------
    name : str
        The camera's name (``cam0``).
    camera_info : sensor_msgs.msg.CameraInfo
    pose : geometry_msgs.msg.PoseStamped or geometry_msgs.msg.Pose
        The pose of ``<name>_optical`` in ``world``.

    Raises
    ------
    CalibrationError
        From Camera's validation (e.g. an all-zero K of an uncalibrated camera).
    """
    from hmmapf_ros.camera import Camera
    fields = camera_info_to_fields(camera_info)
    if fields['distortion_model'] not in ('plumb_bob', ''):
        raise CalibrationError(f'camera {name}: distortion model must be plumb_bob, got '
                               f'{fields["distortion_model"]!r}')
    position, orientation = pose_to_fields(pose)
    return Camera.from_camera_info(name, fields['width'], fields['height'], fields['k'],
                                   fields['d'], position, orientation)


# -- body ----------------------------------------------------------------------------------

def _dof_names(names):
    if names is not None:
        return tuple(names)
    from hmmapf_ros.body import DOF_NAMES
    return tuple(DOF_NAMES)


def joint_state_to_msg(pose, stamp_ns=0, names=None, frame_id='world'):
    """Return a ``sensor_msgs/JointState`` of a 31-DOF pose.

    Parameters
    ----------
    pose : array_like
        (31,) float64: radians, and metres for the pelvis translation (indices 3-5).
    names : sequence of str, optional
        The DOF names (default ``hmmapf_ros.body.DOF_NAMES``).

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


def msg_to_joint_positions(msg, names=None):
    """Return the 31-DOF pose of a ``sensor_msgs/JointState``, in the order of ``names``.

    The message may list the joints in any order and hold extra joints.

    Returns
    -------
    numpy.ndarray
        (31,) float64.

    Raises
    ------
    ConfigError
        If a name is missing or ``position`` and ``name`` differ in length.
    """
    names = _dof_names(names)
    position = np.asarray(msg.position, dtype=np.float64)
    if position.size != len(msg.name):
        raise ConfigError(f'JointState has {len(msg.name)} names but {position.size} '
                          f'positions')
    index = {name: i for i, name in enumerate(msg.name)}
    missing = [n for n in names if n not in index]
    if missing:
        raise ConfigError(f'JointState lacks {", ".join(missing)}')
    return position[[index[n] for n in names]]


def markers_to_msg(names, positions, stamp_ns=0, frame_id='world'):
    """Return a ``hmmapf_ros/MarkerSet`` of marker names and positions.

    Parameters
    ----------
    names : sequence of str
        (n,) marker names (the 15 of ``hmmapf_ros.body.MARKER_NAMES``).
    positions : array_like
        (n, 3) float64 metres in ``frame_id``.
    """
    from geometry_msgs.msg import Point
    from hmmapf_ros.msg import MarkerSet
    positions = np.asarray(positions, dtype=np.float64)
    names = list(names)
    if positions.shape != (len(names), 3):
        raise ConfigError(f'marker positions must have shape ({len(names)}, 3), got '
                          f'{positions.shape}')
    return MarkerSet(header=make_header(stamp_ns, frame_id), names=names,
                     positions=[Point(x=x, y=y, z=z) for x, y, z in positions.tolist()])


def msg_to_markers(msg):
    """Return (names tuple, positions (n, 3) float64 metres) of a ``hmmapf_ros/MarkerSet``."""
    if len(msg.names) != len(msg.positions):
        raise ConfigError(f'MarkerSet has {len(msg.names)} names but {len(msg.positions)} '
                          f'positions')
    positions = np.array([[p.x, p.y, p.z] for p in msg.positions],
                         dtype=np.float64).reshape(-1, 3)
    return tuple(msg.names), positions
