"""The annealing layer in C: resampling, crossover, propagation, reconstruction and annealing.

:class:`AnnealedParticleFilter` runs each layer either with the numpy functions of
:mod:`.annealing`, :mod:`.propagation` and :mod:`.state_space` (the reference) or, when the C
library of :mod:`hmmapf_ros.native` is built, with one call of ``hmmapf_filter_layer`` per
layer before the weighting and one of ``hmmapf_filter_anneal`` after it
(``FilterSettings.backend``). At the paper's 40 particles the numpy layer is a few dozen small
array operations whose fixed cost is most of the filter's time outside the weighting; the C
layer does the same arithmetic in one pass, without the GIL.

The two paths make the same particles from the same seed: :meth:`NativeLayer.draw` draws every
random number with numpy, in the calls, order and shapes of the numpy path (``rng.random`` for
the resampling, ``rng.permutation``, ``rng.random`` and ``rng.integers`` for the crossover,
``rng.random`` for the walk of Eq. 12 and ``rng.standard_normal`` for the features' and the
free parameters' noise), and the C code turns them into particles with the numpy path's
arithmetic. What differs is rounding (sums in another order, libm's exp, sin and cos against
numpy's), which the tests hold to 1e-12 over several steps.

Nothing of the model is cached here or in C: the HMM's means, emission arrays and Cholesky
factors, the walk CDF of the layer's temperature (Eqs. 11-12), the PCA components, epsilon_bar
and the mean pose (Eq. 1) and the noise P (Eq. 10) are read from the propagator and the state
space at every layer, so a model that changes while tracking is used as it is at that moment.
"""

import ctypes
import inspect
import time

import numpy as np

from hmmapf_ros import native
from hmmapf_ros.body import FREE_DOF_INDICES, LEARNED_DOF_INDICES, N_DOF
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.filters.annealing import _as_key, _group_masks, find_beta, resample_indices
from hmmapf_ros.filters.propagation import DiffusionPropagator, HmmPropagator
from hmmapf_ros.filters.state_space import FeatureStateSpace, PoseStateSpace

FILTER_BACKENDS = ('auto', 'native', 'numpy')
_FREE_INDEX = np.array(FREE_DOF_INDICES, dtype=np.int32)
_LEARNED_INDEX = np.array(LEARNED_DOF_INDICES, dtype=np.int32)
# The beta search's own settings, as find_beta's defaults (the filter uses those).
_BETA_SEARCH = tuple(inspect.signature(find_beta).parameters[name].default
                     for name in ('tolerance', 'max_rounds', 'grid_points'))


def resolve_filter_backend(backend):
    """The implementation a filter backend choice runs: 'native' or 'numpy'.

    Parameters
    ----------
    backend : {'auto', 'native', 'numpy'}
        'auto' is 'native' when the C library is built (:func:`hmmapf_ros.native.available`).

    Raises
    ------
    ConfigError
        For an unknown choice, or 'native' without the library (saying why).
    """
    return native.choose(backend, 'numpy', name='filter backend')


def supports(space, propagator):
    """bool: whether the C layer implements this state space and propagator pair."""
    return (type(space) is PoseStateSpace and type(propagator) is DiffusionPropagator) or (
        type(space) is FeatureStateSpace and type(propagator) is HmmPropagator)


def _c(array, dtype=np.float64):
    return np.ascontiguousarray(array, dtype=dtype)


