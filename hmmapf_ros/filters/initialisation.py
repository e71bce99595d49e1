"""Automatic initialisation and lost-track detection (beyond the paper, which starts from
ground truth).

Initialisation from silhouettes alone:

1. Locate the person. Each camera that sees enough foreground gives a ray through its
   silhouette's centroid and one through the silhouette's bottom (the feet). With two or more
   cameras the body centre is the point closest to the centroid rays (least squares); with one,
   the feet ray meets the floor (z = 0). The pelvis height is the model's mean pose's.
2. Search heading and walking phase. Candidates combine ``n_headings`` headings (the global z
   rotation) with every HMM state mean as the walking phase (features f = mu_k, Eq. 1), at the
   located position: ``n_headings * N`` poses, all weighed in one call of the weighting function.
   Their pelvis is at the height where the tracked body shape stands on the floor in the
   model's mean pose (:func:`standing_pelvis_height`).
   The headings are evenly spaced over the full turn, starting from the direction from the
   person to the first camera, so that they turn with the scene: nothing here depends on
   where the world frame's axes point.
3. Hand the best hypotheses to the filter as a weighted starting distribution, then refine with
   a few filter steps on the same frame.

Body size (optional, ``InitialisationSettings.estimate_body_scale``): people's statures range
from about 1.5 to 1.95 m, and a tracker given no body shape uses a default one, scaled as a
whole (every limb length and radius) by a factor estimated from the stature
(``body_scale_method`` 'stature', :func:`body_scale_from_stature`): the top of each camera's
silhouette is traced back to where its ray passes over the located person
(:func:`measure_stature`; the person stands on the floor, so that height is the stature,
whatever the world frame's axes), less the crown above the model's head top
(``crown_above_head_m``), and the factor is the one at which the model's mean pose stands that
tall (:func:`scale_for_stature`). The tracker measures again over the track's first
``stature_frames`` frames and follows the median (:class:`hmmapf_ros.tracking.Tracker`).
The earlier method, ``body_scale_method`` 'search', weighs the candidates of step 2 with the
shape scaled by each of ``n_body_scales`` factors over ``body_scale_range`` and keeps the factor
whose best candidates score highest (:func:`search_body_scale`, then :func:`refine_body_scale`
on the refined particles); the silhouette term of Eq. 8 favours a smaller body (one that stays
inside the foreground), and from candidates that fit the silhouettes only roughly it is
biased low, often to the range's end (docs/tracking.md).

Lost-track detection watches the best log-weight of each step: the track is lost when it stays,
for ``patience`` consecutive frames, below both a floor and the running median of recent good
frames minus a margin.
"""

from dataclasses import dataclass

import numpy as np

from hmmapf_ros.body import default_body_shape, forward_kinematics, FREE_DOF_INDICES, \
    MARKER_NAMES
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.filters.annealing import find_beta, normalised_log_weights

BODY_SCALE_METHODS = ('stature', 'search')


