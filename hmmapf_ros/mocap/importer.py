"""Turn Acclaim ASF/AMC trials into a :class:`~hmmapf_ros.mocap.dataset.MotionDataset`.

Per subject: read the skeleton and its trials, take every ``subsample``-th frame (2: CMU's
120 Hz to the paper's 60 Hz), compute the CMU joints, measure the subject's limb lengths as the
mean joint distances over all its frames (cmu-mocap.md Sec. 3.2), then fit the 31-DOF model to
each trial (:func:`hmmapf_ros.mocap.fit.fit_trial`).
"""

from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
import time

import numpy as np

from hmmapf_ros.body import default_body_shape
from hmmapf_ros.errors import ConfigError, MocapFormatError
from hmmapf_ros.mocap.acclaim import acclaim_forward_kinematics, read_amc, read_asf
from hmmapf_ros.mocap.dataset import MotionDataset, MotionTrial
from hmmapf_ros.mocap.fit import cmu_targets, fit_trial, FitSettings, subject_limb_lengths


@dataclass(frozen=True)
class TrialSource:
    """One trial to import: its AMC file and its subject's ASF file."""

    asf: Path
    amc: Path

    @property
    def subject(self):
        """str: The subject id (the ASF file's stem)."""
        return Path(self.asf).stem

    @property
    def name(self):
        """str: The trial id (the AMC file's stem)."""
        return Path(self.amc).stem


def sources_from_dir(data_dir):
    """List the trials of a CMU-style folder (``<subject>/<subject>.asf``, ``*.amc``).

    Parameters
    ----------
    data_dir : str or os.PathLike

    Returns
    -------
    list of TrialSource
        Sorted by subject and trial.
    """
    root = Path(data_dir)
    if not root.is_dir():
        raise MocapFormatError(f'mocap folder {root} does not exist')
    sources = []
    for asf in sorted(root.rglob('*.asf')):
        for amc in sorted(asf.parent.glob('*.amc')):
            sources.append(TrialSource(asf=asf, amc=amc))
    if not sources:
        raise MocapFormatError(f'no ASF/AMC pairs found under {root}')
    return sources


def sources_from_lists(asf_files, amc_files):
    """Pair AMC files with ASF files: by subject prefix (``07_01.amc`` -> ``07.asf``), or all
    with the only ASF given.

    Parameters
    ----------
    asf_files, amc_files : list of str or os.PathLike

    Returns
    -------
    list of TrialSource
    """
    asfs = [Path(p) for p in asf_files]
    if not asfs or not amc_files:
        raise ConfigError('give at least one ASF and one AMC file')
    by_stem = {a.stem: a for a in asfs}
    sources = []
    for amc in (Path(p) for p in amc_files):
        prefix = amc.stem.split('_')[0]
        if prefix in by_stem:
            sources.append(TrialSource(asf=by_stem[prefix], amc=amc))
        elif len(asfs) == 1:
            sources.append(TrialSource(asf=asfs[0], amc=amc))
        else:
            raise ConfigError(f'cannot tell which ASF belongs to {amc} (no {prefix}.asf among '
                              f'{[str(a) for a in asfs]})')
    return sources


def import_trials(sources, subsample=2, source_fps=120.0, settings=None, shape=None,
                  progress=None, max_frames=None):
    """Read, subsample and fit trials into a motion dataset.

    Parameters
    ----------
    sources : list of TrialSource
    subsample : int
        Keep every ``subsample``-th frame (2: 120 Hz -> 60 Hz).
    source_fps : float
        Frame rate of the AMC files (CMU: 120).
    settings : FitSettings, optional
    shape : BodyShape, optional
        Radii/scales for the model (lengths are replaced per subject); the default shape.
    progress : callable, optional
        Called as ``progress(message)`` with one line per trial.
    max_frames : int, optional
        Keep at most this many (subsampled) frames per trial (for quick tests).

    Returns
    -------
    dataset : MotionDataset
    report : dict
        ``seconds``, ``n_frames``, ``dropped`` (trials whose incomplete last frame was dropped).
    """
    if subsample < 1:
        raise ConfigError(f'subsample must be >= 1, got {subsample}')
    settings = settings or FitSettings()
    base_shape = shape or default_body_shape()
    say = progress or (lambda message: None)
    by_subject = OrderedDict()
    for src in sources:
        by_subject.setdefault(src.subject, []).append(src)
    n_total = len(sources)
    t_start = time.perf_counter()
    trials = OrderedDict()
    lengths = {}
    dropped = []
    count = 0
    for subject, subject_sources in by_subject.items():
        skeleton = read_asf(subject_sources[0].asf)
        loaded = []
        for src in subject_sources:
            motion = read_amc(src.amc, skeleton, drop_incomplete_last_frame=True)
            if motion.dropped_last_frame:
                dropped.append(src.name)
            rows = np.arange(0, motion.n_frames, subsample)
            if max_frames is not None:
                rows = rows[:max_frames]
            pose = acclaim_forward_kinematics(skeleton, motion, frames=rows)
            loaded.append((src, pose, cmu_targets(pose)))
        lengths[subject] = subject_limb_lengths(
            np.concatenate([targets.markers for _, _, targets in loaded]))
        subject_shape = base_shape.with_lengths(lengths[subject])
        for src, pose, targets in loaded:
            count += 1
            t0 = time.perf_counter()
            poses, residual = fit_trial(targets, subject_shape, settings)
            trials[src.name] = MotionTrial(
                name=src.name, subject=subject, fps=source_fps / subsample, poses=poses,
                markers=targets.markers, fit_residual_mm=residual,
                bone_names=pose.bone_names, bone_starts=pose.bone_starts.astype(np.float32),
                bone_ends=pose.bone_ends.astype(np.float32))
            say(f'trial {count}/{n_total} {src.name}: {targets.n_frames} frames, '
                f'mean residual {residual.mean():.2f} mm, max {residual.max():.1f} mm '
                f'({time.perf_counter() - t0:.1f} s)')
    dataset = MotionDataset(trials=dict(trials), subject_lengths_m=lengths)
    report = {'seconds': time.perf_counter() - t_start,
              'n_frames': sum(t.n_frames for t in trials.values()), 'dropped': dropped}
    return dataset, report
