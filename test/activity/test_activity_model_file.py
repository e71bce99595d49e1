"""Tests of the activity-model file format (hmmapf_ros.activity.model_file)."""

import io
import zipfile

import numpy as np
import pytest

from helpers.activity_synth import synth_trials
from hmmapf_ros.activity.model_file import _checksum, ActivityModel, FORMAT_VERSION
from hmmapf_ros.activity.training import train_activity_model, TrainingSettings
from hmmapf_ros.errors import ModelFileError


@pytest.fixture
def model(rng):
    trials = synth_trials(rng, subjects=('07', '35'), trials_per_subject=1, n_frames=90)
    return train_activity_model(trials, 'unknown',
                                settings=TrainingSettings(eta=3, n_states=3, max_iter=3))


@pytest.fixture
def saved(model, tmp_path):
    path = tmp_path / 'model.npz'
    model.save(path)
    return path


def _arrays(path):
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def test_round_trip_is_bit_exact(model, saved, tmp_path):
    back = ActivityModel.load(saved)
    a, b = model._arrays(), back._arrays()
    assert sorted(a) == sorted(b)
    for k in a:
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        assert a[k].tobytes() == b[k].tobytes(), k
    assert back.mode == 'unknown' and back.subject is None
    assert back.subspace.subject_ids == ('07', '35')
    assert back.provenance.training_trials == model.provenance.training_trials
    assert back.provenance.settings == model.provenance.settings
    assert back.hmm.reg_covar == model.hmm.reg_covar
    F = np.random.default_rng(0).normal(size=(20, 3))
    np.testing.assert_array_equal(back.hmm.most_likely_state(F), model.hmm.most_likely_state(F))
    # Saving the loaded model again reproduces every member.
    again = tmp_path / 'again.npz'
    back.save(again)
    first, second = _arrays(saved), _arrays(again)
    assert sorted(first) == sorted(second)
    for k in first:
        assert first[k].tobytes() == second[k].tobytes(), k
    assert str(first['checksum']) == _checksum(first)


def test_known_subject_model_round_trip(rng, tmp_path):
    trials = synth_trials(rng, subjects=('39',), trials_per_subject=2, n_frames=60)
    model = train_activity_model(trials, 'known',
                                 settings=TrainingSettings(eta=2, n_states=3, max_iter=2))
    path = tmp_path / 'known.npz'
    model.save(path)
    back = ActivityModel.load(path)
    assert back.mode == 'known' and back.subject == '39'


