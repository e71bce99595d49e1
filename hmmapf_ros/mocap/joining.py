"""One motion made of several trials in a row: a walk, then a jog, then a walk again.

To test a tracker on a person who changes activity, :func:`join_trials` makes one
:class:`~hmmapf_ros.mocap.dataset.MotionTrial` of several trials of the same subject:

1. each trial after the first starts at the frame of its first ``PHASE_FRAMES`` whose
   joint angles (pelvis and head excluded) are nearest those of the frame it will blend from
   (so that a stride meets a stride in the same phase), and is turned about the vertical so
   that its direction of travel
   (the pelvis's displacement over its first ``DIRECTION_FRAMES`` frames) is the direction
   the motion before it ended with, and moved so that its first frame stands where the
   motion before it was ``blend_frames`` frames before its end;
2. over those ``blend_frames`` frames the two are blended: weight w = (j + 1) /
   (blend_frames + 1) on the new trial at the j-th frame of the overlap, the 3-DOF joints'
   rotations by spherical linear interpolation, the other angles along the shorter arc, the
   pelvis translation, the CMU joints and bones linearly; so no pose jumps where they join.

It returns the segments too: which trial (and so which activity) each frame of the joined
motion shows, the change placed at the middle of each overlap.
"""

from typing import NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation

from hmmapf_ros.body.ground_plane import move_points, move_poses, wrap_angle
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.mocap.dataset import MotionTrial
from hmmapf_ros.mocap.fit import canonicalise_zxy, ZXY_TRIPLES

#: Frames over which a trial's direction of travel is measured.
DIRECTION_FRAMES = 30
#: A trial after the first may start at any of its first this many frames (a third of a
#: second at 60 Hz: half a jogging stride).
PHASE_FRAMES = 20


class Segment(NamedTuple):
    """Frames ``first`` to ``first + n_frames - 1`` of a joined motion show trial ``trial``."""

    trial: str
    first: int
    n_frames: int


def _travel_direction(pelvis_xy):
    step = pelvis_xy[-1] - pelvis_xy[0]
    if np.hypot(*step) < 1e-6:
        raise ConfigError('a joined trial must move: its pelvis stays in place')
    return float(np.arctan2(step[1], step[0]))


def _nearest_phase(pose, candidates):
    """int: the candidate whose learned joint angles are nearest ``pose``'s."""
    joints = slice(6, 28)
    gap = wrap_angle(np.asarray(candidates)[:, joints] - np.asarray(pose)[joints])
    return int(np.argmin(np.sum(gap ** 2, axis=1)))


def _from_frame(trial, start):
    """The trial from frame ``start`` on."""
    if start == 0:
        return trial
    return MotionTrial(name=trial.name, subject=trial.subject, fps=trial.fps,
                       poses=trial.poses[start:], markers=trial.markers[start:],
                       fit_residual_mm=trial.fit_residual_mm[start:],
                       bone_names=trial.bone_names, bone_starts=trial.bone_starts[start:],
                       bone_ends=trial.bone_ends[start:])


def blend_poses(a, b, w):
    """Poses between ``a`` and ``b`` (n, 31) at weights ``w`` (n,) toward ``b``.

    The 3-DOF joints by spherical linear interpolation of their rotations (ZXY Euler angles
    of the body model), the other angles along the shorter arc, the translation linearly.
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)[:, None]
    out = a + w * wrap_angle(b - a)
    out[:, 3:6] = a[:, 3:6] + w * (b[:, 3:6] - a[:, 3:6])
    for ix, iy, iz in ZXY_TRIPLES:
        ra = Rotation.from_euler('ZXY', np.stack([a[:, iz], a[:, ix], a[:, iy]], axis=1))
        rb = Rotation.from_euler('ZXY', np.stack([b[:, iz], b[:, ix], b[:, iy]], axis=1))
        between = Rotation.from_rotvec(w * (ra.inv() * rb).as_rotvec())
        az, ax, ay = (ra * between).as_euler('ZXY').T
        out[:, ix], out[:, iy], out[:, iz] = ax, ay, az
    return canonicalise_zxy(out)


def _moved(trial, yaw, shift):
    """The trial turned by ``yaw`` about the world's origin, then moved by ``shift`` (x, y)."""
    return (move_poses(trial.poses, yaw, shift), move_points(trial.markers, yaw, shift),
            move_points(trial.bone_starts, yaw, shift), move_points(trial.bone_ends, yaw, shift))


