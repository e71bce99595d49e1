"""The per-frame maps each weighting backend reads, made once per camera evidence.

The weighting reads each map V in [0, 1] at 256 levels, ``q = rint(255 clip(V, 0, 1))``, whose
value is ``q / 255`` (:data:`VALUE_OF_LEVEL`) and whose cost ``(1 - q / 255)^2``
(:data:`COST_OF_LEVEL`): a byte a pixel is a quarter of the float32 map's memory, which the
sampler's scattered reads find in cache far more often (as the reference, PARSEC bodytrack,
keeps its maps). The level is within 1/510 of V.

The native backend reads the level maps zero-padded by one pixel (:func:`padded_map`), looking
up value or cost in the tables; the numpy one, for nearest-pixel lookups, the padded float64
cost maps (:func:`padded_cost`), the same doubles, and for bilinear ones the level maps. They are kept here, per :class:`CameraEvidence` object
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
#: Levels of a map as the weighting reads it: level q in 0..255 stands for V = q / 255.
N_LEVELS = 256
VALUE_OF_LEVEL = np.arange(N_LEVELS) / (N_LEVELS - 1.0)
COST_OF_LEVEL = (1.0 - VALUE_OF_LEVEL) ** 2
for _table in (VALUE_OF_LEVEL, COST_OF_LEVEL):
    _table.setflags(write=False)


def levels(value):
    """The levels of a map V: ``rint(255 clip(V, 0, 1))`` as uint8 (computed in float64)."""
    scaled = np.clip(np.asarray(value, dtype=np.float64), 0.0, 1.0) * (N_LEVELS - 1.0)
    return np.rint(scaled).astype(np.uint8)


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
    """The levels of a map (:func:`levels`) with a one-pixel border of 0, cached.

    Parameters
    ----------
    evidence : hmmapf_ros.evidence.CameraEvidence
    name : {'silhouette', 'edges'}

    Returns
    -------
    numpy.ndarray, (H + 2, W + 2) uint8
        The map's levels at ``[1:-1, 1:-1]``, level 0 (V = 0, used for out-of-image lookups)
        around them.
    """
    def make():
        value = getattr(evidence, name)
        padded = np.zeros((value.shape[0] + 2, value.shape[1] + 2), dtype=np.uint8)
        padded[1:-1, 1:-1] = levels(value)      # (np.pad does the same several times slower)
        return padded
    return _cached(evidence, ('padded', name), make)


def padded_cost(evidence, name):
    """The cost ``(1 - V)^2`` of a map's levels (:data:`COST_OF_LEVEL`), padded with 1, cached.

    Parameters
    ----------
    evidence : hmmapf_ros.evidence.CameraEvidence
    name : {'silhouette', 'edges'}
        Which map V.

    Returns
    -------
    numpy.ndarray, (H + 2, W + 2) float64
        The cost of :func:`padded_map`'s level at each pixel (1 on the border).
    """
    return _cached(evidence, ('cost', name),
                   lambda: COST_OF_LEVEL[padded_map(evidence, name)])
