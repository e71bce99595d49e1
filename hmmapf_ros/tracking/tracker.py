"""The tracking pipeline: evidence in, estimate and track status out, frame by frame.

This is the code the ``tracker`` node and the offline evaluation both run. Per frame it

1. checks that some camera sees a person (foreground fraction g_z above a threshold),
2. initialises the filter if needed: from a given pose (ground truth in experiments) or
   automatically from the silhouettes (:mod:`hmmapf_ros.filters.initialisation`),
3. runs one filter step (HMM-APF or standard APF, :mod:`hmmapf_ros.filters.apf`) with the
   weighting function of Eq. 8 / Eq. 9 (:mod:`hmmapf_ros.likelihood`) on this frame's evidence,
4. watches for a lost track and, if allowed, re-initialises automatically on the next frames.

Joint-angle limits enter the weighting only for a known-subject model by default, as in the
paper (Sec. 6.1); ``use_limits`` can force them on or off.
"""

from dataclasses import dataclass, field
import time

import numpy as np

from hmmapf_ros.body.symmetry import mirror_pose
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.filters import FilterSettings, make_filter
from hmmapf_ros.filters.initialisation import (
    body_scale_from_stature, candidate_poses, initialise_from_silhouettes,
    InitialisationSettings, measure_stature, MonitorSettings, refine_body_scale,
    scale_for_stature, search_body_scale, seed_from_candidates, TrackMonitor)
from hmmapf_ros.likelihood import FrameWeighting, WeightingSettings
from hmmapf_ros.tracking.adaptation import AdaptationSettings, MeanPoseAdaptation
from hmmapf_ros.tracking.body_adaptation import BodyAdaptationSettings, BodyShapeAdaptation
from hmmapf_ros.tracking.status import TrackStatus

LIMIT_MODES = ('auto', 'on', 'off')


class FrameLikelihood:
    """The weighting function of one frame as a callable poses (n, 31) -> log w (n,).

    Eq. 8 (or 9) of the frame's evidence, times the walking-direction prior when
    ``travel_heading_rad`` is given (see :class:`TrackerSettings`)::

        log w'(x) = log w(z, x) - kappa * (1 - cos(a2(x) - h_travel))
    """

    def __init__(self, shape, evidence, settings, limits=None, backend='auto',
                 travel_heading_rad=None, travel_weight=0.0):
        self.shape, self.evidence, self.settings, self.limits = shape, evidence, settings, limits
        self.weighting = FrameWeighting(shape, evidence, settings, limits, backend)
        self.travel_heading_rad = travel_heading_rad
        self.travel_weight = float(travel_weight)

    def __call__(self, poses):
        log_w = self.weighting(poses)
        if self.travel_heading_rad is None or self.travel_weight == 0.0:
            return log_w
        heading = np.asarray(poses, dtype=np.float64)[:, 2]
        return log_w - self.travel_weight * (1.0 - np.cos(heading - self.travel_heading_rad))