def join_trials(trials, blend_frames=6, name=None):
    """One motion of several trials in a row (module docstring).

    Parameters
    ----------
    trials : sequence of MotionTrial
        Of one subject, at one frame rate, each longer than ``blend_frames`` and
        :data:`DIRECTION_FRAMES`.
    blend_frames : int
        Frames over which each trial blends into the next (>= 1).
    name : str, optional
        The joined trial's name (default the names joined with '+').

    Returns
    -------
    trial : MotionTrial
    segments : tuple of Segment
    """
    trials = list(trials)
    if not trials:
        raise ConfigError('join_trials needs at least one trial')
    if isinstance(blend_frames, bool) or not isinstance(blend_frames, (int, np.integer)) or \
            blend_frames < 1:
        raise ConfigError(f'blend_frames must be an integer >= 1, got {blend_frames!r}')
    first = trials[0]
    for other in trials[1:]:
        if other.subject != first.subject or other.fps != first.fps or \
                tuple(other.bone_names) != tuple(first.bone_names):
            raise ConfigError(f'trials {first.name} and {other.name} are of another subject, '
                              'frame rate or skeleton: they cannot be joined')
    for trial in trials:
        if trial.n_frames <= blend_frames + 2 * DIRECTION_FRAMES:
            raise ConfigError(f'trial {trial.name} has {trial.n_frames} frames: too short to '
                              f'join over {blend_frames} frames')
    poses, markers = np.array(first.poses), np.array(first.markers)
    starts = np.array(first.bone_starts, dtype=np.float64)
    ends = np.array(first.bone_ends, dtype=np.float64)
    residual = np.array(first.fit_residual_mm)
    segments = [[first.name, 0, first.n_frames]]
    b = blend_frames
    for trial in trials[1:]:
        start = _nearest_phase(poses[-b], trial.poses[:PHASE_FRAMES])
        trial = _from_frame(trial, start)
        heading = _travel_direction(poses[-DIRECTION_FRAMES:, 3:5])
        yaw = heading - _travel_direction(trial.poses[:DIRECTION_FRAMES, 3:5])
        turned = move_points(trial.poses[0, 3:6], yaw)
        shift = poses[-b, 3:5] - turned[:2]
        new_poses, new_markers, new_starts, new_ends = _moved(trial, yaw, shift)
        w = np.arange(1, b + 1) / (b + 1.0)
        blended = blend_poses(poses[-b:], new_poses[:b], w)
        wp = w[:, None, None]
        poses = np.concatenate([poses[:-b], blended, new_poses[b:]])
        markers = np.concatenate([markers[:-b], (1 - wp) * markers[-b:] + wp * new_markers[:b],
                                  new_markers[b:]])
        starts = np.concatenate([starts[:-b], (1 - wp) * starts[-b:] + wp * new_starts[:b],
                                 new_starts[b:]])
        ends = np.concatenate([ends[:-b], (1 - wp) * ends[-b:] + wp * new_ends[:b],
                               new_ends[b:]])
        residual = np.concatenate([residual[:-b], np.maximum(residual[-b:],
                                                             trial.fit_residual_mm[:b]),
                                   trial.fit_residual_mm[b:]])
        switch = poses.shape[0] - trial.n_frames + b // 2      # the overlap's middle
        segments[-1][2] = switch - segments[-1][1]
        segments.append([trial.name, switch, poses.shape[0] - switch])
    joined = MotionTrial(name=name or '+'.join(t.name for t in trials), subject=first.subject,
                         fps=first.fps, poses=poses, markers=markers, fit_residual_mm=residual,
                         bone_names=first.bone_names, bone_starts=starts.astype(np.float32),
                         bone_ends=ends.astype(np.float32))
    return joined, tuple(Segment(*s) for s in segments)
