"""Camera rigs of the synthetic datasets: a list of calibrated cameras read from YAML.

A rig file maps onto :class:`CameraRig` (one :class:`hmmapf_ros.camera.Camera` per entry). Keys
(SI units; pixels for intrinsics)::

    format: hmmapf_ros/camera_rig      # required, exactly this
    version: 1
    fps: 60.0                          # frame rate of the (hardware-triggered) rig
    defaults:                          # optional: keys shared by every camera below
      size: [640, 480]                 # width, height in pixels
      fx: 500.0                        # focal lengths, pixels
      fy: 500.0
      cx: 319.5                        # principal point, pixels (pixel centres at integers)
      cy: 239.5
      distortion_model: plumb_bob      # plumb_bob, rational_polynomial or equidistant
      D: [-0.08, 0.02, 0.0, 0.0, 0.0]  # its coefficients (or [] for none): plumb_bob k1 k2
                                       # p1 p2 k3; rational_polynomial k1 k2 p1 p2 k3 k4 k5
                                       # k6; equidistant (fisheye) k1 k2 k3 k4
    cameras:
      - name: cam0                     # a relative ROS name; the optical frame is cam0_optical
        position: [3.5, -3.5, 2.3]     # optical centre in world, metres (z up)
        look_at: [0.0, 0.0, 0.9]       # a point on the optical axis (image-up = world +z) ...
        # orientation_xyzw: [x, y, z, w]   # ... or the optical frame's orientation instead
        # any of size, fx, fy, cx, cy, distortion_model, D here override the defaults

Without ``distortion_model`` the model follows the number of coefficients in D (8:
rational_polynomial, else plumb_bob); an equidistant D must say so.

The world frame is ``world`` (z up, floor at z = 0); the capture area is centred on the origin.
"""

from dataclasses import dataclass
from pathlib import Path
import re
import sys

import numpy as np
import yaml

from hmmapf_ros.camera import Camera
from hmmapf_ros.camera.model import MAX_IMAGE_SIDE_PX
from hmmapf_ros.errors import CalibrationError, ConfigError

RIG_FORMAT = 'hmmapf_ros/camera_rig'
TYPICAL_LENSES = {
    'plumb_bob': (-0.08, 0.02, 0.0, 0.0, 0.0),
    'rational_polynomial': (0.42, -0.05, 0.0007, -0.0004, -0.002, 0.78, 0.02, -0.01),
    'equidistant': (-0.012, 0.031, -0.024, 0.006),
}
"""A representative lens of each distortion model (``CameraRig.with_lens``): the shipped rigs'
mild barrel plumb_bob lens, a rational fit of the kind RGB-D colour cameras report (barrel,
radial factor 0.83 at the corners of a 640x480, fx = 500 image) and an OpenCV fisheye
calibration's k1..k4 (theta_d within 0.2 % of theta up to 60 degrees)."""
RIG_VERSION = 1
_CAMERA_KEYS = {'name', 'size', 'fx', 'fy', 'cx', 'cy', 'distortion_model', 'D', 'position',
                'look_at', 'orientation_xyzw'}
_INTRINSIC_KEYS = ('size', 'fx', 'fy', 'cx', 'cy', 'distortion_model', 'D')
_RELATIVE_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*')


def config_dir():
    """Return the directory of the shipped rig files (``config/`` of the source or share tree).

    Returns
    -------
    pathlib.Path
    """
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory('hmmapf_ros')) / 'config')
    except Exception:  # noqa: BLE001 - not installed through colcon: use the source tree
        pass
    source_tree = Path(__file__).resolve().parents[2] / 'config'
    candidates.append(source_tree)
    # A pip install puts the config files under <prefix>/share/hmmapf_ros/config.
    candidates.append(Path(sys.prefix) / 'share' / 'hmmapf_ros' / 'config')
    for path in candidates:
        if (path / 'rig_4cam.yaml').is_file():
            return path
    return source_tree


def default_rig_path():
    """Return the path of ``config/rig_4cam.yaml``, the default 4-camera rig."""
    return config_dir() / 'rig_4cam.yaml'


