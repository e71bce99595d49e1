"""Forward kinematics of the body model: known answers, invariants, loop vs vectorised."""

import numpy as np
import pytest

from hmmapf_ros.body import (
    CONE_NAMES, default_body_shape, DOF_NAMES, euler_zxy, forward_kinematics,
    forward_kinematics_loop, FREE_DOF_INDICES, LEARNED_DOF_INDICES, MARKER_NAMES, N_DOF,
)
from hmmapf_ros.errors import ConfigError

M = {name: i for i, name in enumerate(MARKER_NAMES)}
D = {name: i for i, name in enumerate(DOF_NAMES)}
C = {name: i for i, name in enumerate(CONE_NAMES)}


@pytest.fixture(scope='module')
def shape():
    return default_body_shape()


def walking_pose():
    """A mid-stride walking pose close to the CMU means (cmu-mocap.md per-DOF table)."""
    q = np.zeros(N_DOF)
    q[D['pelvis_tz']] = 0.95
    q[D['lhip_ry']] = np.radians(20.0)
    q[D['lknee_ry']] = np.radians(-30.0)
    q[D['rhip_ry']] = np.radians(-10.0)
    q[D['rknee_ry']] = np.radians(-10.0)
    q[D['lclavicle_rx']] = np.radians(-20.0)
    q[D['rclavicle_rx']] = np.radians(16.0)
    q[D['lshoulder_ry']] = np.radians(-84.0)
    q[D['lshoulder_rz']] = np.pi
    q[D['lelbow_ry']] = np.radians(27.0)
    q[D['rshoulder_ry']] = np.radians(84.0)
    q[D['rshoulder_rz']] = np.radians(10.0)
    q[D['relbow_ry']] = np.radians(30.0)
    return q


def random_poses(rng, n):
    q = rng.uniform(-np.pi, np.pi, size=(n, N_DOF))
    q[:, 3:6] = rng.normal(0.0, 2.0, size=(n, 3))
    return q


def test_names_and_indices():
    assert len(DOF_NAMES) == N_DOF == 31
    assert len(set(DOF_NAMES)) == 31
    assert DOF_NAMES[28:] == ('head_rx', 'head_ry', 'head_rz')
    assert FREE_DOF_INDICES == (0, 1, 2, 3, 4, 5, 28, 29, 30)
    assert len(LEARNED_DOF_INDICES) == 22
    assert sorted(FREE_DOF_INDICES + LEARNED_DOF_INDICES) == list(range(31))
    assert list(LEARNED_DOF_INDICES) == sorted(LEARNED_DOF_INDICES)
    assert len(MARKER_NAMES) == 15 and MARKER_NAMES[-1] == 'head'
    assert len(CONE_NAMES) == 10


def test_euler_zxy_matches_product(rng):
    a = rng.uniform(-np.pi, np.pi, size=(5, 3))

    def rx(t):
        return np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])

    def ry(t):
        return np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])

    def rz(t):
        return np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])

    got = euler_zxy(a[:, 0], a[:, 1], a[:, 2])
    for k in range(5):
        want = rz(a[k, 2]) @ rx(a[k, 0]) @ ry(a[k, 1])
        np.testing.assert_allclose(got[k], want, rtol=0, atol=1e-14)


