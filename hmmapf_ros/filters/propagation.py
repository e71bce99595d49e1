"""Particle propagation: Gaussian diffusion (standard APF) and the HMM walk (HMM-APF).

Layers are numbered as in the paper, r = R, R-1, ..., 1 (R first). Every spread shrinks with
the layer by the survival rate tau (Eq. 10)::

    P_r = tau ** (R - r) * P,        Sigma_i^r = tau ** (R - r) * Sigma_i

so a standard deviation shrinks by sqrt(tau ** (R - r)). The HMM temperature shrinks the same
way (Eq. 11)::

    rho_T^r = tau ** (R - r) * rho_T

and a particle whose features f were most likely emitted by state i makes (Eq. 12)::

    K_i^r = ceil(log(1 - rho_T^r) / log(A_ii))

transitions through A before emitting, so that the walk leaves state i with probability at
least rho_T^r (1 - A_ii ** K >= rho_T^r).

HMM-APF propagation of one particle at layer r (the four steps at the end of Sec. 6.2):

1. find the state s_i most likely to have emitted the particle's features f,
2. walk K_i^r transitions from s_i through A to a state s_j; if s_j != s_i, draw the new f
   from N(mu_j, Sigma_j^r); if s_j == s_i, draw it from N(f, Sigma_i^r) (noise around the
   particle's own estimate, so the training data does not dominate refinement). The walk is
   drawn in one step from row s_i of A^(K_i^r), which has the distribution of K_i^r single
   transitions at a cost independent of K (:func:`walk_markov_chain` is the step-by-step
   walk, kept for tests),
3. draw the 9 free parameters from N(omega', P_r) as the standard APF does,
4. the new state is x = omega' || f (Eq. 3).

The standard APF diffuses every parameter with N(x, P_r).

P is diagonal in the particle's own heading frame, not in the world's (:func:`diffuse`): the
global translation's noise is drawn as (forward, left, up) components and turned into the
world by the particle's heading a2, so that a walk in any direction meets the same spread, and
moving the whole scene by a ground-plane motion moves every propagated particle the same way
(:mod:`hmmapf_ros.body.ground_plane`). Optionally the forward and left spreads are both the
larger of the learned two (:func:`horizontal_noise`, isotropic in the ground plane), so that a
particle whose heading is wrong can still follow the person sideways. The rotations' noise is
isotropic already: a2 is the heading and the tilts a0, a1 are about the heading frame's axes.
"""

from dataclasses import dataclass

import numpy as np

from hmmapf_ros.body.ground_plane import heading_to_world_frame, HEADING_INDEX, \
    TRANSLATION_SLICE
from hmmapf_ros.errors import ConfigError

#: Longest HMM walk per particle and layer: A_ii close to 1 would otherwise ask for very many.
MAX_TRANSITIONS = 1000


def layer_scale(layer, n_layers, survival_rate):
    """Return tau ** (R - r), the factor of Eqs. 10 and 11 at layer r (R is the first layer).

    Parameters
    ----------
    layer : int
        r in [1, R].
    n_layers : int
        R.
    survival_rate : float
        tau.
    """
    if not 1 <= layer <= n_layers:
        raise ConfigError(f'layer must be in [1, {n_layers}], got {layer}')
    return float(survival_rate) ** (n_layers - layer)


def transitions_required(self_transition_prob, temperature):
    """K_i^r of Eq. 12: transitions needed to leave state i with probability >= rho.

    Parameters
    ----------
    self_transition_prob : numpy.ndarray, shape (n,)
        A_ii of each particle's state.
    temperature : float
        rho_T^r in [0, 1).

    Returns
    -------
    numpy.ndarray, shape (n,)
        int64 in [0, MAX_TRANSITIONS]; 0 when rho = 0 or A_ii = 0 (then the walk stays or
        leaves at once without counting), MAX_TRANSITIONS when A_ii = 1.
    """
    a_ii = np.asarray(self_transition_prob, dtype=np.float64)
    if not 0.0 <= temperature < 1.0:
        raise ConfigError(f'temperature must be in [0, 1), got {temperature}')
    if temperature == 0.0:
        return np.zeros(a_ii.shape, dtype=np.int64)
    with np.errstate(divide='ignore'):
        log_a = np.log(np.clip(a_ii, 0.0, 1.0))
    k = np.full(a_ii.shape, MAX_TRANSITIONS, dtype=np.float64)
    leaving = log_a < 0.0
    k[leaving] = np.ceil(np.log1p(-temperature) / log_a[leaving])
    # A_ii = 0: the limit of Eq. 12 as A_ii -> 0 is one transition (which surely leaves i).
    k[np.isneginf(log_a)] = 1
    return np.clip(k, 0, MAX_TRANSITIONS).astype(np.int64)


