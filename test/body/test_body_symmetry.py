"""The left-right mirror of a pose reflects its markers in the body's sagittal plane."""

import numpy as np
import pytest

from hmmapf_ros.body import default_body_shape, forward_kinematics, MARKER_NAMES
from hmmapf_ros.body.symmetry import mirror_pose

#: Each marker's mirror image: left <-> right, the midline markers themselves.
_MIRRORED = [MARKER_NAMES.index(n.replace('left_', 'RIGHT_').replace('right_', 'left_')
                                .replace('RIGHT_', 'right_')) for n in MARKER_NAMES]


def _walking_like_poses(rng, n):
    poses = np.zeros((n, 31))
    poses[:, 5] = 0.95
    poses[:, 6:28] = rng.normal(0.0, 0.35, (n, 22))
    return poses


def _reflect_in_body_plane(markers, poses):
    """Reflect markers (n, 15, 3) in the vertical plane through each pelvis along its heading."""
    out = np.empty_like(markers)
    for i, (m, pose) in enumerate(zip(markers, poses)):
        lateral = np.array([-np.sin(pose[2]), np.cos(pose[2]), 0.0])
        d = (m - pose[3:6]) @ lateral
        out[i] = (m - 2.0 * d[:, None] * lateral)[_MIRRORED]
    return out


@pytest.mark.parametrize('heading_deg', [0.0, 37.0, -120.0])
def test_the_mirrored_pose_has_the_reflected_markers(heading_deg):
    rng = np.random.default_rng(3)
    poses = _walking_like_poses(rng, 20)
    poses[:, 2] = np.deg2rad(heading_deg)
    poses[:, 3:5] = rng.uniform(-2.0, 2.0, (20, 2))
    shape = default_body_shape()
    mirrored = forward_kinematics(mirror_pose(poses), shape).markers
    reflected = _reflect_in_body_plane(forward_kinematics(poses, shape).markers, poses)
    # The shipped shape is not exactly symmetric (its left and right limbs differ by a few mm,
    # and so do the CMU bone directions): within 2 cm,
    # where a wrong sign on any one angle moves a marker by decimetres.
    assert np.abs(mirrored - reflected).max() < 0.02
    assert np.median(np.linalg.norm(mirrored - reflected, axis=2)) < 0.01


def test_mirroring_twice_gives_the_pose_back_and_keeps_the_global_pose_and_head():
    rng = np.random.default_rng(4)
    poses = _walking_like_poses(rng, 10)
    poses[:, [0, 1, 2, 3, 4, 28, 29, 30]] = rng.normal(0.0, 0.5, (10, 8))
    once = mirror_pose(poses)
    np.testing.assert_array_equal(mirror_pose(once), poses)
    np.testing.assert_array_equal(once[:, [0, 1, 2, 3, 4, 5, 28, 29, 30]],
                                  poses[:, [0, 1, 2, 3, 4, 5, 28, 29, 30]])
    assert not np.allclose(once, poses)
