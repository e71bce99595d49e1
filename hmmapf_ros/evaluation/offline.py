"""Offline tracking runs over a dataset bag with ground truth, and their per-frame errors.

The same library code the ``tracker`` node runs, without DDS:

1. :func:`extract_evidence` decodes the bag's images ROS-free
   (:mod:`hmmapf_ros.bags.dataset_reader`) and feeds them, set by set, to the live tracker's
   evidence stage (:class:`hmmapf_ros.tracking.live.RigEvidence`): it learns each camera's
   background from the bag's background-only frames and extracts the silhouette and edge maps
   of the person frames. The
   maps do not depend on the filter's seed, so they are cached per bag and evidence settings
   (a compressed ``.npz``; lossless) and every run reads them back.
2. :func:`run_tracker` runs :class:`hmmapf_ros.tracking.Tracker` (what LiveTracker runs on the
   evidence) frame by frame, initialised from the bag's ``/ground_truth/joint_states`` on the
   first person frame (the paper's Sec. 7) or automatically from the silhouettes, and computes
   per frame the paper's three error measures against ``/ground_truth/markers`` (the motion
   capture's joints, not our model's fit): the absolute error of the weighted-mean estimate,
   the optimistic absolute error (best particle) and the weighted relative error
   (:mod:`hmmapf_ros.evaluation.errors`).
"""

from dataclasses import dataclass, field, replace
import hashlib
import json
import os
from pathlib import Path
import time

import numpy as np

from hmmapf_ros.activity.model_file import ActivityModel, FORMAT_VERSION
from hmmapf_ros.activity.training import TrainingSettings
from hmmapf_ros.body import BodyShape, default_body_shape, forward_kinematics
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.evaluation.errors import (
    absolute_error_mm, legs_swapped, relative_error_mm)
from hmmapf_ros.evidence import CameraEvidence, EvidenceSettings
from hmmapf_ros.tracking import Tracker, TrackerSettings

DATA_DIR = Path(__file__).resolve().parent.parent / 'data'
INIT_MODES = ('ground_truth', 'auto')
SHAPE_MODES = ('subject', 'others_mean', 'default')
MODEL_NAMES = ('known', 'unknown_except', 'unknown')
CACHE_VERSION = 1


# -- evidence -------------------------------------------------------------------------------

def _bag_fingerprint(bag_path):
    path = Path(bag_path)
    files = sorted(path.glob('*.mcap')) if path.is_dir() else [path]
    return [(f.name, f.stat().st_size, int(f.stat().st_mtime)) for f in files]


def evidence_cache_key(bag_path, settings, n_frames, cameras):
    """str: a key naming the cached evidence of one bag, settings, frame count and cameras."""
    text = json.dumps([CACHE_VERSION, str(Path(bag_path).resolve()), _bag_fingerprint(bag_path),
                       repr(settings), n_frames, list(cameras) if cameras else None])
    return hashlib.sha1(text.encode()).hexdigest()[:16]


class EvidenceSequence:
    """The cached evidence and the ground truth of a bag's person frames.

    Attributes
    ----------
    bag_path : str
    description : dict
        The bag's description.
    cameras : list of hmmapf_ros.camera.Camera
        The evidence maps' cameras (scaled by the evidence settings).
    stamps_ns : numpy.ndarray, (F,)
    truth_markers : numpy.ndarray, (F, 15, 3)
        Ground-truth markers, metres.
    truth_poses : numpy.ndarray, (F, 31)
        Our model fitted to the motion capture.
    extract_s : float
        Seconds the extraction took (0 if read from the cache).
    """

    def __init__(self, bag_path, description, cameras, stamps_ns, truth_markers, truth_poses,
                 maps, extract_s=0.0):
        self.bag_path = str(bag_path)
        self.description = description
        self.cameras = list(cameras)
        self.stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
        self.truth_markers = np.asarray(truth_markers, dtype=np.float64)
        self.truth_poses = np.asarray(truth_poses, dtype=np.float64)
        self._maps = maps
        self.extract_s = extract_s

    @property
    def n_frames(self):
        """int: person frames with evidence."""
        return len(self.stamps_ns)

    def evidence(self, k):
        """list of CameraEvidence: frame k's evidence (a fresh object per call)."""
        return [CameraEvidence(cam, np.asarray(self._maps[f'sil_{k:05d}_{i}']),
                               np.asarray(self._maps[f'edge_{k:05d}_{i}']))
                for i, cam in enumerate(self.cameras)]