def test_rest_pose_geometry(shape):
    L = shape.lengths_m
    g = forward_kinematics(np.zeros(N_DOF), shape)
    m = g.markers[0]
    np.testing.assert_allclose(m[M['pelvis']], 0.0, atol=1e-15)
    np.testing.assert_allclose(m[M['left_hip']], [0, L[1], 0], atol=1e-15)
    np.testing.assert_allclose(m[M['right_hip']], [0, -L[5], 0], atol=1e-15)
    np.testing.assert_allclose(m[M['left_knee']], [0, L[1], -L[2]], atol=1e-15)
    np.testing.assert_allclose(m[M['left_ankle']], [0, L[1], -L[2] - L[3]], atol=1e-15)
    np.testing.assert_allclose(m[M['right_ankle']], [0, -L[5], -L[6] - L[7]], atol=1e-15)
    # torso along +z, thorax at its top, head straight above
    np.testing.assert_allclose(m[M['thorax']], [0, 0, L[0]], atol=1e-15)
    np.testing.assert_allclose(m[M['head']], [0, 0, L[0] + L[17]], atol=1e-15)
    # shoulders at +-y of the thorax, upper arms and forearms pointing back along -x
    np.testing.assert_allclose(m[M['left_shoulder']], [0, L[9], L[0]], atol=1e-15)
    np.testing.assert_allclose(m[M['right_shoulder']], [0, -L[13], L[0]], atol=1e-15)
    np.testing.assert_allclose(m[M['left_elbow']], [-L[10], L[9], L[0]], atol=1e-15)
    np.testing.assert_allclose(m[M['left_wrist']], [-L[10] - L[11], L[9], L[0]], atol=1e-15)
    np.testing.assert_allclose(m[M['right_wrist']], [-L[14] - L[15], -L[13], L[0]], atol=1e-15)
    # cone frames: torso = identity at the pelvis, legs along world -z
    np.testing.assert_allclose(g.R_world_part[0, C['torso']], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(g.R_world_part[0, C['left_thigh'], :, 2], [0, 0, -1], atol=1e-15)
    np.testing.assert_allclose(g.t_world_part[0, C['head']], [0, 0, L[0]], atol=1e-15)


def test_cone_ends_are_markers(shape, rng):
    """Each cone's far end (s = 1 on its axis) is the next joint's marker."""
    q = random_poses(rng, 20)
    g = forward_kinematics(q, shape)
    far = g.t_world_part + shape.cone_axis_lengths_m[None, :, None] * g.R_world_part[..., 2]
    pairs = {'left_thigh': 'left_knee', 'left_calf': 'left_ankle', 'right_thigh': 'right_knee',
             'right_calf': 'right_ankle', 'left_upper_arm': 'left_elbow',
             'left_forearm': 'left_wrist', 'right_upper_arm': 'right_elbow',
             'right_forearm': 'right_wrist', 'head': 'head'}
    for cone, marker in pairs.items():
        np.testing.assert_allclose(far[:, C[cone]], g.markers[:, M[marker]], rtol=0, atol=1e-12)


def test_vectorised_matches_loop(shape, rng):
    q = random_poses(rng, 40)
    g = forward_kinematics(q, shape)
    for k in range(q.shape[0]):
        ref = forward_kinematics_loop(q[k], shape)
        np.testing.assert_allclose(g.R_world_part[k], ref.R_world_part[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(g.t_world_part[k], ref.t_world_part[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(g.markers[k], ref.markers[0], rtol=0, atol=1e-12)


def test_single_pose_shape_and_bad_shape(shape):
    g = forward_kinematics(np.zeros(N_DOF), shape)
    assert g.markers.shape == (1, 15, 3)
    assert g.R_world_part.shape == (1, 10, 3, 3)
    assert g.t_world_part.shape == (1, 10, 3)
    with pytest.raises(ConfigError, match='shape'):
        forward_kinematics(np.zeros(30), shape)
    with pytest.raises(ConfigError, match='shape'):
        forward_kinematics_loop(np.zeros((2, 31)), shape)


def test_rotations_orthonormal(shape, rng):
    g = forward_kinematics(random_poses(rng, 30), shape)
    R = g.R_world_part
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape),
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, rtol=0, atol=1e-12)


def test_bone_lengths_preserved(shape, rng):
    L = shape.lengths_m
    m = forward_kinematics(random_poses(rng, 50), shape).markers
    bones = [('left_hip', 'left_knee', L[2]), ('left_knee', 'left_ankle', L[3]),
             ('right_hip', 'right_knee', L[6]), ('right_knee', 'right_ankle', L[7]),
             ('left_shoulder', 'left_elbow', L[10]), ('left_elbow', 'left_wrist', L[11]),
             ('right_shoulder', 'right_elbow', L[14]), ('right_elbow', 'right_wrist', L[15]),
             ('pelvis', 'left_hip', L[1]), ('pelvis', 'right_hip', L[5])]
    for a, b, length in bones:
        d = np.linalg.norm(m[:, M[a]] - m[:, M[b]], axis=-1)
        np.testing.assert_allclose(d, length, rtol=0, atol=1e-12)
    # the hip line is perpendicular to the torso axis (no lateral bend in the model)
    g = forward_kinematics(random_poses(rng, 10), shape)
    hip_line = g.markers[:, M['left_hip']] - g.markers[:, M['right_hip']]
    np.testing.assert_allclose(np.einsum('ni,ni->n', hip_line, g.R_world_part[:, 0, :, 2]), 0.0,
                               atol=1e-12)


def test_translation_moves_everything(shape, rng):
    q = random_poses(rng, 5)
    shift = np.array([0.3, -1.2, 0.7])
    q2 = q.copy()
    q2[:, 3:6] += shift
    a = forward_kinematics(q, shape).markers
    b = forward_kinematics(q2, shape).markers
    np.testing.assert_allclose(b - a, np.broadcast_to(shift, a.shape), rtol=0, atol=1e-12)


def test_pelvis_yaw_turns_forward_to_plus_y(shape):
    q = np.zeros(N_DOF)
    q[D['pelvis_rz']] = np.pi / 2
    g = forward_kinematics(q, shape)
    np.testing.assert_allclose(g.R_world_part[0, 0, :, 0], [0, 1, 0], atol=1e-15)
    # the backward-pointing rest arms now point to world -y; the left hip moves to -x
    elbow = g.markers[0, M['left_elbow']] - g.markers[0, M['left_shoulder']]
    np.testing.assert_allclose(elbow / np.linalg.norm(elbow), [0, -1, 0], atol=1e-15)
    np.testing.assert_allclose(g.markers[0, M['left_hip']], [-shape.lengths_m[1], 0, 0],
                               atol=1e-15)


def test_leg_joints_move_the_right_way(shape):
    q = np.zeros(N_DOF)
    rest = forward_kinematics(q, shape).markers[0]
    # knee flexion (negative knee angle) moves the ankle backward and up
    q[D['lknee_ry']] = np.radians(-45.0)
    m = forward_kinematics(q, shape).markers[0]
    assert m[M['left_ankle'], 0] < rest[M['left_ankle'], 0] - 0.2
    assert m[M['left_ankle'], 2] > rest[M['left_ankle'], 2] + 0.1
    np.testing.assert_allclose(m[M['left_knee']], rest[M['left_knee']], atol=1e-15)
    np.testing.assert_allclose(m[M['right_ankle']], rest[M['right_ankle']], atol=1e-15)
    # hip flexion (positive hip y) swings the knee forward
    q = np.zeros(N_DOF)
    q[D['rhip_ry']] = np.radians(30.0)
    m = forward_kinematics(q, shape).markers[0]
    L6 = shape.lengths_m[6]
    np.testing.assert_allclose(m[M['right_knee'], [0, 2]],
                               [L6 * np.sin(np.radians(30)), -L6 * np.cos(np.radians(30))],
                               atol=1e-15)


def test_hanging_arms_and_elbow_flexion(shape):
    q = np.zeros(N_DOF)
    q[D['lshoulder_ry']] = np.radians(-84.0)
    q[D['lshoulder_rz']] = np.pi
    q[D['rshoulder_ry']] = np.radians(84.0)
    m = forward_kinematics(q, shape).markers[0]
    for side in ('left', 'right'):
        arm = m[M[f'{side}_elbow']] - m[M[f'{side}_shoulder']]
        # hanging: mostly down, slightly back (6 deg)
        np.testing.assert_allclose(arm / np.linalg.norm(arm),
                                   [-np.cos(np.radians(84)), 0, -np.sin(np.radians(84))],
                                   atol=1e-12)
    # positive elbow angles flex: the wrist comes forward and up
    q[D['lelbow_ry']] = np.radians(60.0)
    q[D['relbow_ry']] = np.radians(60.0)
    bent = forward_kinematics(q, shape).markers[0]
    for side in ('left', 'right'):
        w = M[f'{side}_wrist']
        assert bent[w, 0] > m[w, 0] + 0.1
        assert bent[w, 2] > m[w, 2] + 0.05


def test_thorax_marker_and_lean(shape):
    """Leaning the thorax moves the upper body; the thorax marker averages the two ends."""
    q = np.zeros(N_DOF)
    q[D['thorax_ry']] = np.radians(10.0)
    g = forward_kinematics(q, shape)
    L0 = shape.lengths_m[0]
    torso_top = np.array([0, 0, L0])
    neck = g.t_world_part[0, C['head']]
    assert abs(np.linalg.norm(neck) - L0) < 1e-12
    assert abs(neck[0]) > 0.05
    np.testing.assert_allclose(g.markers[0, M['thorax']], (torso_top + neck) / 2, atol=1e-15)
    # the torso cone itself does not move
    np.testing.assert_allclose(g.R_world_part[0, 0], np.eye(3), atol=1e-15)
