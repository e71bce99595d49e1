"""A synthetic walker with a CMU-style skeleton, for tests and for demos without mocap data.

:func:`synthetic_walk_trial` makes a :class:`hmmapf_ros.mocap.dataset.MotionTrial`: a periodic
walk in the 31-DOF model (angles oscillating about the CMU walking means of cmu-mocap.md), its
markers from the body model's forward kinematics, and CMU-named bones
(:func:`skeleton_from_model`) built on those joints, including feet, hands and neck. The
rendered person built on these bones is still not the cone model: only its joint centres
coincide with the model's.
"""

import numpy as np

from hmmapf_ros.body import default_body_shape, forward_kinematics, MARKER_NAMES, N_DOF
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.mocap.dataset import MotionTrial

#: Bone order of :func:`skeleton_from_model` (a subset of the CMU skeleton's bones).
SKELETON_BONES = (
    'lhipjoint', 'rhipjoint', 'lowerback', 'upperback', 'thorax', 'lowerneck', 'upperneck',
    'head', 'lclavicle', 'rclavicle', 'lfemur', 'rfemur', 'ltibia', 'rtibia', 'lfoot', 'rfoot',
    'ltoes', 'rtoes', 'lhumerus', 'rhumerus', 'lradius', 'rradius', 'lwrist', 'rwrist',
    'lhand', 'rhand',
)
_M = {name: i for i, name in enumerate(MARKER_NAMES)}

# Mean walking angles (degrees) in the 31-DOF convention (cmu-mocap.md, per-DOF statistics).
_MEAN_DEG = {0: -0.1, 1: -0.2, 2: -91.2, 6: -0.4, 7: 14.0, 8: 1.2, 9: -35.0, 10: 2.7, 11: 14.8,
             12: 1.3, 13: -38.0, 14: -21.7, 15: -5.0, 16: -14.3, 17: -83.5, 18: 178.4,
             19: 27.2, 20: 16.2, 21: -5.2, 22: -14.4, 23: 84.3, 24: 9.7, 25: 30.0, 26: -0.8,
             27: -0.2, 28: -0.9, 29: -4.0, 30: 4.7}


