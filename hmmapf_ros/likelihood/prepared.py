"""The per-frame maps each weighting backend reads, made once per camera evidence.

The native backend reads the silhouette and edge maps zero-padded by one pixel, as float32
(:func:`padded_map`); the numpy one, for nearest-pixel lookups, the padded float64 cost maps
``(1 - V)^2`` (:func:`padded_cost`). They are kept here, per :class:`CameraEvidence` object
(weakly: they go with it), not on the evidence, which stays the extractor's plain result;
:func:`hmmapf_ros.likelihood.prepare_evidence` makes them ahead of the weighting, e.g. in the
evidence threads.
"""

import threading
import weakref

import numpy as np

_PREPARED = weakref.WeakKeyDictionary()      # CameraEvidence -> {(kind, name): array}
_LOCK = threading.Lock()
MAP_NAMES = ('silhouette', 'edges')


def _cached(evidence, key, make):
    with _LOCK:
        maps = _PREPARED.setdefault(evidence, {})
        if key in maps:
            return maps[key]
    value = make()
    value.setflags(write=False)
    with _LOCK:
        return _PREPARED[evidence].setdefault(key, value)


def padded_map(evidence, name):
    """A map with a one-pixel border of zeros (used for out-of-image lookups), cached.

    Parameters
    ----------
    evidence : hmmapf_ros.evidence.CameraEvidence
    name : {'silhouette', 'edges'}

    Returns
    -------
    numpy.ndarray, (H + 2, W + 2) float32
        The map at ``[1:-1, 1:-1]``, zeros around it.
    """
    def make():
        value = getattr(evidence, name)
        padded = np.zeros((value.shape[0] + 2, value.shape[1] + 2), dtype=value.dtype)
        padded[1:-1, 1:-1] = value      # (np.pad does the same several times slower)
        return padded
    return _cached(evidence, ('padded', name), make)


def padded_cost(evidence, name):
    """The squared residual ``(1 - V)^2`` of a map, padded with 1 (outside = V of 0), cached.

    Parameters
    ----------
    evidence : hmmapf_ros.evidence.CameraEvidence
    name : {'silhouette', 'edges'}
        Which map V.

    Returns
    -------
    numpy.ndarray, (H + 2, W + 2) float64
        ``(1 - V)^2`` at ``[1:-1, 1:-1]`` (computed in float64), ones around it.
    """
    def make():
        value = getattr(evidence, name)
        cost = np.empty((value.shape[0] + 2, value.shape[1] + 2))
        cost[0] = cost[-1] = 1.0
        cost[:, 0] = cost[:, -1] = 1.0
        inner = cost[1:-1, 1:-1]
        np.subtract(1.0, value, out=inner, dtype=np.float64)
        np.square(inner, out=inner)
        return cost
    return _cached(evidence, ('cost', name), make)
