"""The shipped CMU walking dataset, the writer/loader round trip and bad files."""

import numpy as np
import pytest

from hmmapf_ros.body import default_body_shape, forward_kinematics, self_intersecting
from hmmapf_ros.errors import ConfigError, ModelFileError
from hmmapf_ros.mocap.dataset import (
    DEFAULT_DATASET_PATH, HELD_OUT_TRIALS, load_motion_dataset, MotionDataset, MotionTrial,
    save_motion_dataset,
)


@pytest.fixture(scope='module')
def shipped():
    return load_motion_dataset()


def test_shipped_file_contents(shipped):
    assert DEFAULT_DATASET_PATH.name == 'cmu_walk.npz'
    assert len(shipped.trials) == 46
    assert shipped.subjects == ('07', '35', '39')
    assert [len(shipped.trials_of(s)) for s in shipped.subjects] == [12, 21, 13]
    assert set(HELD_OUT_TRIALS) <= set(shipped.trials)
    assert 'mocap.cs.cmu.edu' in shipped.acknowledgement
    total = 0
    for name, t in shipped.trials.items():
        n = t.n_frames
        total += n
        assert t.name == name and name.startswith(t.subject + '_')
        assert t.fps == 60.0
        assert t.poses.shape == (n, 31) and t.poses.dtype == np.float64
        assert t.markers.shape == (n, 15, 3) and t.markers.dtype == np.float64
        assert t.fit_residual_mm.shape == (n, 15)
        assert t.bone_starts.shape == t.bone_ends.shape == (n, len(t.bone_names), 3)
        assert t.bone_ends.dtype == np.float32
        for arr in (t.poses, t.markers, t.fit_residual_mm, t.bone_starts, t.bone_ends):
            assert np.all(np.isfinite(arr))
    # ~151 s of walking at 60 Hz (07_12 loses its cut-off last frame)
    assert 9000 < total < 9200


def test_shipped_poses_reproduce_the_ground_truth(shipped):
    """Our model's markers from the stored poses lie within the stated bounds of the CMU joints:
    mean < 4 mm per subject, every frame's mean < 10 mm, every joint < 30 mm."""
    for subject in shipped.subjects:
        shape = default_body_shape().with_lengths(shipped.limb_lengths_m(subject))
        trials = shipped.trials_of(subject)
        poses = np.concatenate([t.poses for t in trials])
        truth = np.concatenate([t.markers for t in trials])
        err_mm = 1000.0 * np.linalg.norm(forward_kinematics(poses, shape).markers - truth,
                                         axis=-1)
        assert err_mm.mean() < 4.0, subject
        assert err_mm.mean(axis=1).max() < 10.0, subject
        assert err_mm.max() < 30.0, subject
        stored = np.concatenate([t.fit_residual_mm for t in trials])
        np.testing.assert_allclose(err_mm, stored, rtol=0, atol=0.05)
        # real walking with the default radii is never flagged as self-intersecting
        assert not self_intersecting(forward_kinematics(poses, shape), shape).any(), subject


def test_shipped_lengths_and_bones(shipped):
    # cmu-mocap.md Sec. 3.2, L2 (left thigh) and L10 (left upper arm), mm
    table = {'07': (391, 280), '35': (418, 286), '39': (387, 261)}
    for subject, (l2, l10) in table.items():
        lengths = 1000.0 * shipped.limb_lengths_m(subject)
        np.testing.assert_allclose(lengths[[2, 10]], [l2, l10], atol=1.5)
    t = shipped.trials['35_01']
    bone_lengths = np.linalg.norm(t.bone_ends - t.bone_starts, axis=-1)
    np.testing.assert_allclose(bone_lengths, np.broadcast_to(bone_lengths[0], bone_lengths.shape),
                               atol=1e-5)
    knee = t.bone_names.index('lfemur')
    np.testing.assert_allclose(t.bone_ends[:, knee], t.markers[:, 9], atol=1e-6)
    with pytest.raises(ConfigError, match='unknown subject'):
        shipped.limb_lengths_m('99')


