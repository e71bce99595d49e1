"""The URDF of the body model: its forward kinematics, computed from the XML by URDF's own rules
(an implementation independent of hmmapf_ros.body.kinematics), gives the model's markers and
part frames, and its moving joints are exactly the 31 JointState names."""

import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest

from hmmapf_ros.body import BodyShape, CONE_NAMES, default_body_shape, DOF_NAMES, \
    forward_kinematics, MARKER_NAMES
from hmmapf_ros.body.urdf import body_urdf, CONE_LINKS, matrix_to_rpy, part_frame_names, \
    part_frames


def _rotation(axis, angle):
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _rpy(roll, pitch, yaw):
    return _rotation([0, 0, 1], yaw) @ _rotation([0, 1, 0], pitch) @ _rotation([1, 0, 0], roll)


def _urdf_frames(text, joint_values):
    """World pose (R, t) of every link: T_child = T_parent T_origin T_joint(q), URDF's rules."""
    root = ElementTree.fromstring(text)
    joints = {j.find('child').get('link'): j for j in root.iter('joint')}
    frames = {}

    def frame(link):
        if link in frames:
            return frames[link]
        joint = joints.get(link)
        if joint is None:                         # the root link
            frames[link] = (np.eye(3), np.zeros(3))
            return frames[link]
        R_parent, t_parent = frame(joint.find('parent').get('link'))
        origin = joint.find('origin')
        xyz = np.array([float(v) for v in origin.get('xyz').split()])
        R = R_parent @ _rpy(*[float(v) for v in origin.get('rpy').split()])
        t = t_parent + R_parent @ xyz
        kind = joint.get('type')
        if kind != 'fixed':
            axis = np.array([float(v) for v in joint.find('axis').get('xyz').split()])
            q = joint_values[joint.get('name')]
            if kind == 'prismatic':
                t = t + R @ (axis * q)
            else:
                R = R @ _rotation(axis, q)
        frames[link] = (R, t)
        return frames[link]
    for link in root.iter('link'):
        frame(link.get('name'))
    return frames, root


@pytest.fixture
def shape():
    base = default_body_shape()
    return BodyShape(lengths_m=base.lengths_m * 1.07, radii_m=base.radii_m, scales=base.scales)


def test_the_moving_joints_are_the_31_joint_state_names(shape):
    root = ElementTree.fromstring(body_urdf(shape))
    moving = [j.get('name') for j in root.iter('joint') if j.get('type') != 'fixed']
    assert sorted(moving) == sorted(DOF_NAMES) and len(moving) == 31
    links = [link.get('name') for link in root.iter('link')]
    assert len(links) == len(set(links))
    assert all(j.find('parent').get('link') in links for j in root.iter('joint'))


def test_urdf_forward_kinematics_reproduces_the_markers_and_part_frames(shape, rng):
    text = body_urdf(shape)
    for _ in range(20):
        pose = rng.uniform(-1.2, 1.2, size=31)
        pose[3:6] = rng.uniform(-3.0, 3.0, size=3)
        frames, _ = _urdf_frames(text, dict(zip(DOF_NAMES, pose)))
        truth = forward_kinematics(pose, shape)
        for k, name in enumerate(MARKER_NAMES):
            if name == 'thorax':           # the midpoint of the torso's top and the chest point
                got = 0.5 * (frames['marker_torso_top'][1] + frames['marker_chest'][1])
            else:
                got = frames[f'marker_{name}'][1]
            np.testing.assert_allclose(got, truth.markers[0, k], rtol=0, atol=1e-9)
        for i, cone in enumerate(CONE_NAMES):
            R, t = frames[CONE_LINKS[cone]]
            np.testing.assert_allclose(R, truth.R_world_part[0, i], rtol=0, atol=1e-9)
            np.testing.assert_allclose(t, truth.t_world_part[0, i], rtol=0, atol=1e-9)


def test_the_broadcast_frames_are_the_urdfs(shape, rng):
    """part_frames (what the tracker sends on TF) agrees with the URDF's own frames."""
    pose = rng.uniform(-1.0, 1.0, size=31)
    frames, _ = _urdf_frames(body_urdf(shape, prefix='p/'), dict(zip(DOF_NAMES, pose)))
    truth = forward_kinematics(pose, shape)
    broadcast = part_frames(truth, prefix='p/')
    assert len(broadcast) == 26
    for name, R, t in broadcast:
        assert name in frames, name
        np.testing.assert_allclose(t, frames[name][1], rtol=0, atol=1e-9)
        if name.startswith('p/marker_'):
            np.testing.assert_array_equal(R, np.eye(3))
            marker = name[len('p/marker_'):]
            if marker in MARKER_NAMES:
                np.testing.assert_allclose(t, truth.markers[0, MARKER_NAMES.index(marker)],
                                           rtol=0, atol=1e-12)
        else:
            np.testing.assert_allclose(R, frames[name][0], rtol=0, atol=1e-9)
    # the thorax marker is the midpoint of the two frames it has instead of its own
    positions = {name: t for name, _, t in broadcast}
    np.testing.assert_allclose(
        0.5 * (positions['p/marker_torso_top'] + positions['p/marker_chest']),
        truth.markers[0, MARKER_NAMES.index('thorax')], rtol=0, atol=1e-12)


def test_the_urdf_names_every_frame_the_tracker_broadcasts_and_the_same_markers(shape):
    """One source of the names: the URDF's marker links are the broadcast marker frames, its
    cone links the broadcast part frames; its other links are the kinematic chain's own."""
    prefix = 'left/'
    links = [link.get('name') for link in ElementTree.fromstring(
        body_urdf(shape, prefix=prefix)).iter('link')]
    broadcast = part_frame_names(prefix)
    assert len(broadcast) == len(set(broadcast)) == 26
    assert set(broadcast) <= set(links)
    assert {n for n in links if n.startswith(f'{prefix}marker_')} == \
        {n for n in broadcast if n.startswith(f'{prefix}marker_')}
    assert {f'{prefix}{CONE_LINKS[c]}' for c in CONE_NAMES} == \
        {n for n in broadcast if not n.startswith(f'{prefix}marker_')}
    # what robot_state_publisher adds: the chest, the clavicles and the chain's helper links
    chain = set(links) - set(broadcast) - {'world'}
    assert {n for n in chain if not n.endswith(('_offset', '_link'))} == {
        f'{prefix}chest', f'{prefix}left_clavicle', f'{prefix}right_clavicle'}
    assert f'{prefix}marker_thorax' not in links


def test_prefix_and_rpy_known_answers(shape):
    text = body_urdf(shape, prefix='left/')
    root = ElementTree.fromstring(text)
    names = [link.get('name') for link in root.iter('link')]
    assert names[0] == 'world' and all(n.startswith('left/') for n in names[1:])
    assert matrix_to_rpy(np.eye(3)) == (0.0, 0.0, 0.0)
    for rpy in ((0.3, -0.2, 1.1), (-2.0, 0.4, -0.5), (0.0, np.pi / 2, 0.7)):
        np.testing.assert_allclose(_rpy(*matrix_to_rpy(_rpy(*rpy))), _rpy(*rpy), atol=1e-12)
