"""Adapting the activity model's mean pose to the tracked person (beyond the paper).

The paper removes each training subject's own mean pose before PCA (Sec. 4) and, for an
unknown subject, rebuilds poses with the average of the training subjects' means (Sec. 7)::

    omega[learned] = mean[learned] + epsilon_bar + Phi f                      (Eq. 1)

A new person's own mean differs from that average by an offset Delta in the 22 learned angles
(how the arms are carried, how the hips turn). Most of it lies outside the eta-dimensional PCA
subspace, where no features f can represent it, and the rest inside it, where the HMM walk
pulls the features back to the training states' means mu_j at every transition (Eqs. 10-12).
This module estimates Delta while tracking, and the filter rebuilds with mean + Delta. For the
HMM that is the bias-only adaptation of speaker adaptation (one offset shared by every state's
mean, Leggetter & Woodland 1995), which needs far less data than a mean per state.

How (:class:`MeanPoseAdaptation`):

1. **Confident frames.** A tracked frame is confident when its best log-weight is no more than
   ``confident_margin`` below the running median of the track's best log-weights. Every
   ``frame_spacing``-th confident frame is kept, at most ``buffer_frames`` (about one gait
   cycle with the defaults at 60 fps): its weighting function (Eq. 8 or 9) and the estimate's
   mean pose with the offset in force at that frame taken out (the frame's *base* pose b_t).
2. **What the frames agree on.** Every ``every_n_frames`` tracked frames the offset that the
   kept frames agree on best is searched::

       D = argmax_D  sum_t log w_t(b_t + D)        (the learned angles only; |D_i| <= bound)

   by a group-wise random search from the last answer: each candidate moves one body part's
   angles (left leg, right leg, left arm, right arm, thorax), the best move of every part is
   combined (the weighting is a sum over the cones' samples, so the parts' gains nearly add),
   ``n_iterations`` times with the step halved each time.
3. **MAP toward the training mean** (Gauvain & Lee 1994, with a prior weight of
   ``prior_frames`` frames): with n confident frames seen so far and D-bar the mean of the
   searches' answers, each weighted by the confident frames it was the first to see::

       Delta = n / (prior_frames + n) * D-bar

   so a short or poor track changes little, and a long one follows its evidence.
4. The filter rebuilds with mean + Delta (:meth:`FeatureStateSpace.to_poses`): every particle's
   pose moves with Delta, and so does every pose the HMM walk emits, which is centred on the
   mean pose.

5. **The HMM's state means** (optional, ``adapt_state_means``): every confident frame's
   features f_t (the estimate projected with the training mean, Eq. 2) are shared among the
   states by their emission posteriors gamma_t(k) under the adapted HMM, and each state's mean
   is re-estimated by MAP (Gauvain & Lee 1994) with a prior weight of ``state_prior_frames``::

       mu_k' = (tau_s mu_k + sum_t gamma_t(k) f_t) / (tau_s + sum_t gamma_t(k))

   The walk of Eqs. 10-12 then emits around the person's own cycle. Delta then keeps only its
   part outside the PCA subspace, (I - Phi Phi^T) Delta, so the two do not count the same
   offset twice.

It starts from Delta = 0 (and the training HMM) and resets when the track is lost or the person
leaves.
"""

from dataclasses import dataclass

import numpy as np

from scipy.special import logsumexp

from hmmapf_ros.activity.hmm import GaussianHMM
from hmmapf_ros.body import LEARNED_DOF_INDICES, N_DOF
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.filters.state_space import POSE_CROSSOVER_GROUPS
from hmmapf_ros.tracking.online import ConfidenceGate, group_random_search

ADAPTATION_MODES = ('auto', 'on', 'off')
_LEARNED = np.array([int(i) for i in LEARNED_DOF_INDICES])
#: The body parts of the learned angles, as positions in LEARNED_DOF_INDICES.
BODY_PART_GROUPS = tuple(
    tuple(int(np.flatnonzero(_LEARNED == i)[0]) for i in group)
    for group in POSE_CROSSOVER_GROUPS if all(i in set(_LEARNED.tolist()) for i in group))