def _small_dataset(rng):
    n, bones = 5, ('a', 'b')
    ends = rng.normal(size=(n, 2, 3)).astype(np.float32)
    root = rng.normal(size=(n, 3)).astype(np.float32)
    starts = np.stack([root, ends[:, 0]], axis=1)
    trial = MotionTrial(name='01_01', subject='01', fps=60.0, poses=rng.normal(size=(n, 31)),
                        markers=rng.normal(size=(n, 15, 3)),
                        fit_residual_mm=rng.uniform(size=(n, 15)), bone_names=bones,
                        bone_starts=starts, bone_ends=ends)
    return MotionDataset(trials={'01_01': trial}, subject_lengths_m={'01': np.arange(18.0)})


def test_round_trip(tmp_path, rng):
    ds = _small_dataset(rng)
    path = tmp_path / 'd.npz'
    save_motion_dataset(path, ds)
    back = load_motion_dataset(path)
    a, b = ds.trials['01_01'], back.trials['01_01']
    np.testing.assert_allclose(b.poses, a.poses, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(b.markers, a.markers, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(b.bone_starts, a.bone_starts)
    np.testing.assert_array_equal(b.bone_ends, a.bone_ends)
    assert b.bone_names == a.bone_names and b.subject == '01' and b.fps == 60.0
    np.testing.assert_array_equal(back.limb_lengths_m('01'), np.arange(18.0))


def test_bad_files(tmp_path, rng):
    good = tmp_path / 'good.npz'
    save_motion_dataset(good, _small_dataset(rng))
    data = good.read_bytes()
    cut = tmp_path / 'cut.npz'
    cut.write_bytes(data[:len(data) // 2])
    with pytest.raises(ModelFileError, match='truncated or not an .npz'):
        load_motion_dataset(cut)
    text = tmp_path / 'text.npz'
    text.write_text('hello')
    with pytest.raises(ModelFileError, match='truncated or not an .npz'):
        load_motion_dataset(text)
    single = tmp_path / 'single.npy'
    np.save(single, np.zeros(3))
    with pytest.raises(ModelFileError, match='single .npy array'):
        load_motion_dataset(single)
    foreign = tmp_path / 'foreign.npz'
    np.savez(foreign, weights=np.zeros(3))
    with pytest.raises(ModelFileError, match='not a motion dataset'):
        load_motion_dataset(foreign)
    with pytest.raises(ModelFileError, match='does not exist'):
        load_motion_dataset(tmp_path / 'missing.npz')
    with np.load(good) as npz:
        arrays = {k: npz[k] for k in npz.files}
    newer = dict(arrays, version=np.array(99))
    np.savez(tmp_path / 'newer.npz', **newer)
    with pytest.raises(ModelFileError, match='unsupported motion dataset version 99'):
        load_motion_dataset(tmp_path / 'newer.npz')
    lacking = {k: v for k, v in arrays.items() if k != '01_01.markers'}
    np.savez(tmp_path / 'lacking.npz', **lacking)
    with pytest.raises(ModelFileError, match='lacks the array'):
        load_motion_dataset(tmp_path / 'lacking.npz')
    wrong = dict(arrays)
    wrong['01_01.markers'] = np.zeros((4, 15, 3), np.float32)
    np.savez(tmp_path / 'wrong.npz', **wrong)
    with pytest.raises(ModelFileError, match='inconsistent'):
        load_motion_dataset(tmp_path / 'wrong.npz')


def test_trial_validation(rng):
    with pytest.raises(ConfigError, match='markers must have shape'):
        MotionTrial(name='x', subject='x', fps=60.0, poses=np.zeros((3, 31)),
                    markers=np.zeros((2, 15, 3)), fit_residual_mm=np.zeros((3, 15)),
                    bone_names=(), bone_starts=np.zeros((3, 0, 3)), bone_ends=np.zeros((3, 0, 3)))
