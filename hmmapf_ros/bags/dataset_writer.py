"""Writing synthetic datasets as rosbag2 MCAP bags (docs/interfaces.md, "Dataset bags").

A dataset bag is a rosbag2 directory (``metadata.yaml`` version 9 and one ``.mcap`` file with
zstd-compressed chunks, each with its CRC) written with rosbags and the mcap library
(:mod:`hmmapf_ros.bags.mcap_storage`), so no ROS installation is needed. In time order:

* at :data:`DATASET_EPOCH_NS`: ``/dataset/description`` (``std_msgs/String``, YAML), every
  ``/<cam>/camera_pose`` (``geometry_msgs/PoseStamped``, frame ``world``), and ``/tf_static``
  (``tf2_msgs/TFMessage``: ``world -> <cam>_optical`` for every camera, the same poses), once;
* frame ``k`` (0-based, background frames included) at ``DATASET_EPOCH_NS + round((k + 1) *
  1e9 / fps)``: per camera the image (``/<cam>/image_raw/compressed``, ``sensor_msgs/
  CompressedImage`` with format ``png`` or ``jpeg``; or ``/<cam>/image_raw``, ``rgb8``) and its
  ``/<cam>/camera_info``; then, for frames showing the person, ``/ground_truth/markers``
  (``hmmapf_ros/MarkerSet``) and ``/ground_truth/joint_states`` (``sensor_msgs/JointState``,
  the 31 DOF names).

Every message's log time equals its ``header.stamp`` (the description has no header; its log
time is the epoch).
"""

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from hmmapf_ros.errors import BagError, ConfigError

#: Stamp of the static messages (2023-11-14T22:13:20Z); frame k is (k + 1) / fps later.
DATASET_EPOCH_NS = 1_700_000_000 * 10**9
COMPRESSIONS = ('jpeg', 'png', 'none')
WORLD_FRAME = 'world'
DESCRIPTION_TOPIC = '/dataset/description'
MARKERS_TOPIC = '/ground_truth/markers'
JOINT_STATES_TOPIC = '/ground_truth/joint_states'
TF_STATIC_TOPIC = '/tf_static'


def frame_stamp_ns(index, fps):
    """Return the stamp of frame ``index`` of a dataset, nanoseconds since the Unix epoch.

    Parameters
    ----------
    index : int
        Frame index, from 0 (background frames included).
    fps : float
        Frame rate, Hz.

    Returns
    -------
    int
        ``DATASET_EPOCH_NS + round((index + 1) * 1e9 / fps)``.
    """
    return DATASET_EPOCH_NS + int(round((index + 1) * 1e9 / fps))


def camera_topics(name, compression):
    """Return the (image, camera_info, camera_pose) topics of camera ``name``."""
    image = f'/{name}/image_raw' + ('' if compression == 'none' else '/compressed')
    return image, f'/{name}/camera_info', f'/{name}/camera_pose'


@dataclass(frozen=True)
class DatasetBagSettings:
    """How images are stored in a dataset bag.

    Attributes
    ----------
    compression : str
        ``'jpeg'`` (default: ~1/10 the size of png for noisy images), ``'png'`` (lossless)
        or ``'none'`` (raw ``rgb8`` ``sensor_msgs/Image``).
    jpeg_quality : int
        JPEG quality, 1-100.
    png_level : int
        PNG (zlib) compression level, 0-9.
    """

    compression: str = 'jpeg'
    jpeg_quality: int = 85
    png_level: int = 3

    def __post_init__(self):
        if self.compression not in COMPRESSIONS:
            raise ConfigError(f'compression must be one of {COMPRESSIONS}, got '
                              f'{self.compression!r}')
        if not 1 <= int(self.jpeg_quality) <= 100:
            raise ConfigError(f'jpeg_quality must be in [1, 100], got {self.jpeg_quality}')
        if not 0 <= int(self.png_level) <= 9:
            raise ConfigError(f'png_level must be in [0, 9], got {self.png_level}')