@dataclass(frozen=True, eq=False)
class CameraRig:
    """A set of synchronised calibrated cameras.

    Attributes
    ----------
    cameras : tuple of Camera
        The cameras, in file order; names are unique.
    fps : float
        Frame rate, Hz (> 0).
    """

    cameras: tuple
    fps: float = 60.0

    def __post_init__(self):
        cameras = tuple(self.cameras)
        if not cameras:
            raise ConfigError('a rig needs at least one camera, got none')
        for cam in cameras:
            if not isinstance(cam, Camera):
                raise ConfigError(f'rig cameras must be Camera objects, got {type(cam).__name__}')
        names = [cam.name for cam in cameras]
        for name in names:
            # The name becomes topic names (<name>/image_raw), a frame (<name>_optical) and
            # file names: a relative ROS name (tokens, '/' between them for a namespace),
            # nothing that climbs out of a namespace or folder.
            if not _RELATIVE_NAME.fullmatch(name) or '__' in name:
                raise ConfigError(f'camera name {name!r} is not a relative ROS name (tokens of '
                                  f'a letter, then letters, digits and single underscores, '
                                  f'joined by "/")')
        if len(set(names)) != len(names):
            raise ConfigError(f'camera names must be unique, got {names}')
        fps = float(self.fps)
        if not np.isfinite(fps) or fps <= 0.0:
            raise ConfigError(f'fps must be finite and > 0, got {self.fps}')
        object.__setattr__(self, 'cameras', cameras)
        object.__setattr__(self, 'fps', fps)

    @property
    def names(self):
        """tuple of str: The camera names."""
        return tuple(cam.name for cam in self.cameras)

    def scaled(self, factor):
        """Return the rig with every image resized by ``factor`` (``Camera.scaled``)."""
        return CameraRig(tuple(cam.scaled(factor) for cam in self.cameras), self.fps)

    def with_lens(self, distortion_model, coefficients=None):
        """Return the rig with every camera's lens replaced (same K, size and pose).

        Parameters
        ----------
        distortion_model : str
            ``plumb_bob``, ``rational_polynomial`` or ``equidistant``.
        coefficients : sequence of float, optional
            Its D; default :data:`TYPICAL_LENSES` of the model.

        Returns
        -------
        CameraRig
        """
        if coefficients is None:
            if distortion_model not in TYPICAL_LENSES:
                raise ConfigError(f'lens must be one of {", ".join(TYPICAL_LENSES)}, got '
                                  f'{distortion_model!r}')
            coefficients = TYPICAL_LENSES[distortion_model]
        return CameraRig(tuple(
            Camera(cam.name, cam.K, coefficients, cam.width, cam.height, cam.R_world_cam,
                   cam.t_world_cam, distortion_model) for cam in self.cameras), self.fps)

    def subset(self, names):
        """Return the rig restricted to the named cameras (in the given order)."""
        by_name = {cam.name: cam for cam in self.cameras}
        missing = [n for n in names if n not in by_name]
        if missing:
            raise ConfigError(f'rig has no camera {missing}; it has {list(by_name)}')
        return CameraRig(tuple(by_name[n] for n in names), self.fps)


