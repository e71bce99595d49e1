"""Render a trial into a dataset bag: the glue between the renderer and the bag writer."""

from dataclasses import asdict, dataclass
import time

import numpy as np

from hmmapf_ros.bags.dataset_writer import (
    bag_size_bytes, DATASET_EPOCH_NS, DatasetBagSettings, DatasetBagWriter,
)
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.render.placement import place_trial, scaled_body_shape, varied_appearance
from hmmapf_ros.camera.rig import rig_to_dict
from hmmapf_ros.render.sequence import centre_trial, SequenceRenderer

DESCRIPTION_FORMAT = 'hmmapf_ros/dataset_description'
DESCRIPTION_VERSION = 1
CMU_ACKNOWLEDGEMENT = ('The data used in this project was obtained from mocap.cs.cmu.edu. '
                       'The database was created with funding from NSF EIA-0196217.')


@dataclass(frozen=True)
class DatasetSummary:
    """What :func:`render_dataset_bag` wrote.

    Attributes
    ----------
    path : str
        The bag directory.
    n_frames, n_background_frames : int
        Frames in the sequence, and how many of them show the empty room.
    n_cameras : int
    size_bytes : int
        Total size of the bag's files.
    render_s, total_s : float
        Time spent rendering images, and in all (rendering, encoding, writing).
    """

    path: str
    n_frames: int
    n_background_frames: int
    n_cameras: int
    size_bytes: int
    render_s: float
    total_s: float


def dataset_description(sequence, rig, *, seed, compression, body_shape=None, rig_file=None,
                        acknowledgement=CMU_ACKNOWLEDGEMENT, placement=None):
    """The YAML mapping written on ``/dataset/description``.

    Parameters
    ----------
    sequence : hmmapf_ros.render.sequence.SequenceRenderer
    rig : hmmapf_ros.camera.rig.CameraRig
    seed : int
    compression : str
    body_shape : hmmapf_ros.body.BodyShape, optional
        The subject's body shape (limb lengths of the subject).
    rig_file : str, optional
    acknowledgement : str
    placement : hmmapf_ros.render.placement.WalkPlacement, optional
        How the recorded walk was placed (recorded as ``placement``).

    Returns
    -------
    dict
        Plain Python types.
    """
    trial = sequence.trial
    settings = asdict(sequence.scene.settings)
    settings['light_direction'] = [float(v) for v in settings['light_direction']]
    description = {
        'format': DESCRIPTION_FORMAT, 'version': DESCRIPTION_VERSION,
        'generator': 'hmmapf_ros.cli.render_dataset',
        'subject': trial.subject, 'trial': trial.name, 'first_trial_frame': trial.first_frame,
        'fps': float(trial.fps), 'n_frames': sequence.n_frames,
        'n_background_frames': sequence.n_background_frames,
        'n_person_frames': trial.n_frames,
        'epoch_ns': DATASET_EPOCH_NS,
        'frame_stamps': 'epoch_ns + round((k + 1) * 1e9 / fps) for frame k from 0',
        'world_offset_m': [float(v) for v in trial.offset_m],
        'cameras': [cam.name for cam in rig.cameras],
        'rig': rig_to_dict(rig), 'rig_file': None if rig_file is None else str(rig_file),
        'seed': int(seed), 'compression': compression,
        'appearance': {'size_scale': float(sequence.appearance.size_scale),
                       'colours_rgb': sequence.appearance.colours.astype(int).tolist()},
        'scene': settings,
        'acknowledgement': acknowledgement,
    }
    if body_shape is not None:
        description['body_shape'] = body_shape.to_dict()
    if placement is not None:
        description['placement'] = placement.to_dict()
    return description


