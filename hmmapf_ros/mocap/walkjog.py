"""CMU subject 35's walks and jogs at 30 Hz (one MATLAB file), and 30 Hz -> 60 Hz.

``cmu35WalkJog.mat`` (shared/data/cmu35-walkjog, its README) holds 33 trials of CMU subject 35,
every 4th frame of the 120 Hz recordings: ``Y`` (frames x 62 AMC channel values, training
trials) with a one-hot trial label per frame in ``lbls``, and ``Ytest``/``lblstest`` (two
more trials). The 62 channels are the AMC values in the order of the ASF's ``:bonedata``
section (root TX TY TZ RX RY RZ, then each bone's ``dof`` values; bones without a dof add
none), which is not the AMC files' line order. :func:`read_walkjog_mat` turns each trial into an
:class:`hmmapf_ros.mocap.acclaim.AmcMotion`, so that it takes the same forward kinematics and
model fit as the AMC files (:func:`hmmapf_ros.mocap.importer.import_motions`).

The tracker's models run at 60 Hz (the diffusion noise and the HMM's transitions are per
frame of the training data). A 30 Hz trial becomes 60 Hz after the fit, on the model's poses
(:func:`upsample_poses`): each 3-DOF joint's rotation (ZXY Euler angles, Eq. of the body
model) is interpolated on the rotation group (spherical linear interpolation of the
rotations between neighbouring frames), the 1- and 2-DOF joints' angles and the pelvis
translation linearly. The alternative, an HMM walked with A^K for the frame step, would make
the jog's model a 30 Hz model with a frame step of half a transition, which Eqs. 10-12 cannot
express with an integer K; interpolating the data keeps one rate for every activity.
"""

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from hmmapf_ros.body import N_DOF
from hmmapf_ros.errors import ConfigError, MocapFormatError
from hmmapf_ros.mocap.acclaim import AmcMotion
from hmmapf_ros.mocap.fit import canonicalise_zxy, ZXY_TRIPLES

#: The training trials, in the column order of ``lbls`` (the file's README).
TRAIN_TRIALS = tuple([f'35_{k:02d}' for k in range(1, 18)]
                     + [f'35_{k:02d}' for k in range(19, 27)] + ['35_28']
                     + [f'35_{k:02d}' for k in range(30, 35)])
#: The test trials, in the column order of ``lblstest``.
TEST_TRIALS = ('35_18', '35_29')
#: The jogs; every other trial is a walk.
JOG_TRIALS = frozenset(['35_17', '35_18'] + [f'35_{k:02d}' for k in range(19, 27)])
#: Frames of the 120 Hz recordings per stored frame.
SOURCE_STEP = 4
SOURCE_FPS = 120.0


def activity_of(trial_name):
    """str: 'jog' or 'walk'."""
    return 'jog' if trial_name in JOG_TRIALS else 'walk'


def bonedata_order(asf_path):
    """tuple of str: the bone names in the order of the ASF file's ``:bonedata`` section."""
    names, inside = [], False
    for line in Path(asf_path).read_text(encoding='utf-8', errors='replace').splitlines():
        tokens = line.split()
        if not tokens:
            continue
        if tokens[0].startswith(':'):
            inside = tokens[0] == ':bonedata'
            continue
        if inside and tokens[0] == 'name' and len(tokens) > 1:
            names.append(tokens[1])
    if not names:
        raise MocapFormatError(f'{asf_path}: no bones in a :bonedata section')
    return tuple(names)


