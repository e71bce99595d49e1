"""Live tracking from synchronised camera frames, ROS-free (the ``tracker`` node's core).

Per synchronised set of frames, :class:`LiveTracker` (its evidence stage, :class:`RigEvidence`,
does steps 1-2 and can be used alone)

1. keeps one background model per camera and feeds it the first ``background_frames`` frames
   of that camera (the paper learns its Gaussian-mixture background from background-only
   images); a camera takes part in tracking once its background is learned,
2. extracts each camera's silhouette and edge maps in worker threads (OpenCV releases the GIL),
3. runs :class:`hmmapf_ros.tracking.Tracker` on the evidence.

A frame that cannot be used (wrong encoding, size not matching the calibration, corrupt) is
skipped for that set and reported in :attr:`LiveResult.problems`; the other cameras go on.
A camera whose image size changes starts a new background model.

:meth:`LiveTracker.prepare` starts a set's evidence in the worker threads and returns at once;
:meth:`LiveTracker.finish` waits for it and runs the filter. A caller can thus prepare set n + 1
while set n is being filtered (the node does): the evidence threads (OpenCV, no GIL) and the
filter overlap on two cores. A lock per camera keeps each background model single-threaded.
"""

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
import threading
import time

import numpy as np

from hmmapf_ros.errors import ConfigError, HmmapfError
from hmmapf_ros.evidence import (CameraEvidence, decode_reduction, EvidenceExtractor,
                                 EvidenceSettings)
from hmmapf_ros.likelihood import prepare_evidence, resolve_backend
from hmmapf_ros.threads import name_native_thread
from hmmapf_ros.tracking.status import TrackStatus
from hmmapf_ros.tracking.tracker import Tracker, TrackerSettings



@dataclass(frozen=True)
class CameraFrame:
    """One camera's frame of a synchronised set.

    Attributes
    ----------
    camera : hmmapf_ros.camera.Camera
        Its calibration at full resolution (from camera_info and camera_pose, or a file).
    image : numpy.ndarray or None
        (H, W, 3) or (H, W) uint8; None if ``decode`` gives it.
    encoding : str or None
        'rgb8', 'bgr8' or 'mono8'; None if ``decode`` gives it.
    stamp_ns : int
        The frame's header stamp.
    decode : callable, optional
        ``decode(reduction) -> (image, encoding, applied)``, run in the evidence thread (e.g.
        JPEG decoding); it may raise an HmmapfError for a corrupt frame. ``reduction`` is a
        factor the decoder may shrink the image by (see
        :func:`hmmapf_ros.evidence.decode_reduction`); ``applied`` says whether it did
        (``reduction``) or not (1).
    """

    camera: object
    image: object
    encoding: object
    stamp_ns: int
    decode: object = None


@dataclass(frozen=True)
class LiveSettings:
    """Settings of :class:`LiveTracker`.

    Attributes
    ----------
    background_frames : int
        Frames per camera that train its background model before it is used for tracking.
    evidence_threads : int
        Worker threads for the per-camera evidence.
    decode_reduced : bool
        Let ``CameraFrame.decode`` shrink a frame while decoding it, by the largest factor
        that keeps it at least as large as the evidence maps (a 640x480 JPEG decodes at
        320x240 in ~0.9 ms instead of ~1.4 ms in full, and needs no resize after); False
        always asks for the full frame, which the extractor then resizes.
    evidence : EvidenceSettings
        Default: the evidence maps at half the images' resolution (scale 0.5).
    tracker : TrackerSettings
    """

    background_frames: int = 30
    evidence_threads: int = 2
    decode_reduced: bool = True
    evidence: EvidenceSettings = field(default_factory=lambda: EvidenceSettings(scale=0.5))
    tracker: TrackerSettings = field(default_factory=TrackerSettings)

    def __post_init__(self):
        for name in ('background_frames', 'evidence_threads'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f'{name} must be an integer >= 1, got {value!r}')
        if not isinstance(self.decode_reduced, bool):
            raise ConfigError(f'decode_reduced must be a bool, got {self.decode_reduced!r}')


@dataclass(frozen=True)
class LiveResult:
    """The outcome of one set.

    Attributes
    ----------
    status : str
        WAITING_FOR_BACKGROUND, or the tracker's status.
    frame : hmmapf_ros.tracking.FrameResult or None
        The tracker's result (None while waiting for the background).
    stamp_ns : int
        The set's stamp (the first frame's).
    cameras_used : tuple of str
        Cameras whose evidence entered the filter step.
    problems : tuple of (str, str)
        (camera, what was wrong) for every frame that was skipped.
    timing_s : dict of str to float
        ``evidence/<camera>`` per camera, ``evidence`` (wall, all cameras), ``tracking`` (wall)
        and ``tracking_cpu`` (the CPU time of the calling thread meanwhile; much less than
        ``tracking`` when the thread waited for the GIL or for a CPU).
    """

    status: str
    frame: object
    stamp_ns: int
    cameras_used: tuple
    problems: tuple
    timing_s: dict


