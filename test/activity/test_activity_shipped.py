"""The shipped activity models load, exclude the held-out trials and match the shipped data."""

import numpy as np
import pytest

from hmmapf_ros.activity import ActivityModel, within_limits
from hmmapf_ros.mocap.dataset import HELD_OUT_TRIALS, load_motion_dataset
from helpers.paths import REPO

DATA = REPO / 'hmmapf_ros' / 'data'
MODELS = {
    'walk_unknown.npz': ('unknown', None, ('07', '35', '39')),
    'walk_known_07.npz': ('known', '07', ('07',)),
    'walk_known_35.npz': ('known', '35', ('35',)),
    'walk_known_39.npz': ('known', '39', ('39',)),
    'walk_unknown_except_07.npz': ('unknown', None, ('35', '39')),
    'walk_unknown_except_35.npz': ('unknown', None, ('07', '39')),
    'walk_unknown_except_39.npz': ('unknown', None, ('07', '35')),
}


@pytest.fixture(scope='module')
def dataset():
    return load_motion_dataset()


@pytest.mark.parametrize('name', sorted(MODELS))
def test_shipped_model(name, dataset):
    mode, subject, subjects = MODELS[name]
    model = ActivityModel.load(DATA / name)
    assert (model.mode, model.subject, model.subspace.subject_ids) == (mode, subject, subjects)
    assert model.eta == 4 and model.n_states == 30 and model.noise_fps == 60.0
    trials = model.provenance.training_trials
    assert not set(trials) & set(HELD_OUT_TRIALS)
    expected = [t.name for s in subjects for t in dataset.trials_of(s)
                if t.name not in HELD_OUT_TRIALS]
    assert sorted(trials) == sorted(expected)
    # The stored HMM reproduces its recorded log-likelihood on the shipped data.
    sp = model.subspace
    feats = [sp.project(dataset.trials[n].poses,
                        sp.subject_mean_pose(dataset.trials[n].subject))[1] for n in trials]
    ll = model.hmm.log_likelihood(np.concatenate(feats), [len(f) for f in feats])
    assert ll == pytest.approx(model.provenance.final_log_likelihood, rel=1e-9, abs=0)
    assert 0.85 < sp.variance_kept < 1.0
    poses = np.concatenate([dataset.trials[n].poses for n in trials])
    assert np.all(within_limits(poses, model.joint_lower, model.joint_upper))
    assert np.all(np.isinf(model.joint_lower[[2, 3, 4, 5]]))
