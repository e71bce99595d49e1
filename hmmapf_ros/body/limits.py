"""Joint limits and self-intersection tests of the body model.

The paper gives zero weight to particles "describing a pose requiring the intersection of limbs"
and, for known-subject tracking, to those "that exceed joint angle limits learned from the
training data" (Sec. 6.1, Eqs. 8-9). :class:`JointLimits` holds per-DOF limits, checked on the
circle for angles so that a range straddling +-pi (the left shoulder z of CMU walking) works.
:func:`self_intersecting` follows bodytrack's geometry check (left forearm vs torso, right
forearm vs torso, left calf vs right calf), vectorised over poses.
"""

from dataclasses import dataclass

import numpy as np

from hmmapf_ros.body.kinematics import ANGLE_DOF_INDICES, as_pose_array, N_DOF, \
    TRANSLATION_DOF_INDICES
from hmmapf_ros.errors import ConfigError

TWO_PI = 2.0 * np.pi

#: Cone pairs tested by :func:`self_intersecting` (indices into CONE_NAMES): the first cone's
#: axis is sampled and tested against the second cone's solid.
INTERSECTION_PAIRS = ((6, 0), (8, 0), (2, 4))
N_AXIS_SAMPLES = 11


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Lower and upper limits of the 31 pose parameters.

    Angles (radians) are compared on the circle: an angle ``a`` is inside when
    ``(a - lower) mod 2 pi <= upper - lower``, so ``upper`` may exceed pi (a range across the
    +-pi seam). A range of 2 pi or more (or infinite bounds) never rejects. Translations
    (indices 3-5, metres) are compared directly and may be +-inf.

    Attributes
    ----------
    lower, upper : numpy.ndarray, shape (31,), float64
        Limits in :data:`DOF_NAMES` order; ``lower <= upper``.

    Raises
    ------
    ConfigError
        On wrong shapes, NaN, or ``lower > upper``.
    """

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self):
        arrays = []
        for name in ('lower', 'upper'):
            arr = np.array(getattr(self, name), dtype=np.float64)
            if arr.shape != (N_DOF,):
                raise ConfigError(f'JointLimits.{name} must have shape ({N_DOF},), '
                                  f'got {arr.shape}')
            if np.any(np.isnan(arr)):
                raise ConfigError(f'JointLimits.{name} must not contain NaN')
            arr.setflags(write=False)
            arrays.append(arr)
        lower, upper = arrays
        bad = np.flatnonzero(lower > upper)
        if bad.size:
            i = bad[0]
            raise ConfigError(f'JointLimits: lower[{i}] ({lower[i]}) must be <= upper[{i}] '
                              f'({upper[i]})')
        object.__setattr__(self, 'lower', lower)
        object.__setattr__(self, 'upper', upper)

    @classmethod
    def unbounded(cls):
        """Return limits that accept every pose."""
        return cls(lower=np.full(N_DOF, -np.inf), upper=np.full(N_DOF, np.inf))

    @classmethod
    def from_poses(cls, poses, margin_rad=0.0, margin_m=0.0):
        """Learn limits from training poses (the paper's "limits learned from training data").

        Angles: circular mean, then the extreme wrapped deviations from it, widened by
        ``margin_rad``. Translations: min and max widened by ``margin_m``.

        Parameters
        ----------
        poses : array_like, shape (n, 31)
            Training poses, n >= 1.
        margin_rad : float
            Extra room on each side of every angle range, radians, >= 0.
        margin_m : float
            Extra room on each side of every translation range, metres, >= 0.

        Returns
        -------
        JointLimits
        """
        q = as_pose_array(poses)
        if margin_rad < 0 or margin_m < 0:
            raise ConfigError(f'margins must be >= 0, got margin_rad={margin_rad}, '
                              f'margin_m={margin_m}')
        ang = list(ANGLE_DOF_INDICES)
        tra = list(TRANSLATION_DOF_INDICES)
        mean = np.angle(np.mean(np.exp(1j * q[:, ang]), axis=0))
        dev = np.angle(np.exp(1j * (q[:, ang] - mean)))
        lower = np.empty(N_DOF)
        upper = np.empty(N_DOF)
        lower[ang] = mean + dev.min(axis=0) - margin_rad
        upper[ang] = mean + dev.max(axis=0) + margin_rad
        lower[tra] = q[:, tra].min(axis=0) - margin_m
        upper[tra] = q[:, tra].max(axis=0) + margin_m
        return cls(lower=lower, upper=upper)

    def contains(self, poses):
        """Test which poses lie within the limits.

        Parameters
        ----------
        poses : array_like, shape (n, 31) or (31,)

        Returns
        -------
        numpy.ndarray, shape (n,), bool
        """
        q = as_pose_array(poses)
        ang = list(ANGLE_DOF_INDICES)
        tra = list(TRANSLATION_DOF_INDICES)
        width = self.upper[ang] - self.lower[ang]
        unlimited = ~np.isfinite(width) | (width >= TWO_PI)
        lower_finite = np.where(unlimited, 0.0, self.lower[ang])
        offset = np.mod(q[:, ang] - lower_finite, TWO_PI)
        ok_ang = unlimited | (offset <= np.where(unlimited, TWO_PI, width))
        ok_tra = (q[:, tra] >= self.lower[tra]) & (q[:, tra] <= self.upper[tra])
        return np.all(ok_ang, axis=1) & np.all(ok_tra, axis=1)


def _axis_inside_cone(geometry, shape, a, b):
    """For cone pair (a, b): does any sphere along cone a's axis reach into cone b's solid?

    Cone a is approximated by ``N_AXIS_SAMPLES`` spheres along its axis, of radius its local
    radius times its smaller cross-section scale. Cone b is the truncated elliptical cone
    inflated by that radius (exact for circular sections; a close bound for elliptical ones).

    Returns
    -------
    numpy.ndarray, shape (n,), bool
    """
    s = np.linspace(0.0, 1.0, N_AXIS_SAMPLES)
    lengths = shape.cone_axis_lengths_m
    R_a = geometry.R_world_part[:, a]
    t_a = geometry.t_world_part[:, a]
    centres = t_a[:, None, :] + (s[:, None] * lengths[a]) * R_a[:, None, :, 2]   # (n, k, 3)
    rho = (shape.radii_m[a, 0] + s * (shape.radii_m[a, 1] - shape.radii_m[a, 0])) \
        * shape.scales[a].min()                                                       # (k,)
    R_b = geometry.R_world_part[:, b]
    t_b = geometry.t_world_part[:, b]
    local = np.einsum('nji,nkj->nki', R_b, centres - t_b[:, None, :])                 # R_b^T (p-t)
    s_b = local[..., 2] / lengths[b]
    within = (s_b >= 0.0) & (s_b <= 1.0)
    s_c = np.clip(s_b, 0.0, 1.0)
    r_b = shape.radii_m[b, 0] + s_c * (shape.radii_m[b, 1] - shape.radii_m[b, 0])
    ax = r_b * shape.scales[b, 0] + rho
    ay = r_b * shape.scales[b, 1] + rho
    inside = (local[..., 0] / ax) ** 2 + (local[..., 1] / ay) ** 2 < 1.0
    return np.any(within & inside, axis=1)


def self_intersecting(geometry, shape):
    """Flag poses whose limbs intersect (forearms vs torso, calf vs calf).

    Parameters
    ----------
    geometry : BodyGeometry
        Posed body of n poses, from :func:`forward_kinematics`.
    shape : BodyShape
        The shape used to pose it.

    Returns
    -------
    numpy.ndarray, shape (n,), bool
        True where any of :data:`INTERSECTION_PAIRS` intersects.
    """
    hit = np.zeros(geometry.n_poses, dtype=bool)
    for a, b in INTERSECTION_PAIRS:
        hit |= _axis_inside_cone(geometry, shape, a, b)
    return hit
