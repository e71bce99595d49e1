"""Training an activity model from motion trials (Darby, Li & Costen 2008, Sec. 4-7).

:func:`train_activity_model` runs the whole pipeline on a set of training trials:

1. PCA of the 22 learned angles about each subject's circular mean pose (Eqs. 1-2,
   :func:`hmmapf_ros.activity.subspace.fit_subspace`), keeping eta components;
2. the eta-D feature sequences f of every trial (Eq. 2, each trial centred on its own
   subject's mean pose), one HMM training sequence per trial;
3. Baum-Welch training of an N-state Gaussian HMM (Sec. 5, 7);
4. joint-angle limits (:func:`learn_joint_limits`) and the standard APF noise P
   (:func:`learn_noise_std`), both from the same training poses.

Joint-angle limits (used in Sec. 6.1 to give zero weight to poses outside them). For every
angular DOF j, with c_j the model's mean pose (the one added back on reconstruction) and
d = wrap(omega_j - c_j) over all training frames::

    lower_j = c_j + min(d) - margin,    upper_j = c_j + max(d) + margin

with ``margin = TrainingSettings.limit_margin_rad`` (default 10 degrees). The interval is kept
about c_j and may extend past +-pi (the shoulder twist); if it would span the whole circle the
DOF is left unlimited. The global heading (index 2) and the translation (3-5) have no limits
(-inf, +inf): they describe where the subject walks, not how.

Noise P (Sec. 6.2: "covariance equal to half the maximum inter-frame change"). For every DOF
j, over all pairs of consecutive frames *within* each training trial (never across trials), at
the trials' own frame rate (60 Hz for the shipped data)::

    noise_std_j = 0.5 * max_t |delta_j(t)|,   delta_j(t) = wrap(omega_j(t+1) - omega_j(t))

(plain difference for the translation, metres). We read the paper's "covariance" as the
standard deviation of the diagonal Gaussian, P = diag(noise_std**2): taken literally as a
variance, half a change in radians (or mm) has the wrong units and would give a
unit-dependent spread.

The translation's change is measured in the heading frame of the earlier frame, as
(forward, left, up) (:func:`hmmapf_ros.body.ground_plane.world_to_heading_frame`), and the
trackers draw its noise in each particle's heading frame: the paper learns P per world axis
from walks that all go one way (the HumanEva subjects walk a circle; the shipped CMU walks all
go along the world's -y), which would let a tracker follow a walk only in the training walks'
direction. The rotations need no such care: a2 is the heading itself and the tilts a0, a1 are
about the heading frame's axes.

Standing still (Sec. 7: "data featuring the subject standing still was removed for the case of
monocular tracking"). With ``TrainingSettings.min_walking_speed_m_s`` > 0 the frames whose
ground-plane pelvis speed, averaged over ``standing_window_s``, is below it are dropped before
training (:func:`walking_segments`); a trial is split where frames are dropped, and each part
of at least two frames is an HMM training sequence of its own, so no transition joins frames
that were not consecutive.
"""

from collections.abc import Sequence
from dataclasses import asdict, dataclass
import json
import time

import numpy as np

from hmmapf_ros.activity.hmm import GaussianHMM
from hmmapf_ros.activity.model_file import ActivityModel, package_version, Provenance, \
    utc_now_iso
from hmmapf_ros.activity.subspace import fit_subspace, HEADING_DOF_INDEX, N_DOF, N_LEARNED, \
    pose_difference, TRANSLATION_DOF_INDICES
from hmmapf_ros.body.ground_plane import TRANSLATION_SLICE, world_to_heading_frame
from hmmapf_ros.errors import ConfigError

_UNLIMITED = (HEADING_DOF_INDEX,) + TRANSLATION_DOF_INDICES


