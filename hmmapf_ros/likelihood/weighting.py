"""The weighting function's entry points: every backend choice goes through resolve_backend."""

import copy
import dataclasses

import numpy as np

from hmmapf_ros import native
from hmmapf_ros.body import JointLimits
from hmmapf_ros.body.kinematics import as_pose_array
from hmmapf_ros.errors import ConfigError, EvidenceError
from hmmapf_ros.evidence import CameraEvidence
from hmmapf_ros.likelihood.numpy_backend import _weighting_terms_numpy
from hmmapf_ros.likelihood.prepared import (
    COST_OF_LEVEL, padded_cost, padded_map, VALUE_OF_LEVEL)
from hmmapf_ros.likelihood.settings import WeightingSettings, WeightingTerms

def _check_inputs(poses, evidence, settings, limits):
    q = as_pose_array(poses)
    if settings is None:
        settings = WeightingSettings()
    if not isinstance(settings, WeightingSettings):
        raise ConfigError(f'settings must be WeightingSettings, got {type(settings).__name__}')
    evidence = list(evidence)
    if not evidence:
        raise EvidenceError('the weighting function needs evidence from at least one camera')
    for ev in evidence:
        if not isinstance(ev, CameraEvidence):
            raise EvidenceError(f'evidence must be CameraEvidence, got {type(ev).__name__}')
    settings = settings.for_cameras(len(evidence))
    if limits is not None and not isinstance(limits, JointLimits):
        raise ConfigError(f'limits must be JointLimits or None, got {type(limits).__name__}')
    return q, evidence, settings


def weighting_terms(poses, shape, evidence, settings=None, limits=None, backend='auto'):
    """Evaluate Eqs. 8 and 9 for many particles and cameras, returning every term.

    Parameters
    ----------
    poses : array_like, (n, 31) or (31,)
        Particle poses (radians; indices 3-5 metres).
    shape : BodyShape
        The body shape.
    evidence : sequence of CameraEvidence
        One per camera (C >= 1).
    settings : WeightingSettings, optional
        Defaults to ``WeightingSettings()``.
    limits : JointLimits, optional
        Joint limits; applied when given and ``settings.use_limits``.
    backend : {'auto', 'native', 'numpy'}
        Which implementation runs (see :func:`resolve_backend`); both give the same result.

    Returns
    -------
    WeightingTerms
    """
    return FrameWeighting(shape, evidence, settings, limits, backend).terms(poses)


def resolve_backend(backend):
    """The implementation a ``backend`` choice runs: 'native' (the C port) or 'numpy'.

    Parameters
    ----------
    backend : {'auto', 'native', 'numpy'}
        'auto' is 'native' when the compiled library loads (:func:`hmmapf_ros.native.available`)
        and 'numpy' otherwise; 'native' insists on the C port.

    Returns
    -------
    str
        'native' or 'numpy'.

    Raises
    ------
    ConfigError
        For an unknown choice, or 'native' when the library is not available.
    """
    return native.choose(backend, 'numpy')


def prepare_evidence(evidence, backend='auto'):
    """Make the per-frame maps a backend reads, ahead of the weighting (e.g. in a worker thread).

    The native backend reads the padded uint8 level maps
    (:func:`hmmapf_ros.likelihood.prepared.padded_map`); the numpy one, for nearest-pixel
    lookups, the padded float64 cost maps (:func:`~hmmapf_ros.likelihood.prepared.padded_cost`).
    Both are kept per evidence object by :mod:`hmmapf_ros.likelihood.prepared`.

    Parameters
    ----------
    evidence : CameraEvidence
    backend : {'auto', 'native', 'numpy'}
        See :func:`resolve_backend`.

    Returns
    -------
    CameraEvidence
        The same object.
    """
    make = padded_map if resolve_backend(backend) == 'native' else padded_cost
    for name in ('silhouette', 'edges'):
        make(evidence, name)
    return evidence


class FrameWeighting:
    """The weighting function of one frame's evidence, set up once and called once per layer.

    Parameters
    ----------
    shape : BodyShape
    evidence : sequence of CameraEvidence
        One per camera (C >= 1).
    settings : WeightingSettings, optional
    limits : JointLimits, optional
        Applied when given and ``settings.use_limits``.
    backend : {'auto', 'native', 'numpy'}
        See :func:`resolve_backend`.

    Attributes
    ----------
    backend : str
        'native' or 'numpy', the implementation that runs.
    """

    def __init__(self, shape, evidence, settings=None, limits=None, backend='auto'):
        _, self.evidence, self.settings = _check_inputs(np.zeros((0, 31)), evidence, settings,
                                                        limits)
        self.shape, self.limits = shape, limits
        self.backend = resolve_backend(backend)
        self._native = None
        if self.backend == 'native':
            maps = [(padded_map(ev, 'silhouette'), padded_map(ev, 'edges'))
                    for ev in self.evidence]
            self._native = native.NativeWeighting(shape, self.evidence, maps, self.settings,
                                                  limits, VALUE_OF_LEVEL, COST_OF_LEVEL)

    def with_shape(self, shape, gamma=None):
        """The same frame's weighting function for another body shape (and Eq. 9's gamma).

        The prepared evidence is shared, so this costs far less than building a new one: the
        body adaptation (:mod:`hmmapf_ros.tracking.body_adaptation`) weighs each of its
        candidate shapes on the frames it keeps.

        Parameters
        ----------
        shape : BodyShape
        gamma : float, optional
            Eq. 9's exponent instead of the frame's.

        Returns
        -------
        FrameWeighting
        """
        other = copy.copy(self)
        other.shape = shape
        if gamma is not None:
            other.settings = dataclasses.replace(self.settings, gamma=float(gamma))
        if self._native is not None:
            other._native = self._native.with_shape(shape, gamma)
        return other

    def terms(self, poses):
        """Every term of the weighting function for ``poses`` ((n, 31) or (31,)).

        Returns
        -------
        WeightingTerms
        """
        q = as_pose_array(poses)
        if self._native is None:
            return _weighting_terms_numpy(q, self.shape, self.evidence, self.settings,
                                          self.limits)
        log_w, valid, e_sil, e_edge, g_x, W = self._native(q)
        g_z = np.array([ev.foreground_fraction for ev in self.evidence])
        return WeightingTerms(log_w, e_sil, e_edge, g_x, g_z, W, valid)

    def __call__(self, poses):
        """log w per pose (n,) float64, -inf for rejected poses."""
        return self.terms(poses).log_weights


def log_weights(poses, shape, evidence, settings=None, limits=None, backend='auto'):
    """The log-weight of each particle (Eq. 8, with Eq. 9's W), vectorised.

    Parameters
    ----------
    poses : array_like, (n, 31) or (31,)
        Particle poses (radians; indices 3-5 metres).
    shape : BodyShape
        The body shape.
    evidence : sequence of CameraEvidence
        One per camera.
    settings : WeightingSettings, optional
        Defaults to ``WeightingSettings()``.
    limits : JointLimits, optional
        Joint limits; applied when given and ``settings.use_limits``.
    backend : {'auto', 'native', 'numpy'}
        See :func:`resolve_backend`.

    Returns
    -------
    numpy.ndarray, (n,) float64
        log w in [-2 / min W, 0], or -inf for rejected poses. Never NaN.
    """
    return weighting_terms(poses, shape, evidence, settings, limits, backend).log_weights