class NativeLayer:
    """One filter's layers in C (see the module doc).

    The random numbers are drawn into buffers made once (``out=`` of the Generator's methods,
    which draws the same numbers as a fresh array), and the C structs that point at the model's
    arrays are remade whenever the propagator or the state space holds a different array
    object than at the previous call: the numbers in them are read by C at every call (an
    array that is not C-contiguous float64 is copied for C at every call).

    Parameters
    ----------
    space : PoseStateSpace or FeatureStateSpace
    propagator : DiffusionPropagator or HmmPropagator
    settings : FilterSettings
    """

    def __init__(self, space, propagator, settings):
        if not supports(space, propagator):
            raise ConfigError(f'the C layer runs PoseStateSpace with DiffusionPropagator or '
                              f'FeatureStateSpace with HmmPropagator, got '
                              f'{type(space).__name__} with {type(propagator).__name__}')
        self._lib = native._library()
        self.space, self.propagator, self.settings = space, propagator, settings
        self.hmm = isinstance(propagator, HmmPropagator)
        self._groups = _as_key(space.crossover_groups)
        self._models = {}
        self._buffers = None
        self._body = (None, None)

    def _sources(self, temperature):
        """The model's arrays as the propagator and the state space hold them now."""
        p, space = self.propagator, self.space
        if not self.hmm:
            return (p.noise_std,)
        w_all, mu_w, log_norm, _ = p.hmm._emission_cache()
        return (p.free_noise_std, w_all, mu_w, log_norm, p.walk_cdf(temperature), p.hmm.means_,
                p._covariance_cholesky, space.subspace.components, space.subspace.epsilon_mean,
                space.mean_pose)

    def _model(self, scale):
        """The model struct of a layer at factor ``scale``, pointing at the current arrays."""
        temperature = scale * self.propagator.temperature if self.hmm else 0.0
        sources = self._sources(temperature)
        cached = self._models.get(scale)
        if cached is not None and len(cached[0]) == len(sources) and all(
                a is b for a, b in zip(cached[0], sources)):
            return cached[1]
        arrays = [_c(a) for a in sources]
        m = native._FilterModel()
        m.dim = self.space.dim
        m.free_noise_std = arrays[0].ctypes.data
        if self.hmm:
            means = arrays[5]
            m.hmm, m.n_free = 1, len(FREE_DOF_INDICES)
            m.n_states, m.eta = means.shape
            m.n_learned = len(LEARNED_DOF_INDICES)
            n_states, eta = means.shape
            expected = ((9,), (eta, n_states * eta), (n_states * eta,), (n_states,),
                        (n_states, n_states), (n_states, eta), (n_states, eta, eta),
                        (m.n_learned, eta), (m.n_learned,), (N_DOF,))
            if m.n_free + eta != m.dim or any(a.shape != e for a, e in zip(arrays, expected)):
                raise ConfigError(f'the HMM-APF model arrays {[a.shape for a in arrays]} do not '
                                  f'fit a state of {m.dim} = 9 + eta columns with eta = {eta}')
            (m.emission_w, m.emission_mu_w, m.emission_log_norm, m.walk_cdf, m.means, m.chol,
             m.components, m.epsilon_mean, m.mean_pose) = (a.ctypes.data for a in arrays[1:])
            m.free_index = _FREE_INDEX.ctypes.data
            m.learned_index = _LEARNED_INDEX.ctypes.data
        else:
            m.hmm, m.n_free = 0, m.dim
            if arrays[0].shape != (m.dim,):
                raise ConfigError(f'noise_std must have {m.dim} values, got {arrays[0].shape}')
        # The sources are kept so that their ids stay theirs; the arrays so that C can read them.
        # A source that had to be copied (not C-contiguous float64) is copied again at every
        # call, so that a change made to it in place is seen.
        if all(a is b for a, b in zip(arrays, sources)):
            self._models[scale] = (sources, (m, arrays))
        else:
            self._models.pop(scale, None)
        return m, arrays

    def _draw_buffers(self):
        """The buffers the layer's random numbers are drawn into, and the struct naming them."""
        n, d = self.settings.n_particles, self.space.dim
        if self._buffers is not None:
            return self._buffers
        n_free = 9 if self.hmm else d
        b = dict(u_resample=np.empty(n), indices=np.zeros(n, dtype=np.int64),
                 order=np.empty(n, dtype=np.int64), u_swap=np.empty(n // 2),
                 group=np.empty(n // 2, dtype=np.int64), u_walk=np.empty(n),
                 z_features=np.empty((n, d - n_free)), z_free=np.empty((n, n_free)),
                 masks=_c(_group_masks(self._groups, d), np.uint8), scratch=np.empty(n),
                 seconds=np.zeros(2))
        draws = native._LayerDraws()
        for name in ('u_resample', 'order', 'u_swap', 'group', 'u_walk', 'z_features',
                     'z_free'):
            setattr(draws, name, b[name].ctypes.data)
        self._buffers = (b, draws, {k: v.ctypes.data for k, v in b.items()})
        return self._buffers

    def draw(self, log_weights, rng):
        """The layer's random numbers, drawn as the numpy path draws them (same calls, order).

        Parameters
        ----------
        log_weights : numpy.ndarray, shape (B,)
            The weights resampled from (no finite one: the indices are drawn instead).
        rng : numpy.random.Generator

        Returns
        -------
        buffers : dict of str to numpy.ndarray
            'u_resample' (or 'indices' when no weight is finite), then 'order', 'u_swap' and
            'group' of the crossover, 'u_walk' and 'z_features' (HMM-APF) and 'z_free'. Valid
            until the next draw.
        resampling_s : float
            Seconds of it spent on the resampling's and the crossover's numbers.
        """
        n, s = self.settings.n_particles, self.settings
        t0 = time.perf_counter()
        b, draws, address = self._draw_buffers()
        if np.isfinite(log_weights).any():                           # resample_indices
            rng.random(out=b['u_resample'])
            draws.u_resample, draws.indices = address['u_resample'], None
        else:
            b['indices'][:] = resample_indices(log_weights, n, rng)
            draws.u_resample, draws.indices = None, address['indices']
        if s.crossover_rate > 0.0 and n >= 2 and self._groups:        # crossover
            b['order'][:] = rng.permutation(n)
            rng.random(out=b['u_swap'])
            b['group'][:] = rng.integers(0, len(self._groups), size=n // 2)
            draws.order = address['order']
        else:
            draws.order = None
        resampling_s = time.perf_counter() - t0
        if self.hmm:
            rng.random(out=b['u_walk'])                               # draw_states
            rng.standard_normal(out=b['z_features'])
        rng.standard_normal(out=b['z_free'])                          # diffuse
        return b, resampling_s

    def layer(self, states, log_weights, scale, rng):
        """Resample, crossover, propagate at ``scale`` = tau ** (R - r) and rebuild the poses.

        Parameters
        ----------
        states : numpy.ndarray, shape (B, d)
        log_weights : numpy.ndarray, shape (B,)
        scale : float
        rng : numpy.random.Generator

        Returns
        -------
        states : numpy.ndarray, shape (B, d)
        poses : numpy.ndarray, shape (B, 31)
        seconds : (float, float)
            Time spent resampling (with crossover: their random numbers and the C part) and
            in the rest of the call (propagation and reconstruction, with their random
            numbers).
        """
        t0 = time.perf_counter()
        n, dim = self.settings.n_particles, self.space.dim
        states, log_weights = _c(states), _c(log_weights)
        if states.shape != (n, dim) or log_weights.shape != (n,):
            raise ConfigError(f'states {states.shape} and log-weights {log_weights.shape} do '
                              f'not match {n} particles of {dim} columns')
        model, _ = self._model(scale)
        b, resampling_s = self.draw(log_weights, rng)
        _, draws, address = self._buffers
        out_states, out_poses = np.empty((n, dim)), np.empty((n, N_DOF))
        hmm_states = np.empty(n, dtype=np.int64)
        status = self._lib.hmmapf_filter_layer(
            n, ctypes.byref(model), states.ctypes.data, log_weights.ctypes.data,
            ctypes.byref(draws), len(self._groups), address['masks'],
            float(self.settings.crossover_rate), float(scale), address['scratch'],
            out_states.ctypes.data, out_poses.ctypes.data, hmm_states.ctypes.data,
            address['seconds'])
        if status != 0:
            raise ConfigError(f'hmmapf_filter_layer refused its input (status {status})')
        resampling_s += float(b['seconds'][0])
        return out_states, out_poses, (resampling_s, time.perf_counter() - t0 - resampling_s)

    def anneal(self, log_w):
        """Eqs. 6-7: beta for the survival rate tau and the normalised log-weights w ** beta.

        Parameters
        ----------
        log_w : numpy.ndarray, shape (B,)
            The layer's log-weights (NaN is taken as -inf, in a copy).

        Returns
        -------
        beta : float
        log_w : numpy.ndarray, shape (B,)
            The log-weights with NaN replaced by -inf.
        log_weights : numpy.ndarray, shape (B,)
            log(w ** beta / sum w ** beta); uniform when no weight is finite.
        """
        s = self.settings
        log_w = np.array(log_w, dtype=np.float64, copy=True)
        n = log_w.size
        out = np.empty(n)
        scratch = np.empty(n)
        beta = self._lib.hmmapf_filter_anneal(
            n, log_w.ctypes.data, float(s.survival_rate), float(s.beta_max), *_BETA_SEARCH,
            scratch.ctypes.data, out.ctypes.data)
        return float(beta), log_w, out

    def mean(self, states, log_weights):
        """The estimate's normalised weights, weighted mean state and its pose.

        Parameters
        ----------
        states : numpy.ndarray, shape (B, d)
        log_weights : numpy.ndarray, shape (B,)
            Normalised.

        Returns
        -------
        weights : numpy.ndarray, shape (B,)
        mean_state : numpy.ndarray, shape (d,)
        mean_pose : numpy.ndarray, shape (31,)
        """
        states, log_weights = _c(states), _c(log_weights)
        n = states.shape[0]
        model, _ = self._model(1.0)
        mask = _c(self.space.angle_mask, np.uint8)
        weights, mean_state, mean_pose = np.empty(n), np.empty(self.space.dim), np.empty(N_DOF)
        scratch = np.empty(n)
        self._lib.hmmapf_filter_mean(n, ctypes.byref(model), states.ctypes.data,
                                     log_weights.ctypes.data, mask.ctypes.data,
                                     scratch.ctypes.data, weights.ctypes.data,
                                     mean_state.ctypes.data, mean_pose.ctypes.data)
        return weights, mean_state, mean_pose

    def markers(self, poses, shape):
        """The 15 virtual markers of poses (n, 31) -> (n, 15, 3) (the C forward kinematics)."""
        if self._body[0] is not shape:
            self._body = (shape, native.body_struct(shape))
        return native.markers(poses, shape, self._body[1])