@dataclass(frozen=True)
class TrainingSettings:
    """Settings of :func:`train_activity_model` (defaults: the paper's Sec. 7).

    Attributes
    ----------
    eta : int
        Principal components kept (4).
    n_states : int
        HMM states N (30).
    max_iter : int
        Maximum Baum-Welch iterations (50).
    tol : float
        Baum-Welch stops when the total log-likelihood gains less than this (nats).
    reg_covar : float
        HMM covariance regularisation psi (rad^2), see :mod:`hmmapf_ros.activity.hmm`.
    kmeans_max_iter : int
        Lloyd iterations of the K-means initialisation.
    limit_margin_rad : float
        Margin added beyond the training range on each side of the joint limits (radians).
    seed : int
        Seed of the initialisation (K-means, random transitions).
    min_walking_speed_m_s : float
        Drop the frames where the subject stands still: ground-plane pelvis speed below this,
        averaged over ``standing_window_s`` (0: keep every frame).
    standing_window_s : float
        The averaging window of that speed (seconds).
    """

    eta: int = 4
    n_states: int = 30
    max_iter: int = 50
    tol: float = 1e-2
    reg_covar: float = 1e-3
    kmeans_max_iter: int = 100
    limit_margin_rad: float = float(np.deg2rad(10.0))
    seed: int = 0
    min_walking_speed_m_s: float = 0.0
    standing_window_s: float = 0.5

    def __post_init__(self):
        for name in ('eta', 'n_states', 'max_iter', 'kmeans_max_iter', 'seed'):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool):
                raise ConfigError(f'{name} must be an integer, got {v!r}')
        if not 1 <= self.eta <= N_LEARNED:
            raise ConfigError(f'eta must be in [1, {N_LEARNED}], got {self.eta}')
        if self.n_states < 1:
            raise ConfigError(f'n_states must be >= 1, got {self.n_states}')
        if self.max_iter < 1:
            raise ConfigError(f'max_iter must be >= 1, got {self.max_iter}')
        if self.kmeans_max_iter < 1:
            raise ConfigError(f'kmeans_max_iter must be >= 1, got {self.kmeans_max_iter}')
        if self.seed < 0:
            raise ConfigError(f'seed must be >= 0, got {self.seed}')
        for name in ('tol', 'reg_covar', 'limit_margin_rad', 'min_walking_speed_m_s',
                     'standing_window_s'):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise ConfigError(f'{name} must be a finite number >= 0, got {v!r}')