def _same_calibration(a, b):
    """bool: whether two cameras have the same size, intrinsics, distortion and pose."""
    return (a.width, a.height) == (b.width, b.height) and all(
        np.array_equal(getattr(a, f), getattr(b, f)) for f in ('K', 'D', 'R_world_cam',
                                                                  't_world_cam'))


@dataclass(frozen=True)
class PendingSet:
    """A set whose evidence runs in the worker threads (from :meth:`RigEvidence.prepare`).

    Attributes
    ----------
    started : float
        ``time.perf_counter()`` when it was submitted.
    stamp_ns : int
        The set's stamp (its first frame's).
    futures : tuple of (CameraFrame, concurrent.futures.Future)
    """

    started: float
    stamp_ns: int
    futures: tuple


@dataclass(frozen=True)
class SetEvidence:
    """The evidence of one set (from :meth:`RigEvidence.collect`).

    Attributes
    ----------
    stamp_ns : int
    evidence : tuple of (str, CameraEvidence)
        Per camera whose background is learned and whose frame was usable.
    learning : bool
        Some camera's frame went into its background model instead.
    problems : tuple of (str, str)
        (camera, what was wrong) for every frame that was skipped.
    timing_s : dict of str to float
        ``evidence/<camera>`` per camera and ``evidence`` (wall, all cameras).
    """

    stamp_ns: int
    evidence: tuple
    learning: bool
    problems: tuple
    timing_s: dict


def evidence_of_maps(stamp_ns, maps, problems=(), timing_s=None):
    """The SetEvidence of maps computed elsewhere (by ``evidence`` nodes).

    Parameters
    ----------
    stamp_ns : int
    maps : sequence of (str, CameraEvidence)
        Per camera: its evidence, with the camera the maps' pixel grid belongs to (already
        scaled). The weighting function's maps are made here.
    problems : sequence of (str, str)
    timing_s : dict, optional

    Returns
    -------
    SetEvidence
    """
    start = time.perf_counter()
    for _, evidence in maps:
        prepare_evidence(evidence)
    timing = dict(timing_s or {})
    timing['evidence'] = timing.get('evidence', 0.0) + time.perf_counter() - start
    return SetEvidence(int(stamp_ns), tuple(maps), False, tuple(problems), timing)


