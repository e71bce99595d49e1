"""The tracker's outputs built from arrays as serialised bytes equal the per-element messages.

Two implementations that must agree: :class:`BodyFrames` / :class:`BodyMarkerArray` (numpy
writes into a serialised template) and :func:`outputs.transforms` / :func:`outputs.body_markers`
(rclpy message objects, element by element), on random poses.
"""

import numpy as np
import pytest

from helpers.ros import require_built_package
from hmmapf_ros.body import default_body_shape, forward_kinematics
from hmmapf_ros.camera import matrices_to_quaternions, matrix_to_quaternion
from hmmapf_ros.camera.model import quaternion_to_matrix
from hmmapf_ros.errors import ConfigError

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def out():
    require_built_package()
    from hmmapf_ros.ros import outputs
    return outputs


def _random_rotations(rng, n):
    q = rng.normal(size=(n, 4))
    return np.stack([quaternion_to_matrix(v / np.linalg.norm(v)) for v in q])


def _walk_pose(rng):
    pose = np.zeros(31)
    pose[3:6] = rng.uniform(-2.0, 2.0, 3) + [0.0, 0.0, 0.9]
    pose[[0, 1, 2]] = rng.uniform(-0.3, 0.3, 3)
    pose[6:] = rng.uniform(-0.5, 0.5, 25)
    return pose


def test_vectorised_quaternions_equal_the_scalar_ones(rng):
    rotations = _random_rotations(rng, 500)
    # and each of Shepperd's four branches for certain: near-identity and 180-degree turns
    rotations = np.concatenate([rotations, [np.eye(3), np.diag([1.0, -1.0, -1.0]),
                                            np.diag([-1.0, 1.0, -1.0]),
                                            np.diag([-1.0, -1.0, 1.0])]])
    got = matrices_to_quaternions(rotations)
    expected = np.stack([matrix_to_quaternion(r) for r in rotations])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-14)
    assert np.all(got[:, 3] >= 0.0)


def _deserialize(data, kind):
    from rclpy.serialization import deserialize_message
    return deserialize_message(data, kind)


def _round_trip(msg):
    from rclpy.serialization import serialize_message
    return _deserialize(serialize_message(msg), type(msg))


def _tf_arrays(msg):
    return (
        [(t.header.frame_id, t.header.stamp.sec, t.header.stamp.nanosec, t.child_frame_id)
         for t in msg.transforms],
        np.array([[t.transform.translation.x, t.transform.translation.y,
                   t.transform.translation.z, t.transform.rotation.x, t.transform.rotation.y,
                   t.transform.rotation.z, t.transform.rotation.w] for t in msg.transforms]))


@pytest.mark.parametrize('prefix, parent', [('', 'world'), ('left/', 'map')])
def test_body_frames_from_arrays_equal_the_per_element_tf_message(out, rng, prefix, parent):
    from tf2_msgs.msg import TFMessage
    from hmmapf_ros.body.urdf import part_frames
    shape = default_body_shape()
    frames = out.BodyFrames(prefix, parent)
    for _ in range(5):
        geometry = forward_kinematics(_walk_pose(rng), shape)
        stamp_ns = int(rng.integers(0, 2**31 - 1)) * 10**9 + int(rng.integers(0, 10**9))
        got = _deserialize(frames.serialize(geometry, stamp_ns), TFMessage)
        expected = out.transforms(part_frames(geometry, prefix), stamp_ns, parent)
        (got_fields, got_values), (want_fields, want_values) = _tf_arrays(got), \
            _tf_arrays(expected)
        assert len(got_fields) == 26
        assert got_fields == want_fields
        np.testing.assert_allclose(got_values, want_values, rtol=0, atol=1e-12)


def _marker_arrays(msg):
    fields = [(m.header.frame_id, m.header.stamp.sec, m.header.stamp.nanosec, m.ns, m.id,
               m.type, m.action, (m.color.r, m.color.g, m.color.b, m.color.a), len(m.points))
              for m in msg.markers]
    poses = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z,
                       m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
                       m.pose.orientation.w, m.scale.x, m.scale.y, m.scale.z]
                      for m in msg.markers])
    points = np.array([[p.x, p.y, p.z] for m in msg.markers for p in m.points])
    return fields, poses, points


def test_body_markers_from_arrays_equal_the_per_element_marker_array(out, rng):
    from types import SimpleNamespace
    from visualization_msgs.msg import MarkerArray
    markers = out.BodyMarkerArray('map')
    for k in range(5):
        shape = default_body_shape().scaled(float(rng.uniform(0.8, 1.2))) if k else \
            default_body_shape()
        pose = _walk_pose(rng)
        geometry = forward_kinematics(pose, shape)
        estimate = SimpleNamespace(mean_pose=pose, mean_markers=geometry.markers[0])
        stamp_ns = int(rng.integers(0, 2**40))
        got = _deserialize(markers.serialize(geometry, estimate.mean_markers, shape, stamp_ns),
                           MarkerArray)
        # as a subscriber receives it (the colours are float32 on the wire)
        expected = _round_trip(out.body_markers(estimate, shape, stamp_ns, 'map', geometry))
        got_fields, got_poses, got_points = _marker_arrays(got)
        want_fields, want_poses, want_points = _marker_arrays(expected)
        assert len(got_fields) == 11 and got_fields == want_fields
        np.testing.assert_allclose(got_poses, want_poses, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(got_points, want_points)
        # the rest of every marker (lifetime, texture, text, ...) as the reference has it
        for a, b in zip(got.markers, expected.markers):
            a.pose, a.scale, a.points = b.pose, b.scale, b.points
        assert got == expected


def test_a_template_writes_exactly_the_values_given(rng):
    require_built_package()
    from rclpy.serialization import serialize_message
    from tf2_msgs.msg import TFMessage
    from hmmapf_ros.ros.outputs import BodyFrames
    frames = BodyFrames('p/', 'world')
    sec = rng.integers(0, 2**31 - 1, 26)
    nanosec = rng.integers(0, 10**9, 26)
    values = rng.normal(size=(26, 7)) * 1e3
    values[0, 0] = 0.0                      # a zero, where a marker value would never be
    data = frames._template.fill(sec=sec, nanosec=nanosec, transform=values)
    reference = frames._build(sec, nanosec, values)
    assert _deserialize(data, TFMessage) == _round_trip(reference)
    assert len(data) == len(serialize_message(reference))
    with pytest.raises(ConfigError, match='shape'):
        frames._template.fill(sec=sec, nanosec=nanosec, transform=values[:, :6])


def test_a_stamp_outside_the_time_range_is_refused(out):
    geometry = forward_kinematics(np.zeros(31), default_body_shape())
    with pytest.raises(ConfigError, match='stamp'):
        out.BodyFrames().serialize(geometry, -1)
