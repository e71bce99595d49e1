"""Message fields to the library's arrays and objects, read duck-typed (no message types).

The readers work on any object with a ROS message's fields: rclpy's messages in the nodes and
rosbags' deserialised ones in the bag readers and the evaluation, so the library reads bags
without ROS installed. Images (``sensor_msgs/Image`` rgb8, bgr8 and mono8 with any row
``step``; ``sensor_msgs/CompressedImage`` png and jpeg), ``sensor_msgs/CameraInfo`` and
``geometry_msgs/Pose`` fields (as :class:`hmmapf_ros.camera.Camera` consumes them), the
31-DOF ``sensor_msgs/JointState``, ``hmmapf_ros/MarkerSet`` and ``builtin_interfaces/Time``.
Units are SI throughout; stamps are integer nanoseconds. The writers, which build message
objects, are :mod:`hmmapf_ros.ros.conversions`.
"""

import numpy as np

from hmmapf_ros.errors import CalibrationError, ConfigError, EvidenceError

ENCODINGS = {'rgb8': 3, 'bgr8': 3, 'mono8': 1}
NS_PER_S = 1_000_000_000


def time_to_ns(stamp):
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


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


#: Encodings read by conversion to one of :data:`ENCODINGS`: name -> (bytes per pixel, the
#: OpenCV conversion's name in ``cv2``, what it gives). ROS's ``yuv422`` is UYVY,
#: ``yuv422_yuy2`` (also written ``yuyv``) is YUYV; ``bayer_<pattern>8`` names the colour of
#: the first row's first two pixels and the second row's (OpenCV's ``COLOR_Bayer<pattern>``).
CONVERTED_ENCODINGS = {
    'bgra8': (4, 'COLOR_BGRA2BGR', 'bgr8'),
    'rgba8': (4, 'COLOR_RGBA2RGB', 'rgb8'),
    'yuv422': (2, 'COLOR_YUV2BGR_UYVY', 'bgr8'),
    'uyvy': (2, 'COLOR_YUV2BGR_UYVY', 'bgr8'),
    'yuv422_yuy2': (2, 'COLOR_YUV2BGR_YUYV', 'bgr8'),
    'yuyv': (2, 'COLOR_YUV2BGR_YUYV', 'bgr8'),
    'bayer_rggb8': (1, 'COLOR_BayerRGGB2BGR', 'bgr8'),
    'bayer_bggr8': (1, 'COLOR_BayerBGGR2BGR', 'bgr8'),
    'bayer_gbrg8': (1, 'COLOR_BayerGBRG2BGR', 'bgr8'),
    'bayer_grbg8': (1, 'COLOR_BayerGRBG2BGR', 'bgr8'),
}
READABLE_ENCODINGS = tuple(ENCODINGS) + tuple(CONVERTED_ENCODINGS)


def _pixel_rows(msg, encoding, bytes_per_pixel):
    """The message's pixel bytes as (H, W * bytes_per_pixel) uint8, checked against its size."""
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise EvidenceError(f'image size must be positive, got {width}x{height}')
    row = width * bytes_per_pixel
    if step < row:
        raise EvidenceError(f'image step {step} is less than width * bytes per pixel = {row}')
    if encoding in ('yuv422', 'uyvy', 'yuv422_yuy2', 'yuyv') and width % 2:
        raise EvidenceError(f'a {encoding} image needs an even width, got {width}')
    data = np.frombuffer(msg.data, dtype=np.uint8)
    # The last row needs only `row` bytes, not a whole `step`.
    needed = step * (height - 1) + row
    if data.size < needed:
        raise EvidenceError(f'a {width}x{height} {encoding} image with step {step} needs '
                            f'{needed} bytes of data, got {data.size}')
    rows = np.lib.stride_tricks.as_strided(data, shape=(height, row), strides=(step, 1))
    return np.ascontiguousarray(rows)


