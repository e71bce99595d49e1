"""The per-frame pipeline, ROS-free: what the tracker node and the evaluation both run.

- :mod:`.tracker`: :class:`Tracker` (person check, initialisation, the filter step, loss and
  recovery) on one synchronised set of camera evidence, with :class:`TrackerSettings`;
- :mod:`.live`: :class:`LiveTracker`, camera frames -> background models and evidence in
  worker threads (:class:`RigEvidence`) -> :class:`Tracker`;
- :mod:`.scheduler`: the two-stage pipeline that overlaps a set's evidence with the filter
  step of the set before, and the rule that drops sets when it falls behind;
- :mod:`.status`: :class:`TrackStatus`.
"""

from hmmapf_ros.tracking.status import TrackStatus
from hmmapf_ros.tracking.tracker import (
    FrameLikelihood, FrameResult, LIMIT_MODES, Tracker, TrackerSettings)

__all__ = ['FrameLikelihood', 'FrameResult', 'LIMIT_MODES', 'Tracker', 'TrackerSettings',
           'TrackStatus']
