"""Small dataset-like rosbag2 MCAP bags for the reader and player tests, written with rosbags.

The layout follows docs/interfaces.md: the description and each camera's pose once at the
start, then per frame each camera's image and camera_info, the ground-truth markers and joint
states, plus a topic of a custom type (``acme_msgs/msg/Widget``) that this package does not
know. Every message's log time equals its header stamp.
"""

from dataclasses import dataclass, field
import zlib

import numpy as np

T0_NS = 1_700_000_000 * 10**9 + 250_000_000
CUSTOM_TYPE = 'acme_msgs/msg/Widget'
CUSTOM_MSG = """std_msgs/Header header
float64 value
string label
int32[] counts
"""
DOF_NAMES = (
    'pelvis_rx pelvis_ry pelvis_rz pelvis_tx pelvis_ty pelvis_tz lhip_rx lhip_ry lhip_rz '
    'lknee_ry rhip_rx rhip_ry rhip_rz rknee_ry lclavicle_rx lclavicle_ry lshoulder_rx '
    'lshoulder_ry lshoulder_rz lelbow_ry rclavicle_rx rclavicle_ry rshoulder_rx rshoulder_ry '
    'rshoulder_rz relbow_ry thorax_ry thorax_rz head_rx head_ry head_rz').split()
MARKER_NAMES = (
    'thorax', 'pelvis', 'left_shoulder', 'left_elbow', 'left_wrist', 'right_shoulder',
    'right_elbow', 'right_wrist', 'left_hip', 'left_knee', 'left_ankle', 'right_hip',
    'right_knee', 'right_ankle', 'head')


@dataclass
class Expected:
    """What a test bag holds, for assertions."""

    messages: list = field(default_factory=list)  # (topic, type, log_time_ns, info dict)
    cameras: tuple = ()
    frame_stamps_ns: tuple = ()

    def topics(self):
        counts = {}
        for topic, type_name, _, _ in self.messages:
            counts.setdefault(topic, [type_name, 0])[1] += 1
        return {topic: tuple(value) for topic, value in counts.items()}


def typestore_with_custom():
    """Return a fresh Jazzy typestore with hmmapf_ros's and the custom test type registered."""
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    from hmmapf_ros.bags.types import message_definitions
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in message_definitions().items():
        types.update(get_types_from_msg(text, name))
    types.update(get_types_from_msg(CUSTOM_MSG, CUSTOM_TYPE))
    store.register(types)
    return store


def image_pixels(camera_index, frame, height, width):
    """Return the deterministic (height, width, 3) uint8 pixels of one test frame."""
    rng = np.random.default_rng(1000 * camera_index + frame)
    return rng.integers(0, 256, size=(height, width, 3), dtype=np.uint8)


