"""Settings and result types of the weighting function (Eqs. 8, 9)."""

import dataclasses
from dataclasses import dataclass
import math
import numbers
import os

import numpy as np

from hmmapf_ros.errors import ConfigError

#: Poses whose pelvis is farther than this from the world origin (metres) are rejected like
#: non-finite ones: no camera sees them, and their arithmetic could overflow.
MAX_TRANSLATION_M = 1.0e4
INTERPOLATIONS = ('nearest', 'bilinear')
G_X_METHODS = ('area', 'union')
RATIO_MODES = ('divide', 'multiply')
BACKENDS = ('auto', 'native', 'numpy')


@dataclass(frozen=True)
class WeightingSettings:
    """Settings of the weighting function (Eqs. 8, 9).

    Attributes
    ----------
    n_axial : int
        Silhouette samples per cone along its axis (>= 1).
    n_across : int
        Silhouette samples per cone across it (>= 1).
    n_edge : int
        Edge samples on each of a cone's two outline sides (>= 2).
    use_edges : bool
        Add the edge term (False: silhouette only, the paper's monocular weighting).
    gamma : float
        Exponent of the foreground-ratio factor W of Eq. 9 (>= 0; 0 gives W = 1).
    interpolation : {'nearest', 'bilinear'}
        How maps are read at sample points.
    g_x_method : {'area', 'union'}
        Estimate of the pose's foreground fraction g_x (see the module docstring).
    ratio_mode : {'divide', 'multiply'}
        How W enters: ``'divide'`` is Eq. 8 as printed, ``-log w = e / W`` (no effect when the
        error e is 0, e.g. for a model wholly inside the silhouette); ``'multiply'`` uses
        ``w = W exp(-e)``, i.e. ``-log w = e - log W``, which penalises size mismatch even then.
    use_limits : bool
        Reject poses outside the joint limits passed to :func:`log_weights`.
    reject_self_intersection : bool
        Reject self-intersecting poses.
    follow_camera_count : bool
        With one camera, weigh with ``monocular_use_edges`` and ``monocular_gamma`` instead of
        ``use_edges`` and ``gamma`` (:meth:`for_cameras`): the paper's monocular weighting is
        silhouettes alone with the foreground-ratio factor (Sec. 6.1, Eq. 9, gamma = 5), its
        two-camera one silhouettes and edges with W = 1. False: ``use_edges`` and ``gamma``
        whatever the rig.
    monocular_use_edges : bool
        ``use_edges`` with one camera (when ``follow_camera_count``).
    monocular_gamma : float
        ``gamma`` with one camera (when ``follow_camera_count``).
    n_threads : int
        Threads the native backend splits a call's particles over (0: one per CPU this process
        may run on, ``os.sched_getaffinity``); the result is the same for any count. A call
        uses at most one thread per :data:`hmmapf_ros.native.MIN_PARTICLES_PER_THREAD`
        particles (the numpy backend runs in the calling thread).
    """

    n_axial: int = 8
    n_across: int = 4
    n_edge: int = 10
    use_edges: bool = True
    gamma: float = 0.0
    interpolation: str = 'nearest'
    g_x_method: str = 'union'
    ratio_mode: str = 'divide'
    use_limits: bool = True
    reject_self_intersection: bool = True
    follow_camera_count: bool = True
    monocular_use_edges: bool = False
    monocular_gamma: float = 5.0
    n_threads: int = 0

    def __post_init__(self):
        for name, lo in (('n_axial', 1), ('n_across', 1), ('n_edge', 2), ('n_threads', 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < lo:
                raise ConfigError(f'{name} must be an integer >= {lo}, got {value!r}')
        for name in ('gamma', 'monocular_gamma'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or \
                    not math.isfinite(value) or value < 0:
                raise ConfigError(f'{name} must be a finite number >= 0, got {value!r}')
        if self.interpolation not in INTERPOLATIONS:
            raise ConfigError(
                f'interpolation must be one of {INTERPOLATIONS}, got {self.interpolation!r}')
        if self.g_x_method not in G_X_METHODS:
            raise ConfigError(
                f'g_x_method must be one of {G_X_METHODS}, got {self.g_x_method!r}')
        if self.ratio_mode not in RATIO_MODES:
            raise ConfigError(f'ratio_mode must be one of {RATIO_MODES}, got {self.ratio_mode!r}')
        for name in ('use_edges', 'use_limits', 'reject_self_intersection',
                     'follow_camera_count', 'monocular_use_edges'):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f'{name} must be a bool, got {getattr(self, name)!r}')

    def for_cameras(self, n_cameras):
        """WeightingSettings: the settings a frame of ``n_cameras`` cameras is weighed with.

        With one camera and ``follow_camera_count``, ``use_edges`` and ``gamma`` are the
        monocular ones; otherwise these settings unchanged.
        """
        if n_cameras != 1 or not self.follow_camera_count or (
                self.use_edges == self.monocular_use_edges and self.gamma == self.monocular_gamma):
            return self
        return dataclasses.replace(self, use_edges=self.monocular_use_edges,
                                   gamma=float(self.monocular_gamma))

    @property
    def threads(self):
        """int: the thread count ``n_threads`` stands for (>= 1)."""
        if self.n_threads:
            return self.n_threads
        try:
            return max(len(os.sched_getaffinity(0)), 1)
        except AttributeError:                  # not on Linux
            return os.cpu_count() or 1

    @property
    def sample_grid(self):
        """The fractions the samples of a cone are made of, three 1-D float64 arrays.

        ``a_sil`` (n_axial,) along the axis and ``b_sil`` (n_across,) across it (the silhouette
        samples are their grid), and ``a_edge`` (n_edge,) along each long side (b = 0 and 1).
        """
        a_sil = (np.arange(self.n_axial) + 0.5) / self.n_axial
        b_sil = (np.arange(self.n_across) + 0.5) / self.n_across
        return a_sil, b_sil, np.linspace(0.0, 1.0, self.n_edge)

    @property
    def silhouette_fractions(self):
        """(a, b) of the silhouette samples of one cone, each (n_axial * n_across,)."""
        a, b, _ = self.sample_grid
        aa, bb = np.meshgrid(a, b, indexing='ij')
        return aa.ravel(), bb.ravel()

    @property
    def edge_fractions(self):
        """(a, b) of the edge samples of one cone, each (2 * n_edge,): side b = 0, then b = 1."""
        a = self.sample_grid[2]
        return np.concatenate([a, a]), np.repeat([0.0, 1.0], self.n_edge)


@dataclass(frozen=True, eq=False)
class WeightingTerms:
    """The parts of the weighting function for n particles and C cameras.

    Attributes
    ----------
    log_weights : numpy.ndarray, (n,) float64
        log w per particle (-inf for rejected poses).
    silhouette_error : numpy.ndarray, (n, C) float64
        e_sil per particle and camera, in [0, 1].
    edge_error : numpy.ndarray, (n, C) float64
        e_edge per particle and camera, in [0, 1] (computed even if unused).
    g_x : numpy.ndarray, (n, C) float64
        Estimated foreground fraction of each pose's projection (NaN when gamma = 0, where it
        is not needed and not computed).
    g_z : numpy.ndarray, (C,) float64
        Foreground fraction of each camera's silhouette map.
    W : numpy.ndarray, (n, C) float64
        The factor of Eq. 9.
    valid : numpy.ndarray, (n,) bool
        False for poses rejected before weighting (NaN, limits, self-intersection).
    """

    log_weights: np.ndarray
    silhouette_error: np.ndarray
    edge_error: np.ndarray
    g_x: np.ndarray
    g_z: np.ndarray
    W: np.ndarray
    valid: np.ndarray
