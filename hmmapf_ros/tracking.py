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

from hmmapf_ros.errors import ConfigError
from hmmapf_ros.filters import FilterSettings, make_filter
from hmmapf_ros.filters.initialisation import (
    initialise_from_silhouettes, InitialisationSettings, MonitorSettings, TrackMonitor)
from hmmapf_ros.likelihood import FrameWeighting, WeightingSettings

STATUSES = ('no_person', 'initialising', 'tracking', 'lost')
LIMIT_MODES = ('auto', 'on', 'off')


class FrameLikelihood:
    """The weighting function of one frame as a callable poses (n, 31) -> log w (n,).

    It records the seconds spent per call in ``timing_s`` (the filter adds them up).
    """

    def __init__(self, shape, evidence, settings, limits=None, backend='auto'):
        self.shape, self.evidence, self.settings, self.limits = shape, evidence, settings, limits
        self.weighting = FrameWeighting(shape, evidence, settings, limits, backend)
        self.timing_s = {}

    def __call__(self, poses):
        return self.weighting(poses)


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
    """

    filter: FilterSettings = field(default_factory=FilterSettings)
    weighting: WeightingSettings = field(default_factory=WeightingSettings)
    initialisation: InitialisationSettings = field(default_factory=InitialisationSettings)
    monitor: MonitorSettings = field(default_factory=MonitorSettings)
    min_foreground_fraction: float = 0.001
    auto_initialise: bool = True
    auto_reinitialise: bool = True
    use_limits: str = 'auto'

    def __post_init__(self):
        if not 0.0 <= self.min_foreground_fraction < 1.0:
            raise ConfigError(f'min_foreground_fraction must be in [0, 1), got '
                              f'{self.min_foreground_fraction}')
        if self.use_limits not in LIMIT_MODES:
            raise ConfigError(f'use_limits must be one of {LIMIT_MODES}, got '
                              f'{self.use_limits!r}')


@dataclass(frozen=True)
class FrameResult:
    """What the pipeline made of one frame.

    Attributes
    ----------
    status : str
        One of :data:`STATUSES`.
    estimate : hmmapf_ros.filters.Estimate or None
        None when there is no person or the initialisation found none.
    reinitialisations : int
        Automatic re-initialisations since the pipeline started.
    processing_s : float
        Wall time of this frame's processing (excluding evidence extraction).
    """

    status: str
    estimate: object
    reinitialisations: int
    processing_s: float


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
        self.filter = make_filter(model, shape, settings.filter, rng, mean_pose)
        use = settings.use_limits == 'on' or (settings.use_limits == 'auto'
                                              and model.mode == 'known')
        self.limits = model.joint_limits() if use else None
        self.monitor = TrackMonitor(settings.monitor)
        self.reinitialisations = 0
        self._lost = False

    def person_visible(self, evidence):
        """bool: whether any camera's foreground fraction reaches the threshold."""
        return any(e.foreground_fraction >= self.settings.min_foreground_fraction
                   for e in evidence)

    def reset(self):
        """Forget the track; the next frame initialises again."""
        self.filter = make_filter(self.model, self.shape, self.settings.filter,
                                  self.filter.rng, getattr(self.filter.space, 'mean_pose', None))
        self.monitor.reset()

    def process(self, evidence, initial_pose=None):
        """Process one synchronised set of camera evidence.

        Parameters
        ----------
        evidence : sequence of hmmapf_ros.evidence.CameraEvidence
        initial_pose : array_like, shape (31,), optional
            Start (or restart) the filter from this pose before stepping.

        Returns
        -------
        FrameResult
        """
        start = time.perf_counter()
        if not evidence:
            raise ConfigError('process() needs the evidence of at least one camera')
        likelihood = FrameLikelihood(self.shape, evidence, self.settings.weighting, self.limits)
        status = 'tracking'
        if initial_pose is not None:
            self.filter.initialise(np.asarray(initial_pose, dtype=np.float64))
            self.monitor.reset()
            if self._lost:
                self.reinitialisations += 1
            self._lost = False
        elif not self.person_visible(evidence):
            if self.filter.initialised:
                self.reset()
            return FrameResult('no_person', None, self.reinitialisations,
                               time.perf_counter() - start)
        if not self.filter.initialised:
            if self._lost and not self.settings.auto_reinitialise:
                return FrameResult('lost', None, self.reinitialisations,
                                   time.perf_counter() - start)
            if not self._lost and not self.settings.auto_initialise:
                return FrameResult('initialising', None, self.reinitialisations,
                                   time.perf_counter() - start)
            estimate = initialise_from_silhouettes(
                self.filter, self.model, evidence, likelihood, self.settings.initialisation,
                self.settings.filter.survival_rate)
            if self._lost and estimate is not None:
                self.reinitialisations += 1
            self._lost = False
            self.monitor.reset()
            return FrameResult('initialising', estimate, self.reinitialisations,
                               time.perf_counter() - start)
        estimate = self.filter.step(likelihood)
        if self.monitor.update(estimate.best_log_weight):
            status = 'lost'
            self._lost = True
            self.reset()
        return FrameResult(status, estimate, self.reinitialisations, time.perf_counter() - start)