def render_dataset_bag(trial, rig, path, *, seed, n_frames=None, n_background_frames=60,
                       first_frame=0, bag_settings=None, scene_settings=None, body_shape=None,
                       rig_file=None, progress=None, placement=None, build=1.0,
                       segments=None,
                       colour_seed=None):
    """Render a trial for a rig and write it as a dataset bag.

    Parameters
    ----------
    trial : hmmapf_ros.mocap.dataset.MotionTrial
        A shipped trial, or one made by :func:`hmmapf_ros.render.synthetic.synthetic_walk_trial`.
    rig : hmmapf_ros.camera.rig.CameraRig
    path : str or os.PathLike
        Bag directory to create.
    seed : int
        Seeds room textures, flicker and noise.
    n_frames : int, optional
        Person frames (default: the whole trial from ``first_frame``).
    n_background_frames : int
        Empty-room frames first (default 60: one second).
    first_frame : int
        First trial frame used.
    bag_settings : hmmapf_ros.bags.dataset_writer.DatasetBagSettings, optional
    scene_settings : hmmapf_ros.render.scene.SceneSettings, optional
    body_shape : hmmapf_ros.body.BodyShape, optional
        The subject's shape, recorded in the description (default
        :func:`hmmapf_ros.body.default_body_shape`).
    rig_file : str, optional
        Recorded in the description.
    progress : callable, optional
        Called as ``progress(done, total)`` after each frame.
    placement : hmmapf_ros.render.placement.WalkPlacement, optional
        Where, which way, how fast and how large the walk is
        (:func:`hmmapf_ros.render.placement.place_trial`); default the centred recording.
        ``body_shape`` is scaled with ``placement.body_scale``.
    build : float
        Girth of the rendered person relative to the subject's (the recorded body shape's
        radii scale with it).
    colour_seed : int, optional
        Other clothing colours (default the subject's own).
    segments : list of dict, optional
        Which person frames show which trial and activity (a joined trial,
        :func:`hmmapf_ros.mocap.joining.join_trials`): recorded in the description as
        ``segments`` (``trial``, ``activity``, ``first_frame``, ``n_frames``).

    Returns
    -------
    DatasetSummary
    """
    if trial.fps != rig.fps:
        raise ConfigError(f'trial {trial.name} runs at {trial.fps} fps but the rig at {rig.fps}')
    start = time.perf_counter()
    if body_shape is None:
        from hmmapf_ros.body import default_body_shape
        body_shape = default_body_shape()
    bag_settings = DatasetBagSettings() if bag_settings is None else bag_settings
    rng = np.random.default_rng(seed)
    appearance = None
    if placement is None:
        centred = centre_trial(trial, n_frames, first_frame)
    else:
        centred = place_trial(trial, placement, n_frames, first_frame)
        body_shape = scaled_body_shape(body_shape, placement.body_scale)
    if build != 1.0 or colour_seed is not None:
        appearance = varied_appearance(centred, build, colour_seed)
        body_shape = scaled_body_shape(body_shape, 1.0, build)
    sequence = SequenceRenderer(centred, rig.cameras, rng=rng,
                                n_background_frames=n_background_frames,
                                scene_settings=scene_settings, appearance=appearance)
    description = dataset_description(sequence, rig, seed=seed,
                                      compression=bag_settings.compression,
                                      body_shape=body_shape, rig_file=rig_file,
                                      placement=placement)
    if segments is not None:
        description['segments'] = [dict(s) for s in segments]
    render_s = 0.0
    with DatasetBagWriter(path, rig.cameras, rig.fps, description, bag_settings) as writer:
        for index in range(sequence.n_frames):
            t0 = time.perf_counter()
            frame = sequence.render(index)
            render_s += time.perf_counter() - t0
            writer.write_frame(index, [v.image for v in frame.views], frame.pose, frame.markers)
            if progress is not None:
                progress(index + 1, sequence.n_frames)
    return DatasetSummary(path=str(path), n_frames=sequence.n_frames,
                          n_background_frames=sequence.n_background_frames,
                          n_cameras=len(rig.cameras), size_bytes=bag_size_bytes(path),
                          render_s=render_s, total_s=time.perf_counter() - start)
