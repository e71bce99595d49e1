"""Synthetic multi-camera sequences of a motion-capture trial.

A sequence is ``n_background_frames`` frames of the empty room (for learning the background
model, as the paper's background models are learned from person-free sequences) followed by
the trial's frames, with the person built on the trial's own CMU bones
(:mod:`hmmapf_ros.render.person`) and rendered by :class:`hmmapf_ros.render.scene.SceneRenderer`.
Each trial is shifted horizontally so that its walk passes through the centre of the capture
area (the midpoint of the rendered pelvis path goes to x = y = 0); the ground truth (poses and
markers) is shifted with it.
"""

from dataclasses import dataclass
import zlib

import numpy as np

from hmmapf_ros.errors import ConfigError
from hmmapf_ros.render.person import build_person, skeleton_stature_m, subject_appearance
from hmmapf_ros.render.scene import SceneRenderer

PELVIS_MARKER = 1   # MARKER_NAMES index of the pelvis


@dataclass(frozen=True, eq=False)
class CentredTrial:
    """A trial cut to the rendered frames and shifted into the capture area.

    Attributes
    ----------
    name, subject : str
    fps : float
    poses : numpy.ndarray, shape (n, 31), float64
        Ground-truth states, pelvis translation (3, 4) shifted by ``offset_m``.
    markers : numpy.ndarray, shape (n, 15, 3), float64
        Ground-truth markers, shifted, metres.
    bone_names : tuple of str
    bone_starts, bone_ends : numpy.ndarray, shape (n, b, 3), float64
        The CMU bones, shifted, metres.
    offset_m : numpy.ndarray, shape (3,), float64
        The shift added to every position (z = 0); for a walk placed by
        :func:`hmmapf_ros.render.placement.place_trial`, which may also turn it, the shift of
        its midpoint.
    first_frame : int
        Index in the original trial of frame 0.
    """

    name: str
    subject: str
    fps: float
    poses: np.ndarray
    markers: np.ndarray
    bone_names: tuple
    bone_starts: np.ndarray
    bone_ends: np.ndarray
    offset_m: np.ndarray
    first_frame: int = 0

    @property
    def n_frames(self):
        """int: Number of frames."""
        return self.poses.shape[0]


def centre_trial(trial, n_frames=None, first_frame=0):
    """Cut a trial to ``n_frames`` frames and shift its walk through the area's centre.

    Parameters
    ----------
    trial : hmmapf_ros.mocap.MotionTrial or any object with its attributes
        ``name``, ``subject``, ``fps``, ``poses``, ``markers``, ``bone_names``,
        ``bone_starts``, ``bone_ends``.
    n_frames : int, optional
        Frames to keep (default: all from ``first_frame``).
    first_frame : int
        First trial frame kept.

    Returns
    -------
    CentredTrial

    Raises
    ------
    ConfigError
        If the trial has fewer frames than asked for.
    """
    total = int(np.shape(trial.poses)[0])
    if not 0 <= first_frame < total:
        raise ConfigError(f'first_frame must be in [0, {total}), got {first_frame}')
    available = total - first_frame
    n = available if n_frames is None else int(n_frames)
    if not 1 <= n <= available:
        raise ConfigError(f'trial {trial.name} has {available} frames from frame '
                          f'{first_frame}; asked for {n_frames}')
    keep = slice(first_frame, first_frame + n)
    markers = np.array(trial.markers[keep], dtype=np.float64)
    pelvis = markers[:, PELVIS_MARKER]
    offset = np.zeros(3)
    offset[:2] = -0.5 * (pelvis[0, :2] + pelvis[-1, :2])
    poses = np.array(trial.poses[keep], dtype=np.float64)
    poses[:, 3:5] += offset[:2]
    return CentredTrial(
        name=str(trial.name), subject=str(trial.subject), fps=float(trial.fps), poses=poses,
        markers=markers + offset, bone_names=tuple(str(b) for b in trial.bone_names),
        bone_starts=np.asarray(trial.bone_starts[keep], dtype=np.float64) + offset,
        bone_ends=np.asarray(trial.bone_ends[keep], dtype=np.float64) + offset,
        offset_m=offset, first_frame=int(first_frame))