def decode_image_msg(msg):
    """The pixels of a ``sensor_msgs/Image`` in one of :data:`ENCODINGS`, and which.

    rgb8, bgr8 and mono8 come as they are; bgra8 and rgba8 lose their alpha; yuv422 (UYVY),
    yuv422_yuy2 / yuyv (YUYV) and the four 8-bit Bayer patterns are converted to bgr8 by
    OpenCV.

    Returns
    -------
    (numpy.ndarray, str)
        (H, W, 3) or (H, W) uint8, C-contiguous, and 'rgb8', 'bgr8' or 'mono8'. An rgb8,
        bgr8 or mono8 image with unpadded rows is a view of the message's data (no copy);
        padded rows and converted encodings are copied.

    Raises
    ------
    EvidenceError
        For another encoding, or a ``step`` or data length that does not fit the size.
    """
    encoding = msg.encoding
    height, width = int(msg.height), int(msg.width)
    if encoding in ENCODINGS:
        channels = ENCODINGS[encoding]
        rows = _pixel_rows(msg, encoding, channels)
        return rows.reshape((height, width) if channels == 1 else (height, width, 3)), encoding
    if encoding not in CONVERTED_ENCODINGS:
        raise EvidenceError(f'image encoding must be one of {", ".join(READABLE_ENCODINGS)}, '
                            f'got {encoding!r}')
    import cv2
    size, code, gives = CONVERTED_ENCODINGS[encoding]
    rows = _pixel_rows(msg, encoding, size)
    shape = (height, width) if size == 1 else (height, width, size)
    return np.ascontiguousarray(cv2.cvtColor(rows.reshape(shape), getattr(cv2, code))), gives


def msg_to_image(msg, desired_encoding=None):
    """Return the pixels of a ``sensor_msgs/Image`` as a numpy array.

    Parameters
    ----------
    msg : sensor_msgs.msg.Image
        Any of :data:`READABLE_ENCODINGS` (:func:`decode_image_msg`), rows ``step`` bytes
        apart (``step`` >= width * bytes per pixel).
    desired_encoding : str, optional
        Convert to ``'rgb8'``, ``'bgr8'`` or ``'mono8'``; None keeps the message's encoding
        when it is one of those (and gives bgr8 or rgb8 for the converted ones).

    Returns
    -------
    numpy.ndarray
        (H, W, 3) or (H, W) uint8, C-contiguous: a view of the message's data when neither a
        conversion nor padded rows need a copy (:func:`decode_image_msg`), else a copy.

    Raises
    ------
    EvidenceError
        For another encoding, or a ``step`` or data length that does not fit the size.
    """
    image, encoding = decode_image_msg(msg)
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


def camera_info_to_fields(msg):
    """Return the fields of a ``sensor_msgs/CameraInfo`` as Camera uses them.

    Returns
    -------
    dict
        ``width``, ``height`` (int), ``distortion_model`` (str), ``d`` (n,), ``k`` (9,),
        ``r`` (9,), ``p`` (12,) float64 arrays (row-major), ``binning_x``, ``binning_y``
        (int) and ``roi``: a dict of ``x_offset``, ``y_offset``, ``width``, ``height`` (int)
        and ``do_rectify`` (bool).
    """
    roi = getattr(msg, 'roi', None)
    return {'width': int(msg.width), 'height': int(msg.height),
            'distortion_model': str(msg.distortion_model),
            'd': np.asarray(msg.d, dtype=np.float64).copy(),
            'k': np.asarray(msg.k, dtype=np.float64).copy(),
            'r': np.asarray(msg.r, dtype=np.float64).copy(),
            'p': np.asarray(msg.p, dtype=np.float64).copy(),
            'binning_x': int(getattr(msg, 'binning_x', 0)),
            'binning_y': int(getattr(msg, 'binning_y', 0)),
            'roi': {key: int(getattr(roi, key, 0))
                    for key in ('x_offset', 'y_offset', 'width', 'height')} |
            {'do_rectify': bool(getattr(roi, 'do_rectify', False))}}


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


EVIDENCE_MAP_ENCODING = '32FC1'