def extract_evidence(bag_path, settings=None, n_frames=None, cameras=None, cache_dir=None,
                     progress=None):
    """Learn the background and extract the evidence of a dataset bag's person frames.

    Parameters
    ----------
    bag_path : str or os.PathLike
    settings : hmmapf_ros.evidence.EvidenceSettings, optional
        Default: the tracker node's (evidence at half resolution).
    n_frames : int, optional
        Person frames to extract (default all).
    cameras : sequence of str, optional
        Cameras to use (default all of the bag's).
    cache_dir : str or os.PathLike, optional
        Where to cache the maps (None: no cache).
    progress : callable, optional
        ``progress(done, total)`` per frame.

    Returns
    -------
    EvidenceSequence
    """
    from hmmapf_ros.bags.dataset_reader import open_dataset_bag
    from hmmapf_ros.tracking.live import LiveSettings, RigEvidence
    settings = EvidenceSettings(scale=0.5) if settings is None else settings
    with open_dataset_bag(bag_path) as bag:
        n_bg = bag.n_background_frames
        truth = bag.ground_truth
        total = len(truth.stamps_ns) if n_frames is None else min(n_frames,
                                                                  len(truth.stamps_ns))
        if total < 1:
            raise ConfigError(f'bag {bag_path} has no ground-truth person frames')
        names = bag.camera_names if cameras is None else list(cameras)
        unknown = set(names) - set(bag.camera_names)
        if unknown:
            raise ConfigError(f'bag {bag_path} has no camera {sorted(unknown)}')
        scaled = [c.scaled(settings.scale) for c in bag.cameras if c.name in names]
        scaled.sort(key=lambda c: names.index(c.name))
        stamps = truth.stamps_ns[:total]
        description = bag.description
        key = evidence_cache_key(bag_path, settings, total, names)
        cache = None if cache_dir is None else Path(cache_dir) / f'evidence_{key}.npz'
        if cache is not None and cache.is_file():
            maps = np.load(cache, allow_pickle=False)
            return EvidenceSequence(bag_path, description, scaled, stamps, truth.markers[:total],
                                    truth.poses[:total], maps)
        start = time.perf_counter()
        rig = RigEvidence(LiveSettings(background_frames=max(n_bg, 1), evidence=settings))
        first = {int(s): k for k, s in enumerate(stamps)}
        maps = {}
        try:
            for index, frames in bag.frames(0, n_bg + total, names):
                got = rig.collect(rig.prepare(frames))
                k = first.get(int(frames[0].stamp_ns))
                if k is None:
                    continue
                if len(got.evidence) != len(names):
                    raise ConfigError(f'bag {bag_path}: frame {index} gave no evidence for '
                                      f'every camera')
                for i, (_, item) in enumerate(got.evidence):
                    maps[f'sil_{k:05d}_{i}'] = item.silhouette
                    maps[f'edge_{k:05d}_{i}'] = item.edges
                if progress is not None:
                    progress(k + 1, total)
        finally:
            rig.close()
        if len(maps) != 2 * total * len(names):
            raise ConfigError(f'bag {bag_path}: evidence for {len(maps) // (2 * len(names))} '
                              f'of {total} person frames')
        if cache is not None:
            cache.parent.mkdir(parents=True, exist_ok=True)
            partial = cache.with_name(cache.name + f'.{os.getpid()}.tmp.npz')
            np.savez_compressed(partial, **maps)
            os.replace(partial, cache)
        return EvidenceSequence(bag_path, description, scaled, stamps, truth.markers[:total],
                                truth.poses[:total], maps, time.perf_counter() - start)


