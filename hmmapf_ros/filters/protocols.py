"""The annealed particle filter's pluggable parts, as typing Protocols (Sec. 6).

:class:`hmmapf_ros.filters.AnnealedParticleFilter` runs the same annealing loop (Eq. 7's
beta per layer, resampling, crossover, propagation, weighting) for the standard APF and for
HMM-APF; what differs is plugged in:

* a :class:`StateSpace`: what a particle is (the pose itself, or HMM-APF's x = omega' || f of
  Eq. 3) and how it maps to and from poses;
* a :class:`Propagator`: how a layer moves the particles (Gaussian diffusion, or the HMM walk
  of Eqs. 10-12 with diffusion of the free parameters);
* a :class:`Likelihood`: the frame's weighting function (Eq. 8 or 9), poses to log-weights.

The shipped implementations are :class:`~hmmapf_ros.filters.state_space.PoseStateSpace`,
:class:`~hmmapf_ros.filters.state_space.FeatureStateSpace`,
:class:`~hmmapf_ros.filters.propagation.DiffusionPropagator`,
:class:`~hmmapf_ros.filters.propagation.HmmPropagator` and
:class:`~hmmapf_ros.tracking.tracker.FrameLikelihood` (the C layers of
:mod:`hmmapf_ros.filters.native_step` run the first two pairs only).
"""

from typing import Protocol, runtime_checkable, Sequence, Tuple

import numpy as np


@runtime_checkable
class StateSpace(Protocol):
    """What a particle is.

    Attributes
    ----------
    name : str
        'apf' or 'hmm_apf'.
    dim : int
        Length of a state vector.
    angle_mask : numpy.ndarray, shape (dim,), bool
        Which entries are angles (averaged on the circle in the estimate).
    crossover_groups : sequence of tuple of int
        The entries crossover swaps together.
    """

    name: str
    dim: int
    angle_mask: np.ndarray
    crossover_groups: Sequence[Tuple[int, ...]]

    def from_poses(self, poses: np.ndarray) -> np.ndarray:
        """States (n, dim) of poses (n, 31)."""

    def to_poses(self, states: np.ndarray) -> np.ndarray:
        """Poses (n, 31) of states (n, dim)."""


@runtime_checkable
class Propagator(Protocol):
    """How one annealing layer moves the particles."""

    def propagate(self, states: np.ndarray, scale: float,
                  rng: np.random.Generator) -> Tuple[np.ndarray, np.ndarray]:
        """Moved states (n, dim), and per particle the HMM state it was emitted from (None
        without an HMM).

        ``scale`` is the layer's factor tau ** (R - r) of Eqs. 10-11.
        """


@runtime_checkable
class Likelihood(Protocol):
    """A frame's weighting function (Eq. 8, or Eq. 9 with the foreground-ratio factor)."""

    def __call__(self, poses: np.ndarray) -> np.ndarray:
        """log w (n,) of poses (n, 31); -inf for rejected poses."""
