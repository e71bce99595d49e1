"""Body shape: limb lengths and cone radii of the 10-cone model, with YAML load/save.

The shape follows bodytrack's ``BodyShapeParameters.txt`` (body-model.md Sec. 1.4): 18 lengths
in HumanEva's ``ComputeLimbLengths`` order, and for each of the 10 cones a proximal radius (at the
cone frame's origin), a distal radius (at the far end) and x/y scales of the elliptical
cross-section. Everything is in metres.

YAML layout (SI units on disk; see ``hmmapf_ros/data/body_shape_default.yaml``)::

    format: hmmapf_ros/body_shape
    version: 1
    lengths_m:            # the 18 lengths by name (LENGTH_KEYS); unused slots may be omitted
      torso: 0.458        # L0, pelvis -> thorax
      ...
    cones:                # one entry per cone (CONE_NAMES)
      torso: {radius_proximal_m: 0.13, radius_distal_m: 0.15, scale_x: 0.65, scale_y: 1.0}
      ...
"""

from dataclasses import dataclass
import functools
from pathlib import Path

import numpy as np
import yaml

from hmmapf_ros.body.kinematics import CONE_NAMES, N_CONES
from hmmapf_ros.errors import ConfigError

SHAPE_FORMAT = 'hmmapf_ros/body_shape'
SHAPE_VERSION = 1

#: YAML keys of the 18 lengths, in ComputeLimbLengths order (L0 .. L17).
LENGTH_KEYS = (
    'torso', 'left_hip_offset', 'left_thigh', 'left_shin', 'left_foot',
    'right_hip_offset', 'right_thigh', 'right_shin', 'right_foot',
    'left_clavicle', 'left_upper_arm', 'left_forearm', 'left_hand',
    'right_clavicle', 'right_upper_arm', 'right_forearm', 'right_hand',
    'head',
)
N_LENGTHS = 18
#: Length slots the model does not use (feet and hands).
UNUSED_LENGTH_INDICES = (4, 8, 12, 16)
USED_LENGTH_INDICES = tuple(i for i in range(N_LENGTHS) if i not in UNUSED_LENGTH_INDICES)
#: For each cone, the length index and the sign of its axis (arms run along local -z).
CONE_LENGTH_INDEX = (0, 2, 3, 6, 7, 10, 11, 14, 15, 17)
CONE_AXIS_SIGN = (1.0, 1.0, 1.0, 1.0, 1.0, -1.0, -1.0, -1.0, -1.0, 1.0)
CONE_KEYS = ('radius_proximal_m', 'radius_distal_m', 'scale_x', 'scale_y')

DEFAULT_SHAPE_PATH = Path(__file__).resolve().parent.parent / 'data' / 'body_shape_default.yaml'