def read_walkjog_mat(mat_path, skeleton, asf_path):
    """Every trial of the MATLAB file as an AMC motion (30 Hz).

    Parameters
    ----------
    mat_path : str or os.PathLike
        ``cmu35WalkJog.mat``.
    skeleton : hmmapf_ros.mocap.acclaim.AsfSkeleton
        Subject 35's (``35.asf``).
    asf_path : str or os.PathLike
        The same ASF file, for its bone order.

    Returns
    -------
    list of AmcMotion
        In :data:`TRAIN_TRIALS` then :data:`TEST_TRIALS` order; ``frame_numbers`` are the
        120 Hz recording's (1, 5, 9, ...), ``channels`` in file units (degrees, ASF lengths).

    Raises
    ------
    MocapFormatError
        When the file's arrays or the skeleton's channel count do not match.
    """
    from scipy.io import loadmat
    try:
        data = loadmat(str(mat_path))
    except (OSError, ValueError) as exc:
        raise MocapFormatError(f'cannot read {mat_path}: {exc}') from None
    by_bone = {b.name: b for b in skeleton.bones}
    layout = [('root', len(skeleton.root_order))]
    layout += [(name, len(by_bone[name].dofs)) for name in bonedata_order(asf_path)
               if name in by_bone and by_bone[name].dofs]
    width = sum(n for _, n in layout)
    motions = []
    for values_key, labels_key, names in (('Y', 'lbls', TRAIN_TRIALS),
                                          ('Ytest', 'lblstest', TEST_TRIALS)):
        if values_key not in data or labels_key not in data:
            raise MocapFormatError(f'{mat_path}: no {values_key!r} and {labels_key!r}')
        values = np.asarray(data[values_key], dtype=np.float64)
        labels = np.asarray(data[labels_key])
        if values.ndim != 2 or values.shape[1] != width:
            raise MocapFormatError(f'{mat_path}: {values_key} has shape {values.shape}; '
                                   f'{skeleton.name}.asf has {width} channels')
        if labels.shape != (values.shape[0], len(names)):
            raise MocapFormatError(f'{mat_path}: {labels_key} has shape {labels.shape}, '
                                   f'expected ({values.shape[0]}, {len(names)})')
        if not np.all(np.isfinite(values)):
            raise MocapFormatError(f'{mat_path}: non-finite values in {values_key}')
        for column, name in enumerate(names):
            rows = np.flatnonzero(labels[:, column] > 0.5)
            if rows.size == 0:
                raise MocapFormatError(f'{mat_path}: no frames of {name}')
            if np.any(np.diff(rows) != 1):
                raise MocapFormatError(f'{mat_path}: the frames of {name} are not contiguous')
            block = values[rows]
            channels, start = {}, 0
            for bone, n in layout:
                channels[bone] = block[:, start:start + n].copy()
                start += n
            motions.append(AmcMotion(name=name, channels=channels, frame_numbers=1 + SOURCE_STEP
                                     * np.arange(rows.size)))
    return motions