class DatasetBagWriter:
    """Writes one dataset bag; use as a context manager.

    Parameters
    ----------
    path : str or os.PathLike
        The bag directory to create (must not exist).
    cameras : sequence of hmmapf_ros.camera.Camera
    fps : float
        Frame rate of the sequence, Hz.
    description : dict
        Provenance written as YAML on ``/dataset/description`` (plain Python types).
    settings : DatasetBagSettings, optional

    Raises
    ------
    BagError
        If the bag cannot be created (e.g. the path exists).
    """

    def __init__(self, path, cameras, fps, description, settings=None):
        self.path = Path(path)
        self.cameras = tuple(cameras)
        if not self.cameras:
            raise ConfigError('a dataset bag needs at least one camera')
        self.fps = float(fps)
        if not np.isfinite(self.fps) or self.fps <= 0:
            raise ConfigError(f'fps must be > 0, got {fps}')
        self.description = dict(description)
        self.settings = DatasetBagSettings() if settings is None else settings
        self._writer = None
        self._store = None
        self._connections = {}
        self.n_frames_written = 0

    # ------------------------------------------------------------------ messages

    def _header(self, stamp_ns, frame_id):
        types = self._store.types
        time = types['builtin_interfaces/msg/Time'](sec=stamp_ns // 10**9,
                                                      nanosec=stamp_ns % 10**9)
        return types['std_msgs/msg/Header'](stamp=time, frame_id=frame_id)

    def _write(self, topic, msg, stamp_ns):
        connection = self._connections[topic]
        self._writer.write(connection, stamp_ns,
                           self._store.serialize_cdr(msg, connection.msgtype))

    def _camera_info(self, camera, stamp_ns):
        types = self._store.types
        fields = camera.camera_info_fields()
        roi = types['sensor_msgs/msg/RegionOfInterest'](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        return types['sensor_msgs/msg/CameraInfo'](
            header=self._header(stamp_ns, f'{camera.name}_optical'), height=fields['height'],
            width=fields['width'], distortion_model=fields['distortion_model'],
            d=np.array(fields['d'], dtype=np.float64), k=np.array(fields['k'], dtype=np.float64),
            r=np.array(fields['r'], dtype=np.float64), p=np.array(fields['p'], dtype=np.float64),
            binning_x=0, binning_y=0, roi=roi)

    def _image(self, camera, image, stamp_ns):
        types = self._store.types
        header = self._header(stamp_ns, f'{camera.name}_optical')
        mode = self.settings.compression
        if mode == 'none':
            return types['sensor_msgs/msg/Image'](
                header=header, height=image.shape[0], width=image.shape[1], encoding='rgb8',
                is_bigendian=0, step=3 * image.shape[1],
                data=np.ascontiguousarray(image).reshape(-1))
        bgr = np.ascontiguousarray(image[..., ::-1])
        if mode == 'jpeg':
            ok, data = cv2.imencode('.jpg', bgr,
                                    [cv2.IMWRITE_JPEG_QUALITY, int(self.settings.jpeg_quality)])
        else:
            ok, data = cv2.imencode('.png', bgr,
                                    [cv2.IMWRITE_PNG_COMPRESSION, int(self.settings.png_level)])
        if not ok:
            raise BagError(f'could not encode a {mode} image for camera {camera.name}')
        return types['sensor_msgs/msg/CompressedImage'](header=header, format=mode,
                                                        data=data.reshape(-1))

    def _pose(self, camera, stamp_ns):
        types = self._store.types
        position, q = camera.pose_fields()
        pose = types['geometry_msgs/msg/Pose'](
            position=types['geometry_msgs/msg/Point'](x=float(position[0]), y=float(position[1]),
                                                      z=float(position[2])),
            orientation=types['geometry_msgs/msg/Quaternion'](
                x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))
        return types['geometry_msgs/msg/PoseStamped'](
            header=self._header(stamp_ns, WORLD_FRAME), pose=pose)

    def _tf_static(self, stamp_ns):
        types = self._store.types
        transforms = []
        for camera in self.cameras:
            position, q = camera.pose_fields()
            transforms.append(types['geometry_msgs/msg/TransformStamped'](
                header=self._header(stamp_ns, WORLD_FRAME),
                child_frame_id=f'{camera.name}_optical',
                transform=types['geometry_msgs/msg/Transform'](
                    translation=types['geometry_msgs/msg/Vector3'](
                        x=float(position[0]), y=float(position[1]), z=float(position[2])),
                    rotation=types['geometry_msgs/msg/Quaternion'](
                        x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))))
        return types['tf2_msgs/msg/TFMessage'](transforms=transforms)

    # ------------------------------------------------------------------ life cycle

    def open(self):
        """Create the bag and write the description and camera poses."""
        from rosbags.rosbag2.errors import WriterError
        from hmmapf_ros.bags.mcap_storage import rosbag2_writer, StorageSettings
        from hmmapf_ros.bags.recording import check_output_path
        from hmmapf_ros.bags.types import project_typestore
        check_output_path(self.path)
        from hmmapf_ros.body import DOF_NAMES, MARKER_NAMES
        self._dof_names = list(DOF_NAMES)
        self._marker_names = list(MARKER_NAMES)
        self._store = project_typestore()
        try:
            # Chunks closed by size only: a dataset is written in one go, not recorded live.
            writer = rosbag2_writer(self.path, StorageSettings(flush_period_s=0.0))
            writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f'cannot create dataset bag {self.path}: {exc}') from None
        self._writer = writer
        topics = [(DESCRIPTION_TOPIC, 'std_msgs/msg/String')]
        image_type = ('sensor_msgs/msg/Image' if self.settings.compression == 'none'
                      else 'sensor_msgs/msg/CompressedImage')
        for cam in self.cameras:
            image, info, pose = camera_topics(cam.name, self.settings.compression)
            topics += [(pose, 'geometry_msgs/msg/PoseStamped'), (image, image_type),
                       (info, 'sensor_msgs/msg/CameraInfo')]
        topics += [(TF_STATIC_TOPIC, 'tf2_msgs/msg/TFMessage'),
                   (MARKERS_TOPIC, 'hmmapf_ros/msg/MarkerSet'),
                   (JOINT_STATES_TOPIC, 'sensor_msgs/msg/JointState')]
        for topic, msgtype in topics:
            self._connections[topic] = writer.add_connection(topic, msgtype,
                                                             typestore=self._store)
        text = yaml.safe_dump(self.description, sort_keys=False)
        self._write(DESCRIPTION_TOPIC, self._store.types['std_msgs/msg/String'](data=text),
                    DATASET_EPOCH_NS)
        for cam in self.cameras:
            self._write(camera_topics(cam.name, self.settings.compression)[2],
                        self._pose(cam, DATASET_EPOCH_NS), DATASET_EPOCH_NS)
        self._write(TF_STATIC_TOPIC, self._tf_static(DATASET_EPOCH_NS), DATASET_EPOCH_NS)
        return self

    def write_frame(self, index, images, pose=None, markers=None):
        """Write one frame: every camera's image and camera_info, then the ground truth.

        Parameters
        ----------
        index : int
            Frame index over the sequence (sets the stamp, :func:`frame_stamp_ns`); frames must
            come in increasing order.
        images : sequence of numpy.ndarray, each (h, w, 3) uint8
            RGB images, one per camera in camera order, of the cameras' sizes.
        pose : array_like, shape (31,), optional
            Ground-truth state (omit for background-only frames).
        markers : array_like, shape (15, 3), optional
            Ground-truth markers, metres, world frame.

        Returns
        -------
        int
            The frame's stamp, nanoseconds.
        """
        if self._writer is None:
            raise BagError('write_frame called on a dataset bag that is not open')
        if len(images) != len(self.cameras):
            raise ConfigError(f'need {len(self.cameras)} images, got {len(images)}')
        stamp = frame_stamp_ns(index, self.fps)
        for cam, image in zip(self.cameras, images):
            image = np.asarray(image)
            if image.shape != (cam.height, cam.width, 3) or image.dtype != np.uint8:
                raise ConfigError(f'camera {cam.name}: image must be ({cam.height}, '
                                  f'{cam.width}, 3) uint8, got {image.shape} {image.dtype}')
            topic_image, topic_info, _ = camera_topics(cam.name, self.settings.compression)
            self._write(topic_image, self._image(cam, image, stamp), stamp)
            self._write(topic_info, self._camera_info(cam, stamp), stamp)
        if (pose is None) != (markers is None):
            raise ConfigError('give both pose and markers, or neither')
        if pose is not None:
            types = self._store.types
            markers = np.asarray(markers, dtype=np.float64)
            pose = np.asarray(pose, dtype=np.float64)
            if markers.shape != (len(self._marker_names), 3) or pose.shape != (
                    len(self._dof_names),):
                raise ConfigError(f'pose must be ({len(self._dof_names)},) and markers '
                                  f'({len(self._marker_names)}, 3), got {pose.shape} and '
                                  f'{markers.shape}')
            point = types['geometry_msgs/msg/Point']
            self._write(MARKERS_TOPIC, types['hmmapf_ros/msg/MarkerSet'](
                header=self._header(stamp, WORLD_FRAME), names=list(self._marker_names),
                positions=[point(x=float(x), y=float(y), z=float(z)) for x, y, z in markers],
                spread_m=np.zeros(0)), stamp)
            self._write(JOINT_STATES_TOPIC, types['sensor_msgs/msg/JointState'](
                header=self._header(stamp, WORLD_FRAME), name=list(self._dof_names),
                position=pose.copy(), velocity=np.zeros(0), effort=np.zeros(0)), stamp)
        self.n_frames_written += 1
        return stamp

    def close(self):
        """Finish the bag (writes the MCAP summary and metadata.yaml)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()
        return False


def bag_size_bytes(path):
    """Return the total size of a bag directory's files, bytes."""
    return sum(p.stat().st_size for p in Path(path).rglob('*') if p.is_file())