# -- runs -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class RunConfig:
    """One tracker configuration of an experiment.

    Attributes
    ----------
    name : str
        The label in tables and plots (e.g. 'HMM-APF 40x5').
    tracker : hmmapf_ros.tracking.TrackerSettings
    model : str
        'known' (``walk_known_<SS>.npz`` of the bag's subject), 'unknown_except'
        (``walk_unknown_except_<SS>.npz``: leave that subject out), 'unknown'
        (``walk_unknown.npz``), or a path to a model file.
    shape : {'subject', 'others_mean', 'default'}
        The body shape: the bag's subject's limb lengths (known subject), the average limb
        lengths of the motion dataset's other subjects (unknown subject), or the shipped
        default shape.
    init_mode : {'ground_truth', 'auto'}
        Start from the ground-truth fit on the first person frame, or from the silhouettes.
    n_frames : int
        Person frames tracked (the paper: 150).
    retrain : hmmapf_ros.activity.training.TrainingSettings, optional
        None: the shipped model file. Else the model named by ``model`` is re-estimated from
        its training trials for every run with these settings and the run's seed (Sec. 7:
        "the HMM reestimated from training data each time"; :func:`train_run_model`).
    """

    name: str
    tracker: TrackerSettings = field(default_factory=TrackerSettings)
    model: str = 'known'
    shape: str = 'subject'
    init_mode: str = 'ground_truth'
    n_frames: int = 150
    retrain: TrainingSettings = None

    def __post_init__(self):
        if self.shape not in SHAPE_MODES:
            raise ConfigError(f'shape must be one of {SHAPE_MODES}, got {self.shape!r}')
        if self.init_mode not in INIT_MODES:
            raise ConfigError(f'init_mode must be one of {INIT_MODES}, got {self.init_mode!r}')
        if isinstance(self.n_frames, bool) or not isinstance(self.n_frames, int) or \
                self.n_frames < 1:
            raise ConfigError(f'n_frames must be an integer >= 1, got {self.n_frames!r}')
        if self.retrain is not None:
            if not isinstance(self.retrain, TrainingSettings):
                raise ConfigError(f'retrain must be a TrainingSettings or None, got '
                                  f'{type(self.retrain).__name__}')
            if self.model not in MODEL_NAMES:
                raise ConfigError(f'retrain needs one of the models {MODEL_NAMES}, not a file '
                                  f'({self.model!r})')

    def with_filter(self, **changes):
        """RunConfig: a copy with some FilterSettings fields changed."""
        return replace(self, tracker=replace(self.tracker,
                                             filter=replace(self.tracker.filter, **changes)))


def resolve_model(model, subject):
    """ActivityModel: the model a RunConfig names, for the bag's subject."""
    names = {'known': f'walk_known_{subject}.npz',
             'unknown_except': f'walk_unknown_except_{subject}.npz',
             'unknown': 'walk_unknown.npz'}
    return ActivityModel.load(DATA_DIR / names[model] if model in names else model)


def model_training_trials(model, subject, dataset):
    """The trials a named model is trained on, as the shipped files were (docs/activity-model.md).

    Parameters
    ----------
    model : {'known', 'unknown_except', 'unknown'}
    subject : str
        The tracked subject.
    dataset : hmmapf_ros.mocap.dataset.MotionDataset

    Returns
    -------
    (list of MotionTrial, str)
        The trials (never the held-out test trials) and the model's mode ('known' or
        'unknown').
    """
    from hmmapf_ros.mocap.dataset import HELD_OUT_TRIALS
    if model not in MODEL_NAMES:
        raise ConfigError(f'model must be one of {MODEL_NAMES}, got {model!r}')
    subjects = {'known': [subject],
                'unknown_except': [s for s in dataset.subjects if s != subject],
                'unknown': list(dataset.subjects)}[model]
    trials = [t for s in subjects for t in dataset.trials_of(s) if t.name not in HELD_OUT_TRIALS]
    return trials, 'known' if model == 'known' else 'unknown'


_TRAINED = {}


def train_run_model(model, subject, settings, seed, cache_dir=None):
    """Re-estimate a named model from its training trials with a run's seed (Sec. 7).

    The same trials and settings as the shipped file except ``seed`` (the shipped files are
    seed 0, so ``seed=0`` with the default settings reproduces them). Trained models are kept
    in this process and, with ``cache_dir``, as ``models/<model>_<subject>_<key>.npz`` there.

    Returns
    -------
    ActivityModel
    """
    from hmmapf_ros.activity.training import train_activity_model
    settings = replace(settings, seed=int(seed))
    text = json.dumps([model, subject, repr(settings), FORMAT_VERSION])
    key = f'{model}_{subject}_{hashlib.sha1(text.encode()).hexdigest()[:12]}'
    if key in _TRAINED:
        return _TRAINED[key]
    path = Path(cache_dir) / 'models' / f'{key}.npz' if cache_dir is not None else None
    if path is not None and path.is_file():
        trained = ActivityModel.load(path)
    else:
        from hmmapf_ros.mocap.dataset import load_motion_dataset
        trials, mode = model_training_trials(model, subject, load_motion_dataset())
        trained = train_activity_model(trials, mode, subject if mode == 'known' else None,
                                       settings)
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            trained.save(path)            # atomic: two workers may train the same model
    _TRAINED.clear()
    _TRAINED[key] = trained
    return trained