def msg_to_evidence_map(msg):
    """Return an evidence map (silhouette or edges) of a ``sensor_msgs/Image`` in 32FC1.

    The ``evidence`` node publishes each map as it computed it: float32, values in [0, 1].

    Returns
    -------
    numpy.ndarray, shape (height, width), float32
        C-contiguous; a view of the message's data where it can be (unpadded little-endian
        rows), else a copy.

    Raises
    ------
    EvidenceError
        For another encoding, a step or data size that does not match, values outside [0, 1].
    """
    if msg.encoding != EVIDENCE_MAP_ENCODING:
        raise EvidenceError(f'an evidence map must be {EVIDENCE_MAP_ENCODING}, got '
                            f'{msg.encoding!r}')
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height < 1 or width < 1 or step < 4 * width or len(msg.data) != step * height:
        raise EvidenceError(f'an evidence map of {width}x{height} with step {step} cannot '
                            f'hold {len(msg.data)} bytes')
    dtype = np.dtype('>f4' if msg.is_bigendian else '<f4')
    rows = np.frombuffer(msg.data, dtype=np.uint8).reshape(height, step)
    if step != 4 * width:
        rows = np.ascontiguousarray(rows[:, :4 * width])     # padded rows: one copy
    # Unpadded little-endian rows (the evidence node's) are read in place, without a copy.
    values = rows.view(dtype).reshape(height, width).astype(np.float32, copy=False)
    if not np.all(np.isfinite(values)) or values.min() < 0.0 or values.max() > 1.0:
        raise EvidenceError('an evidence map must hold values in [0, 1]')
    return values


def calibration_key(camera_info, pose):
    """Return a hashable key of everything in a CameraInfo and pose that a Camera is built from.

    Two messages with equal keys give the same :func:`camera_from_messages`; any change (image
    size, distortion model or coefficients, K, R, P, the pose) changes the key, so a cache of
    cameras by key never serves a stale calibration.
    """
    fields = camera_info_to_fields(camera_info)
    position, orientation = pose_to_fields(pose)
    return (fields['width'], fields['height'], fields['distortion_model'],
            *(tuple(fields[k].tolist()) for k in ('d', 'k', 'r', 'p')),
            fields['binning_x'], fields['binning_y'], tuple(fields['roi'].values()),
            tuple(position.tolist()), tuple(orientation.tolist()))


def camera_from_messages(name, camera_info, pose):
    """Return a :class:`hmmapf_ros.camera.Camera` of a CameraInfo and its camera_pose.

    The distortion model is ``plumb_bob`` (5 coefficients, or 4), ``rational_polynomial`` (8)
    or ``equidistant`` (4, OpenCV's fisheye k1..k4); an empty one is taken from the number of
    coefficients (plumb_bob, or rational_polynomial for 8). ``width``, ``height``, ``k`` and
    ``d`` are the full-resolution calibration (REP 104); a ``roi`` and ``binning_x/y`` turn it
    into the camera of the cropped, binned image the driver sends
    (:meth:`hmmapf_ros.camera.Camera.binned_region`), which is the size the images must have.
    ``roi.do_rectify`` only concerns rectified images (``image_rect``): the raw images read here
    are the raw region, whatever it says.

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
        For an unknown distortion model (the message names it), coefficients of the wrong
        number, a roi outside the sensor, or from Camera's validation (e.g. an all-zero K of an
        uncalibrated camera).
    """
    from hmmapf_ros.camera import Camera, DISTORTION_MODELS
    fields = camera_info_to_fields(camera_info)
    model = fields['distortion_model']
    if model not in DISTORTION_MODELS + ('',):
        raise CalibrationError(
            f'camera {name}: distortion model {model!r} is not supported; supported: '
            f'{", ".join(DISTORTION_MODELS)}')
    position, orientation = pose_to_fields(pose)
    try:
        camera = Camera.from_camera_info(name, fields['width'], fields['height'], fields['k'],
                                         fields['d'], position, orientation, model or None)
    except CalibrationError as error:
        raise CalibrationError(f'camera {name}: {error}') from None
    roi = fields['roi']
    return camera.binned_region(roi['x_offset'], roi['y_offset'], roi['width'], roi['height'],
                                fields['binning_x'], fields['binning_y'])


def _dof_names(names):
    if names is not None:
        return tuple(names)
    from hmmapf_ros.body import DOF_NAMES
    return tuple(DOF_NAMES)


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


def msg_to_markers(msg):
    """Return (names tuple, positions (n, 3) float64 metres) of a ``hmmapf_ros/MarkerSet``."""
    if len(msg.names) != len(msg.positions):
        raise ConfigError(f'MarkerSet has {len(msg.names)} names but {len(msg.positions)} '
                          f'positions')
    positions = np.array([[p.x, p.y, p.z] for p in msg.positions],
                         dtype=np.float64).reshape(-1, 3)
    return tuple(msg.names), positions