@dataclass(frozen=True)
class InitialisationSettings:
    """Settings of the automatic initialisation.

    Attributes
    ----------
    n_headings : int
        Headings tried, evenly spaced over the full turn.
    min_foreground_px : int
        A camera takes part in locating the person only with at least this many foreground
        pixels (of its possibly scaled evidence).
    n_hypotheses : int
        How many of the best candidates start the filter.
    refine_steps : int
        Filter steps on the initialising frame after seeding it.
    estimate_body_scale : bool
        Estimate a global scale of the body shape at automatic initialisation (module doc).
    body_scale_range : tuple of float
        (low, high) of the scales searched.
    n_body_scales : int
        Scales tried over ``body_scale_range`` (evenly spaced, ends included).
    body_scale_method : {'stature', 'search'}
        How the scale is estimated: 'stature', from the silhouettes' top above the floor
        (:func:`body_scale_from_stature`); 'search', by weighing the candidates at every scale
        (:func:`search_body_scale`, then :func:`refine_body_scale`).
    crown_above_head_m : float
        How far a person's crown (the silhouette's top) rises above the model's head top at
        scale 1 (metres; scaled with the body). The model's head cone ends where the motion
        capture's head bone does (cmu-mocap.md), at the level of the head markers, about 9 cm
        below the crown of an adult of 1.75 m.
    stature_frames : int
        With 'stature': over a track's first this many frames the stature is measured again
        at every ``stature_every``-th frame, at the estimate's position, and the scale follows
        the median of the measurements (a walking person's head rises and falls through the
        gait cycle; the model's mean pose stands as the cycle does on average).
    stature_every : int
        See ``stature_frames``.
    """

    n_headings: int = 12
    min_foreground_px: int = 50
    n_hypotheses: int = 40
    refine_steps: int = 3
    estimate_body_scale: bool = False
    body_scale_range: tuple = (0.8, 1.2)
    n_body_scales: int = 9
    body_scale_method: str = 'stature'
    crown_above_head_m: float = 0.09
    stature_frames: int = 60
    stature_every: int = 5

    def __post_init__(self):
        for name, low in (('n_headings', 1), ('min_foreground_px', 1), ('n_hypotheses', 1),
                          ('refine_steps', 0), ('n_body_scales', 1), ('stature_frames', 0),
                          ('stature_every', 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ConfigError(f'{name} must be an integer >= {low}, got {value!r}')
        if not isinstance(self.estimate_body_scale, (bool, np.bool_)):
            raise ConfigError(f'estimate_body_scale must be a bool, got '
                              f'{self.estimate_body_scale!r}')
        if self.body_scale_method not in BODY_SCALE_METHODS:
            raise ConfigError(f'body_scale_method must be one of {BODY_SCALE_METHODS}, got '
                              f'{self.body_scale_method!r}')
        crown = self.crown_above_head_m
        if isinstance(crown, bool) or not isinstance(crown, (int, float, np.number)) or \
                not 0.0 <= float(crown) <= 0.3:
            raise ConfigError(f'crown_above_head_m must be in [0, 0.3] m, got '
                              f'{self.crown_above_head_m!r}')
        low_high = tuple(float(v) for v in self.body_scale_range)
        if len(low_high) != 2 or not 0.3 < low_high[0] <= 1.0 <= low_high[1] < 3.0:
            raise ConfigError(f'body_scale_range must be (low <= 1 <= high) within (0.3, 3), '
                              f'got {self.body_scale_range!r}')
        object.__setattr__(self, 'body_scale_range', low_high)


def _closest_point_to_rays(origins, directions):
    """The point minimising the summed squared distance to lines (origins + s * directions)."""
    d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    projector = np.eye(3)[None, :, :] - d[:, :, None] * d[:, None, :]
    a = projector.sum(axis=0)
    b = np.einsum('nij,nj->i', projector, origins)
    return np.linalg.solve(a, b)


def locate_person(evidence, min_foreground_px=50):
    """Estimate the person's horizontal position from silhouettes (step 1 of the module doc).

    Parameters
    ----------
    evidence : sequence of hmmapf_ros.evidence.CameraEvidence
    min_foreground_px : int

    Returns
    -------
    numpy.ndarray, shape (2,) or None
        World (x, y) in metres, or None if no camera sees enough foreground (or the rays are
        degenerate).
    """
    centres, bottoms = [], []
    for item in evidence:
        mask = item.silhouette > 0.5
        if int(mask.sum()) < min_foreground_px:
            continue
        v, u = np.nonzero(mask)
        centroid = np.array([[u.mean(), v.mean()]])
        low = v >= np.percentile(v, 97)
        bottom = np.array([[np.median(u[low]), v[low].mean()]])
        centres.append(item.camera.pixel_rays(centroid))
        bottoms.append(item.camera.pixel_rays(bottom))
    if not centres:
        return None
    if len(centres) >= 2:
        origins = np.concatenate([o for o, _ in centres])
        directions = np.concatenate([d for _, d in centres])
        try:
            return _closest_point_to_rays(origins, directions)[:2]
        except np.linalg.LinAlgError:
            return None
    origin, direction = bottoms[0][0][0], bottoms[0][1][0]
    if direction[2] >= -1e-6:           # the feet ray must go down to meet the floor
        return None
    s = -origin[2] / direction[2]
    return (origin + s * direction)[:2]


def first_heading(evidence, position_xy):
    """float: the heading (rad) from the person towards the first camera, the search's start.

    Parameters
    ----------
    evidence : sequence of hmmapf_ros.evidence.CameraEvidence
    position_xy : array_like, shape (2,)
        The located person, world metres.
    """
    towards = evidence[0].camera.t_world_cam[:2] - np.asarray(position_xy, dtype=np.float64)
    if not np.all(np.isfinite(towards)) or np.hypot(*towards) < 1e-9:
        return 0.0
    return float(np.arctan2(towards[1], towards[0]))


def measure_stature(evidence, position_xy, min_foreground_px=50):
    """The height (m) of the silhouettes' top above the floor at the person's position.

    Each camera that sees enough foreground gives the ray through the top of its silhouette
    (the row above which 0.2 % of the foreground lies, at the median column of the rows near
    it; the pixel's upper edge). Where that ray passes the vertical line through the located
    person (``position_xy``, :func:`locate_person`) is the top of the head; the median over the
    cameras is returned. The person stands on the floor (z = 0), so this is the stature in
    the walking posture, whatever the world frame's axes.

    Parameters
    ----------
    evidence : sequence of hmmapf_ros.evidence.CameraEvidence
    position_xy : array_like, shape (2,)
    min_foreground_px : int

    Returns
    -------
    float or None
        None when no camera sees enough foreground or looks at the person from the side.
    """
    where = np.asarray(position_xy, dtype=np.float64)
    heights = []
    for item in evidence:
        mask = item.silhouette > 0.5
        if int(mask.sum()) < min_foreground_px:
            continue
        v, u = np.nonzero(mask)
        top = float(np.percentile(v, 0.2))
        near = v <= top + 2.0
        origin, direction = (a[0] for a in item.camera.pixel_rays(
            np.array([[np.median(u[near]), top - 0.5]])))
        horizontal = direction[:2] @ direction[:2]
        if horizontal < 1e-6:
            continue
        along = float((where - origin[:2]) @ direction[:2] / horizontal)
        if along <= 0.0:
            continue
        heights.append(origin[2] + along * direction[2])
    return float(np.median(heights)) if heights else None


def model_head_top(model, shape, mean_pose=None):
    """float: the head top's height (m) in the mean pose with ``shape`` standing on the floor.

    The pelvis at :func:`standing_pelvis_height`, the height :func:`measure_stature` measures
    of a person in that posture.
    """
    mean = np.array(model.subspace.mean_pose if mean_pose is None else mean_pose, float)
    mean[5] = standing_pelvis_height(model, shape, mean)
    return float(forward_kinematics(mean[None, :], shape).markers[0, MARKER_NAMES.index(
        'head'), 2])


def body_scale_from_stature(model, evidence, shape, settings, mean_pose=None):
    """The scale of ``shape`` whose standing height matches the measured stature, or None.

    The scale s solves ``model_head_top(shape.scaled(s)) + s * crown = measure_stature(...)``
    with crown = ``settings.crown_above_head_m`` (the head top's height is nearly proportional
    to s: it is found on the model at two scales and interpolated), clipped to
    ``settings.body_scale_range``.

    Parameters
    ----------
    model : ActivityModel
    evidence : sequence of CameraEvidence
    shape : hmmapf_ros.body.BodyShape
    settings : InitialisationSettings
    mean_pose : array_like, shape (31,), optional

    Returns
    -------
    float or None
        None if the person could not be located or measured.
    """
    position = locate_person(evidence, settings.min_foreground_px)
    if position is None:
        return None
    stature = measure_stature(evidence, position, settings.min_foreground_px)
    if stature is None or not np.isfinite(stature) or stature <= 0.0:
        return None
    return scale_for_stature(model, shape, stature, settings, mean_pose)


def scale_for_stature(model, shape, stature_m, settings, mean_pose=None):
    """float: the scale of ``shape`` whose mean pose stands ``stature_m`` tall, clipped.

    See :func:`body_scale_from_stature`.
    """
    low, high = settings.body_scale_range
    at_low, at_high = (model_head_top(model, shape.scaled(x), mean_pose)
                       + x * settings.crown_above_head_m for x in (low, high))
    scale = low + (stature_m - at_low) * (high - low) / (at_high - at_low)
    return float(np.clip(scale, low, high))


def search_body_scale(model, evidence, shape, likelihood_for_scale, settings, mean_pose=None):
    """The body scale whose candidates score best (module docstring), or None.

    Parameters
    ----------
    model : ActivityModel
    evidence : sequence of CameraEvidence
    shape : hmmapf_ros.body.BodyShape
        The shape being scaled.
    likelihood_for_scale : callable
        ``likelihood_for_scale(scale)`` -> the frame's weighting function (poses (n, 31) ->
        (n,)) with ``shape.scaled(scale)``.
    settings : InitialisationSettings
    mean_pose : array_like, shape (31,), optional

    Returns
    -------
    float or None
        None if the person could not be located.
    """
    position = locate_person(evidence, settings.min_foreground_px)
    if position is None:
        return None
    heading = first_heading(evidence, position)
    best, best_score = None, -np.inf
    for scale in np.linspace(*settings.body_scale_range, settings.n_body_scales):
        candidates = candidate_poses(model, position, settings.n_headings, mean_pose, heading,
                                     shape.scaled(float(scale)))
        log_w = np.asarray(likelihood_for_scale(float(scale))(candidates), dtype=np.float64)
        top = np.sort(log_w[np.isfinite(log_w)])[-5:]
        score = top.mean() if top.size else -np.inf
        if score > best_score:
            best, best_score = float(scale), score
    return best


def refine_body_scale(poses, weights, scale, likelihood_for_scale, settings):
    """The scale within +-4 % of ``scale`` under which refined particles score best.

    Parameters
    ----------
    poses : numpy.ndarray, shape (n, 31)
        Particles tracked with the shape scaled by ``scale``.
    weights : numpy.ndarray, shape (n,)
    scale : float
    likelihood_for_scale : callable
        As for :func:`search_body_scale`.
    settings : InitialisationSettings

    Returns
    -------
    new_scale : float
        Within ``settings.body_scale_range``.
    poses : numpy.ndarray, shape (n, 31)
        The particles with their pelvis height moved to the new scale.
    """
    low, high = settings.body_scale_range
    weights = np.asarray(weights, dtype=np.float64)
    best, best_score, best_poses = scale, -np.inf, poses
    for factor in np.clip(scale * (1.0 + np.arange(-4, 5) * 0.01), low, high):
        moved = np.array(poses, dtype=np.float64, copy=True)
        moved[:, 5] *= factor / scale
        log_w = np.asarray(likelihood_for_scale(float(factor))(moved), dtype=np.float64)
        finite = np.isfinite(log_w)
        if not finite.any():
            continue
        score = weights[finite] @ log_w[finite] / max(weights[finite].sum(), 1e-300)
        if score > best_score:
            best, best_score, best_poses = float(factor), score, moved
    return best, best_poses


def model_height(model, shape, mean_pose=None):
    """float: the body's height in the model: head top above the ankles in the mean pose (m).

    The markers 'head' and 'left_ankle'/'right_ankle' of the model's mean pose (or
    ``mean_pose``) with ``shape``; compares the size of two shapes in the same posture.
    """
    mean = np.array(model.subspace.mean_pose if mean_pose is None else mean_pose, float)
    markers = forward_kinematics(mean[None, :], shape).markers[0]
    ankles = [MARKER_NAMES.index('left_ankle'), MARKER_NAMES.index('right_ankle')]
    return float(markers[MARKER_NAMES.index('head'), 2] - markers[ankles, 2].mean())


def standing_pelvis_height(model, shape, mean_pose=None):
    """float: the pelvis height (m) at which the mean pose stands on the floor with ``shape``.

    The lower ankle of the mean pose is put as high above the floor as it is with the default
    shape at the mean pose's own pelvis height, so that a shorter or taller body stands on
    the floor as the default one does.
    """
    mean = np.array(model.subspace.mean_pose if mean_pose is None else mean_pose, float)
    ankles = [MARKER_NAMES.index('left_ankle'), MARKER_NAMES.index('right_ankle')]
    clearance = forward_kinematics(mean[None, :], default_body_shape()).markers[0, ankles, 2]
    mean[5] = 0.0
    lowest = forward_kinematics(mean[None, :], shape).markers[0, ankles, 2]
    return float(clearance.min() - lowest.min())


def candidate_poses(model, position_xy, n_headings, mean_pose=None, heading_offset_rad=0.0,
                    shape=None):
    """Poses for every (heading, HMM state) pair at a position (step 2 of the module doc).

    Parameters
    ----------
    model : hmmapf_ros.activity.model_file.ActivityModel
    position_xy : array_like, shape (2,)
    n_headings : int
    mean_pose : array_like, shape (31,), optional
        Reconstruction mean (default the model's).
    heading_offset_rad : float
        The first heading; the others follow every 2 pi / n_headings.
    shape : hmmapf_ros.body.BodyShape, optional
        The body shape tracked: the pelvis is put at its :func:`standing_pelvis_height`
        (default: the mean pose's pelvis height).

    Returns
    -------
    numpy.ndarray, shape (n_headings * N, 31)
    """
    mean = np.asarray(model.subspace.mean_pose if mean_pose is None else mean_pose, float)
    headings = heading_offset_rad + np.arange(n_headings) * (2 * np.pi / n_headings)
    n_states = model.hmm.n_states
    free = np.tile(mean[list(FREE_DOF_INDICES)], (n_headings * n_states, 1))
    free[:, 2] = np.repeat(headings, n_states)
    free[:, 3:5] = np.asarray(position_xy, dtype=np.float64)
    if shape is not None:
        free[:, 5] = standing_pelvis_height(model, shape, mean)
    features = np.tile(model.hmm.means_, (n_headings, 1))
    return model.subspace.reconstruct(free, features, mean)


def seed_from_candidates(tracker, candidates, log_likelihood, n_hypotheses,
                         target_survival=0.5):
    """Start a filter from the best of some candidate poses (step 3 of the module doc).

    The candidates are weighed in one call of the frame's weighting function; the best
    ``n_hypotheses`` start the filter with annealed weights (the beta of Eq. 7 that gives
    ``target_survival``).

    Parameters
    ----------
    tracker : hmmapf_ros.filters.AnnealedParticleFilter
    candidates : numpy.ndarray, shape (m, 31)
    log_likelihood : callable
        The frame's weighting function, poses (n, 31) -> (n,).
    n_hypotheses : int
    target_survival : float

    Returns
    -------
    bool
        False (and the filter untouched) when no candidate has a finite weight.
    """
    log_w = np.asarray(log_likelihood(candidates), dtype=np.float64)
    if not np.isfinite(log_w).any():
        return False
    order = np.argsort(-log_w)[:n_hypotheses]
    best = log_w[order]
    weights = np.exp(normalised_log_weights(best, find_beta(best, target_survival)))
    tracker.initialise(poses=candidates[order], weights=weights)
    return True


def initialise_from_silhouettes(tracker, model, evidence, log_likelihood, settings,
                                target_survival=0.5):
    """Seed a filter from silhouettes and refine it on the same frame (see the module doc).

    Parameters
    ----------
    tracker : hmmapf_ros.filters.AnnealedParticleFilter
    model : ActivityModel
    evidence : sequence of CameraEvidence
    log_likelihood : callable
        The frame's weighting function, poses (n, 31) -> (n,).
    settings : InitialisationSettings
    target_survival : float
        Survival rate used to weight the seed hypotheses.

    Returns
    -------
    hmmapf_ros.filters.Estimate or None
        The estimate after refinement, or None if the person could not be located.
    """
    position = locate_person(evidence, settings.min_foreground_px)
    if position is None:
        return None
    mean_pose = getattr(tracker.space, 'mean_pose', None)
    candidates = candidate_poses(model, position, settings.n_headings, mean_pose,
                                 first_heading(evidence, position), tracker.shape)
    if not seed_from_candidates(tracker, candidates, log_likelihood, settings.n_hypotheses,
                                target_survival):
        return None
    estimate = None
    for _ in range(max(1, settings.refine_steps)):
        estimate = tracker.step(log_likelihood)
    return estimate


@dataclass(frozen=True)
class MonitorSettings:
    """Settings of the lost-track detector.

    Attributes
    ----------
    floor : float
        A best log-weight below this is poor (log w of Eq. 8 lies in [-2, 0]).
    margin : float
        ... and so is one this far below the running median of recent good frames.
    patience : int
        Consecutive poor frames that make the track lost.
    window : int
        Good frames in the running median.
    """

    floor: float = -0.7
    margin: float = 0.25
    patience: int = 5
    window: int = 30

    def __post_init__(self):
        if not np.isfinite(self.floor) or not np.isfinite(self.margin) or self.margin < 0:
            raise ConfigError(f'floor and margin must be finite (margin >= 0), got '
                              f'{self.floor}, {self.margin}')
        for name in ('patience', 'window'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ConfigError(f'{name} must be an integer >= 1, got {value!r}')


class TrackMonitor:
    """Decides from the best log-weight of each step whether the track is lost."""

    def __init__(self, settings=None):
        self.settings = settings or MonitorSettings()
        self.reset()

    def reset(self):
        """Forget the history (after a (re-)initialisation)."""
        self._good = []
        self._poor_run = 0

    def update(self, best_log_weight):
        """Record one step's best log-weight; return True if the track is now lost."""
        s = self.settings
        reference = np.median(self._good) if self._good else 0.0
        poor = (not np.isfinite(best_log_weight)) or (
            best_log_weight < s.floor and best_log_weight < reference - s.margin)
        if poor:
            self._poor_run += 1
        else:
            self._poor_run = 0
            self._good = (self._good + [float(best_log_weight)])[-s.window:]
        return self._poor_run >= s.patience