def upsample_poses(poses, factor=2):
    """Poses at ``factor`` times the frame rate, interpolated between the given ones.

    The 3-DOF joints (ZXY triples) by spherical linear interpolation of their rotations; the
    other angles (unwrapped) and the pelvis translation linearly. The given poses are kept
    as every ``factor``-th output frame.

    Parameters
    ----------
    poses : array_like, shape (n, 31)
    factor : int
        >= 1.

    Returns
    -------
    numpy.ndarray, shape (factor * (n - 1) + 1, 31)
        Canonical ZXY angles (|x| <= pi/2), as the model fit gives.
    """
    q = np.asarray(poses, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != N_DOF or q.shape[0] < 1:
        raise ConfigError(f'poses must have shape (n, {N_DOF}), got {q.shape}')
    if isinstance(factor, bool) or not isinstance(factor, (int, np.integer)) or factor < 1:
        raise ConfigError(f'factor must be an integer >= 1, got {factor!r}')
    n = q.shape[0]
    if n == 1 or factor == 1:
        return q.copy()
    times = np.arange(n, dtype=np.float64)
    wanted = np.arange(factor * (n - 1) + 1, dtype=np.float64) / factor
    out = np.empty((wanted.size, N_DOF))
    triples = [list(t) for t in ZXY_TRIPLES]
    in_triples = {i for t in triples for i in t}
    unwrapped = np.unwrap(q, axis=0)
    unwrapped[:, 3:6] = q[:, 3:6]               # the pelvis translation, metres
    for i in range(N_DOF):
        if i not in in_triples:
            out[:, i] = np.interp(wanted, times, unwrapped[:, i])
    for ix, iy, iz in triples:
        # E(ax, ay, az) = Rz(az) Rx(ax) Ry(ay): intrinsic 'ZXY' with angles (az, ax, ay).
        rotations = Rotation.from_euler('ZXY', np.stack([q[:, iz], q[:, ix], q[:, iy]], axis=1))
        az, ax, ay = Slerp(times, rotations)(wanted).as_euler('ZXY').T
        out[:, ix], out[:, iy], out[:, iz] = ax, ay, az
    return canonicalise_zxy(out)


def _upsample_points(points, factor):
    """Points (n, k, 3) at ``factor`` times the rate, linearly between frames."""
    p = np.asarray(points, dtype=np.float64)
    n = p.shape[0]
    if n == 1 or factor == 1:
        return p.copy()
    wanted = np.arange(factor * (n - 1) + 1) / factor
    low = np.minimum(np.floor(wanted).astype(int), n - 2)
    w = (wanted - low)[:, None, None]
    return (1.0 - w) * p[low] + w * p[low + 1]


def import_walkjog(mat_path, asf_path, trials=None, fps=60.0, settings=None, shape=None,
                   progress=None, max_frames=None):
    """Fit the file's trials to the 31-DOF model and bring them to ``fps``.

    As :func:`hmmapf_ros.mocap.importer.import_trials` does for AMC files: the CMU joints of
    every frame, the subject's limb lengths (mean joint distances over every frame read), the
    model fitted frame by frame (:func:`hmmapf_ros.mocap.fit.fit_trial`); then the fitted
    poses are brought from 30 Hz to ``fps`` by :func:`upsample_poses`, and the CMU joints and
    bones (the ground truth) linearly.

    Parameters
    ----------
    mat_path, asf_path : str or os.PathLike
        ``cmu35WalkJog.mat`` and subject 35's ``35.asf``.
    trials : iterable of str, optional
        The trials to import (default all 33).
    fps : float
        A multiple of 30 (60: the shipped models' rate).
    settings : FitSettings, optional
    shape : BodyShape, optional
        Radii and scales (the lengths are the subject's); the default shape.
    progress : callable, optional
        ``progress(message)``, a line per trial.
    max_frames : int, optional
        At most this many 30 Hz frames per trial (quick tests).

    Returns
    -------
    MotionDataset
        Trials named as in the file (:data:`TRAIN_TRIALS`, :data:`TEST_TRIALS`); which are
        jogs: :func:`activity_of`.
    """
    from hmmapf_ros.body import default_body_shape, forward_kinematics
    from hmmapf_ros.mocap.acclaim import acclaim_forward_kinematics, read_asf
    from hmmapf_ros.mocap.dataset import MotionDataset, MotionTrial
    from hmmapf_ros.mocap.fit import cmu_targets, fit_trial, FitSettings, subject_limb_lengths
    source_fps = SOURCE_FPS / SOURCE_STEP
    factor = int(round(fps / source_fps))
    if factor < 1 or abs(factor * source_fps - fps) > 1e-9:
        raise ConfigError(f'fps must be a multiple of {source_fps:g}, got {fps!r}')
    skeleton = read_asf(asf_path)
    wanted = None if trials is None else set(trials)
    motions = [m for m in read_walkjog_mat(mat_path, skeleton, asf_path)
               if wanted is None or m.name in wanted]
    if wanted is not None and len(motions) != len(wanted):
        missing = sorted(wanted - {m.name for m in motions})
        raise ConfigError(f'{mat_path} has no trials {missing}')
    say = progress or (lambda message: None)
    loaded = []
    for motion in motions:
        rows = np.arange(motion.n_frames)[:max_frames]
        pose = acclaim_forward_kinematics(skeleton, motion, frames=rows)
        loaded.append((motion, pose, cmu_targets(pose)))
    lengths = subject_limb_lengths(np.concatenate([t.markers for _, _, t in loaded]))
    subject_shape = (shape or default_body_shape()).with_lengths(lengths)
    out = {}
    for motion, pose, targets in loaded:
        fitted, _ = fit_trial(targets, subject_shape, settings or FitSettings())
        poses = upsample_poses(fitted, factor)
        markers = _upsample_points(targets.markers, factor)
        residual = 1000.0 * np.linalg.norm(
            forward_kinematics(poses, subject_shape).markers - markers, axis=-1)
        out[motion.name] = MotionTrial(
            name=motion.name, subject=skeleton.name, fps=source_fps * factor, poses=poses,
            markers=markers, fit_residual_mm=residual, bone_names=pose.bone_names,
            bone_starts=_upsample_points(pose.bone_starts, factor).astype(np.float32),
            bone_ends=_upsample_points(pose.bone_ends, factor).astype(np.float32))
        say(f'{motion.name} ({activity_of(motion.name)}): {targets.n_frames} frames at '
            f'{source_fps:g} Hz -> {poses.shape[0]} at {source_fps * factor:g} Hz, mean '
            f'residual {residual.mean():.1f} mm')
    return MotionDataset(trials=out, subject_lengths_m={skeleton.name: lengths})