def walk_markov_chain(start_states, n_transitions, transmat, rng):
    """Make n_transitions[i] transitions through A from start_states[i], for every particle.

    Vectorised over particles: one categorical draw per step for the particles still walking.

    Parameters
    ----------
    start_states : numpy.ndarray, shape (n,)
    n_transitions : numpy.ndarray, shape (n,)
    transmat : numpy.ndarray, shape (N, N)
    rng : numpy.random.Generator

    Returns
    -------
    numpy.ndarray, shape (n,)
        The final states.
    """
    states = np.array(start_states, dtype=np.int64, copy=True)
    steps = np.asarray(n_transitions, dtype=np.int64)
    cdf = np.cumsum(transmat, axis=1)
    cdf[:, -1] = 1.0
    absorbing = np.diagonal(transmat) >= 1.0   # a walk that cannot leave its state may stop
    for step in range(int(steps.max(initial=0))):
        walking = (steps > step) & ~absorbing[states]
        if not walking.any():
            break
        current = states[walking]
        draws = rng.random(current.size)
        # The first column whose cumulative probability exceeds the draw.
        nxt = (cdf[current] <= draws[:, None]).sum(axis=1)
        states[walking] = np.minimum(nxt, transmat.shape[0] - 1)
    return states


def k_step_transition_matrix(transmat, n_transitions):
    """The distribution of the state reached after K_i transitions from each state i.

    Row i is row i of A^(K_i): making K_i transitions through A one at a time
    (:func:`walk_markov_chain`) and drawing once from this row give the same distribution, but
    the draw costs the same for any K (Eq. 12 asks for hundreds of transitions from a state
    whose A_ii is close to 1, which a step-by-step walk pays for in time).

    Parameters
    ----------
    transmat : numpy.ndarray, shape (N, N)
        A, rows summing to 1.
    n_transitions : numpy.ndarray, shape (N,)
        K_i >= 0 for each state.

    Returns
    -------
    numpy.ndarray, shape (N, N)
        Row-stochastic.
    """
    transmat = np.asarray(transmat, dtype=np.float64)
    k = np.asarray(n_transitions, dtype=np.int64)
    out = np.empty_like(transmat)
    powers = {}
    for i, ki in enumerate(k):
        if ki not in powers:
            powers[ki] = np.linalg.matrix_power(transmat, int(ki))
        out[i] = powers[ki][i]
    return out


def draw_states(cdf_rows, rng):
    """One categorical draw per row of cumulative probabilities (n, N) -> (n,) int64."""
    draws = rng.random(cdf_rows.shape[0])
    # The first column whose cumulative probability exceeds the draw.
    nxt = (cdf_rows <= draws[:, None]).sum(axis=1)
    return np.minimum(nxt, cdf_rows.shape[1] - 1)


TRANSLATION_NOISE_MODES = ('auto', 'isotropic', 'heading_frame')


def translation_noise_mode(mode, n_cameras):
    """The translation noise drawn for a rig: 'auto' is isotropic with two or more cameras.

    One camera sees the person's depth poorly, and noise as wide across the heading as along it
    lets the estimate drift in depth; with two or more the heading is weakly observed when a
    walk goes towards one camera and across the other, and the learned, narrow sideways noise
    then cannot follow the person (docs/tracking.md has the measurements).

    Parameters
    ----------
    mode : {'auto', 'isotropic', 'heading_frame'}
    n_cameras : int

    Returns
    -------
    {'isotropic', 'heading_frame'}
    """
    if mode not in TRANSLATION_NOISE_MODES:
        raise ConfigError(f'translation noise mode must be one of {TRANSLATION_NOISE_MODES}, '
                          f'got {mode!r}')
    if mode != 'auto':
        return mode
    return 'isotropic' if n_cameras >= 2 else 'heading_frame'


def horizontal_noise(noise_std, mode):
    """The translation noise the filter draws: (forward, left, up) as learned, or isotropic.

    Parameters
    ----------
    noise_std : numpy.ndarray, shape (d,)
        Entries 3-5 are the learned (forward, left, up) standard deviations.
    mode : {'isotropic', 'heading_frame'}
        'isotropic': forward and left both get the larger of the two, so the horizontal
        spread is the same in every direction and does not rely on the particle's heading
        being right; 'heading_frame': as learned, along and across the particle's heading.

    Returns
    -------
    numpy.ndarray, shape (d,)
    """
    if mode not in TRANSLATION_NOISE_MODES[1:]:
        raise ConfigError(f"translation noise must be 'isotropic' or 'heading_frame' (resolve "
                          f"'auto' with translation_noise_mode), got {mode!r}")
    std = np.array(noise_std, dtype=np.float64, copy=True)
    if mode == 'isotropic':
        std[3] = std[4] = max(std[3], std[4])
    return std


def diffuse(states, noise_std, scale, rng):
    """Return states + N(0, scale * P) with P diagonal in the heading frame (Eq. 10).

    Parameters
    ----------
    states : numpy.ndarray, shape (n, d), d >= 6
        Columns 0-5 are the global rotation (a0, a1, heading a2) and translation (metres),
        as in the 31-DOF pose and in omega' of Eq. 3.
    noise_std : numpy.ndarray, shape (d,)
        sqrt of P's diagonal; entries 3-5 are the (forward, left, up) translation noise
        (equal forward and left: isotropic in the ground plane, :func:`horizontal_noise`).
    scale : float
        tau ** (R - r).
    rng : numpy.random.Generator

    Returns
    -------
    numpy.ndarray, shape (n, d)
    """
    noise = rng.standard_normal(states.shape) * (np.sqrt(scale) * noise_std)
    noise[:, TRANSLATION_SLICE] = heading_to_world_frame(noise[:, TRANSLATION_SLICE],
                                                         states[:, HEADING_INDEX])
    return states + noise