def _frozen_array(value, shape, name):
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f'{name} must be numeric with shape {shape}: {exc}') from None
    if arr.shape != shape:
        raise ConfigError(f'{name} must have shape {shape}, got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f'{name} must be finite, got {arr.tolist()}')
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class BodyShape:
    """Limb lengths and cone radii of the body model.

    Attributes
    ----------
    lengths_m : numpy.ndarray, shape (18,), float64
        Lengths L0..L17 in metres, ComputeLimbLengths order (:data:`LENGTH_KEYS`). The unused
        slots 4, 8, 12, 16 (feet, hands) may be 0; all others must be > 0.
    radii_m : numpy.ndarray, shape (10, 2), float64
        Per cone (:data:`CONE_NAMES` order) the proximal radius (at the cone frame's origin)
        and the distal radius (at the far end), metres, > 0.
    scales : numpy.ndarray, shape (10, 2), float64
        Per cone the x and y scales of the elliptical cross-section, > 0.

    Raises
    ------
    ConfigError
        On wrong shapes, non-finite values, or non-positive used values.
    """

    lengths_m: np.ndarray
    radii_m: np.ndarray
    scales: np.ndarray

    def __post_init__(self):
        lengths = _frozen_array(self.lengths_m, (N_LENGTHS,), 'lengths_m')
        radii = _frozen_array(self.radii_m, (N_CONES, 2), 'radii_m')
        scales = _frozen_array(self.scales, (N_CONES, 2), 'scales')
        for i in USED_LENGTH_INDICES:
            if not lengths[i] > 0.0:
                raise ConfigError(f'lengths_m[{i}] ({LENGTH_KEYS[i]}) must be > 0 m, '
                                  f'got {lengths[i]}')
        for i in UNUSED_LENGTH_INDICES:
            if lengths[i] < 0.0:
                raise ConfigError(f'lengths_m[{i}] ({LENGTH_KEYS[i]}, unused) must be >= 0 m, '
                                  f'got {lengths[i]}')
        for arr, what in ((radii, 'radii_m'), (scales, 'scales')):
            bad = np.argwhere(~(arr > 0.0))
            if bad.size:
                i, j = bad[0]
                raise ConfigError(f'{what}[{i}, {j}] ({CONE_NAMES[i]}) must be > 0, '
                                  f'got {arr[i, j]}')
        object.__setattr__(self, 'lengths_m', lengths)
        object.__setattr__(self, 'radii_m', radii)
        object.__setattr__(self, 'scales', scales)

    @property
    def cone_axis_lengths_m(self):
        """numpy.ndarray, shape (10,): signed length of each cone along its local z, metres.

        Negative for the arms, which run along local -z (e.g. -L10 for the left upper arm).
        """
        return np.asarray(CONE_AXIS_SIGN) * self.lengths_m[list(CONE_LENGTH_INDEX)]

    def with_lengths(self, lengths_m):
        """Return a copy with other limb lengths (radii and scales kept).

        Parameters
        ----------
        lengths_m : array_like, shape (18,)
            New lengths, metres.

        Returns
        -------
        BodyShape
        """
        return BodyShape(lengths_m=lengths_m, radii_m=self.radii_m, scales=self.scales)

    def scaled(self, length_factor, radius_factor=None):
        """Return the shape of a person scaled in size.

        Parameters
        ----------
        length_factor : float
            Multiplies every limb length, > 0.
        radius_factor : float, optional
            Multiplies every radius (default ``length_factor``: the same person, larger).

        Returns
        -------
        BodyShape
        """
        radius_factor = length_factor if radius_factor is None else radius_factor
        for name, value in (('length_factor', length_factor), ('radius_factor', radius_factor)):
            if not np.isfinite(value) or value <= 0:
                raise ConfigError(f'{name} must be finite and > 0, got {value!r}')
        return BodyShape(lengths_m=self.lengths_m * float(length_factor),
                         radii_m=self.radii_m * float(radius_factor), scales=self.scales)

    def to_dict(self):
        """Return the YAML mapping (plain Python types, SI units)."""
        lengths = {}
        for i, key in enumerate(LENGTH_KEYS):
            lengths[key] = float(self.lengths_m[i])
        cones = {}
        for i, name in enumerate(CONE_NAMES):
            vals = (self.radii_m[i, 0], self.radii_m[i, 1], self.scales[i, 0], self.scales[i, 1])
            cones[name] = {k: float(v) for k, v in zip(CONE_KEYS, vals)}
        return {'format': SHAPE_FORMAT, 'version': SHAPE_VERSION,
                'lengths_m': lengths, 'cones': cones}

    @classmethod
    def from_dict(cls, data, source='<dict>'):
        """Build a shape from the YAML mapping (see the module docstring).

        Parameters
        ----------
        data : dict
            The parsed YAML document.
        source : str
            Name used in error messages (the file name).

        Returns
        -------
        BodyShape

        Raises
        ------
        ConfigError
            If keys are missing or unknown, or values are invalid.
        """
        if not isinstance(data, dict):
            raise ConfigError(f'{source}: expected a mapping at the top level, '
                              f'got {type(data).__name__}')
        fmt = data.get('format', SHAPE_FORMAT)
        if fmt != SHAPE_FORMAT:
            raise ConfigError(f'{source}: format must be {SHAPE_FORMAT!r}, got {fmt!r}')
        version = data.get('version', SHAPE_VERSION)
        if version != SHAPE_VERSION:
            raise ConfigError(f'{source}: unsupported version {version!r} '
                              f'(this code reads version {SHAPE_VERSION})')
        unknown = set(data) - {'format', 'version', 'lengths_m', 'cones'}
        if unknown:
            raise ConfigError(f'{source}: unknown top-level keys {sorted(unknown)}')
        lengths_in = data.get('lengths_m')
        cones_in = data.get('cones')
        if not isinstance(lengths_in, dict):
            raise ConfigError(f'{source}: lengths_m must be a mapping of {list(LENGTH_KEYS)}')
        if not isinstance(cones_in, dict):
            raise ConfigError(f'{source}: cones must be a mapping of {list(CONE_NAMES)}')
        unknown = set(lengths_in) - set(LENGTH_KEYS)
        if unknown:
            raise ConfigError(f'{source}: unknown keys in lengths_m: {sorted(unknown)}')
        lengths = np.zeros(N_LENGTHS)
        for i, key in enumerate(LENGTH_KEYS):
            if key not in lengths_in:
                if i in UNUSED_LENGTH_INDICES:
                    continue
                raise ConfigError(f'{source}: lengths_m.{key} is missing')
            lengths[i] = _number(lengths_in[key], f'{source}: lengths_m.{key}')
        unknown = set(cones_in) - set(CONE_NAMES)
        if unknown:
            raise ConfigError(f'{source}: unknown cones: {sorted(unknown)}')
        radii = np.zeros((N_CONES, 2))
        scales = np.zeros((N_CONES, 2))
        for i, name in enumerate(CONE_NAMES):
            cone = cones_in.get(name)
            if not isinstance(cone, dict):
                raise ConfigError(f'{source}: cones.{name} must be a mapping with keys '
                                  f'{list(CONE_KEYS)}')
            extra = set(cone) - set(CONE_KEYS)
            if extra:
                raise ConfigError(f'{source}: unknown keys in cones.{name}: {sorted(extra)}')
            vals = []
            for key in CONE_KEYS:
                if key not in cone:
                    raise ConfigError(f'{source}: cones.{name}.{key} is missing')
                vals.append(_number(cone[key], f'{source}: cones.{name}.{key}'))
            radii[i] = vals[:2]
            scales[i] = vals[2:]
        try:
            return cls(lengths_m=lengths, radii_m=radii, scales=scales)
        except ConfigError as exc:
            raise ConfigError(f'{source}: {exc}') from None

    @classmethod
    def from_yaml(cls, path):
        """Load a shape from a YAML file.

        Parameters
        ----------
        path : str or os.PathLike

        Returns
        -------
        BodyShape

        Raises
        ------
        ConfigError
            If the file cannot be read or parsed, or holds invalid values.
        """
        path = Path(path)
        try:
            text = path.read_text(encoding='utf-8')
        except OSError as exc:
            raise ConfigError(f'cannot read body shape file {path}: {exc}') from None
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ConfigError(f'{path}: not valid YAML: {exc}') from None
        return cls.from_dict(data, source=str(path))

    def to_yaml(self, path):
        """Write the shape to a YAML file (metres, the layout of the module docstring).

        Parameters
        ----------
        path : str or os.PathLike
        """
        Path(path).write_text(yaml.safe_dump(self.to_dict(), sort_keys=False), encoding='utf-8')


def _number(value, what):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{what} must be a number, got {value!r}')
    return float(value)


@functools.lru_cache(maxsize=1)
def default_body_shape():
    """The shipped default shape, ``hmmapf_ros/data/body_shape_default.yaml``.

    Read once and shared (a BodyShape is immutable): the initialisation asks for it at every
    call (:func:`hmmapf_ros.filters.initialisation.standing_pelvis_height`), and parsing the
    YAML took longer than the initialisation's weighting.

    Returns
    -------
    BodyShape
    """
    return BodyShape.from_yaml(DEFAULT_SHAPE_PATH)