@dataclass(frozen=True)
class TrackerSettings:
    """Settings of the whole pipeline.

    Attributes
    ----------
    filter : FilterSettings
    weighting : WeightingSettings
    initialisation : InitialisationSettings
    monitor : MonitorSettings
    min_foreground_fraction : float
        A camera sees a person when its silhouette map's mean is at least this.
    auto_initialise : bool
        Initialise from the silhouettes when no pose is given (else wait, reporting
        'initialising', until :meth:`Tracker.process` gets an initial pose: ground-truth mode).
    auto_reinitialise : bool
        Re-initialise from the silhouettes when the track is lost (else stay lost until a
        pose is given).
    use_limits : {'auto', 'on', 'off'}
        Joint limits in the weighting: 'auto' = for known-subject models only (Sec. 6.1).
    travel_heading_weight : float
        kappa of the walking-direction prior (beyond the paper; 0 turns it off): people walk
        the way they face, so while the estimate moves faster than ``travel_min_speed_m_s``
        (its mean velocity over the last ``travel_window`` tracked frames), a particle whose
        heading a2 differs from the direction of that motion by d has its log-weight lowered
        by kappa * (1 - cos d) (:class:`FrameLikelihood`). With two cameras, a walk seen from
        the front by one and from the side by the other leaves the heading, and whether the
        body faces or backs the way it goes, weakly observed; the prior keeps the body
        turning with a curved path. It depends on the world frame only through the estimate,
        so it turns with the scene.
    travel_window : int
        Tracked frames over which the velocity is measured (>= 2).
    travel_min_speed_m_s : float
        Below this speed (standing, turning on the spot) there is no prior.
    mirror_fraction : float
        Before each step this fraction of the particles is replaced by its left-right mirror
        (:func:`hmmapf_ros.body.symmetry.mirror_pose`; beyond the paper): where the views cannot
        tell the legs apart the mirrored hypothesis stays alive in the set, and the annealing
        keeps it when the evidence prefers it. 0 turns it off.
    reorient_after_deg : float
        When the walk's direction is known (the prior above is on) and the estimate's heading
        is more than this far from it, the particle set is seeded again facing the walk
        (:meth:`Tracker.reorient`): silhouettes seen at initialisation hardly tell a body
        facing one camera from one facing the other, and the filter's small heading noise
        takes seconds to turn a wrong start. With two or more cameras only (one camera sees
        the walk's direction poorly in depth). 180 turns it off.
    adaptation : AdaptationSettings
        The person's own mean pose, estimated while tracking
        (:mod:`hmmapf_ros.tracking.adaptation`; by default for unknown-subject models).
    body_adaptation : BodyAdaptationSettings
        The person's limb lengths and girths, refined over the first seconds of each track
        (:mod:`hmmapf_ros.tracking.body_adaptation`; by default when the tracker estimates the
        body's size).
    """

    filter: FilterSettings = field(default_factory=FilterSettings)
    weighting: WeightingSettings = field(default_factory=WeightingSettings)
    initialisation: InitialisationSettings = field(default_factory=InitialisationSettings)
    monitor: MonitorSettings = field(default_factory=MonitorSettings)
    min_foreground_fraction: float = 0.001
    auto_initialise: bool = True
    auto_reinitialise: bool = True
    use_limits: str = 'auto'
    travel_heading_weight: float = 1.0
    travel_window: int = 10
    travel_min_speed_m_s: float = 0.3
    mirror_fraction: float = 0.0
    reorient_after_deg: float = 40.0
    adaptation: AdaptationSettings = field(default_factory=AdaptationSettings)
    body_adaptation: BodyAdaptationSettings = field(default_factory=BodyAdaptationSettings)

    def __post_init__(self):
        if not 0.0 <= self.min_foreground_fraction < 1.0:
            raise ConfigError(f'min_foreground_fraction must be in [0, 1), got '
                              f'{self.min_foreground_fraction}')
        if self.use_limits not in LIMIT_MODES:
            raise ConfigError(f'use_limits must be one of {LIMIT_MODES}, got '
                              f'{self.use_limits!r}')
        for name in ('travel_heading_weight', 'travel_min_speed_m_s'):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ConfigError(f'{name} must be finite and >= 0, got {value!r}')
        if not 0.0 <= self.mirror_fraction <= 0.5:
            raise ConfigError(f'mirror_fraction must be in [0, 0.5], got {self.mirror_fraction!r}')
        if not 0.0 <= self.reorient_after_deg <= 180.0:
            raise ConfigError(f'reorient_after_deg must be in [0, 180], got '
                              f'{self.reorient_after_deg!r}')
        if isinstance(self.travel_window, bool) or \
                not isinstance(self.travel_window, (int, np.integer)) or self.travel_window < 2:
            raise ConfigError(f'travel_window must be an integer >= 2, got '
                              f'{self.travel_window!r}')


@dataclass(frozen=True)
class FrameResult:
    """What the pipeline made of one frame.

    Attributes
    ----------
    status : TrackStatus
        NO_PERSON, INITIALISING, TRACKING or LOST.
    estimate : hmmapf_ros.filters.Estimate or None
        None when there is no person or the initialisation found none.
    reinitialisations : int
        Automatic re-initialisations since the pipeline started.
    processing_s : float
        Wall time of this frame's processing (excluding evidence extraction).
    shape : hmmapf_ros.body.BodyShape or None
        The body shape the estimate was made with (the tracker's, scaled when it estimates the
        body's size, and adapted to the person when it adapts the body).
    mean_pose_offset : numpy.ndarray, shape (31,), or None
        The person's mean-pose offset Delta in force after this frame (radians, at the learned
        angles; :mod:`hmmapf_ros.tracking.adaptation`); None when the tracker does not adapt.
    """

    status: str
    estimate: object
    reinitialisations: int
    processing_s: float
    shape: object = None
    mean_pose_offset: object = None


