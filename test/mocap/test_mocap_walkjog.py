"""Subject 35's walks and jogs at 30 Hz (the MATLAB file), and bringing them to 60 Hz."""

import numpy as np
import pytest
from scipy.io import savemat
from scipy.spatial.transform import Rotation

from helpers.mocap_data import cmu_dir, walkjog_file
from hmmapf_ros.body import default_body_shape, forward_kinematics
from hmmapf_ros.errors import ConfigError, MocapFormatError
from hmmapf_ros.mocap.acclaim import read_amc, read_asf
from hmmapf_ros.mocap.dataset import load_motion_dataset
from hmmapf_ros.mocap.walkjog import (
    activity_of, bonedata_order, import_walkjog, JOG_TRIALS, read_walkjog_mat, TEST_TRIALS,
    TRAIN_TRIALS, upsample_poses)


@pytest.fixture(scope='module')
def asf():
    return cmu_dir() / '35' / '35.asf'


@pytest.fixture(scope='module')
def motions(asf):
    return read_walkjog_mat(walkjog_file(), read_asf(asf), asf)


def _markers_mm(a, b, shape):
    return 1000.0 * np.linalg.norm(forward_kinematics(a, shape).markers
                                   - forward_kinematics(b, shape).markers, axis=-1).mean()


def test_every_trial_is_read_and_35_01_equals_its_amc_file_every_4th_frame(asf, motions):
    assert [m.name for m in motions] == list(TRAIN_TRIALS + TEST_TRIALS)
    assert len(motions) == 33 and len(JOG_TRIALS) == 10
    assert activity_of('35_22') == 'jog' and activity_of('35_01') == 'walk'
    jog_seconds = sum(m.n_frames for m in motions if activity_of(m.name) == 'jog') / 30.0
    assert 11.0 < jog_seconds < 14.0           # about 12 s of jogging (the file's README)
    amc = read_amc(cmu_dir() / '35' / '35_01.amc', read_asf(asf),
                   drop_incomplete_last_frame=True)
    first = motions[0]
    np.testing.assert_array_equal(first.frame_numbers[:3], [1, 5, 9])
    for bone, values in first.channels.items():
        np.testing.assert_array_equal(values, amc.channels[bone][::4][:first.n_frames])
    # The AMC files' line order is not the file's: reading in it would scramble the bones.
    assert bonedata_order(asf)[:3] == ('lhipjoint', 'lfemur', 'ltibia')


def test_a_file_that_does_not_match_the_skeleton_is_refused(asf, tmp_path):
    bad = tmp_path / 'bad.mat'
    savemat(bad, {'Y': np.zeros((4, 61)), 'lbls': np.ones((4, 31)),
                  'Ytest': np.zeros((2, 61)), 'lblstest': np.ones((2, 2))})
    with pytest.raises(MocapFormatError, match='62 channels'):
        read_walkjog_mat(bad, read_asf(asf), asf)
    with pytest.raises(MocapFormatError):
        read_walkjog_mat(tmp_path / 'missing.mat', read_asf(asf), asf)


def test_a_walk_at_30_hz_upsampled_gives_back_its_60_hz_frames():
    """The shipped 35_01 at 60 Hz, every other frame dropped and interpolated back."""
    dataset = load_motion_dataset()
    poses = dataset.trials['35_01'].poses
    shape = default_body_shape().with_lengths(dataset.limb_lengths_m('35'))
    up = upsample_poses(poses[::2])
    assert up.shape == (2 * len(poses[::2]) - 1, 31)
    np.testing.assert_allclose(up[::2], poses[::2][:len(up[::2])], atol=1e-9)
    odd = np.arange(1, min(len(up), len(poses)), 2)
    interpolated = _markers_mm(up[odd], poses[odd], shape)
    held = _markers_mm(poses[odd - 1], poses[odd], shape)
    print(f'odd frames: interpolated {interpolated:.2f} mm, previous frame held {held:.1f} mm')
    assert interpolated < 3.0 and held > 5 * interpolated


def test_a_joint_turning_steadily_is_interpolated_on_the_rotation_group():
    """A hip turning at a constant rate about an oblique axis: the midpoint is the rotation
    half-way along, which interpolating the Euler angles does not give."""
    axis = np.array([0.6, 0.3, 0.74])
    axis /= np.linalg.norm(axis)
    poses = np.zeros((3, 31))
    poses[:, 5] = 0.9
    for k, angle in enumerate((0.0, 0.9, 1.8)):
        az, ax, ay = Rotation.from_rotvec(angle * axis).as_euler('ZXY')
        poses[k, [6, 7, 8]] = ax, ay, az
    up = upsample_poses(poses)
    half = up[1, [8, 6, 7]]                       # az, ax, ay of the first midpoint
    truth = Rotation.from_rotvec(0.45 * axis)
    assert (Rotation.from_euler('ZXY', half) * truth.inv()).magnitude() < 1e-9
    euler_mid = 0.5 * (poses[0, [8, 6, 7]] + poses[1, [8, 6, 7]])
    assert (Rotation.from_euler('ZXY', euler_mid) * truth.inv()).magnitude() > 1e-3
    with pytest.raises(ConfigError):
        upsample_poses(poses, factor=0)
    with pytest.raises(ConfigError):
        upsample_poses(poses[:, :30])


def test_a_walk_and_a_jog_are_fitted_and_brought_to_60_hz(asf):
    dataset = import_walkjog(walkjog_file(), asf, trials=['35_01', '35_19'], max_frames=30)
    walk, jog = dataset.trials['35_01'], dataset.trials['35_19']
    assert walk.fps == jog.fps == 60.0 and walk.n_frames == jog.n_frames == 59
    assert np.median(walk.fit_residual_mm) < 5.0 and np.median(jog.fit_residual_mm) < 5.0
    shipped = load_motion_dataset()
    reference = shipped.trials['35_01']
    shape = default_body_shape().with_lengths(shipped.limb_lengths_m('35'))
    error = _markers_mm(walk.poses, reference.poses[:walk.n_frames], shape)
    print(f'35_01 from 30 Hz against the shipped 60 Hz fit: {error:.2f} mm')
    assert error < 6.0
    with pytest.raises(ConfigError):
        import_walkjog(walkjog_file(), asf, trials=['35_01'], fps=45.0)
    with pytest.raises(ConfigError, match='35_99'):
        import_walkjog(walkjog_file(), asf, trials=['35_99'])
