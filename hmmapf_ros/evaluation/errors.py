"""The paper's error measures over the 15 virtual markers, in millimetres (Sec. 7).

* Absolute error: the mean Euclidean distance between the estimate's 15 markers and the 15
  ground-truth markers (HumanEva's ``error.m``).
* Optimistic absolute error: the lowest absolute error of any particle in the set (a lower
  bound for comparing particle-based trackers, Balan et al. 2005).
* Weighted relative error: per particle, both marker sets are translated so that their pelvis
  markers coincide, the mean distance is taken over the other 14 markers (HumanEva's
  ``error_rel.m`` joint set), and the particles' errors are averaged with their weights pi.

Beyond the paper, :func:`legs_swapped` tells a frame whose estimate has the legs the wrong
way round (left and right traded), the failure that silhouettes seen from the side invite.
"""

import numpy as np

from hmmapf_ros.body import MARKER_NAMES
from hmmapf_ros.errors import ConfigError

PELVIS = MARKER_NAMES.index('pelvis')
_NOT_PELVIS = np.array([i for i in range(len(MARKER_NAMES)) if i != PELVIS])


def _check(markers, truth):
    markers = np.asarray(markers, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    if truth.shape != (len(MARKER_NAMES), 3) or markers.shape[-2:] != truth.shape:
        raise ConfigError(f'markers must be (..., 15, 3) and truth (15, 3), got '
                          f'{markers.shape} and {truth.shape}')
    return markers, truth


def absolute_error_mm(markers, truth):
    """Mean marker distance, mm.

    Parameters
    ----------
    markers : array_like, shape (..., 15, 3)
        Estimated markers, metres (any leading shape: one estimate or many particles).
    truth : array_like, shape (15, 3)
        Ground-truth markers, metres.

    Returns
    -------
    float or numpy.ndarray of shape (...)
    """
    markers, truth = _check(markers, truth)
    return np.linalg.norm(markers - truth, axis=-1).mean(axis=-1) * 1000.0


def optimistic_error_mm(particle_markers, truth):
    """The lowest absolute error of any particle, mm.

    Parameters
    ----------
    particle_markers : array_like, shape (B, 15, 3)
    truth : array_like, shape (15, 3)
    """
    return float(np.min(absolute_error_mm(particle_markers, truth)))


def relative_error_mm(markers, truth):
    """Pelvis-aligned mean distance over the 14 other markers, mm (shape (...))."""
    markers, truth = _check(markers, truth)
    aligned = markers - markers[..., PELVIS:PELVIS + 1, :]
    reference = truth - truth[PELVIS]
    distance = np.linalg.norm(aligned[..., _NOT_PELVIS, :] - reference[_NOT_PELVIS], axis=-1)
    return distance.mean(axis=-1) * 1000.0


_LEFT_LEG = [MARKER_NAMES.index(n) for n in ('left_hip', 'left_knee', 'left_ankle')]
_RIGHT_LEG = [MARKER_NAMES.index(n) for n in ('right_hip', 'right_knee', 'right_ankle')]
#: How much closer (metres, mean over the 6 leg markers) the swapped truth must be.
SWAP_MARGIN_M = 0.03


def legs_swapped(markers, truth, margin_m=SWAP_MARGIN_M):
    """Whether the estimate's legs are the truth's the other way round.

    True when the 6 leg markers (hips, knees, ankles) are on average more than ``margin_m``
    closer to the truth's with left and right traded than to the truth's own. With the legs
    together (double support) neither is closer, so such frames never count.

    Parameters
    ----------
    markers : array_like, shape (..., 15, 3)
    truth : array_like, shape (15, 3)

    Returns
    -------
    numpy.ndarray of bool, shape (...)
    """
    markers, truth = _check(markers, truth)
    legs = _LEFT_LEG + _RIGHT_LEG
    same = np.linalg.norm(markers[..., legs, :] - truth[legs], axis=-1).mean(axis=-1)
    traded = np.linalg.norm(markers[..., legs, :] - truth[_RIGHT_LEG + _LEFT_LEG],
                            axis=-1).mean(axis=-1)
    return traded < same - margin_m


def weighted_relative_error_mm(particle_markers, weights, truth):
    """The particles' relative errors averaged with their weights, mm.

    Parameters
    ----------
    particle_markers : array_like, shape (B, 15, 3)
    weights : array_like, shape (B,)
        Non-negative; normalised here.
    truth : array_like, shape (15, 3)
    """
    weights = np.asarray(weights, dtype=np.float64)
    if weights.ndim != 1 or np.any(weights < 0) or weights.sum() <= 0:
        raise ConfigError('weights must be a non-negative vector with a positive sum')
    errors = relative_error_mm(particle_markers, truth)
    if errors.shape != weights.shape:
        raise ConfigError(f'{weights.size} weights for {errors.size} particles')
    return float(weights @ errors / weights.sum())