def test_truncated_files_are_rejected(saved, tmp_path):
    data = saved.read_bytes()
    for n in (0, 10, len(data) // 3, len(data) // 2, len(data) - 30, len(data) - 1):
        bad = tmp_path / f'trunc_{n}.npz'
        bad.write_bytes(data[:n])
        with pytest.raises(ModelFileError):
            ActivityModel.load(bad)


def test_a_flipped_byte_in_any_member_is_rejected(saved, tmp_path):
    data = bytearray(saved.read_bytes())
    with zipfile.ZipFile(saved) as zf:
        infos = zf.infolist()
    assert len(infos) > 20
    for info in infos:
        # The member's data starts after its 30-byte local header, name and extra field.
        name_len = int.from_bytes(data[info.header_offset + 26:info.header_offset + 28],
                                  'little')
        extra_len = int.from_bytes(data[info.header_offset + 28:info.header_offset + 30],
                                   'little')
        start = info.header_offset + 30 + name_len + extra_len
        pos = start + info.compress_size // 2
        bad_bytes = bytearray(data)
        bad_bytes[pos] ^= 0x10
        bad = tmp_path / 'flipped.npz'
        bad.write_bytes(bytes(bad_bytes))
        with pytest.raises(ModelFileError):
            ActivityModel.load(bad)


def test_a_consistent_edit_is_caught_by_the_checksum(saved, tmp_path):
    arrays = _arrays(saved)
    arrays['hmm_means'] = arrays['hmm_means'] + 1e-12   # valid zip, valid values, wrong data
    bad = tmp_path / 'edited.npz'
    np.savez_compressed(bad, **arrays)
    with pytest.raises(ModelFileError, match='checksum'):
        ActivityModel.load(bad)


def test_foreign_and_future_files_are_rejected(saved, tmp_path):
    foreign = tmp_path / 'foreign.npz'
    np.savez(foreign, poses=np.zeros((3, 31)), names=np.array(['a', 'b']))
    with pytest.raises(ModelFileError, match='not an hmmapf_ros activity model'):
        ActivityModel.load(foreign)

    npy = tmp_path / 'array.npy'
    np.save(npy, np.zeros(3))
    with pytest.raises(ModelFileError, match='not an npz'):
        ActivityModel.load(npy)

    text = tmp_path / 'text.npz'
    text.write_text('hello, not a zip')
    with pytest.raises(ModelFileError):
        ActivityModel.load(text)

    with pytest.raises(ModelFileError, match='does not exist'):
        ActivityModel.load(tmp_path / 'missing.npz')

    pickled = tmp_path / 'pickled.npz'
    arrays = _arrays(saved)
    arrays['subspace_subject_ids'] = np.array([{'a': 1}], dtype=object)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    pickled.write_bytes(buf.getvalue())
    with pytest.raises(ModelFileError):
        ActivityModel.load(pickled)

    future = tmp_path / 'future.npz'
    arrays = _arrays(saved)
    arrays['format_version'] = np.array(FORMAT_VERSION + 1, dtype=np.int64)
    arrays['checksum'] = np.array(_checksum(arrays))
    np.savez_compressed(future, **arrays)
    with pytest.raises(ModelFileError, match=f'version {FORMAT_VERSION + 1}.*retrain'):
        ActivityModel.load(future)

    missing = tmp_path / 'missing_key.npz'
    arrays = _arrays(saved)
    del arrays['noise_std']
    np.savez_compressed(missing, **arrays)
    with pytest.raises(ModelFileError, match='noise_std'):
        ActivityModel.load(missing)


def test_inconsistent_contents_are_rejected(saved, tmp_path):
    arrays = _arrays(saved)
    arrays['hmm_transmat'] = arrays['hmm_transmat'] * 2.0     # rows no longer sum to 1
    arrays['checksum'] = np.array(_checksum(arrays))
    bad = tmp_path / 'inconsistent.npz'
    np.savez_compressed(bad, **arrays)
    with pytest.raises(ModelFileError, match='inconsistent'):
        ActivityModel.load(bad)


def test_save_writes_the_exact_path(model, tmp_path):
    path = tmp_path / 'model.bin'
    model.save(path)
    assert path.is_file() and not (tmp_path / 'model.bin.npz').exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ['model.bin']


def test_limits_convert_to_the_body_joint_limits(model):
    limits = model.joint_limits()
    np.testing.assert_array_equal(limits.lower, model.joint_lower)
    np.testing.assert_array_equal(limits.upper, model.joint_upper)
    assert model.noise_covariance.shape == (31, 31)
    np.testing.assert_array_equal(np.diag(model.noise_covariance), model.noise_std ** 2)


def test_a_version_1_file_is_converted_to_heading_frame_noise(saved, tmp_path):
    # Version 1 stored the translation noise per world axis. Its training walks went along
    # the mean heading h: with h = -90 degrees (the shipped walks: along -y) the world's y
    # noise is the forward noise and x the sideways one.
    arrays = _arrays(saved)
    arrays['format_version'] = np.array(1, dtype=np.int64)
    mean_pose = arrays['subspace_mean_pose'].copy()
    mean_pose[2] = -np.pi / 2
    arrays['subspace_mean_pose'] = mean_pose
    world = arrays['noise_std'].copy()
    world[3:6] = [0.007, 0.020, 0.005]
    arrays['noise_std'] = world
    arrays['checksum'] = np.array(_checksum(arrays))
    old = tmp_path / 'version1.npz'
    np.savez_compressed(old, **arrays)
    model = ActivityModel.load(old)
    assert model.format_version_read == 1
    np.testing.assert_allclose(model.noise_std[3:6], [0.020, 0.007, 0.005], rtol=1e-12)
    np.testing.assert_array_equal(model.noise_std[:3], world[:3])
    # at a heading of 30 degrees the variances mix as the diagonal of the turned covariance
    mean_pose[2] = np.deg2rad(30.0)
    arrays['subspace_mean_pose'] = mean_pose
    arrays['checksum'] = np.array(_checksum(arrays))
    np.savez_compressed(old, **arrays)
    forward, left = ActivityModel.load(old).noise_std[3:5]
    assert forward == pytest.approx(np.sqrt(0.75 * 0.007 ** 2 + 0.25 * 0.020 ** 2), rel=1e-12)
    assert left == pytest.approx(np.sqrt(0.25 * 0.007 ** 2 + 0.75 * 0.020 ** 2), rel=1e-12)
    # saving writes the current version
    model.save(tmp_path / 'again.npz')
    assert int(_arrays(tmp_path / 'again.npz')['format_version']) == FORMAT_VERSION
    assert ActivityModel.load(tmp_path / 'again.npz').format_version_read == FORMAT_VERSION


@pytest.mark.parametrize('dof, value, unit', [(3, 1e300, 'm'), (10, 4.0, 'rad'), (5, 2.5, 'm')])
def test_implausible_noise_is_refused_at_load_with_the_reason(saved, tmp_path, dof, value,
                                                              unit):
    arrays = _arrays(saved)
    noise = arrays['noise_std'].copy()
    noise[dof] = value
    arrays['noise_std'] = noise
    arrays['checksum'] = np.array(_checksum(arrays))     # a consistent file, absurd contents
    bad = tmp_path / 'noisy.npz'
    np.savez_compressed(bad, **arrays)
    with pytest.raises(ModelFileError, match=rf'noise_std is implausible.*DOF {dof}: .* {unit}'):
        ActivityModel.load(bad)
