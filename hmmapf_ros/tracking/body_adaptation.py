"""Adapting the body shape to the tracked person (beyond the paper).

The paper tracks each subject with that subject's own limb lengths and cone radii (Sec. 3); a
tracker given no body shape starts from the default one, scaled by one factor searched at the
automatic initialisation (:mod:`hmmapf_ros.filters.initialisation`). People differ limb by
limb, and that one factor, found from candidate poses that fit the silhouettes only roughly, is
biased toward a small body (the silhouette term of Eq. 8 favours a body that stays inside the
foreground). Over the first seconds of a track the poses fit far better, and the edge term
brings the weighting's peak close to the true size, so the shape is refined from the tracked
frames.

How (:class:`BodyShapeAdaptation`):

1. **Parameters.** The shape is the start shape S0 (the tracker's, scaled by the
   initialisation's factor) with every limb length and cone radius multiplied by
   ``exp(theta_g)`` of the groups it belongs to (:data:`SHAPE_GROUPS`): the whole body's size,
   then the torso, hips, thighs, shins, shoulders, upper arms, forearms and head lengths, and
   the torso, leg and arm girths. Left and right share a factor (a person is nearly
   symmetric, and the views rarely tell the two sides' sizes apart). Every
   ``|theta_g| <= max_log_factor``.
2. **Confident frames.** While the track is younger than ``track_frames`` frames, every
   ``frame_spacing``-th confident frame (best log-weight no more than ``confident_margin``
   below the running median of the track's, :class:`ConfidenceGate`) is kept, at most
   ``buffer_frames``: its weighting function (Eq. 8 or 9), the ``n_poses`` best particles of
   its estimate and the shape they were tracked with.
3. **What the frames agree on.** Every ``every_n_frames`` tracked frames::

       theta_hat = argmax_theta  sum_t max_i log w_t(x_ti; S(theta))

   where the best of the frame's kept poses x_ti counts (the pose is uncertain too; the
   silhouettes place the pelvis, so the poses stay as tracked whatever the limbs). The search is
   group-wise random search from the last answer (as :mod:`hmmapf_ros.tracking.adaptation`'s):
   each candidate moves one group, the best move of every group is combined, ``n_iterations``
   times with the step halved each time.
4. **MAP toward the start shape** (the shrinkage form of Gauvain & Lee 1994, with a prior
   weight of ``prior_frames`` confident frames): with n confident frames seen and theta-bar the
   mean of the searches' answers, each weighted by the confident frames it was the first to
   see::

       theta = n / (prior_frames + n) * theta-bar

5. The tracker then tracks with S(theta), the filter's particles as they are.

It starts from theta = 0 when a track starts, and stops adapting once the track is
``track_frames`` old; the shape then stays until the track ends.
"""

from dataclasses import dataclass

import numpy as np

from hmmapf_ros.body.kinematics import N_CONES
from hmmapf_ros.body.shape import BodyShape, N_LENGTHS, USED_LENGTH_INDICES
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.tracking.online import ConfidenceGate, group_random_search

BODY_ADAPTATION_MODES = ('auto', 'on', 'off')

#: The shape's groups: (name, length indices (LENGTH_KEYS order), cone indices (CONE_NAMES
#: order) whose radii it scales).
SHAPE_GROUPS = (
    ('size', USED_LENGTH_INDICES, tuple(range(N_CONES))),
    ('torso', (0,), ()),
    ('hips', (1, 5), ()),
    ('thighs', (2, 6), ()),
    ('shins', (3, 7), ()),
    ('shoulders', (9, 13), ()),
    ('upper_arms', (10, 14), ()),
    ('forearms', (11, 15), ()),
    ('head', (17,), (9,)),
    ('torso_girth', (), (0,)),
    ('leg_girth', (), (1, 2, 3, 4)),
    ('arm_girth', (), (5, 6, 7, 8)),
)
SHAPE_GROUP_NAMES = tuple(name for name, _, _ in SHAPE_GROUPS)
_ONE_GROUP_EACH = tuple((g,) for g in range(len(SHAPE_GROUPS)))
_LENGTH_LOADING = np.zeros((len(SHAPE_GROUPS), N_LENGTHS))
_RADIUS_LOADING = np.zeros((len(SHAPE_GROUPS), N_CONES))
for _g, (_, _lengths, _cones) in enumerate(SHAPE_GROUPS):
    _LENGTH_LOADING[_g, list(_lengths)] = 1.0
    _RADIUS_LOADING[_g, list(_cones)] = 1.0


