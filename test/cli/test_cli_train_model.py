"""End-to-end test of the train_model command line on a small synthetic dataset file."""

import numpy as np

from helpers.activity_synth import synth_trials
from hmmapf_ros.activity import ActivityModel
from hmmapf_ros.cli.train_model import main
from hmmapf_ros.mocap import dataset as dataset_mod


def _write_dataset(path, rng, subjects=('07', '35', '39'), trials_per_subject=2, n_frames=80):
    trials = {}
    for t in synth_trials(rng, subjects=subjects, trials_per_subject=trials_per_subject,
                          n_frames=n_frames):
        n = t.poses.shape[0]
        trials[t.name] = dataset_mod.MotionTrial(
            name=t.name, subject=t.subject, fps=t.fps, poses=t.poses.astype(np.float32),
            markers=np.zeros((n, 15, 3)), fit_residual_mm=np.zeros((n, 15)),
            bone_names=('root',), bone_starts=np.zeros((n, 1, 3), np.float32),
            bone_ends=np.ones((n, 1, 3), np.float32))
    lengths = {s: np.full(18, 0.3) for s in subjects}
    dataset_mod.save_motion_dataset(path, dataset_mod.MotionDataset(trials=trials,
                                                                    subject_lengths_m=lengths))
    return trials


def test_train_model_end_to_end(rng, tmp_path, capsys):
    data = tmp_path / 'walk.npz'
    trials = _write_dataset(data, rng)
    out = tmp_path / 'model.npz'
    status = main(['--dataset', str(data), '--out', str(out), '--eta', '3', '--n-states', '4',
                   '--max-iter', '4', '--seed', '5'])
    text = capsys.readouterr().out
    assert status == 0
    for needle in ('variance kept', 'log-likelihood per iteration', 'iteration   1',
                   'training time', f'wrote {out}'):
        assert needle in text
    model = ActivityModel.load(out)
    assert model.mode == 'unknown' and model.eta == 3 and model.n_states == 4
    held_out = set(dataset_mod.HELD_OUT_TRIALS)
    expected = tuple(n for n in trials if n not in held_out)
    assert model.provenance.training_trials == expected
    assert model.provenance.seed == 5
    kept = f'{100 * model.subspace.variance_kept:.2f} %'
    assert kept in text


def test_train_model_known_subject_and_selection(rng, tmp_path, capsys):
    data = tmp_path / 'walk.npz'
    _write_dataset(data, rng)
    out = tmp_path / 'known.npz'
    assert main(['--dataset', str(data), '--out', str(out), '--mode', 'known', '--subjects',
                 '35', '--n-states', '3', '--max-iter', '2', '--exclude', '--quiet']) == 0
    model = ActivityModel.load(out)
    assert model.subject == '35'
    assert model.provenance.training_trials == ('35_01', '35_02')
    out2 = tmp_path / 'clipped.npz'
    assert main(['--dataset', str(data), '--out', str(out2), '--n-states', '3',
                 '--max-iter', '2', '--frames-per-subject', '100', '--quiet']) == 0
    assert ActivityModel.load(out2).provenance.training_frames == 3 * 80
    capsys.readouterr()
    # Bad input: a clear message and exit status 2, no file.
    bad = tmp_path / 'bad.npz'
    assert main(['--dataset', str(data), '--out', str(bad), '--mode', 'known']) == 2
    assert 'exactly one subject' in capsys.readouterr().err
    assert main(['--dataset', str(tmp_path / 'none.npz'), '--out', str(bad)]) == 2
    assert main(['--dataset', str(data), '--out', str(bad), '--trials', '99_01']) == 2
    assert not bad.exists()


def test_train_model_refuses_an_unwritable_out_before_training(rng, tmp_path, capsys):
    data = tmp_path / 'walk.npz'
    _write_dataset(data, rng)
    args = ['--dataset', str(data), '--eta', '3', '--n-states', '4', '--max-iter', '4']
    for out, reason in ((tmp_path, 'is a directory'),
                        (tmp_path / 'no' / 'such' / 'model.npz', 'does not exist'),
                        (tmp_path / ('m' * 300 + '.npz'), 'too long')):
        assert main(args + ['--out', str(out)]) == 2
        captured = capsys.readouterr()
        assert reason in captured.err, captured.err
        assert 'training the' not in captured.out       # refused before any work