def _unit(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def skeleton_from_model(poses, shape):
    """CMU-named bones on the body model's joints, with feet, hands and neck added.

    Parameters
    ----------
    poses : array_like, shape (n, 31) or (31,)
    shape : hmmapf_ros.body.BodyShape

    Returns
    -------
    bone_names : tuple of str
        :data:`SKELETON_BONES`.
    bone_starts, bone_ends : numpy.ndarray, shape (n, 26, 3), float64
        Metres.
    """
    geometry = forward_kinematics(poses, shape)
    m = geometry.markers
    R_p = geometry.R_world_part[:, 0]
    forward, up = R_p[..., 0], R_p[..., 2]
    pelvis, neck = m[:, _M['pelvis']], m[:, _M['thorax']]
    # The thorax marker is half-way up the torso cone's top; the neck base is the head cone's
    # origin, which is the body model's thorax point.
    neck = geometry.t_world_part[:, 9]
    head_axis = geometry.R_world_part[:, 9][..., 2]
    head_len = shape.lengths_m[17]
    waist = pelvis + (neck - pelvis) / 3.0
    chest = pelvis + 2.0 * (neck - pelvis) / 3.0
    neck_mid = neck + 0.3 * head_len * head_axis
    head_base = neck + 0.45 * head_len * head_axis
    head_end = neck + 0.72 * head_len * head_axis
    bones = {'lowerback': (pelvis, waist), 'upperback': (waist, chest),
             'thorax': (chest, neck), 'lowerneck': (neck, neck_mid),
             'upperneck': (neck_mid, head_base), 'head': (head_base, head_end)}
    for side, name in (('l', 'left'), ('r', 'right')):
        hip, knee, ankle = (m[:, _M[f'{name}_{j}']] for j in ('hip', 'knee', 'ankle'))
        sho, elb, wri = (m[:, _M[f'{name}_{j}']] for j in ('shoulder', 'elbow', 'wrist'))
        ball = ankle + 0.11 * forward - 0.06 * up
        hand_dir = _unit(wri - elb)
        bones.update({
            f'{side}hipjoint': (pelvis, hip), f'{side}femur': (hip, knee),
            f'{side}tibia': (knee, ankle), f'{side}foot': (ankle, ball),
            f'{side}toes': (ball, ball + 0.05 * forward),
            f'{side}clavicle': (neck, sho), f'{side}humerus': (sho, elb),
            f'{side}radius': (elb, wri), f'{side}wrist': (wri, wri + 0.08 * hand_dir),
            f'{side}hand': (wri + 0.08 * hand_dir, wri + 0.12 * hand_dir)})
    starts = np.stack([bones[b][0] for b in SKELETON_BONES], axis=1)
    ends = np.stack([bones[b][1] for b in SKELETON_BONES], axis=1)
    return SKELETON_BONES, starts, ends


def walking_poses(n_frames, fps=60.0, speed_m_s=1.3, cadence_hz=0.9, heading_rad=None):
    """A periodic walk in the 31-DOF model, starting at (0, 2, z) and heading along -y.

    Parameters
    ----------
    n_frames : int
    fps : float
    speed_m_s : float
        Walking speed.
    cadence_hz : float
        Gait cycles (two steps) per second.
    heading_rad : float, optional
        Pelvis z rotation (default the CMU mean, about -91 deg: walking along -y).

    Returns
    -------
    numpy.ndarray, shape (n_frames, 31), float64
    """
    if int(n_frames) < 1 or not fps > 0:
        raise ConfigError(f'need n_frames >= 1 and fps > 0, got {n_frames}, {fps}')
    t = np.arange(int(n_frames)) / float(fps)
    phase = 2.0 * np.pi * cadence_hz * t
    poses = np.zeros((t.size, N_DOF))
    for k, v in _MEAN_DEG.items():
        poses[:, k] = np.radians(v)
    if heading_rad is not None:
        poses[:, 2] = heading_rad
    swing = np.sin(phase)
    poses[:, 7] += np.radians(20.0) * swing
    poses[:, 11] -= np.radians(20.0) * swing
    poses[:, 9] -= np.radians(25.0) * np.clip(np.sin(phase + 1.2), 0.0, None)
    poses[:, 13] -= np.radians(25.0) * np.clip(-np.sin(phase + 1.2), 0.0, None)
    poses[:, 17] -= np.radians(15.0) * swing
    poses[:, 23] -= np.radians(15.0) * swing
    poses[:, 27] += np.radians(5.0) * swing
    heading = poses[:, 2]
    forward = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    poses[:, 3:5] = np.array([0.0, 2.0]) + forward * (speed_m_s * t)[:, None]
    poses[:, 5] = 0.89 + 0.015 * np.cos(2.0 * phase)
    return poses


def synthetic_walk_trial(n_frames=120, fps=60.0, shape=None, name='synthetic_01',
                         subject='synthetic'):
    """A synthetic walking trial with CMU-style bones (see the module docstring).

    Parameters
    ----------
    n_frames : int
    fps : float
    shape : hmmapf_ros.body.BodyShape, optional
        Default :func:`hmmapf_ros.body.default_body_shape`.
    name, subject : str

    Returns
    -------
    hmmapf_ros.mocap.dataset.MotionTrial
    """
    shape = default_body_shape() if shape is None else shape
    poses = walking_poses(n_frames, fps)
    markers = forward_kinematics(poses, shape).markers
    names, starts, ends = skeleton_from_model(poses, shape)
    return MotionTrial(name=name, subject=subject, fps=float(fps), poses=poses,
                       markers=markers, fit_residual_mm=np.zeros(markers.shape[:2]),
                       bone_names=names, bone_starts=starts.astype(np.float32),
                       bone_ends=ends.astype(np.float32))