class Tracker:
    """Frame-by-frame tracking with initialisation and recovery (see the module docstring).

    Parameters
    ----------
    model : hmmapf_ros.activity.model_file.ActivityModel
    shape : hmmapf_ros.body.BodyShape
    settings : TrackerSettings
    rng : numpy.random.Generator
    mean_pose : array_like, shape (31,), optional
        HMM-APF's reconstruction mean; default the model's.
    """

    def __init__(self, model, shape, settings, rng, mean_pose=None):
        self.model, self.shape, self.settings = model, shape, settings
        self.base_shape = shape
        self.body_scale = 1.0
        # Rebuilt for the rig's number of cameras when a track starts (_start_filter).
        self._n_cameras = 0
        self.filter = make_filter(model, shape, settings.filter, rng, mean_pose, n_cameras=0)
        self._base_mean_pose = getattr(self.filter.space, 'mean_pose', None)
        # The tracker's own draws (mirrored particles, adaptation) come from children of rng,
        # so that the filter's draws do not depend on them.
        self._rng = _child_generator(rng)
        self.adaptation = None
        if settings.adaptation.applies_to(model.mode, settings.filter.kind):
            self.adaptation = MeanPoseAdaptation(settings.adaptation, _child_generator(rng),
                                                 model.subspace, model.hmm,
                                                 self._base_mean_pose)
        self.body_adaptation = None
        if settings.body_adaptation.applies_to(settings.initialisation.estimate_body_scale):
            self.body_adaptation = BodyShapeAdaptation(settings.body_adaptation,
                                                       _child_generator(rng))
        self._start_scale = 1.0
        self._track_age, self._statures = 0, []
        use = settings.use_limits == 'on' or (settings.use_limits == 'auto'
                                              and model.mode == 'known')
        self.limits = model.joint_limits() if use else None
        self.monitor = TrackMonitor(settings.monitor)
        self.reinitialisations = 0
        self.reorientations = 0
        self._lost = False
        self._forget_motion()

    def person_visible(self, evidence):
        """bool: whether any camera's foreground fraction reaches the threshold."""
        return any(e.foreground_fraction >= self.settings.min_foreground_fraction
                   for e in evidence)

    def _mean_pose(self):
        """The reconstruction mean in force: the model's, plus Delta when adapting."""
        if self.adaptation is None or self._base_mean_pose is None:
            return self._base_mean_pose
        return self._base_mean_pose + self.adaptation.offset_pose()

    def _new_filter(self):
        self.filter = make_filter(self.model, self.shape, self.settings.filter,
                                  self.filter.rng, self._mean_pose(), n_cameras=self._n_cameras)

    def _adapt(self, estimate, likelihood):
        """Feed a tracked frame to the mean-pose adaptation; rebuild with a new Delta."""
        if self.adaptation is not None and self.adaptation.observe(estimate,
                                                                   likelihood.weighting):
            self.filter.space.mean_pose = self._mean_pose()
            if self.adaptation.hmm is not None:
                self.filter.use_hmm(self.adaptation.hmm)

    def _adapt_body(self, estimate, likelihood):
        """Feed a tracked frame to the body adaptation; track with its new shape if it moved."""
        if self.body_adaptation is not None and self.body_adaptation.observe(
                estimate, likelihood.weighting):
            self._use_shape(self.body_adaptation.shape())
            self.body_scale = self._start_scale * float(np.exp(self.body_adaptation.theta[0]))

    def _use_shape(self, shape):
        """Track with ``shape`` from now on, the particles as they are: the silhouettes place
        the pelvis, so a longer or shorter body keeps it where it was tracked."""
        self.shape = shape
        self.filter.shape = shape

    def _measure_stature(self, evidence, estimate):
        """Pool the stature over the track's first frames; rescale when its median moves.

        The stature is measured at the estimate's position, and the scale is the one at
        which the model's mean pose stands as tall as the median of the measurements
        (:func:`hmmapf_ros.filters.initialisation.scale_for_stature`): the gait cycle's rise
        and fall averages out. The estimate's own posture is not used: a poor early track
        would then bend the size, and the size the track.
        """
        init = self.settings.initialisation
        if not init.estimate_body_scale or init.body_scale_method != 'stature' or \
                self._track_age >= init.stature_frames:
            return
        self._track_age += 1
        if self._track_age % init.stature_every:
            return
        stature = measure_stature(evidence, estimate.mean_pose[3:5], init.min_foreground_px)
        if stature is None:
            return
        self._statures.append(stature)
        scale = scale_for_stature(self.model, self.base_shape, float(np.median(self._statures)),
                                  init, getattr(self.filter.space, 'mean_pose', None))
        if abs(scale / self.body_scale - 1.0) > 0.002:
            self.body_scale = self._start_scale = scale
            self._use_shape(self.base_shape.scaled(scale))
            if self.body_adaptation is not None:     # its limbs start again from this size
                self.body_adaptation.start_track(self.shape)

    def _start_body(self):
        """A track starts: the stature is pooled again; the body adaptation starts from the
        shape in force."""
        self._track_age = 0
        self._statures = []
        if self.body_adaptation is not None:
            self.body_adaptation.start_track(self.shape)
            self._start_scale = self.body_scale

    def _offset(self):
        return None if self.adaptation is None else self.adaptation.offset_pose()

    def _start_filter(self, n_cameras):
        """Before a track starts: a filter for this many cameras (translation_noise 'auto')."""
        if n_cameras != self._n_cameras:
            self._n_cameras = n_cameras
            self._new_filter()

    def reset(self):
        """Forget the track (and the person's adapted mean and body); the next frame
        initialises."""
        if self.adaptation is not None:
            self.adaptation.reset()
        if self.body_adaptation is not None and self.body_adaptation.start is not None:
            self.shape = self.body_adaptation.start
            self.body_scale = self._start_scale
            self.body_adaptation.reset()
        self._new_filter()
        self.monitor.reset()
        self._forget_motion()

    def _forget_motion(self):
        """A new track: no walking direction yet, and no reorientation."""
        self._travel = []          # the last travel_window estimated pelvis positions (x, y)
        self._since_reorient = None

    def travel_heading(self):
        """float or None: the direction the estimate has moved in (rad), if fast enough.

        The frames are taken to come at the model's rate (``model.noise_fps``), as the
        diffusion noise P does.
        """
        s = self.settings
        if s.travel_heading_weight == 0.0 or len(self._travel) < s.travel_window:
            return None
        step = (self._travel[-1] - self._travel[0]) / (len(self._travel) - 1)
        if np.hypot(*step) * self.model.noise_fps < s.travel_min_speed_m_s:
            return None
        return float(np.arctan2(step[1], step[0]))

    def _reorient_if_needed(self, likelihood):
        """Seed the particles facing the walk when the estimate's heading is far from it."""
        s = self.settings
        travel = likelihood.travel_heading_rad
        if self._since_reorient is not None:
            self._since_reorient += 1
        if travel is None or s.reorient_after_deg >= 180.0 or not self._travel or \
                self._n_cameras < 2 or (
                self._since_reorient is not None and self._since_reorient < s.travel_window):
            return
        heading = self._last_heading
        if abs(np.angle(np.exp(1j * (heading - travel)))) <= np.deg2rad(s.reorient_after_deg):
            return
        self.reorient(likelihood, travel)

    def _mirror_some_particles(self):
        n = self.settings.filter.n_particles
        k = int(round(self.settings.mirror_fraction * n))
        if k == 0:
            return
        index = self._rng.choice(n, size=k, replace=False)
        self.filter.replace_particles(index, mirror_pose(self.filter.particle_poses()[index]))

    def reorient(self, likelihood, heading_rad):
        """Seed the particle set again facing ``heading_rad``, where the estimate stands.

        The candidates are those of the automatic initialisation (every HMM state as the
        walking phase, :func:`hmmapf_ros.filters.initialisation.candidate_poses`) at the last
        estimate's position and at headings within +-30 degrees of ``heading_rad``, weighed by
        this frame's weighting function; the best ``n_hypotheses`` start the filter.
        """
        init = self.settings.initialisation
        position = self._travel[-1]
        mean_pose = getattr(self.filter.space, 'mean_pose', None)
        candidates = np.concatenate([
            candidate_poses(self.model, position, 1, mean_pose, heading_rad + np.deg2rad(d),
                            self.shape) for d in (-30.0, -15.0, 0.0, 15.0, 30.0)])
        if not seed_from_candidates(self.filter, candidates, likelihood, init.n_hypotheses,
                                    self.settings.filter.survival_rate):
            return
        self.reorientations += 1
        self._since_reorient = 0

    def _remember(self, estimate):
        self._travel = (self._travel + [estimate.mean_pose[3:5].copy()])[
            -self.settings.travel_window:]
        self._last_heading = float(estimate.mean_pose[2])

    def _use_body_scale(self, scale):
        """Track with the base shape scaled by ``scale`` from now on (a new filter)."""
        self.body_scale = float(scale)
        self.shape = self.base_shape.scaled(self.body_scale)
        self._new_filter()

    def _likelihood_for_scale(self, evidence):
        def make(scale):
            return FrameLikelihood(self.base_shape.scaled(scale), evidence,
                                   self.settings.weighting, self.limits)
        return make

    def _initialise(self, evidence, likelihood):
        """Automatic initialisation, with the body's size when asked (filters.initialisation)."""
        init = self.settings.initialisation
        if not init.estimate_body_scale:
            return initialise_from_silhouettes(self.filter, self.model, evidence, likelihood,
                                               init, self.settings.filter.survival_rate)
        for_scale = self._likelihood_for_scale(evidence)
        mean_pose = getattr(self.filter.space, 'mean_pose', None)
        if init.body_scale_method == 'stature':
            scale = body_scale_from_stature(self.model, evidence, self.base_shape, init,
                                            mean_pose)
        else:
            scale = search_body_scale(self.model, evidence, self.base_shape, for_scale, init,
                                      mean_pose)
        if scale is None:
            return None
        self._use_body_scale(scale)
        estimate = initialise_from_silhouettes(
            self.filter, self.model, evidence, for_scale(scale), init,
            self.settings.filter.survival_rate)
        if estimate is None or init.body_scale_method == 'stature':
            return estimate
        refined, poses = refine_body_scale(estimate.particle_poses, estimate.weights, scale,
                                           for_scale, init)
        if refined != scale:
            self._use_body_scale(refined)
            self.filter.initialise(poses=poses, weights=estimate.weights)
            estimate = self.filter.step(for_scale(refined))
        return estimate

    def process(self, evidence, initial_pose=None):
        """Process one synchronised set of camera evidence.

        Parameters
        ----------
        evidence : sequence of hmmapf_ros.evidence.CameraEvidence
        initial_pose : array_like, shape (31,), optional
            Start (or restart) the filter from this pose before stepping; ignored when no
            camera sees the person in this frame.

        Returns
        -------
        FrameResult
        """
        start = time.perf_counter()
        if not evidence:
            raise ConfigError('process() needs the evidence of at least one camera')
        likelihood = FrameLikelihood(self.shape, evidence, self.settings.weighting, self.limits)
        status = TrackStatus.TRACKING
        if initial_pose is not None and not self.person_visible(evidence):
            # A pose given for a frame in which no camera sees the person starts nothing (the
            # node gives a pose from ~/initial_pose again with every set until a track starts).
            initial_pose = None
        if initial_pose is not None:
            if self.adaptation is not None:      # a given pose may be another person's
                self.adaptation.reset()
            self._start_filter(len(evidence))
            if self._base_mean_pose is not None:
                self.filter.space.mean_pose = self._mean_pose()
            self.filter.initialise(np.asarray(initial_pose, dtype=np.float64))
            self._start_body()
            self.monitor.reset()
            self._forget_motion()
            if self._lost:
                self.reinitialisations += 1
            self._lost = False
        elif not self.person_visible(evidence):
            if self.filter.initialised:
                self.reset()
            return FrameResult(TrackStatus.NO_PERSON, None, self.reinitialisations,
                               time.perf_counter() - start)
        if not self.filter.initialised:
            if self._lost and not self.settings.auto_reinitialise:
                return FrameResult(TrackStatus.LOST, None, self.reinitialisations,
                                   time.perf_counter() - start)
            if not self._lost and not self.settings.auto_initialise:
                return FrameResult(TrackStatus.INITIALISING, None, self.reinitialisations,
                                   time.perf_counter() - start)
            self._start_filter(len(evidence))
            estimate = self._initialise(evidence, likelihood)
            self._start_body()
            if self._lost and estimate is not None:
                self.reinitialisations += 1
            self._lost = False
            self.monitor.reset()
            self._forget_motion()
            if estimate is not None:
                self._remember(estimate)
            return FrameResult(TrackStatus.INITIALISING, estimate, self.reinitialisations,
                               time.perf_counter() - start, self.shape, self._offset())
        likelihood.travel_heading_rad = self.travel_heading()
        likelihood.travel_weight = self.settings.travel_heading_weight
        self._reorient_if_needed(likelihood)
        self._mirror_some_particles()
        estimate = self.filter.step(likelihood)
        shape = self.shape
        self._remember(estimate)
        if self.monitor.update(estimate.best_log_weight):
            status = TrackStatus.LOST
            self._lost = True
            self.reset()
        else:
            self._adapt(estimate, likelihood)
            self._measure_stature(evidence, estimate)
            self._adapt_body(estimate, likelihood)
        return FrameResult(status, estimate, self.reinitialisations, time.perf_counter() - start,
                           shape, self._offset())


def _child_generator(rng):
    """An independent Generator from ``rng``'s seed sequence, without drawing from ``rng``."""
    try:
        return rng.spawn(1)[0]
    except (AttributeError, TypeError, ValueError):   # not made from a SeedSequence
        return np.random.default_rng(rng.bit_generator.state['state']['state'] % (2 ** 63))
