"""Joint limits and self-intersection."""

import numpy as np
import pytest

from hmmapf_ros.body import (
    default_body_shape, DOF_NAMES, forward_kinematics, JointLimits, N_DOF, self_intersecting,
)
from hmmapf_ros.errors import ConfigError

from test_body_kinematics import walking_pose

D = {name: i for i, name in enumerate(DOF_NAMES)}


def test_unbounded_accepts_everything(rng):
    q = rng.uniform(-10, 10, size=(50, N_DOF))
    assert JointLimits.unbounded().contains(q).all()


def test_contains_plain_and_wrapped():
    lower = np.full(N_DOF, -np.inf)
    upper = np.full(N_DOF, np.inf)
    lower[D['lknee_ry']], upper[D['lknee_ry']] = -2.0, 0.1
    # a range across the +-pi seam: 150 deg .. 210 deg
    lower[D['lshoulder_rz']], upper[D['lshoulder_rz']] = np.radians(150), np.radians(210)
    lower[D['pelvis_tz']], upper[D['pelvis_tz']] = 0.5, 1.2
    lim = JointLimits(lower=lower, upper=upper)
    q = np.zeros((6, N_DOF))
    q[:, D['pelvis_tz']] = 1.0
    q[:, D['lshoulder_rz']] = np.pi
    q[1, D['lknee_ry']] = 0.2                       # knee over-extended
    q[2, D['lshoulder_rz']] = -np.radians(170)      # = 190 deg: inside
    q[3, D['lshoulder_rz']] = np.radians(140)       # outside
    q[4, D['pelvis_tz']] = 1.3                      # translation outside
    q[5, D['lknee_ry']] = -2.0                      # on the bound: inside
    np.testing.assert_array_equal(lim.contains(q), [True, False, True, False, False, True])
    assert lim.contains(q[0]).shape == (1,)


def test_from_poses_contains_its_training_data(rng):
    q = rng.normal(0.0, 0.3, size=(200, N_DOF))
    q[:, D['lshoulder_rz']] = np.pi + rng.normal(0.0, 0.2, 200)   # straddles the seam
    q[:, D['lshoulder_rz']] = np.angle(np.exp(1j * q[:, D['lshoulder_rz']]))
    lim = JointLimits.from_poses(q, margin_rad=1e-9, margin_m=1e-9)
    assert lim.contains(q).all()
    width = lim.upper[D['lshoulder_rz']] - lim.lower[D['lshoulder_rz']]
    assert width < 2.0                       # a narrow arc, not the whole circle
    out = q[:1].copy()
    out[0, D['lshoulder_rz']] = 0.0
    assert not lim.contains(out)[0]


def test_limits_validation():
    with pytest.raises(ConfigError, match=r'lower\[3\]'):
        lo = np.zeros(N_DOF)
        hi = np.ones(N_DOF)
        lo[3] = 2.0
        JointLimits(lower=lo, upper=hi)
    with pytest.raises(ConfigError, match='shape'):
        JointLimits(lower=np.zeros(30), upper=np.ones(30))
    with pytest.raises(ConfigError, match='NaN'):
        JointLimits(lower=np.full(N_DOF, np.nan), upper=np.ones(N_DOF))
    with pytest.raises(ConfigError, match='margins'):
        JointLimits.from_poses(np.zeros((2, N_DOF)), margin_rad=-1.0)


def test_walking_pose_is_not_self_intersecting(rng):
    shape = default_body_shape()
    q = np.tile(walking_pose(), (20, 1))
    q[:, [0, 1, 2]] = rng.uniform(-np.pi, np.pi, size=(20, 3))   # any global orientation
    q[:, 3:6] = rng.normal(0.0, 3.0, size=(20, 3))
    assert not self_intersecting(forward_kinematics(q, shape), shape).any()


def test_forearm_into_torso_is_flagged():
    shape = default_body_shape()
    base = walking_pose()
    q = np.tile(base, (4, 1))
    # 0: left forearm folded across the belly; 1: right one; 2: both untouched
    q[0, D['lshoulder_rx']] = np.radians(0.0)
    q[0, D['lshoulder_rz']] = np.pi + np.radians(90.0)
    q[0, D['lelbow_ry']] = np.radians(100.0)
    q[1, D['rshoulder_rz']] = np.radians(-90.0)
    q[1, D['relbow_ry']] = np.radians(100.0)
    # 3: calves crossed: left hip adducted so the left calf passes through the right one
    q[3, D['lhip_rx']] = np.radians(-25.0)
    q[3, D['lhip_ry']] = 0.0
    q[3, D['lknee_ry']] = 0.0
    q[3, D['rhip_ry']] = 0.0
    q[3, D['rknee_ry']] = 0.0
    g = forward_kinematics(q, shape)
    flags = self_intersecting(g, shape)
    np.testing.assert_array_equal(flags, [True, True, False, True])
