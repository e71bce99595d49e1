"""The annealed particle filter: standard APF and the HMM-guided APF (Sec. 6, 6.2).

One time step m of either filter, with R layers r = R, ..., 1 and B particles per layer::

    for r = R, ..., 1:
        resample B particles from the current weighted set (with replacement)
        crossover: swap parameter groups between random pairs
        propagate: r = R applies the temporal dynamics, later layers refine; every spread is
                   scaled by tau ** (R - r) (Eq. 10; HMM temperature Eq. 11)
        weigh:     log w = weighting function of the particles' poses (Eq. 8 or 9)
        anneal:    beta_r such that the survival rate is tau (Eqs. 6-7);
                   weights proportional to w ** beta_r

The weighted set of the last layer (r = 1) is the filter's output at time m and the starting
set at m + 1. The standard APF propagates the full 31-DOF pose by Gaussian diffusion with the
diagonal noise P; HMM-APF propagates x = omega' || f, walking the activity HMM for f and
diffusing the 9 free parameters with P (see :mod:`hmmapf_ros.filters.propagation`).

The filter knows nothing of images: ``step`` takes a callable that maps poses (n, 31) to
log-weights (n,), so the same filter runs on image evidence, on synthetic likelihoods in tests,
or offline in the evaluation.
"""

from dataclasses import dataclass, field
import time

import numpy as np

from hmmapf_ros.body import forward_kinematics, FREE_DOF_INDICES, N_DOF
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.filters.annealing import (
    crossover, effective_sample_size, find_beta, normalised_log_weights, resample_indices)
from hmmapf_ros.filters.native_step import (
    FILTER_BACKENDS, NativeLayer, resolve_filter_backend, supports)
from hmmapf_ros.filters.propagation import (
    DiffusionPropagator, HmmPropagator, horizontal_noise, layer_scale, TRANSLATION_NOISE_MODES,
    translation_noise_mode)
from hmmapf_ros.filters.state_space import (
    circular_weighted_mean, FeatureStateSpace, PoseStateSpace)

FILTER_KINDS = ('hmm_apf', 'apf')