@dataclass(frozen=True)
class DiffusionPropagator:
    """Gaussian diffusion x' ~ N(x, P_r) with a diagonal P (standard APF, Sec. 6.2, Eq. 10).

    Attributes
    ----------
    noise_std : numpy.ndarray, shape (31,)
        sqrt of P's diagonal at the first layer (r = R), in the state's units; the
        translation's (3-5) in the heading frame (:func:`diffuse`).
    """

    noise_std: np.ndarray

    def __post_init__(self):
        std = np.asarray(self.noise_std, dtype=np.float64)
        if std.ndim != 1 or std.size < 6 or not np.all(np.isfinite(std)) or np.any(std < 0):
            raise ConfigError(f'noise_std must be a finite, non-negative vector of >= 6 values '
                              f'(rotation, translation first), got {std!r}')
        object.__setattr__(self, 'noise_std', std)

    def propagate(self, states, scale, rng):
        """Return states + N(0, scale * P) noise; ``scale`` is tau ** (R - r) (Eq. 10).

        Returns
        -------
        states : numpy.ndarray, shape (n, d)
        hmm_states : None
        """
        return diffuse(states, self.noise_std, scale, rng), None


@dataclass(frozen=True)
class HmmPropagator:
    """The HMM-guided propagation of Sec. 6.2 over states x = omega' || f (Eq. 3).

    Attributes
    ----------
    hmm : hmmapf_ros.activity.hmm.GaussianHMM
        The fitted activity HMM over the eta PCA features.
    free_noise_std : numpy.ndarray, shape (9,)
        sqrt of P's diagonal for the 9 free parameters at the first layer; the translation's
        (3-5) in the heading frame (:func:`diffuse`).
    temperature : float
        rho_T in [0, 1).
    """

    hmm: object
    free_noise_std: np.ndarray
    temperature: float

    def __post_init__(self):
        std = np.asarray(self.free_noise_std, dtype=np.float64)
        if std.shape != (9,) or not np.all(np.isfinite(std)) or np.any(std < 0):
            raise ConfigError(f'free_noise_std must be 9 finite values >= 0, got {std!r}')
        object.__setattr__(self, 'free_noise_std', std)
        if not 0.0 <= self.temperature < 1.0:
            raise ConfigError(f'temperature (rho_T) must be in [0, 1), got {self.temperature}')
        chol = np.linalg.cholesky(np.asarray(self.hmm.covars_, dtype=np.float64))
        object.__setattr__(self, '_covariance_cholesky', chol)
        object.__setattr__(self, '_walk_cdfs', {})

    def walk_cdf(self, temperature):
        """Cumulative rows of the K_i-step transition matrix at temperature rho (Eqs. 11-12).

        Row i holds the cumulative distribution of the state a walk of K_i transitions from
        state i ends in, K_i from :func:`transitions_required`; cached per temperature (an
        annealing step uses R of them).

        Returns
        -------
        numpy.ndarray, shape (N, N)
        """
        cdf = self._walk_cdfs.get(temperature)
        if cdf is None:
            transmat = np.asarray(self.hmm.transmat_, dtype=np.float64)
            k = transitions_required(np.diagonal(transmat), temperature)
            cdf = np.cumsum(k_step_transition_matrix(transmat, k), axis=1)
            cdf[:, -1] = 1.0
            cdf.setflags(write=False)
            self._walk_cdfs[temperature] = cdf
        return cdf

    def propagate(self, states, scale, rng):
        """Propagate states at a layer whose Eq. 10/11 factor is ``scale`` = tau ** (R - r).

        Parameters
        ----------
        states : numpy.ndarray, shape (n, 9 + eta)
        scale : float
        rng : numpy.random.Generator

        Returns
        -------
        states : numpy.ndarray, shape (n, 9 + eta)
        hmm_states : numpy.ndarray, shape (n,)
            The state s_j each particle's new features were emitted from (or stayed in).
        """
        free, features = states[:, :9], states[:, 9:]
        start = self.hmm.most_likely_state(features)                          # step 1
        # K_i^r transitions (Eqs. 11-12), drawn at once from the K-step transition matrix.
        final = draw_states(self.walk_cdf(scale * self.temperature)[start], rng)  # step 2
        stayed = final == start
        centre = np.where(stayed[:, None], features, self.hmm.means_[final])
        z = rng.standard_normal(features.shape)
        # Sigma_j^r = scale * Sigma_j (Eq. 10): its Cholesky factor is sqrt(scale) * L_j.
        new_features = centre + np.sqrt(scale) * np.einsum(
            'nij,nj->ni', self._covariance_cholesky[final], z)
        new_free = diffuse(free, self.free_noise_std, scale, rng)             # step 3
        return np.concatenate([new_free, new_features], axis=1), final        # step 4