def _as_trial_poses(trial):
    poses = np.asarray(trial.poses, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != N_DOF or poses.shape[0] < 2:
        raise ConfigError(f'trial {trial.name!r}: poses must have shape (n >= 2, {N_DOF}), '
                          f'got {poses.shape}')
    if not np.all(np.isfinite(poses)):
        raise ConfigError(f'trial {trial.name!r}: poses must be finite')
    return poses


def learn_joint_limits(poses, centre_pose, margin_rad):
    """Joint-angle limits about a centre pose (see the module docstring).

    Parameters
    ----------
    poses : array_like, shape (n, 31)
        All training poses (radians, metres).
    centre_pose : array_like, shape (31,)
        The pose the intervals are centred on (the model's mean pose).
    margin_rad : float
        Margin beyond the training range on each side (radians).

    Returns
    -------
    lower, upper : numpy.ndarray, shape (31,)
        float64 limits; -inf/+inf for the heading, the translation, and any DOF whose
        interval would cover the whole circle.
    """
    centre = np.asarray(centre_pose, dtype=np.float64)
    d = pose_difference(poses, centre)
    lower = centre + d.min(axis=0) - margin_rad
    upper = centre + d.max(axis=0) + margin_rad
    free = np.zeros(N_DOF, dtype=bool)
    free[list(_UNLIMITED)] = True
    free |= (upper - lower) >= 2.0 * np.pi
    lower[free], upper[free] = -np.inf, np.inf
    return lower, upper


def within_limits(poses, lower, upper):
    """Circular containment test for limits from :func:`learn_joint_limits`.

    An angle a is inside [lower, upper] iff ``wrap(a - lower) mod 2 pi <= upper - lower``, so a
    shoulder twist of -179 degrees is inside limits of [150, 215] degrees. Infinite limits
    always pass.

    Parameters
    ----------
    poses : array_like, shape (n, 31)
    lower, upper : array_like, shape (31,)

    Returns
    -------
    numpy.ndarray, shape (n,)
        bool, True where every DOF is inside its limits.
    """
    p = np.atleast_2d(np.asarray(poses, dtype=np.float64))
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    finite = np.isfinite(lower) & np.isfinite(upper)
    offset = np.mod(p[:, finite] - lower[finite], 2.0 * np.pi)
    return np.all(offset <= (upper - lower)[finite], axis=1)


def walking_segments(poses, fps, min_speed_m_s, window_s=0.5):
    """The parts of a trial where the subject walks (not standing still).

    Parameters
    ----------
    poses : array_like, shape (n, 31)
    fps : float
        The trial's frame rate.
    min_speed_m_s : float
        Frames whose ground-plane pelvis speed (central differences, averaged over a window of
        ``window_s`` seconds) is below this are standing; 0 keeps every frame.
    window_s : float

    Returns
    -------
    list of (int, int)
        ``(start, stop)`` slices of the walking frames, each at least 2 frames long.
    """
    poses = np.asarray(poses, dtype=np.float64)
    n = poses.shape[0]
    if min_speed_m_s <= 0.0 or n < 2:
        return [(0, n)] if n >= 2 else []
    step = np.gradient(poses[:, TRANSLATION_SLICE][:, :2], axis=0)
    speed = np.hypot(step[:, 0], step[:, 1]) * float(fps)
    width = max(1, int(round(window_s * fps)))
    kernel = np.ones(width) / width
    # Average with the edges padded by their own values, so the ends are not read as slow.
    padded = np.pad(speed, (width // 2, width - 1 - width // 2), mode='edge')
    walking = np.convolve(padded, kernel, mode='valid') >= min_speed_m_s
    segments, start = [], None
    for k, w in enumerate(np.append(walking, False)):
        if w and start is None:
            start = k
        elif not w and start is not None:
            if k - start >= 2:
                segments.append((start, k))
            start = None
    return segments


class _TrialPart:
    """Part of a training trial (its walking frames)."""

    def __init__(self, trial, start, stop, whole):
        self.subject, self.fps = trial.subject, trial.fps
        self.name = str(trial.name) if whole else f'{trial.name}[{start}:{stop}]'
        self.poses = np.asarray(trial.poses)[start:stop]


def drop_standing(trials, settings):
    """The trials' walking parts (:func:`walking_segments`), as training trials.

    Returns
    -------
    list
        Objects with ``name``, ``subject``, ``fps`` and ``poses``; a trial without standing
        frames is kept whole under its own name.
    """
    parts = []
    for t in trials:
        n = len(t.poses)
        for start, stop in walking_segments(t.poses, t.fps, settings.min_walking_speed_m_s,
                                            settings.standing_window_s):
            parts.append(_TrialPart(t, start, stop, whole=(start, stop) == (0, n)))
    return parts


def learn_noise_std(trial_poses):
    """The standard APF's noise P as a standard deviation per DOF (Sec. 6.2).

    Parameters
    ----------
    trial_poses : Sequence[array_like]
        One (n_i, 31) pose array per training trial, all at the same frame rate.

    Returns
    -------
    numpy.ndarray, shape (31,)
        0.5 * the largest absolute inter-frame change of each DOF within any trial (radians;
        wrapped for the angles); for 3-5 the (forward, left, up) change of the translation in
        the earlier frame's heading frame, metres.
    """
    max_step = np.zeros(N_DOF)
    for poses in trial_poses:
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape[0] < 2:
            continue
        step = pose_difference(poses[1:], poses[:-1])
        step[:, TRANSLATION_SLICE] = world_to_heading_frame(step[:, TRANSLATION_SLICE],
                                                            poses[:-1, HEADING_DOF_INDEX])
        max_step = np.maximum(max_step, np.abs(step).max(axis=0))
    return 0.5 * max_step


def train_activity_model(trials, mode='unknown', subject=None, settings=None, callback=None):
    """Train an activity model on motion trials (Sec. 4-7).

    Parameters
    ----------
    trials : Sequence
        Training trials, objects with ``name`` (str), ``subject`` (str), ``fps`` (float) and
        ``poses`` ((n, 31) radians/metres), e.g. :class:`hmmapf_ros.mocap.dataset.MotionTrial`.
        All must share one frame rate.
    mode : str
        'unknown' (several subjects; reconstruction with the circular average of their mean
        poses) or 'known' (one subject).
    subject : str, optional
        For mode 'known': the subject; all trials must be theirs. Inferred when the trials
        hold a single subject.
    settings : TrainingSettings, optional
        Default ``TrainingSettings()``.
    callback : callable, optional
        ``callback(iteration, log_likelihood)`` after each Baum-Welch iteration.

    Returns
    -------
    ActivityModel
    """
    settings = TrainingSettings() if settings is None else settings
    if not isinstance(settings, TrainingSettings):
        raise ConfigError(f'settings must be a TrainingSettings, got {type(settings).__name__}')
    if not isinstance(trials, Sequence) or len(trials) == 0:
        raise ConfigError('train_activity_model needs a non-empty sequence of trials')
    if mode not in ('known', 'unknown'):
        raise ConfigError(f"mode must be 'known' or 'unknown', got {mode!r}")
    subjects = sorted({str(t.subject) for t in trials})
    if mode == 'known':
        if subject is None:
            if len(subjects) != 1:
                raise ConfigError(f'a known-subject model needs one subject; the trials hold '
                                  f'{subjects}: pass subject=')
            subject = subjects[0]
        subject = str(subject)
        if subjects != [subject]:
            raise ConfigError(f'known-subject model of {subject!r}: the trials hold the '
                              f'subjects {subjects}')
    elif subject is not None:
        raise ConfigError(f'an unknown-subject model takes no subject, got {subject!r}')
    names = [str(t.name) for t in trials]
    if len(set(names)) != len(names):
        raise ConfigError(f'trial names must be unique, got {names}')
    fps = {float(t.fps) for t in trials}
    if len(fps) != 1:
        raise ConfigError(f'all training trials must share one frame rate, got {sorted(fps)}')
    fps = fps.pop()
    if settings.min_walking_speed_m_s > 0.0:
        trials = drop_standing(trials, settings)
        if not trials:
            raise ConfigError(f'no walking frames left: every frame is slower than '
                              f'{settings.min_walking_speed_m_s} m/s')
        names = [str(t.name) for t in trials]

    start = time.perf_counter()
    poses = [_as_trial_poses(t) for t in trials]
    by_subject = {}
    for t, p in zip(trials, poses):
        by_subject.setdefault(str(t.subject), []).append(p)
    subspace = fit_subspace(by_subject, eta=settings.eta)
    features = [subspace.project(p, subspace.subject_mean_pose(t.subject))[1]
                for t, p in zip(trials, poses)]
    hmm = GaussianHMM(n_states=settings.n_states, max_iter=settings.max_iter, tol=settings.tol,
                      reg_covar=settings.reg_covar, kmeans_max_iter=settings.kmeans_max_iter,
                      seed=settings.seed)
    hmm.fit(np.concatenate(features), [f.shape[0] for f in features],
            rng=np.random.default_rng(settings.seed), callback=callback)
    all_poses = np.concatenate(poses)
    lower, upper = learn_joint_limits(all_poses, subspace.mean_pose, settings.limit_margin_rad)
    noise_std = learn_noise_std(poses)
    elapsed = time.perf_counter() - start

    provenance = Provenance(
        training_trials=tuple(names), training_frames=int(all_poses.shape[0]),
        settings_json=json.dumps(asdict(settings), sort_keys=True), seed=int(settings.seed),
        package_version=package_version(), created_utc=utc_now_iso(),
        log_likelihood_history=hmm.log_likelihood_history_,
        final_log_likelihood=float(hmm.log_likelihood_), n_iter=int(hmm.n_iter_),
        converged=bool(hmm.converged_), training_time_s=float(elapsed))
    return ActivityModel(mode=mode, subject=subject if mode == 'known' else None,
                         subspace=subspace, hmm=hmm, joint_lower=lower, joint_upper=upper,
                         noise_std=noise_std, noise_fps=fps, provenance=provenance)