@dataclass(frozen=True)
class FilterSettings:
    """Settings of both filters (defaults: the paper's Sec. 7).

    Attributes
    ----------
    kind : str
        'hmm_apf' (the paper's method) or 'apf' (standard APF, the baseline).
    n_particles : int
        B, particles per layer (40 in the paper: 200 evaluations per frame with R = 5).
    n_layers : int
        R, annealing layers (5).
    survival_rate : float
        tau, the target particle survival rate of every layer (0.5, Eq. 7); also the factor
        of the per-layer scalings (Eqs. 10, 11).
    temperature : float
        rho_T of Eqs. 11-12 (HMM-APF only), in [0, 1). The paper's monocular runs use 0.6.
    crossover_rate : float
        Fraction of random particle pairs that swap one parameter group after resampling.
    noise_scale : float
        Multiplies the standard deviations of P (1 = the learned noise).
    beta_max : float
        Upper end of the beta bisection.
    translation_noise : {'auto', 'heading_frame', 'isotropic'}
        How the global translation's learned (forward, left, up) noise is drawn
        (:func:`hmmapf_ros.filters.propagation.horizontal_noise`): 'heading_frame' (as
        learned, along and across each particle's heading), 'isotropic' (the larger
        horizontal spread in every direction of the ground plane), or 'auto' (the default:
        isotropic with two or more cameras, heading frame with one;
        :func:`hmmapf_ros.filters.propagation.translation_noise_mode`).
    backend : {'auto', 'native', 'numpy'}
        Who runs each layer's resampling, crossover, propagation, reconstruction and
        annealing, and the estimate's mean: 'native' the C library
        (:mod:`hmmapf_ros.filters.native_step`), 'numpy' the numpy functions (the reference),
        'auto' (the default) C when it is built. Both make the same particles from the same
        seed, up to rounding.
    """

    kind: str = 'hmm_apf'
    n_particles: int = 40
    n_layers: int = 5
    survival_rate: float = 0.5
    temperature: float = 0.6
    crossover_rate: float = 0.5
    noise_scale: float = 1.0
    beta_max: float = 1000.0
    translation_noise: str = 'auto'
    backend: str = 'auto'

    def __post_init__(self):
        if self.kind not in FILTER_KINDS:
            raise ConfigError(f'kind must be one of {FILTER_KINDS}, got {self.kind!r}')
        for name in ('n_particles', 'n_layers'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ConfigError(f'{name} must be an integer >= 1, got {value!r}')
        if self.n_particles < 2:
            raise ConfigError(f'n_particles must be >= 2, got {self.n_particles}')
        if not 0.0 < self.survival_rate < 1.0:
            raise ConfigError(f'survival_rate must be in (0, 1), got {self.survival_rate}')
        if not 0.0 <= self.temperature < 1.0:
            raise ConfigError(f'temperature must be in [0, 1), got {self.temperature}')
        if not 0.0 <= self.crossover_rate <= 1.0:
            raise ConfigError(f'crossover_rate must be in [0, 1], got {self.crossover_rate}')
        if not np.isfinite(self.noise_scale) or self.noise_scale < 0.0:
            raise ConfigError(f'noise_scale must be finite and >= 0, got {self.noise_scale}')
        if not np.isfinite(self.beta_max) or self.beta_max <= 0.0:
            raise ConfigError(f'beta_max must be finite and > 0, got {self.beta_max}')
        if self.translation_noise not in TRANSLATION_NOISE_MODES:
            raise ConfigError(f'translation_noise must be one of {TRANSLATION_NOISE_MODES}, '
                              f'got {self.translation_noise!r}')
        if self.backend not in FILTER_BACKENDS:
            raise ConfigError(f'backend must be one of {FILTER_BACKENDS}, got {self.backend!r}')


@dataclass(frozen=True)
class Estimate:
    """The filter's output for one time step.

    Attributes
    ----------
    mean_pose : numpy.ndarray, shape (31,)
        The weighted mean of the final particle set (circular for angles), as a pose.
    best_pose : numpy.ndarray, shape (31,)
        The particle with the highest weight.
    mean_markers, best_markers : numpy.ndarray, shape (15, 3)
        Their 15 virtual markers, metres.
    marker_spread_m : numpy.ndarray, shape (15,)
        How far the particles' markers spread about their weighted mean, per marker, metres
        (:func:`marker_spread`): small where the evidence pins a marker, larger where it does
        not (a limb no camera sees); 0 when every particle agrees.
    particle_poses : numpy.ndarray, shape (B, 31)
        Every particle of the final layer.
    weights : numpy.ndarray, shape (B,)
        Their normalised weights (sum 1).
    log_likelihoods : numpy.ndarray, shape (B,)
        Their un-annealed log-weights log w (Eq. 8/9); -inf where rejected.
    effective_sample_size : float
        1 / sum(weights ** 2).
    best_log_weight : float
        max log w; -inf if every particle was rejected.
    mean_log_weight : float
        Weighted mean of the finite log w.
    betas : numpy.ndarray, shape (R,)
        The annealing exponent of each layer, r = R first.
    hmm_state : int
        The HMM state most likely to have emitted the mean pose's features; -1 for 'apf'.
    timing_s : dict of str to float
        Seconds spent per stage in this step.
    """

    mean_pose: np.ndarray
    best_pose: np.ndarray
    mean_markers: np.ndarray
    best_markers: np.ndarray
    particle_poses: np.ndarray
    weights: np.ndarray
    log_likelihoods: np.ndarray
    effective_sample_size: float
    best_log_weight: float
    mean_log_weight: float
    betas: np.ndarray
    hmm_state: int
    marker_spread_m: np.ndarray
    timing_s: dict = field(default_factory=dict)


def marker_spread(markers, weights):
    """The weighted particle set's spread of each marker, metres.

    The final layer's weighted set approximates the posterior of the pose (Sec. 6); its
    spread per marker k is the weighted RMS distance from the weighted mean::

        s_k = sqrt(sum_i w_i |m_ik - mbar_k|^2),    mbar_k = sum_i w_i m_ik

    computed about the first particle's markers (``sum w |d|^2 - |sum w d|^2`` with
    ``d = m_i - m_0``), so that identical particles give exactly 0.

    Parameters
    ----------
    markers : numpy.ndarray, shape (B, K, 3)
        Every particle's markers, metres.
    weights : numpy.ndarray, shape (B,)
        Their normalised weights (sum 1).

    Returns
    -------
    numpy.ndarray, shape (K,), float64
    """
    markers = np.asarray(markers, dtype=np.float64)
    weights = np.asarray(weights, dtype=np.float64)
    if markers.ndim != 3 or markers.shape[2] != 3 or weights.shape != markers.shape[:1]:
        raise ConfigError(f'marker_spread needs markers (B, K, 3) and weights (B,), got '
                          f'{markers.shape} and {weights.shape}')
    offsets = markers - markers[:1]
    mean_square = weights @ np.square(offsets).sum(axis=2)             # (K,)
    mean_offset = np.tensordot(weights, offsets, axes=1)                # (K, 3)
    return np.sqrt(np.maximum(mean_square - np.square(mean_offset).sum(axis=1), 0.0))


class AnnealedParticleFilter:
    """An annealed particle filter over a state space with a propagator (see the module doc).

    Build one with :func:`make_filter`. Call :meth:`initialise`, then :meth:`step` once per
    frame.

    Parameters
    ----------
    space : hmmapf_ros.filters.protocols.StateSpace
        PoseStateSpace (APF) or FeatureStateSpace (HMM-APF).
    propagator : hmmapf_ros.filters.protocols.Propagator
        DiffusionPropagator or HmmPropagator.
    shape : hmmapf_ros.body.BodyShape
        The body shape for the estimate's markers.
    settings : FilterSettings
    rng : numpy.random.Generator
    hmm : GaussianHMM, optional
        For the estimate's hmm_state (HMM-APF).
    """

    def __init__(self, space, propagator, shape, settings, rng, hmm=None):
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f'rng must be a numpy.random.Generator, got {type(rng).__name__}')
        self.space = space
        self.propagator = propagator
        self.shape = shape
        self.settings = settings
        self.rng = rng
        self.hmm = hmm
        self._states = None
        self._log_weights = None
        backend = resolve_filter_backend(settings.backend)
        if backend == 'native' and not supports(space, propagator):
            if settings.backend == 'native':
                raise ConfigError(f'backend native runs PoseStateSpace with DiffusionPropagator '
                                  f'or FeatureStateSpace with HmmPropagator, got '
                                  f'{type(space).__name__} with {type(propagator).__name__}')
            backend = 'numpy'
        #: The C layers (:mod:`hmmapf_ros.filters.native_step`), or None for numpy.
        self._native = NativeLayer(space, propagator, settings) if backend == 'native' else None

    @property
    def backend(self):
        """str: 'native' or 'numpy', what runs the layers (``FilterSettings.backend``)."""
        return 'numpy' if self._native is None else 'native'

    @property
    def initialised(self):
        """bool: whether :meth:`initialise` has been called."""
        return self._states is not None

    def initialise(self, pose=None, *, poses=None, weights=None):
        """Start the particle set from one pose or from a weighted set of poses.

        Parameters
        ----------
        pose : array_like, shape (31,), optional
            Every particle starts here with equal weight (the paper starts from ground truth).
        poses : array_like, shape (m, 31), optional
            A distribution to start from instead: B particles are drawn from it by ``weights``.
        weights : array_like, shape (m,), optional
            Weights of ``poses`` (default equal).
        """
        n = self.settings.n_particles
        if (pose is None) == (poses is None):
            raise ConfigError('initialise needs exactly one of pose or poses')
        if pose is not None:
            pose = np.asarray(pose, dtype=np.float64)
            if pose.shape != (N_DOF,) or not np.all(np.isfinite(pose)):
                raise ConfigError(f'pose must be 31 finite values, got shape {pose.shape}')
            states = np.repeat(self.space.from_poses(pose[None, :]), n, axis=0)
        else:
            poses = np.asarray(poses, dtype=np.float64)
            if poses.ndim != 2 or poses.shape[1] != N_DOF or poses.shape[0] < 1 or \
                    not np.all(np.isfinite(poses)):
                raise ConfigError(f'poses must be finite with shape (m, 31), got {poses.shape}')
            if weights is None:
                log_w = np.zeros(poses.shape[0])
            else:
                weights = np.asarray(weights, dtype=np.float64)
                if weights.shape != (poses.shape[0],) or np.any(weights < 0) or \
                        not np.all(np.isfinite(weights)) or weights.sum() <= 0:
                    raise ConfigError('weights must be finite, >= 0, not all 0, one per pose')
                with np.errstate(divide='ignore'):
                    log_w = np.log(weights)
            states = self.space.from_poses(poses)[resample_indices(log_w, n, self.rng)]
        self._states = states
        self._log_weights = np.full(n, -np.log(n))

    def use_hmm(self, hmm):
        """HMM-APF: walk ``hmm`` from now on (the same states and transitions, other means).

        The K-step walk distributions (Eqs. 11-12) depend only on the transitions, so the
        ones computed so far are kept when ``hmm`` has the same transition matrix.
        """
        old = self.propagator
        if not isinstance(old, HmmPropagator):
            raise ConfigError('use_hmm() needs an HMM-APF filter')
        new = HmmPropagator(hmm, old.free_noise_std, old.temperature)
        if np.array_equal(np.asarray(hmm.transmat_), np.asarray(old.hmm.transmat_)):
            new._walk_cdfs.update(old._walk_cdfs)
        self.propagator, self.hmm = new, hmm
        if self._native is not None:
            self._native.propagator = new

    def particle_poses(self):
        """numpy.ndarray, shape (B, 31): the poses of the current particle set."""
        if not self.initialised:
            raise ConfigError('particle_poses() before initialise()')
        return self.space.to_poses(self._states)

    def replace_particles(self, index, poses):
        """Put ``poses`` (k, 31) in place of particles ``index`` (k,), keeping their weights."""
        if not self.initialised:
            raise ConfigError('replace_particles() before initialise()')
        self._states[np.asarray(index, dtype=np.int64)] = self.space.from_poses(poses)

    def step(self, log_likelihood):
        """Advance one time step (R annealing layers) on this frame's evidence.

        Parameters
        ----------
        log_likelihood : hmmapf_ros.filters.protocols.Likelihood
            ``log_likelihood(poses) -> log_w``: poses (n, 31) to log-weights (n,) (-inf for
            rejected poses), the weighting function of this frame.

        Returns
        -------
        Estimate
        """
        if not self.initialised:
            raise ConfigError('step() before initialise()')
        s = self.settings
        timing = {'resampling': 0.0, 'propagation': 0.0, 'weighting': 0.0}
        states, log_weights = self._states, self._log_weights
        betas = np.empty(s.n_layers)
        log_w = None
        for index, layer in enumerate(range(s.n_layers, 0, -1)):
            scale = layer_scale(layer, s.n_layers, s.survival_rate)
            t0 = time.perf_counter()
            if self._native is not None:
                # Resampling and crossover (their draws and C) count as resampling, the rest of
                # the call as propagation, as on the numpy path.
                states, poses, (resampling_s, _) = self._native.layer(
                    states, log_weights, scale, self.rng)
                t1 = t0 + resampling_s
            else:
                states = states[resample_indices(log_weights, s.n_particles, self.rng)]
                states = crossover(states, self.space.crossover_groups, s.crossover_rate,
                                   self.rng)
                t1 = time.perf_counter()
                states, _ = self.propagator.propagate(states, scale, self.rng)
                poses = self.space.to_poses(states)
            t2 = time.perf_counter()
            log_w = np.asarray(log_likelihood(poses), dtype=np.float64)
            if log_w.shape != (s.n_particles,):
                raise ConfigError(f'log_likelihood returned shape {log_w.shape}, '
                                  f'expected ({s.n_particles},)')
            if self._native is not None:
                t3 = time.perf_counter()
                betas[index], log_w, log_weights = self._native.anneal(log_w)
            else:
                log_w = np.where(np.isnan(log_w), -np.inf, log_w)
                t3 = time.perf_counter()
                betas[index] = find_beta(log_w, s.survival_rate, s.beta_max)
                log_weights = normalised_log_weights(log_w, betas[index])
            t4 = time.perf_counter()
            timing['resampling'] += (t1 - t0) + (t4 - t3)
            timing['propagation'] += t2 - t1
            timing['weighting'] += t3 - t2
        self._states, self._log_weights = states, log_weights
        t5 = time.perf_counter()
        estimate = self._estimate(states, poses, log_weights, log_w, betas)
        timing['estimate'] = time.perf_counter() - t5
        return Estimate(**{**estimate, 'timing_s': timing})

    def _estimate(self, states, poses, log_weights, log_w, betas):
        if self._native is not None:
            weights, mean_state, mean_pose = self._native.mean(states, log_weights)
        else:
            weights = np.exp(log_weights)
            weights /= weights.sum()
            mean_state = circular_weighted_mean(states, weights, self.space.angle_mask)
            mean_pose = self.space.to_poses(mean_state[None, :])[0]
        best = int(np.argmax(log_weights))
        # The mean pose, the best particle and every particle, posed in one call.
        every = np.concatenate([mean_pose[None, :], poses[best][None, :], poses])
        markers = (forward_kinematics(every, self.shape).markers if self._native is None
                   else self._native.markers(every, self.shape))
        finite = np.isfinite(log_w)
        hmm_state = -1
        if self.hmm is not None:
            hmm_state = int(self.hmm.most_likely_state(mean_state[None, 9:])[0])
        return dict(
            mean_pose=mean_pose, best_pose=poses[best].copy(),
            mean_markers=markers[0], best_markers=markers[1],
            particle_poses=poses.copy(), weights=weights, log_likelihoods=log_w,
            effective_sample_size=effective_sample_size(log_weights),
            best_log_weight=float(log_w.max()),
            mean_log_weight=float(weights[finite] @ log_w[finite]) if finite.any()
            else -np.inf,
            betas=betas, hmm_state=hmm_state,
            marker_spread_m=marker_spread(markers[2:], weights))


