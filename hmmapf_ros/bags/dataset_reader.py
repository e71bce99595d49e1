"""Reading dataset bags back, ROS-free: cameras, frames, images and ground truth.

A dataset bag (docs/interfaces.md, "Dataset bags"; written by
:mod:`hmmapf_ros.bags.dataset_writer`) is read with :class:`hmmapf_ros.bags.reader.BagReader`
and rosbags' message objects, which carry the ``sensor_msgs`` fields: no rclpy is needed.
:func:`open_dataset_bag` indexes the bag once (description, camera calibrations, frame stamps,
ground truth); :meth:`DatasetBag.frames` then decodes the images frame by frame, as
:class:`hmmapf_ros.tracking.live.CameraFrame` sets (what the tracker node builds from its synchronised
topics).
"""

from dataclasses import dataclass

import cv2
import numpy as np
import yaml

from hmmapf_ros.bags.dataset_writer import (
    DESCRIPTION_TOPIC, JOINT_STATES_TOPIC, MARKERS_TOPIC)
from hmmapf_ros.bags.reader import BagReader
from hmmapf_ros.body import DOF_NAMES, MARKER_NAMES
from hmmapf_ros.errors import BagError, EvidenceError
from hmmapf_ros.message_fields import decode_image_msg

IMAGE_TYPE = 'sensor_msgs/msg/Image'
COMPRESSED_TYPE = 'sensor_msgs/msg/CompressedImage'


def decode_image(msg, type_name):
    """Decode a rosbags ``sensor_msgs/Image`` or ``CompressedImage`` into an array.

    Parameters
    ----------
    msg : object
        The deserialised message (fields as in sensor_msgs).
    type_name : str
        ``'sensor_msgs/msg/Image'`` or ``'sensor_msgs/msg/CompressedImage'``.

    Returns
    -------
    image : numpy.ndarray
        (H, W, 3) or (H, W) uint8.
    encoding : str
        'rgb8', 'bgr8' or 'mono8' (other raw encodings are converted,
        :func:`hmmapf_ros.message_fields.decode_image_msg`).

    Raises
    ------
    BagError
        For an unsupported encoding or format, or data that does not decode.
    """
    if type_name == COMPRESSED_TYPE:
        fmt = str(msg.format).lower()
        if 'png' not in fmt and 'jpeg' not in fmt and 'jpg' not in fmt:
            raise BagError(f'compressed image format must be png or jpeg, got {msg.format!r}')
        data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
        image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
        if image is None:
            raise BagError(f'compressed image ({msg.format}, {data.size} bytes) does not decode')
        return image, ('mono8' if image.ndim == 2 else 'bgr8')
    if type_name == IMAGE_TYPE:
        try:
            return decode_image_msg(msg)
        except EvidenceError as error:
            raise BagError(str(error)) from None
    raise BagError(f'not an image message type: {type_name}')


@dataclass(frozen=True)
class GroundTruth:
    """The ground truth of the person frames, in frame order.

    Attributes
    ----------
    stamps_ns : numpy.ndarray, shape (F,) int64
    markers : numpy.ndarray, shape (F, 15, 3)
        The motion capture's 15 joints (``MARKER_NAMES`` order), metres, world frame.
    poses : numpy.ndarray, shape (F, 31)
        Our model fitted to the motion capture (``DOF_NAMES`` order).
    """

    stamps_ns: np.ndarray
    markers: np.ndarray
    poses: np.ndarray