@dataclass(frozen=True)
class BodyAdaptationSettings:
    """Settings of the body-shape adaptation (module docstring).

    Attributes
    ----------
    mode : {'auto', 'on', 'off'}
        'auto': adapt when the tracker estimates the body's size (no body shape given:
        ``InitialisationSettings.estimate_body_scale``); 'on': also refine a given shape;
        'off' (the default: on people rendered from motion capture the search shrinks the
        body, as the silhouette term of Eq. 8 favours a body inside the foreground, and
        tracks worse than the stature alone; docs/tracking.md).
    track_frames : int
        Adapt while the track is younger than this many frames (3 s at 60 fps).
    buffer_frames : int
        Confident frames kept for the search.
    frame_spacing : int
        Keep every this-many-th confident frame.
    every_n_frames : int
        Search once every this many tracked frames.
    n_poses : int
        Best particles kept per frame.
    n_candidates : int
        Candidate moves per group and iteration.
    n_iterations : int
        Iterations per search (the step halves each time).
    step : float
        Standard deviation of a candidate move of theta_g at the first iteration.
    max_log_factor : float
        Bound of every |theta_g| (0.15: within 0.86x-1.16x of the start shape per group).
    prior_frames : float
        The prior's weight in confident frames (step 4).
    confident_margin : float
        How far below the running median of the best log-weights a confident frame may be.
    min_buffer_frames : int
        Kept frames needed before the first search.
    gamma : float or None
        Eq. 9's exponent in the search's weighting (None: the frame's). The foreground-ratio
        factor penalises a body smaller than the silhouette, which the silhouette term does
        not; it penalises the parts the model lacks (feet, hands, neck, hair) too.
    """

    mode: str = 'off'
    track_frames: int = 180
    buffer_frames: int = 8
    frame_spacing: int = 8
    every_n_frames: int = 20
    n_poses: int = 4
    n_candidates: int = 4
    n_iterations: int = 3
    step: float = 0.04
    max_log_factor: float = 0.15
    prior_frames: float = 10.0
    confident_margin: float = 0.1
    min_buffer_frames: int = 4
    gamma: float = None

    def __post_init__(self):
        if self.mode not in BODY_ADAPTATION_MODES:
            raise ConfigError(f'body adaptation mode must be one of {BODY_ADAPTATION_MODES}, '
                              f'got {self.mode!r}')
        for name in ('track_frames', 'buffer_frames', 'frame_spacing', 'every_n_frames',
                     'n_poses', 'n_candidates', 'n_iterations', 'min_buffer_frames'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ConfigError(f'{name} must be an integer >= 1, got {value!r}')
        if self.min_buffer_frames > self.buffer_frames:
            raise ConfigError(f'min_buffer_frames ({self.min_buffer_frames}) must not exceed '
                              f'buffer_frames ({self.buffer_frames})')
        for name in ('step', 'max_log_factor', 'prior_frames', 'confident_margin'):
            value = getattr(self, name)
            if isinstance(value, bool) or not np.isfinite(value) or value < 0:
                raise ConfigError(f'{name} must be finite and >= 0, got {value!r}')
        if self.gamma is not None and (isinstance(self.gamma, bool) or
                                       not np.isfinite(self.gamma) or self.gamma < 0):
            raise ConfigError(f'gamma must be None or finite and >= 0, got {self.gamma!r}')
        if self.max_log_factor > 0.5:
            raise ConfigError(f'max_log_factor must be <= 0.5, got {self.max_log_factor!r}')

    def applies_to(self, estimates_body_scale):
        """bool: whether to adapt, given whether the tracker estimates the body's size."""
        return self.mode == 'on' or (self.mode == 'auto' and bool(estimates_body_scale))


def adapted_shape(start, theta):
    """The shape S(theta): ``start`` with each group's lengths and radii times exp(theta_g).

    Parameters
    ----------
    start : BodyShape
    theta : array_like, shape (len(SHAPE_GROUPS),)

    Returns
    -------
    BodyShape
    """
    theta = np.asarray(theta, dtype=np.float64)
    lengths = start.lengths_m * np.exp(theta @ _LENGTH_LOADING)
    radii = start.radii_m * np.exp(theta @ _RADIUS_LOADING)[:, None]
    return BodyShape(lengths_m=lengths, radii_m=radii, scales=start.scales)


class BodyShapeAdaptation:
    """The online estimate of the person's body shape (module docstring).

    Parameters
    ----------
    settings : BodyAdaptationSettings
    rng : numpy.random.Generator
        Draws the search's candidates.

    Attributes
    ----------
    theta : numpy.ndarray, shape (len(SHAPE_GROUPS),)
        The log-factors in force (step 4).
    start : BodyShape or None
        S0, set by :meth:`start_track`.
    searches : int
        Searches since the track started.
    """

    def __init__(self, settings, rng):
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f'rng must be a numpy.random.Generator, got {type(rng).__name__}')
        self.settings, self.rng = settings, rng
        self._gate = ConfidenceGate(settings.confident_margin)
        self.start = None
        self.reset()

    def reset(self):
        """Forget the track: theta = 0, no frames (the start shape is kept)."""
        self.theta = np.zeros(len(SHAPE_GROUPS))
        self._data_mean = np.zeros(len(SHAPE_GROUPS))
        self._n_confident = 0
        self._n_unsearched = 0
        self._age = 0
        self._since_search = 0
        self._since_kept = None
        self._frames = []              # [(weighting, poses (k, 31))]
        self._gate.reset()
        self.searches = 0

    def start_track(self, start_shape):
        """A track starts with ``start_shape`` as S0 (theta = 0)."""
        self.reset()
        self.start = start_shape

    @property
    def active(self):
        """bool: whether the track is still young enough to adapt."""
        return self.start is not None and self._age < self.settings.track_frames

    def shape(self, theta=None):
        """BodyShape: S(theta) (default the theta in force)."""
        return adapted_shape(self.start, self.theta if theta is None else theta)

    def observe(self, estimate, weighting):
        """Take one tracked frame; return True when theta changed (the tracker must reshape).

        Parameters
        ----------
        estimate : hmmapf_ros.filters.Estimate
            This frame's estimate, made with S(theta) in force.
        weighting : hmmapf_ros.likelihood.FrameWeighting
            This frame's weighting function (Eq. 8 or 9) with that shape.

        Returns
        -------
        bool
        """
        s = self.settings
        if not self.active:
            return False
        self._age += 1
        self._since_search += 1
        if self._gate(estimate.best_log_weight):
            self._n_confident += 1
            self._n_unsearched += 1
            if self._since_kept is None or self._since_kept >= s.frame_spacing - 1:
                order = np.argsort(-np.asarray(estimate.weights))[:s.n_poses]
                poses = np.array(estimate.particle_poses[order], dtype=np.float64)
                self._frames = (self._frames + [(weighting, poses)])[-s.buffer_frames:]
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
        self.theta = n / (s.prior_frames + n) * self._data_mean
        self.searches += 1
        return True

    def score(self, thetas):
        """sum_t max_i log w_t(x_ti; S(theta)) over the kept frames, per theta (k,)."""
        thetas = np.atleast_2d(np.asarray(thetas, dtype=np.float64))
        total = np.zeros(thetas.shape[0])
        for j, theta in enumerate(thetas):
            shape = self.shape(theta)
            for weighting, poses in self._frames:
                log_w = np.asarray(weighting.with_shape(shape, self.settings.gamma)(poses),
                                   dtype=np.float64)
                total[j] += np.max(log_w)
        return np.where(np.isnan(total), -np.inf, total)

    def search(self, start):
        """The theta the kept frames agree on best, searched from ``start`` (step 3).

        Returns
        -------
        numpy.ndarray, shape (len(SHAPE_GROUPS),)
            Within +- max_log_factor.
        """
        s = self.settings
        return group_random_search(self.score, start, _ONE_GROUP_EACH, self.rng,
                                   s.n_candidates, s.n_iterations, s.step, s.max_log_factor)