def write_test_bag(path, *, n_cameras=2, n_frames=5, width=32, height=24, fps=30.0,
                   custom=True, compressed=True, bare_mcap=False):
    """Write a dataset-like bag and return what it holds.

    Parameters
    ----------
    path : pathlib.Path
        The bag directory to create (or, with ``bare_mcap``, the directory the bare ``.mcap``
        file is moved into: the file's path is in the returned ``Expected.path``).

    Returns
    -------
    Expected
    """
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    store = typestore_with_custom()
    t = store.types
    expected = Expected(cameras=tuple(f'cam{i}' for i in range(n_cameras)))

    def header(stamp_ns, frame_id):
        return t['std_msgs/msg/Header'](
            stamp=t['builtin_interfaces/msg/Time'](sec=stamp_ns // 10**9,
                                                   nanosec=stamp_ns % 10**9),
            frame_id=frame_id)

    never = QosTime(sec=0, nsec=0)
    latched = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE,
                  QosDurability.TRANSIENT_LOCAL, never, never, QosLiveliness.AUTOMATIC, never,
                  False)
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if compressed:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        connections = {}

        def add(topic, type_name, qos=()):
            connections[topic] = writer.add_connection(topic, type_name, typestore=store,
                                                       offered_qos_profiles=qos)

        add('/dataset/description', 'std_msgs/msg/String', [latched])
        for cam in expected.cameras:
            add(f'/{cam}/camera_pose', 'geometry_msgs/msg/PoseStamped', [latched])
        for cam in expected.cameras:
            add(f'/{cam}/image_raw', 'sensor_msgs/msg/Image')
            add(f'/{cam}/camera_info', 'sensor_msgs/msg/CameraInfo')
        add('/ground_truth/markers', 'hmmapf_ros/msg/MarkerSet')
        add('/ground_truth/joint_states', 'sensor_msgs/msg/JointState')
        if custom:
            add('/acme/widget', CUSTOM_TYPE)

        def write(topic, type_name, stamp_ns, msg, info):
            data = store.serialize_cdr(msg, type_name)
            writer.write(connections[topic], stamp_ns, data)
            info = dict(info, crc=zlib.crc32(data), size=len(data))
            expected.messages.append((topic, type_name, stamp_ns, info))

        text = f'subject: test\nframes: {n_frames}\ncameras: {list(expected.cameras)}\n'
        write('/dataset/description', 'std_msgs/msg/String', T0_NS,
              t['std_msgs/msg/String'](data=text), {'text': text})
        for index, cam in enumerate(expected.cameras):
            position = (float(index), -2.0, 1.5)
            pose = t['geometry_msgs/msg/Pose'](
                position=t['geometry_msgs/msg/Point'](x=position[0], y=position[1],
                                                      z=position[2]),
                orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
            write(f'/{cam}/camera_pose', 'geometry_msgs/msg/PoseStamped', T0_NS,
                  t['geometry_msgs/msg/PoseStamped'](header=header(T0_NS, 'world'), pose=pose),
                  {'stamp_ns': T0_NS, 'position': position})
        stamps = []
        for frame in range(n_frames):
            stamp_ns = T0_NS + int(round(frame * 1e9 / fps))
            stamps.append(stamp_ns)
            for index, cam in enumerate(expected.cameras):
                pixels = image_pixels(index, frame, height, width)
                image = t['sensor_msgs/msg/Image'](
                    header=header(stamp_ns, f'{cam}_optical'), height=height, width=width,
                    encoding='rgb8', is_bigendian=0, step=width * 3,
                    data=pixels.reshape(-1))
                write(f'/{cam}/image_raw', 'sensor_msgs/msg/Image', stamp_ns, image,
                      {'stamp_ns': stamp_ns, 'frame': frame,
                       'pixels_crc': zlib.crc32(pixels.tobytes())})
                k = np.array([500.0, 0, width / 2, 0, 500.0, height / 2, 0, 0, 1])
                p = np.array([500.0, 0, width / 2, 0, 0, 500.0, height / 2, 0, 0, 0, 1, 0])
                info = t['sensor_msgs/msg/CameraInfo'](
                    header=header(stamp_ns, f'{cam}_optical'), height=height, width=width,
                    distortion_model='plumb_bob', d=np.zeros(5), k=k,
                    r=np.eye(3).reshape(-1), p=p, binning_x=0, binning_y=0,
                    roi=t['sensor_msgs/msg/RegionOfInterest'](
                        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
                write(f'/{cam}/camera_info', 'sensor_msgs/msg/CameraInfo', stamp_ns, info,
                      {'stamp_ns': stamp_ns})
            markers = np.arange(45, dtype=np.float64).reshape(15, 3) * 0.01 + frame
            write('/ground_truth/markers', 'hmmapf_ros/msg/MarkerSet', stamp_ns,
                  t['hmmapf_ros/msg/MarkerSet'](
                      header=header(stamp_ns, 'world'), names=list(MARKER_NAMES),
                      positions=[t['geometry_msgs/msg/Point'](x=x, y=y, z=z)
                                 for x, y, z in markers], spread_m=np.zeros(0)),
                  {'stamp_ns': stamp_ns, 'markers': markers})
            joints = np.linspace(-1.0, 1.0, 31) * (frame + 1)
            write('/ground_truth/joint_states', 'sensor_msgs/msg/JointState', stamp_ns,
                  t['sensor_msgs/msg/JointState'](
                      header=header(stamp_ns, 'world'), name=list(DOF_NAMES), position=joints,
                      velocity=np.zeros(0), effort=np.zeros(0)),
                  {'stamp_ns': stamp_ns, 'position': joints})
            if custom:
                widget = t[CUSTOM_TYPE](header=header(stamp_ns, 'world'), value=frame * 0.5,
                                        label=f'widget {frame}',
                                        counts=np.arange(frame, dtype=np.int32))
                write('/acme/widget', CUSTOM_TYPE, stamp_ns, widget,
                      {'stamp_ns': stamp_ns, 'value': frame * 0.5})
    expected.frame_stamps_ns = tuple(stamps)
    expected.path = path
    if bare_mcap:
        mcap = next(path.glob('*.mcap'))
        expected.path = mcap
        (path / 'metadata.yaml').unlink()
    return expected


def write_mcap_without_schemas(path, type_name, known_data):
    """Write a bare .mcap whose /mystery (of type_name) and /chatter (String) lack schemas."""
    from mcap.writer import Writer
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema(name=type_name, encoding='', data=b'')
        channel = writer.register_channel(topic='/mystery', message_encoding='cdr',
                                          schema_id=schema)
        writer.add_message(channel, log_time=T0_NS, publish_time=T0_NS, data=b'\x00\x01\x00\x00')
        string_schema = writer.register_schema(name='std_msgs/msg/String', encoding='', data=b'')
        string_channel = writer.register_channel(topic='/chatter', message_encoding='cdr',
                                                 schema_id=string_schema)
        writer.add_message(string_channel, log_time=T0_NS + 1, publish_time=T0_NS + 1,
                           data=known_data)
        writer.finish()