def resolve_shape(mode, description):
    """BodyShape: the body shape a RunConfig names, for a bag's description."""
    if mode == 'default':
        return default_body_shape()
    if mode == 'subject':
        if 'body_shape' not in description:
            raise ConfigError('the bag has no body_shape in its description')
        return BodyShape.from_dict(description['body_shape'], '/dataset/description')
    from hmmapf_ros.mocap.dataset import load_motion_dataset
    dataset = load_motion_dataset()
    subject = str(description['subject'])
    others = [s for s in dataset.subjects if s != subject]
    lengths = np.mean([dataset.limb_lengths_m(s) for s in others], axis=0)
    return default_body_shape().with_lengths(lengths)


@dataclass
class RunResult:
    """Per-frame outcome of one run (F frames).

    Attributes
    ----------
    config : str
        The RunConfig's name.
    bag : str
        The bag's name.
    seed : int
    absolute_mm, optimistic_mm, weighted_relative_mm : numpy.ndarray, (F,)
        The error measures per frame (NaN where there was no estimate).
    status : list of str
    processing_s : numpy.ndarray, (F,)
        Seconds per frame in the tracker (evidence excluded).
    mean_markers : numpy.ndarray, (F, 15, 3)
        The weighted-mean estimate's markers (NaN where none).
    reinitialisations : int
    body_scale : float
        The tracker's body scale at the end of the run (1 unless it estimates it).
    height_error_mm : float
        With an estimated body scale: the body's height in the model
        (:func:`hmmapf_ros.filters.initialisation.model_height`) with the estimated shape, less
        the same with the bag's true ``body_shape`` (NaN otherwise).
    particles : list of (numpy.ndarray, numpy.ndarray) or None
        Per frame the final layer's (poses (B, 31), weights (B,)), when asked for (tests);
        None in a frame without an estimate.
    legs_swapped : numpy.ndarray of bool, (F,)
        Frames whose estimate has the legs the other way round
        (:func:`hmmapf_ros.evaluation.errors.legs_swapped`; False without an estimate).
    reorientations : int
        Times the tracker seeded the particles facing the walk again.
    """

    config: str
    bag: str
    seed: int
    absolute_mm: np.ndarray
    optimistic_mm: np.ndarray
    weighted_relative_mm: np.ndarray
    status: list
    processing_s: np.ndarray
    mean_markers: np.ndarray
    reinitialisations: int = 0
    body_scale: float = 1.0
    height_error_mm: float = float('nan')
    particles: list = None
    legs_swapped: np.ndarray = None
    reorientations: int = 0

    def __post_init__(self):
        if self.legs_swapped is None:
            self.legs_swapped = np.zeros(len(self.absolute_mm), dtype=bool)
        self.legs_swapped = np.asarray(self.legs_swapped, dtype=bool)

    def to_dict(self, markers=False):
        """dict of plain Python values (JSON)."""
        data = {'config': self.config, 'bag': self.bag, 'seed': int(self.seed),
                'reinitialisations': int(self.reinitialisations), 'status': list(self.status),
                'body_scale': float(self.body_scale),
                'legs_swapped': [bool(v) for v in self.legs_swapped],
                'reorientations': int(self.reorientations),
                'height_error_mm': None if not np.isfinite(self.height_error_mm)
                else float(self.height_error_mm)}
        for name in ('absolute_mm', 'optimistic_mm', 'weighted_relative_mm', 'processing_s'):
            data[name] = [None if not np.isfinite(v) else float(v) for v in getattr(self, name)]
        if markers:
            data['mean_markers'] = np.where(np.isfinite(self.mean_markers), self.mean_markers,
                                            0.0).tolist()
        return data

    @classmethod
    def from_dict(cls, data):
        """RunResult: the inverse of :meth:`to_dict`."""
        arrays = {name: np.array([np.nan if v is None else v for v in data[name]], dtype=float)
                  for name in ('absolute_mm', 'optimistic_mm', 'weighted_relative_mm',
                               'processing_s')}
        n = len(arrays['absolute_mm'])
        markers = np.array(data['mean_markers'], dtype=float) if 'mean_markers' in data \
            else np.full((n, 15, 3), np.nan)
        return cls(config=data['config'], bag=data['bag'], seed=int(data['seed']),
                   status=list(data['status']), mean_markers=markers,
                   reinitialisations=int(data.get('reinitialisations', 0)),
                   legs_swapped=np.array(data.get('legs_swapped', [False] * n), dtype=bool),
                   reorientations=int(data.get('reorientations', 0)),
                   body_scale=float(data.get('body_scale', 1.0)),
                   height_error_mm=float('nan') if data.get('height_error_mm') is None
                   else float(data['height_error_mm']), **arrays)