class RigEvidence:
    """Per-camera background models and evidence extraction in worker threads (module doc).

    Usable alone (the evaluation extracts a bag's evidence with it) or under
    :class:`LiveTracker`.

    Parameters
    ----------
    settings : LiveSettings
        Its ``background_frames``, ``evidence_threads``, ``decode_reduced`` and ``evidence``.
    prepare_weighting : bool
        Also make the maps the weighting function reads (False where the evidence is only
        published, by the ``evidence`` node).
    """

    def __init__(self, settings, prepare_weighting=True):
        self.settings = settings
        self._prepare_weighting = prepare_weighting
        self._extractors = {}        # camera name -> (EvidenceExtractor, camera it was made for)
        self._locks = {}             # camera name -> lock around its extractor
        self._pool = ThreadPoolExecutor(max_workers=settings.evidence_threads,
                                        thread_name_prefix='evidence',
                                        initializer=name_native_thread)
        resolve_backend('auto')         # load the C library now, not on the first frame

    def close(self):
        """Stop the worker threads."""
        self._pool.shutdown(wait=True)

    def background_progress(self):
        """dict: background frames learned so far per camera."""
        return {name: ex.n_background_frames(name)
                for name, (ex, _) in list(self._extractors.items())}

    def forget_backgrounds(self):
        """Drop every camera's background model: the next ``background_frames`` frames of each
        camera are learned anew (after a jump in time, for a bag whose every pass starts with
        the empty scene). Frames whose evidence already runs finish with the old model."""
        self._extractors = {}

    def _extractor(self, camera):
        """The camera's extractor and the camera it was made for (new if the size changed)."""
        entry = self._extractors.get(camera.name)
        if entry is None or (entry[1].width, entry[1].height) != (camera.width, camera.height):
            entry = (EvidenceExtractor([camera], self.settings.evidence), camera)
            self._extractors[camera.name] = entry
        return entry

    def _evidence(self, frame):
        with self._locks.setdefault(frame.camera.name, threading.Lock()):
            return self._evidence_locked(frame)

    def _evidence_locked(self, frame):
        start = time.perf_counter()
        reduction = 1
        if frame.decode is not None:
            camera = frame.camera
            offered = (decode_reduction(camera, self.settings.evidence.scale)
                       if self.settings.decode_reduced else 1)
            image, encoding, reduction = frame.decode(offered)
            if reduction not in (1, offered):
                raise HmmapfError(f'the decoder of camera {camera.name!r} was offered a '
                                  f'reduction of {offered} and says it applied {reduction}')
            frame = CameraFrame(camera, image, encoding, frame.stamp_ns)
        extractor, made_for = self._extractor(frame.camera)
        name = frame.camera.name
        if extractor.n_background_frames(name) < self.settings.background_frames:
            extractor.add_background_frame(name, frame.image, frame.encoding, reduction)
            return None, time.perf_counter() - start
        evidence = extractor.extract(name, frame.image, frame.encoding, reduction)
        if not _same_calibration(frame.camera, made_for):
            # The calibration changed since this camera's extractor was made (same image size,
            # so its background model still holds): weigh against the latest calibration.
            camera = frame.camera.scaled(self.settings.evidence.scale)
            evidence = CameraEvidence(camera, evidence.silhouette, evidence.edges)
        # Make the maps the weighting function reads here, in the worker thread.
        if self._prepare_weighting:
            prepare_evidence(evidence)
        return evidence, time.perf_counter() - start

    def prepare(self, frames):
        """Start the evidence of a set in the worker threads; return at once.

        Parameters
        ----------
        frames : sequence of CameraFrame
            One per camera that delivered a frame for this instant.

        Returns
        -------
        PendingSet
        """
        if not frames:
            raise ConfigError('a set needs at least one camera frame')
        return PendingSet(time.perf_counter(), frames[0].stamp_ns,
                          tuple((f, self._pool.submit(self._evidence, f)) for f in frames))

    def collect(self, pending):
        """Wait for a pending set's evidence.

        Returns
        -------
        SetEvidence
        """
        evidence, problems, timing = [], [], {}
        learning = False
        for frame, future in pending.futures:
            name = frame.camera.name
            try:
                item, seconds = future.result()
            except HmmapfError as error:
                problems.append((name, str(error)))
                continue
            timing[f'evidence/{name}'] = seconds
            if item is None:
                learning = True
            else:
                evidence.append((name, item))
        timing['evidence'] = time.perf_counter() - pending.started
        return SetEvidence(pending.stamp_ns, tuple(evidence), learning, tuple(problems), timing)


class LiveTracker:
    """Background learning, evidence and tracking for a rig of cameras (see module doc).

    Parameters
    ----------
    model : hmmapf_ros.activity.model_file.ActivityModel
    shape : hmmapf_ros.body.BodyShape
    settings : LiveSettings
    rng : numpy.random.Generator
    """

    def __init__(self, model, shape, settings, rng):
        self.settings = settings
        self.rig = RigEvidence(settings)
        self.tracker = Tracker(model, shape, settings.tracker, rng)

    def close(self):
        """Stop the evidence threads."""
        self.rig.close()

    def background_progress(self):
        """dict: background frames learned so far per camera."""
        return self.rig.background_progress()

    def process(self, frames, initial_pose=None):
        """Process one synchronised set: :meth:`finish` of :meth:`prepare`.

        Parameters
        ----------
        frames : sequence of CameraFrame
            One per camera that delivered a frame for this instant.
        initial_pose : array_like, shape (31,), optional
            (Re)start the filter from this pose (e.g. ground truth).

        Returns
        -------
        LiveResult
        """
        return self.finish(self.prepare(frames), initial_pose)

    def prepare(self, frames):
        """Start the evidence of a set in the worker threads; a PendingSet for finish()."""
        return self.rig.prepare(frames)

    def finish(self, pending, initial_pose=None):
        """Wait for a pending set's evidence and run the filter step on it.

        Parameters
        ----------
        pending : PendingSet or SetEvidence
            From :meth:`prepare`, or evidence computed elsewhere (the ``evidence`` nodes,
            :func:`evidence_of_maps`).
        initial_pose : array_like, shape (31,), optional

        Returns
        -------
        LiveResult
        """
        got = pending if isinstance(pending, SetEvidence) else self.rig.collect(pending)
        timing = dict(got.timing_s)
        if not got.evidence:
            status = TrackStatus.WAITING_FOR_BACKGROUND if got.learning \
                else TrackStatus.NO_PERSON
            return LiveResult(status, None, got.stamp_ns, (), got.problems, timing)
        t0, cpu0 = time.perf_counter(), time.thread_time()
        result = self.tracker.process([e for _, e in got.evidence], initial_pose)
        timing['tracking'] = time.perf_counter() - t0
        timing['tracking_cpu'] = time.thread_time() - cpu0
        return LiveResult(result.status, result, got.stamp_ns,
                          tuple(n for n, _ in got.evidence), got.problems, timing)
