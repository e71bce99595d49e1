"""Known answers for the absolute, optimistic and weighted relative errors."""

import numpy as np
import pytest

from hmmapf_ros.errors import ConfigError
from hmmapf_ros.evaluation.errors import (
    absolute_error_mm, optimistic_error_mm, PELVIS, relative_error_mm,
    weighted_relative_error_mm)


def test_absolute_error_known_answer(rng):
    truth = rng.normal(size=(15, 3))
    offsets = np.zeros((15, 3))
    offsets[:, 0] = np.arange(15) * 0.001          # marker i is i mm off along x
    assert absolute_error_mm(truth + offsets, truth) == pytest.approx(7.0)
    assert absolute_error_mm(truth, truth) == 0.0


def test_optimistic_error_is_the_best_particle(rng):
    truth = rng.normal(size=(15, 3))
    particles = truth + np.array([0.05, 0.01, 0.03])[:, None, None] * np.array([1.0, 0, 0])
    assert optimistic_error_mm(particles, truth) == pytest.approx(10.0)


def test_relative_error_ignores_a_global_shift_but_not_a_pose_change(rng):
    truth = rng.normal(size=(15, 3))
    shifted = truth + np.array([0.3, -1.0, 0.2])
    assert relative_error_mm(shifted, truth) == pytest.approx(0.0, abs=1e-9)
    bent = shifted.copy()
    bent[PELVIS + 1] += [0.014, 0.0, 0.0]           # one of the 14 others moves 14 mm
    assert relative_error_mm(bent, truth) == pytest.approx(1.0)


def test_weighted_relative_error_weights_the_particles(rng):
    truth = rng.normal(size=(15, 3))
    good = truth + 5.0                               # pelvis-aligned error 0
    bad = truth.copy()
    bad[np.arange(15) != PELVIS] += [0.0, 0.0, 0.1]  # 100 mm on every other marker
    particles = np.stack([good, bad, bad])
    assert weighted_relative_error_mm(particles, [0.5, 0.25, 0.25], truth) == \
        pytest.approx(50.0)
    assert weighted_relative_error_mm(particles, [2.0, 1.0, 1.0], truth) == pytest.approx(50.0)
    with pytest.raises(ConfigError):
        weighted_relative_error_mm(particles, [1.0, 1.0], truth)


def test_legs_the_other_way_round_are_told_and_legs_together_are_not():
    from hmmapf_ros.body import default_body_shape, forward_kinematics, MARKER_NAMES
    from hmmapf_ros.body.symmetry import mirror_pose
    from hmmapf_ros.evaluation.errors import legs_swapped
    pose = np.zeros(31)
    pose[5] = 0.95
    pose[7], pose[11] = 0.5, -0.4             # one thigh forward, the other back (hip ry)
    shape = default_body_shape()
    truth = forward_kinematics(pose[None], shape).markers[0]
    mirrored = forward_kinematics(mirror_pose(pose)[None], shape).markers[0]
    assert not legs_swapped(truth, truth)
    assert legs_swapped(mirrored, truth)
    traded = truth.copy()
    left = [MARKER_NAMES.index(n) for n in ('left_hip', 'left_knee', 'left_ankle')]
    right = [MARKER_NAMES.index(n) for n in ('right_hip', 'right_knee', 'right_ankle')]
    traded[left + right] = truth[right + left]
    np.testing.assert_array_equal(legs_swapped(np.stack([truth, traded]), truth),
                                  [False, True])
    standing = np.zeros(31)
    standing[5] = 0.95
    still = forward_kinematics(standing[None], shape).markers[0]
    assert not legs_swapped(forward_kinematics(mirror_pose(standing)[None], shape).markers[0],
                            still)