@dataclass(frozen=True)
class AdaptationSettings:
    """Settings of the mean-pose adaptation (module docstring).

    Attributes
    ----------
    mode : {'auto', 'on', 'off'}
        'auto': adapt for unknown-subject models only (a known-subject model already has the
        person's own mean, Sec. 7); 'on', 'off'. HMM-APF only.
    prior_frames : float
        tau, the prior's weight in confident frames (step 3).
    buffer_frames : int
        Confident frames kept for the search.
    frame_spacing : int
        Keep every this-many-th confident frame.
    every_n_frames : int
        Search once every this many tracked frames.
    n_candidates : int
        Candidate moves per body part and iteration.
    n_iterations : int
        Iterations per search (the step halves each time).
    step_deg : float
        Standard deviation of a candidate move at the first iteration, per angle (degrees).
    max_offset_deg : float
        Bound of every angle of D and Delta (degrees).
    confident_margin : float
        How far below the running median of the best log-weights a confident frame may be.
    min_buffer_frames : int
        Kept frames needed before the first search.
    adapt_state_means : bool
        Also re-estimate the HMM's state means (step 5).
    state_prior_frames : float
        tau_s of step 5, in confident frames' posterior mass per state.
    """

    mode: str = 'auto'
    prior_frames: float = 30.0
    buffer_frames: int = 6
    frame_spacing: int = 10
    every_n_frames: int = 10
    n_candidates: int = 6
    n_iterations: int = 3
    step_deg: float = 6.0
    max_offset_deg: float = 30.0
    confident_margin: float = 0.1
    min_buffer_frames: int = 3
    adapt_state_means: bool = False
    state_prior_frames: float = 10.0

    def __post_init__(self):
        if self.mode not in ADAPTATION_MODES:
            raise ConfigError(f'adaptation mode must be one of {ADAPTATION_MODES}, got '
                              f'{self.mode!r}')
        for name in ('buffer_frames', 'frame_spacing', 'every_n_frames', 'n_candidates',
                     'n_iterations', 'min_buffer_frames'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ConfigError(f'{name} must be an integer >= 1, got {value!r}')
        if self.min_buffer_frames > self.buffer_frames:
            raise ConfigError(f'min_buffer_frames ({self.min_buffer_frames}) must not exceed '
                              f'buffer_frames ({self.buffer_frames})')
        if not isinstance(self.adapt_state_means, (bool, np.bool_)):
            raise ConfigError(f'adapt_state_means must be a bool, got '
                              f'{self.adapt_state_means!r}')
        for name in ('prior_frames', 'step_deg', 'max_offset_deg', 'confident_margin',
                     'state_prior_frames'):
            value = getattr(self, name)
            if isinstance(value, bool) or not np.isfinite(value) or value < 0:
                raise ConfigError(f'{name} must be finite and >= 0, got {value!r}')

    def applies_to(self, model_mode, filter_kind):
        """bool: whether to adapt for a model of this mode ('known'/'unknown') and filter."""
        if filter_kind != 'hmm_apf' or self.mode == 'off':
            return False
        return self.mode == 'on' or model_mode != 'known'


class MeanPoseAdaptation:
    """The online estimate of the person's mean-pose offset Delta (module docstring).

    Parameters
    ----------
    settings : AdaptationSettings
    rng : numpy.random.Generator
        Draws the search's candidates (its own generator, so that the filter's draws do not
        depend on when the searches run).
    subspace : hmmapf_ros.activity.subspace.PcaSubspace, optional
    hmm : hmmapf_ros.activity.hmm.GaussianHMM, optional
    base_mean_pose : numpy.ndarray, shape (31,), optional
        The model's PCA, HMM and reconstruction mean: needed with ``adapt_state_means``.

    Attributes
    ----------
    offset : numpy.ndarray, shape (22,)
        Delta (radians) at the learned angles.
    hmm : GaussianHMM or None
        The HMM with the adapted state means (the model's until the first update); None
        without ``adapt_state_means``.
    """

    def __init__(self, settings, rng, subspace=None, hmm=None, base_mean_pose=None):
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f'rng must be a numpy.random.Generator, got {type(rng).__name__}')
        if settings.adapt_state_means and (subspace is None or hmm is None
                                           or base_mean_pose is None):
            raise ConfigError('adapt_state_means needs the subspace, HMM and base mean pose')
        self.settings = settings
        self.rng = rng
        self._subspace, self._base_hmm = subspace, hmm
        self._base_mean_pose = None if base_mean_pose is None else np.asarray(
            base_mean_pose, dtype=np.float64)
        if subspace is not None:
            phi = np.asarray(subspace.components, dtype=np.float64)
            self._outside_span = np.eye(phi.shape[0]) - phi @ phi.T
        self._gate = ConfidenceGate(settings.confident_margin)
        self.reset()

    def reset(self):
        """Forget the person: Delta = 0, no frames."""
        self.offset = np.zeros(len(_LEARNED))       # Delta (radians), step 3
        self._data_mean = np.zeros(len(_LEARNED))   # D-bar
        self._n_confident = 0
        self._n_unsearched = 0
        self._since_search = 0
        self._since_kept = None
        self._gate.reset()
        self._frames = []                           # [(weighting, base pose (31,))]
        self.searches = 0
        self.hmm = self._base_hmm if self.settings.adapt_state_means else None
        if self.hmm is not None:
            self._state_sums = np.zeros_like(self._base_hmm.means_)
            self._state_mass = np.zeros(self._base_hmm.n_states)

    @property
    def n_confident(self):
        """int: confident frames seen since the last reset."""
        return self._n_confident

    def offset_pose(self):
        """numpy.ndarray, shape (31,): Delta placed at the learned angles, 0 elsewhere."""
        full = np.zeros(N_DOF)
        full[_LEARNED] = self.offset
        return full

    def observe(self, estimate, weighting):
        """Take one tracked frame; return True when Delta changed (the filter must rebuild).

        Parameters
        ----------
        estimate : hmmapf_ros.filters.Estimate
            This frame's estimate, made with the current Delta.
        weighting : callable
            This frame's weighting function, poses (n, 31) -> log w (n,) (Eq. 8 or 9).

        Returns
        -------
        bool
        """
        s = self.settings
        self._since_search += 1
        if self._gate(estimate.best_log_weight):
            self._n_confident += 1
            self._n_unsearched += 1
            if self.hmm is not None:
                self._add_state_statistics(estimate.mean_pose)
            if self._since_kept is None or self._since_kept >= s.frame_spacing - 1:
                base = np.array(estimate.mean_pose, dtype=np.float64)
                base[_LEARNED] -= self.offset
                self._frames = (self._frames + [(weighting, base)])[-s.buffer_frames:]
                self._since_kept = 0
            else:
                self._since_kept += 1
        if self._since_search < s.every_n_frames or len(self._frames) < s.min_buffer_frames \
                or self._n_unsearched == 0:
            return False
        self._since_search = 0
        found = self.search(self._data_mean)
        self._data_mean += (found - self._data_mean) * (self._n_unsearched / self._n_confident)
        self._n_unsearched = 0
        n = self._n_confident
        self.offset = n / (s.prior_frames + n) * self._data_mean
        if self.hmm is not None:
            self.offset = self._outside_span @ self.offset
            self._update_state_means()
        self.searches += 1
        return True

    def _add_state_statistics(self, mean_pose):
        """Step 5's sums: f_t shared among the states by their emission posteriors."""
        _, features = self._subspace.project(mean_pose, self._base_mean_pose)
        log_b = self.hmm.log_emission(features)[0]
        gamma = np.exp(log_b - logsumexp(log_b))
        self._state_sums += gamma[:, None] * features[0]
        self._state_mass += gamma

    def _update_state_means(self):
        tau = self.settings.state_prior_frames
        base = self._base_hmm
        mass = (tau + self._state_mass)[:, None]
        means = np.where(mass > 0, (tau * base.means_ + self._state_sums) / np.maximum(
            mass, 1e-300), base.means_)
        self.hmm = GaussianHMM.from_params(means, base.covars_, base.transmat_,
                                           base.startprob_)

    def score(self, offsets):
        """sum_t log w_t(b_t + D) over the kept frames, for candidate offsets D (k, 22)."""
        offsets = np.atleast_2d(np.asarray(offsets, dtype=np.float64))
        total = np.zeros(offsets.shape[0])
        for weighting, base in self._frames:
            poses = np.repeat(base[None, :], offsets.shape[0], axis=0)
            poses[:, _LEARNED] += offsets
            total += np.asarray(weighting(poses), dtype=np.float64)
        return np.where(np.isnan(total), -np.inf, total)

    def search(self, start):
        """The offset D the kept frames agree on best, searched from ``start`` (step 2).

        Returns
        -------
        numpy.ndarray, shape (22,)
            Radians, within +- max_offset_deg.
        """
        s = self.settings
        return group_random_search(self.score, start, BODY_PART_GROUPS, self.rng,
                                   s.n_candidates, s.n_iterations, np.deg2rad(s.step_deg),
                                   np.deg2rad(s.max_offset_deg))
