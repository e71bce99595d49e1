"""The transform tree the tracker reads camera extrinsics from (/tf_static, /tf)."""

import numpy as np
import pytest

from hmmapf_ros.camera import matrix_to_quaternion
from hmmapf_ros.camera.transforms import TransformTree
from hmmapf_ros.errors import CalibrationError


def _random_rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_lookups_compose_chains_in_either_direction(rng):
    # world -> rig -> cam0_optical, and world -> mount -> cam1_optical
    poses = {('world', 'rig'): (_random_rotation(rng), rng.normal(size=3)),
             ('rig', 'cam0_optical'): (_random_rotation(rng), rng.normal(size=3)),
             ('world', 'mount'): (_random_rotation(rng), rng.normal(size=3)),
             ('mount', 'cam1_optical'): (_random_rotation(rng), rng.normal(size=3))}
    tree = TransformTree()
    for (parent, child), (R, t) in poses.items():
        tree.set(parent, child, t, matrix_to_quaternion(R))
    point = rng.normal(size=3)
    R_wr, t_wr = poses[('world', 'rig')]
    R_rc, t_rc = poses[('rig', 'cam0_optical')]
    expected = R_wr @ (R_rc @ point + t_rc) + t_wr           # cam0 point in world, by hand
    R, t = tree.lookup('world', 'cam0_optical')
    np.testing.assert_allclose(R @ point + t, expected, atol=1e-12)
    R_back, t_back = tree.lookup('cam0_optical', 'world')     # the inverse
    np.testing.assert_allclose(R_back @ expected + t_back, point, atol=1e-12)
    # across branches: cam1 in cam0 = (cam0 in world)^-1 (cam1 in world)
    R0, t0 = tree.lookup('world', 'cam0_optical')
    R1, t1 = tree.lookup('world', 'cam1_optical')
    R01, t01 = tree.lookup('cam0_optical', 'cam1_optical')
    np.testing.assert_allclose(R0 @ (R01 @ point + t01) + t0, R1 @ point + t1, atol=1e-12)
    assert tree.lookup('/world', 'world')[1].tolist() == [0.0, 0.0, 0.0]
    assert tree.frames() == {'world', 'rig', 'mount', 'cam0_optical', 'cam1_optical'}


def test_the_latest_transform_wins_and_bad_ones_are_refused(rng):
    tree = TransformTree()
    tree.set('world', 'cam', [1.0, 0.0, 0.0], [0, 0, 0, 1])
    tree.set('world', 'cam', [2.0, 0.0, 0.0], [0, 0, 0, 1])
    np.testing.assert_array_equal(tree.lookup('world', 'cam')[1], [2.0, 0.0, 0.0])
    with pytest.raises(CalibrationError, match='no transform'):
        tree.lookup('world', 'elsewhere')
    with pytest.raises(CalibrationError, match='unit quaternion'):
        tree.set('world', 'x', [0, 0, 0], [0, 0, 0, 2])
    with pytest.raises(CalibrationError, match='finite'):
        tree.set('world', 'x', [np.nan, 0, 0], [0, 0, 0, 1])
    with pytest.raises(CalibrationError, match='two different frames'):
        tree.set('world', 'world', [0, 0, 0], [0, 0, 0, 1])
    tree.set('cam', 'world_again', [0, 0, 0], [0, 0, 0, 1])
    tree.set('world_again', 'world', [0, 0, 0], [0, 0, 0, 1])     # a loop
    with pytest.raises(CalibrationError, match='loop'):
        tree.lookup('world', 'cam')


def test_only_transforms_that_can_move_a_camera_are_wanted(rng):
    tree = TransformTree()
    unit = [0.0, 0.0, 0.0, 1.0]
    wanted = tree.wanted({'cam0_optical'})
    # nothing known yet: every frame may link the camera to the world
    assert wanted('odom') and wanted('cam0_optical') and wanted('left/head')
    for parent, child in (('world', 'odom'), ('odom', 'base'), ('base', 'cam0_optical'),
                          ('world', 'left/head'), ('base', 'wheel')):
        tree.set(parent, child, rng.normal(size=3), unit)
    wanted = tree.wanted({'cam0_optical'})
    assert all(wanted(f) for f in ('cam0_optical', 'base', 'odom', '/odom'))
    assert not wanted('left/head') and not wanted('wheel')      # known, moves no camera
    assert wanted('cam1_optical')                                # new: may be a camera's
    tree.set('world', 'wheel', rng.normal(size=3), unit)        # base re-hung under wheel
    tree.set('wheel', 'base', rng.normal(size=3), unit)
    wanted = tree.wanted({'cam0_optical'})
    assert wanted('wheel') and not wanted('odom')
    tree.set('base', 'wheel', rng.normal(size=3), unit)         # a loop: all let through
    assert tree.wanted({'cam0_optical'})('odom')