class DatasetBag:
    """An indexed dataset bag (use :func:`open_dataset_bag`; a context manager).

    Attributes
    ----------
    path : str
    description : dict
        The ``/dataset/description`` YAML.
    cameras : list of hmmapf_ros.camera.Camera
        Full-resolution calibrations, in the description's camera order.
    stamps_ns : numpy.ndarray, shape (N,) int64
        Every frame's stamp (background frames first).
    n_background_frames : int
    ground_truth : GroundTruth
    """

    def __init__(self, path):
        from hmmapf_ros.message_fields import camera_from_messages
        self.path = str(path)
        self._reader = BagReader(path).open()
        try:
            topics = self._reader.topics
            if DESCRIPTION_TOPIC not in topics:
                raise BagError(f'bag {path}: no {DESCRIPTION_TOPIC}: not a dataset bag')
            first = next(self._reader.messages([DESCRIPTION_TOPIC]))
            self.description = yaml.safe_load(self._reader.deserialize(first).data)
            names = list(self.description['cameras'])
            self.n_background_frames = int(self.description['n_background_frames'])
            self._image_topics = {}
            for name in names:
                for topic in (f'/{name}/image_raw/compressed', f'/{name}/image_raw'):
                    if topic in topics:
                        self._image_topics[topic] = name
                        break
                else:
                    raise BagError(f'bag {path}: no image topic for camera {name}')
            poses, infos = {}, {}
            for message in self._reader.messages(
                    [f'/{n}/camera_pose' for n in names] + [f'/{n}/camera_info' for n in names]):
                name = message.topic.split('/')[1]
                store = poses if message.topic.endswith('camera_pose') else infos
                if name not in store:
                    store[name] = self._reader.deserialize(message)
                if len(poses) == len(infos) == len(names):
                    break
            self.cameras = [camera_from_messages(n, infos[n], poses[n]) for n in names]
            self._names = names
            first_topic = next(t for t, n in self._image_topics.items() if n == names[0])
            self.stamps_ns = np.array([m.log_time_ns for m in self._reader.messages(
                [first_topic])], dtype=np.int64)
            self.ground_truth = self._read_ground_truth()
        except BaseException:
            self._reader.close()
            raise

    def _read_ground_truth(self):
        markers, poses = {}, {}
        from hmmapf_ros.message_fields import msg_to_joint_positions, msg_to_markers
        for message in self._reader.messages([MARKERS_TOPIC, JOINT_STATES_TOPIC]):
            msg = self._reader.deserialize(message)
            stamp = message.log_time_ns
            if message.topic == MARKERS_TOPIC:
                names, positions = msg_to_markers(msg)
                order = [names.index(n) for n in MARKER_NAMES]
                markers[stamp] = positions[order]
            else:
                poses[stamp] = msg_to_joint_positions(msg, DOF_NAMES)
        stamps = sorted(set(markers) & set(poses))
        return GroundTruth(np.array(stamps, dtype=np.int64),
                           np.array([markers[s] for s in stamps]).reshape(-1, 15, 3),
                           np.array([poses[s] for s in stamps]).reshape(-1, len(DOF_NAMES)))

    @property
    def camera_names(self):
        """list of str: the cameras, in order."""
        return list(self._names)

    def frames(self, start=0, stop=None, cameras=None):
        """Decode frames ``start`` to ``stop`` (indices over all frames, background included).

        Parameters
        ----------
        start, stop : int
        cameras : sequence of str, optional
            Only these cameras (default all).

        Yields
        ------
        index : int
        frames : list of hmmapf_ros.tracking.live.CameraFrame
            One per camera, in camera order.
        """
        from hmmapf_ros.tracking.live import CameraFrame
        stop = len(self.stamps_ns) if stop is None else min(stop, len(self.stamps_ns))
        if start >= stop:
            return
        wanted = self._names if cameras is None else list(cameras)
        by_name = {c.name: c for c in self.cameras}
        topics = [t for t, n in self._image_topics.items() if n in wanted]
        stamp_index = {int(s): i for i, s in enumerate(self.stamps_ns)}
        pending = {}
        for message in self._reader.messages(topics, start_ns=int(self.stamps_ns[start]),
                                             stop_ns=int(self.stamps_ns[stop - 1]) + 1):
            name = self._image_topics[message.topic]
            image, encoding = decode_image(self._reader.deserialize(message),
                                           message.type_name)
            stamp = message.log_time_ns
            pending.setdefault(stamp, {})[name] = CameraFrame(by_name[name], image, encoding,
                                                              stamp)
            if len(pending[stamp]) == len(wanted):
                group = pending.pop(stamp)
                yield stamp_index[stamp], [group[n] for n in wanted]

    def close(self):
        """Close the bag."""
        self._reader.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()


def open_dataset_bag(path):
    """Open and index a dataset bag.

    Parameters
    ----------
    path : str or os.PathLike
        The bag directory.

    Returns
    -------
    DatasetBag

    Raises
    ------
    BagError
        If it is not a readable dataset bag.
    """
    return DatasetBag(path)