def frame_errors(estimate, shape, truth):
    """The three error measures of one frame's estimate, mm.

    Parameters
    ----------
    estimate : hmmapf_ros.filters.Estimate
    shape : BodyShape
        The shape the filter tracks with (for the particles' markers).
    truth : numpy.ndarray, (15, 3)

    Returns
    -------
    tuple of float
        (absolute error of the weighted mean, optimistic absolute error, weighted relative).
    """
    markers = forward_kinematics(estimate.particle_poses, shape).markers
    absolute = float(absolute_error_mm(estimate.mean_markers, truth))
    optimistic = float(np.min(absolute_error_mm(markers, truth)))
    relative = relative_error_mm(markers, truth)
    weights = np.asarray(estimate.weights, dtype=np.float64)
    weighted = float(weights @ relative / weights.sum())
    return absolute, optimistic, weighted


def run_tracker(sequence, config, seed, keep_particles=False, model_cache_dir=None):
    """Track a bag's person frames with one configuration and seed.

    Parameters
    ----------
    sequence : EvidenceSequence
    config : RunConfig
    seed : int
        Seeds the filter's numpy Generator (and the model's training, with
        ``config.retrain``).
    keep_particles : bool
        Keep every frame's (particle_poses, weights) in ``RunResult.particles`` (tests).
    model_cache_dir : str or os.PathLike, optional
        Where models trained for runs are kept (:func:`train_run_model`).

    Returns
    -------
    RunResult
    """
    subject = str(sequence.description['subject'])
    model = resolve_model(config.model, subject) if config.retrain is None else \
        train_run_model(config.model, subject, config.retrain, seed, model_cache_dir)
    shape = resolve_shape(config.shape, sequence.description)
    tracker = Tracker(model, shape, config.tracker, np.random.default_rng(seed))
    n = min(config.n_frames, sequence.n_frames)
    errors = np.full((3, n), np.nan)
    markers = np.full((n, 15, 3), np.nan)
    processing = np.zeros(n)
    swapped = np.zeros(n, dtype=bool)
    status, particles = [], []
    for k in range(n):
        initial = sequence.truth_poses[0] if (k == 0 and config.init_mode == 'ground_truth') \
            else None
        result = tracker.process(sequence.evidence(k), initial)
        status.append(result.status)
        processing[k] = result.processing_s
        estimate = result.estimate
        if estimate is not None:
            errors[:, k] = frame_errors(estimate, result.shape or shape,
                                        sequence.truth_markers[k])
            markers[k] = estimate.mean_markers
            swapped[k] = bool(legs_swapped(estimate.mean_markers, sequence.truth_markers[k]))
        if keep_particles:
            particles.append(None if estimate is None else
                             (estimate.particle_poses.copy(), estimate.weights.copy()))
    height_error = float('nan')
    if config.tracker.initialisation.estimate_body_scale and \
            'body_shape' in sequence.description:
        from hmmapf_ros.filters.initialisation import model_height
        truth = resolve_shape('subject', sequence.description)
        height_error = 1000.0 * (model_height(model, tracker.shape)
                                 - model_height(model, truth))
    return RunResult(config=config.name, bag=Path(sequence.bag_path).name, seed=int(seed),
                     absolute_mm=errors[0], optimistic_mm=errors[1],
                     weighted_relative_mm=errors[2], status=status, processing_s=processing,
                     mean_markers=markers, reinitialisations=tracker.reinitialisations,
                     body_scale=tracker.body_scale, height_error_mm=height_error,
                     particles=particles if keep_particles else None, legs_swapped=swapped,
                     reorientations=tracker.reorientations)