def _vector(value, size, what):
    try:
        array = np.asarray(value, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise ConfigError(f'{what} must be a list of {size} numbers, got {value!r}') from None
    if array.size != size or not np.all(np.isfinite(array)):
        raise ConfigError(f'{what} must be {size} finite numbers, got {value!r}')
    return array


def _camera_from_entry(entry, defaults, where):
    if not isinstance(entry, dict):
        raise ConfigError(f'{where}: each camera must be a mapping, got {entry!r}')
    unknown = set(entry) - _CAMERA_KEYS
    if unknown:
        raise ConfigError(f'{where}: unknown camera keys {sorted(unknown)}; '
                          f'expected some of {sorted(_CAMERA_KEYS)}')
    merged = {key: defaults[key] for key in _INTRINSIC_KEYS if key in defaults}
    merged.update(entry)
    name = merged.get('name')
    if not isinstance(name, str) or not name:
        raise ConfigError(f'{where}: camera needs a non-empty string name, got {name!r}')
    where = f'{where} ({name})'
    missing = [key for key in ('size', 'fx', 'fy', 'cx', 'cy', 'position') if key not in merged]
    if missing:
        raise ConfigError(f'{where}: missing keys {missing}')
    size = _vector(merged['size'], 2, f'{where} size')
    if not all(float(v).is_integer() and 0 < v <= MAX_IMAGE_SIDE_PX for v in size):
        raise ConfigError(f'{where}: size must be two whole numbers of pixels in 1 .. '
                          f'{MAX_IMAGE_SIDE_PX}, got {merged["size"]!r}')
    k = np.array([[float(merged['fx']), 0.0, float(merged['cx'])],
                  [0.0, float(merged['fy']), float(merged['cy'])],
                  [0.0, 0.0, 1.0]])
    d = np.asarray(merged.get('D', []), dtype=np.float64)
    model = merged.get('distortion_model')
    if model is not None and not isinstance(model, str):
        raise ConfigError(f'{where}: distortion_model must be a string, got {model!r}')
    position = _vector(merged['position'], 3, f'{where} position')
    has_look_at = 'look_at' in merged
    has_quaternion = 'orientation_xyzw' in merged
    if has_look_at == has_quaternion:
        raise ConfigError(f'{where}: give exactly one of look_at and orientation_xyzw')
    try:
        if has_look_at:
            return Camera.look_at(name, k, d, int(size[0]), int(size[1]), position,
                                  _vector(merged['look_at'], 3, f'{where} look_at'),
                                  distortion_model=model)
        return Camera.from_camera_info(
            name, int(size[0]), int(size[1]), k.ravel(), d, position,
            _vector(merged['orientation_xyzw'], 4, f'{where} orientation_xyzw'), model)
    except CalibrationError as exc:
        raise CalibrationError(f'{where}: {exc}') from None


def rig_from_dict(data, source='<dict>'):
    """Build a rig from the parsed YAML mapping of the module docstring.

    Parameters
    ----------
    data : dict
        The mapping.
    source : str
        Where it came from (for error messages).

    Returns
    -------
    CameraRig

    Raises
    ------
    ConfigError, CalibrationError
        On a missing or malformed key.
    """
    if not isinstance(data, dict):
        raise ConfigError(f'{source}: a rig file must hold a mapping, got {type(data).__name__}')
    if data.get('format') != RIG_FORMAT:
        raise ConfigError(f'{source}: format must be {RIG_FORMAT!r}, got {data.get("format")!r}')
    if data.get('version') != RIG_VERSION:
        raise ConfigError(f'{source}: unsupported rig version {data.get("version")!r} '
                          f'(this code reads {RIG_VERSION})')
    defaults = data.get('defaults') or {}
    if not isinstance(defaults, dict) or set(defaults) - set(_INTRINSIC_KEYS):
        raise ConfigError(f'{source}: defaults must be a mapping of {list(_INTRINSIC_KEYS)}, '
                          f'got {defaults!r}')
    entries = data.get('cameras')
    if not isinstance(entries, list) or not entries:
        raise ConfigError(f'{source}: cameras must be a non-empty list')
    cameras = tuple(_camera_from_entry(entry, defaults, f'{source} camera {i}')
                    for i, entry in enumerate(entries))
    return CameraRig(cameras, data.get('fps', 60.0))


def rig_to_dict(rig):
    """Return the YAML mapping of a rig (quaternion orientations, explicit intrinsics).

    Parameters
    ----------
    rig : CameraRig

    Returns
    -------
    dict
        Loadable by :func:`rig_from_dict`.
    """
    cameras = []
    for cam in rig.cameras:
        position, quaternion = cam.pose_fields()
        cameras.append({
            'name': cam.name, 'size': [cam.width, cam.height], 'fx': cam.fx, 'fy': cam.fy,
            'cx': cam.cx, 'cy': cam.cy, 'distortion_model': cam.distortion_model,
            'D': [float(v) for v in cam.D],
            'position': [float(v) for v in position],
            'orientation_xyzw': [float(v) for v in quaternion]})
    return {'format': RIG_FORMAT, 'version': RIG_VERSION, 'fps': rig.fps, 'cameras': cameras}


def load_rig(path=None):
    """Load a rig YAML file.

    Parameters
    ----------
    path : str or os.PathLike, optional
        The file; None loads ``config/rig_4cam.yaml``. A bare file name that does not exist
        relative to the working directory is looked up in the shipped ``config/``.

    Returns
    -------
    CameraRig

    Raises
    ------
    ConfigError
        If the file is missing, not YAML, or malformed.
    """
    path = default_rig_path() if path is None else Path(path)
    if not path.is_file() and (config_dir() / path.name).is_file():
        path = config_dir() / path.name
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f'rig file {path} does not exist') from None
    except yaml.YAMLError as exc:
        raise ConfigError(f'rig file {path} is not valid YAML: {exc}') from None
    return rig_from_dict(data, str(path))