def subject_rng(subject):
    """Return the Generator that fixes a subject's looks (seeded from the subject id).

    Parameters
    ----------
    subject : str

    Returns
    -------
    numpy.random.Generator
        The same stream for the same id, so a subject looks alike in every trial and run.
    """
    return np.random.default_rng(zlib.crc32(str(subject).encode()))


@dataclass(frozen=True, eq=False)
class SequenceFrame:
    """One rendered instant of a sequence.

    Attributes
    ----------
    index : int
        Frame index over the whole sequence (background frames first), from 0.
    views : list of hmmapf_ros.render.scene.RenderedView
        One per camera.
    pose : numpy.ndarray, shape (31,), or None
        Ground-truth state; None for background-only frames.
    markers : numpy.ndarray, shape (15, 3), or None
        Ground-truth markers, metres; None for background-only frames.
    gain : float
        The frame's lighting gain.
    """

    index: int
    views: list
    pose: np.ndarray
    markers: np.ndarray
    gain: float

    @property
    def has_person(self):
        """bool: Whether the person is in the scene."""
        return self.pose is not None


class SequenceRenderer:
    """Renders a centred trial, preceded by background-only frames, for a camera rig.

    Parameters
    ----------
    trial : CentredTrial
    cameras : sequence of hmmapf_ros.camera.Camera
    n_background_frames : int
        Empty-room frames before the person appears (>= 0; default 60, one second).
    rng : numpy.random.Generator
        Draws the room textures, flicker and sensor noise.
    scene_settings : hmmapf_ros.render.scene.SceneSettings, optional
    appearance : hmmapf_ros.render.person.PersonAppearance, optional
        Default: drawn from :func:`subject_rng` of the trial's subject.
    """

    def __init__(self, trial, cameras, *, rng, n_background_frames=60, scene_settings=None,
                 appearance=None):
        if int(n_background_frames) < 0:
            raise ConfigError(f'n_background_frames must be >= 0, got {n_background_frames}')
        self.trial = trial
        self.n_background_frames = int(n_background_frames)
        self.rng = rng
        self.scene = SceneRenderer(cameras, scene_settings, rng=rng)
        if appearance is None:
            stature = skeleton_stature_m(trial.bone_names, trial.bone_starts, trial.bone_ends)
            appearance = subject_appearance(trial.subject, stature, subject_rng(trial.subject))
        self.appearance = appearance
        self.solids = build_person(trial.bone_names, trial.bone_starts, trial.bone_ends,
                                   appearance)

    @property
    def cameras(self):
        """tuple of Camera: The rig's cameras."""
        return self.scene.cameras

    @property
    def n_frames(self):
        """int: Frames in the sequence (background + person)."""
        return self.n_background_frames + self.trial.n_frames

    def render(self, index):
        """Render frame ``index`` of the sequence.

        Frames must be rendered in order for a run to be reproducible from its seed (the
        noise is drawn from the shared generator).

        Parameters
        ----------
        index : int
            In [0, n_frames).

        Returns
        -------
        SequenceFrame
        """
        if not 0 <= index < self.n_frames:
            raise ConfigError(f'frame index must be in [0, {self.n_frames}), got {index}')
        gain = self.scene.lighting_gain(index, self.trial.fps, self.rng)
        k = index - self.n_background_frames
        solids = self.solids.frame(k) if k >= 0 else None
        views = self.scene.render_frame(solids, gain, self.rng)
        if k < 0:
            return SequenceFrame(index, views, None, None, gain)
        return SequenceFrame(index, views, self.trial.poses[k].copy(),
                             self.trial.markers[k].copy(), gain)

    def __iter__(self):
        for index in range(self.n_frames):
            yield self.render(index)