def make_filter(model, shape, settings, rng, mean_pose=None, *, n_cameras):
    """Build the standard APF or HMM-APF from a trained activity model.

    Parameters
    ----------
    model : hmmapf_ros.activity.model_file.ActivityModel
        Gives the noise P (both filters) and the subspace and HMM (HMM-APF).
    shape : hmmapf_ros.body.BodyShape
    settings : FilterSettings
    rng : numpy.random.Generator
    mean_pose : array_like, shape (31,), optional
        HMM-APF's reconstruction mean (Eq. 1 plus the mean pose); default the model's (the
        subject's for a known-subject model, the average for an unknown-subject one).
    n_cameras : int
        The cameras the filter will weight with (resolves ``translation_noise='auto'``).

    Returns
    -------
    AnnealedParticleFilter
    """
    mode = translation_noise_mode(settings.translation_noise, n_cameras)
    noise_std = horizontal_noise(np.asarray(model.noise_std, dtype=np.float64),
                                 mode) * settings.noise_scale
    if settings.kind == 'apf':
        return AnnealedParticleFilter(PoseStateSpace(), DiffusionPropagator(noise_std), shape,
                                      settings, rng)
    space = FeatureStateSpace(model.subspace, mean_pose)
    propagator = HmmPropagator(model.hmm, noise_std[list(FREE_DOF_INDICES)],
                               settings.temperature)
    return AnnealedParticleFilter(space, propagator, shape, settings, rng, hmm=model.hmm)
