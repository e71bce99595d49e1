"""Tests of the training pipeline: limits, noise P, and train_activity_model."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from helpers.activity_synth import LSHOULDER_RZ, synth_trials
from hmmapf_ros.activity.subspace import wrap_angle
from hmmapf_ros.activity.training import (learn_joint_limits, learn_noise_std,
                                          train_activity_model, TrainingSettings,
                                          walking_segments, within_limits)
from hmmapf_ros.errors import ConfigError

SMALL = TrainingSettings(eta=3, n_states=4, max_iter=5, seed=3)


def test_noise_std_is_half_the_largest_step_within_trials():
    a = np.zeros((5, 31))
    a[:, 7] = [0.0, 0.1, 0.3, 0.35, 0.2]          # largest step 0.2 rad
    a[:, 3] = [0.0, 0.01, 0.02, 0.05, 0.06]       # largest step 0.03 m
    a[:, LSHOULDER_RZ] = np.deg2rad([179.0, -179.0, -178.0, 179.5, 179.0])  # 2.5 deg step
    b = np.full((4, 31), 2.5)                      # far from the end of a: must not count
    b[:, 7] = [2.5, 2.55, 2.5, 2.45]
    std = learn_noise_std([a, b])
    assert std[7] == pytest.approx(0.1, rel=0, abs=1e-12)
    assert std[3] == pytest.approx(0.015, rel=0, abs=1e-12)
    assert std[LSHOULDER_RZ] == pytest.approx(np.deg2rad(2.5) / 2, rel=0, abs=1e-12)
    assert std[0] == 0.0 and std.shape == (31,)


def test_joint_limits_known_answers_and_seam():
    centre = np.zeros(31)
    centre[LSHOULDER_RZ] = np.pi - 0.1
    poses = np.tile(centre, (3, 1))
    poses[:, 7] = [-0.2, 0.1, 0.3]
    poses[:, LSHOULDER_RZ] = wrap_angle(centre[LSHOULDER_RZ] + np.array([-0.3, 0.0, 0.4]))
    poses[:, 2] = [3.0, -3.0, 0.0]
    poses[:, 4] = [10.0, -10.0, 0.0]
    margin = 0.05
    lower, upper = learn_joint_limits(poses, centre, margin)
    assert (lower[7], upper[7]) == pytest.approx((-0.25, 0.35), rel=0, abs=1e-12)
    assert lower[LSHOULDER_RZ] == pytest.approx(np.pi - 0.45, rel=0, abs=1e-12)
    assert upper[LSHOULDER_RZ] == pytest.approx(np.pi + 0.35, rel=0, abs=1e-12)
    for i in (2, 3, 4, 5):
        assert lower[i] == -np.inf and upper[i] == np.inf
    assert np.all(within_limits(poses, lower, upper))
    outside = poses[:1].copy()
    outside[0, LSHOULDER_RZ] = wrap_angle(np.pi + 0.5)   # beyond upper across the seam
    assert not within_limits(outside, lower, upper)[0]
    inside = poses[:1].copy()
    inside[0, LSHOULDER_RZ] = -np.pi + 0.3                # = pi + 0.3 - 2 pi: inside
    assert within_limits(inside, lower, upper)[0]
    from hmmapf_ros import body
    limits = body.JointLimits(lower=lower, upper=upper)
    test_poses = np.concatenate([poses, outside, inside])
    np.testing.assert_array_equal(limits.contains(test_poses),
                                  within_limits(test_poses, lower, upper))


def test_train_unknown_subject_model_on_synthetic_trials(rng):
    trials = synth_trials(rng, subjects=('01', '02', '03'), trials_per_subject=2,
                          n_frames=120)
    seen = []
    model = train_activity_model(trials, 'unknown', settings=SMALL,
                                 callback=lambda i, ll: seen.append((i, ll)))
    assert model.mode == 'unknown' and model.subject is None
    assert model.eta == 3 and model.n_states == 4
    assert model.subspace.subject_ids == ('01', '02', '03')
    p = model.provenance
    assert p.training_trials == tuple(t.name for t in trials)
    assert p.training_frames == 720 and p.n_iter == len(seen) <= 5
    np.testing.assert_array_equal(p.log_likelihood_history, [ll for _, ll in seen])
    assert p.settings['n_states'] == 4 and p.seed == 3
    all_poses = np.concatenate([t.poses for t in trials])
    assert np.all(within_limits(all_poses, model.joint_lower, model.joint_upper))
    np.testing.assert_array_equal(model.noise_std, learn_noise_std([t.poses for t in trials]))
    assert model.noise_fps == 60.0
    # The HMM was trained on each trial projected about its own subject's mean pose.
    feats = [model.subspace.project(t.poses, model.subspace.subject_mean_pose(t.subject))[1]
             for t in trials]
    ll = model.hmm.log_likelihood(np.concatenate(feats), [f.shape[0] for f in feats])
    assert ll == pytest.approx(p.final_log_likelihood, rel=1e-12, abs=0)
    again = train_activity_model(trials, 'unknown', settings=SMALL)
    np.testing.assert_array_equal(again.hmm.means_, model.hmm.means_)


def test_train_known_subject_model(rng):
    trials = synth_trials(rng, subjects=('35',), trials_per_subject=2, n_frames=100)
    model = train_activity_model(trials, 'known', settings=SMALL)
    assert model.mode == 'known' and model.subject == '35'
    np.testing.assert_array_equal(model.subspace.mean_pose,
                                  model.subspace.subject_mean_pose('35'))


def test_training_input_is_validated(rng):
    trials = synth_trials(rng, subjects=('01', '02'), trials_per_subject=1, n_frames=60)
    with pytest.raises(ConfigError, match='one subject'):
        train_activity_model(trials, 'known', settings=SMALL)
    with pytest.raises(ConfigError, match='subjects'):
        train_activity_model(trials, 'known', subject='01', settings=SMALL)
    with pytest.raises(ConfigError, match='mode'):
        train_activity_model(trials, 'walk', settings=SMALL)
    odd = trials + [SimpleNamespace(name='03_01', subject='03', fps=120.0,
                                    poses=trials[0].poses)]
    with pytest.raises(ConfigError, match='frame rate'):
        train_activity_model(odd, 'unknown', settings=SMALL)
    with pytest.raises(ConfigError, match='unique'):
        train_activity_model(trials + trials[:1], 'unknown', settings=SMALL)
    for bad in (dict(eta=0), dict(eta=23), dict(n_states=0), dict(tol=-1.0),
                dict(limit_margin_rad=float('nan')), dict(seed=-1), dict(max_iter=2.0)):
        with pytest.raises(ConfigError):
            TrainingSettings(**bad)


def test_the_learned_noise_does_not_depend_on_the_walks_direction(rng):
    from hmmapf_ros.activity.training import learn_noise_std
    from hmmapf_ros.body.ground_plane import move_poses
    trials = synth_trials(rng, subjects=('07',), trials_per_subject=2, n_frames=120)
    poses = [np.asarray(t.poses) for t in trials]
    for p in poses:   # walk forward along the heading at 1.2 m/s (60 Hz)
        heading = p[:, 2]
        steps = 0.02 * np.stack([np.cos(heading), np.sin(heading)], axis=1)
        p[:, 3:5] = np.cumsum(steps, axis=0)
    noise = learn_noise_std(poses)
    for yaw in (np.pi / 2, -2.0, 0.3):
        turned = learn_noise_std([move_poses(p, yaw, (4.0, -1.0)) for p in poses])
        np.testing.assert_allclose(turned, noise, rtol=1e-9, atol=1e-12)
    # forward is the 20 mm step; sideways only what the heading's wobble makes of it
    assert noise[3] == pytest.approx(0.01, rel=1e-3)
    assert noise[4] < 0.5 * noise[3]


def test_walking_segments_drop_a_stand_in_the_middle():
    fps = 60.0
    poses = np.zeros((300, 31))
    speed = np.r_[np.full(100, 1.2), np.zeros(100), np.full(100, 1.2)]   # walk, stand, walk
    poses[:, 4] = -np.cumsum(speed) / fps                                # along -y
    segments = walking_segments(poses, fps, 0.3, 0.5)
    assert len(segments) == 2
    (a0, a1), (b0, b1) = segments
    assert a0 == 0 and b1 == 300
    # The 0.5 s average is 0.3 m/s a quarter of the window into the stand (7-8 frames).
    assert 105 <= a1 <= 110 and 190 <= b0 <= 195
    assert walking_segments(poses, fps, 0.0) == [(0, 300)]
    assert walking_segments(np.zeros((50, 31)), fps, 0.3) == []


def test_training_without_standing_frames_splits_the_trials(rng):
    trials = synth_trials(rng, subjects=('35',), trials_per_subject=2, n_frames=120)
    for t in trials:                         # walking at 1.2 m/s along +x ...
        t.poses[:, 3] = np.arange(120) * 0.02
    trials[0].poses[40:80, 3] = trials[0].poses[40, 3]     # ... but the first stands a while
    settings = TrainingSettings(eta=3, n_states=4, max_iter=3, seed=3,
                                min_walking_speed_m_s=0.3)
    model = train_activity_model(trials, 'known', settings=settings)
    names = model.provenance.training_trials
    assert len(names) == 3 and names[2] == trials[1].name      # the second is kept whole
    assert names[0].startswith(f'{trials[0].name}[0:') and names[1].endswith(':120]')
    # 40 standing frames; the 0.5 s average reads as standing the 25 or so far enough inside.
    assert 240 - 30 <= model.provenance.training_frames <= 240 - 10
    whole = train_activity_model(trials, 'known', settings=replace(settings,
                                                                   min_walking_speed_m_s=0.0))
    assert whole.provenance.training_frames == 240
    with pytest.raises(ConfigError, match='no walking frames'):
        train_activity_model(trials, 'known', settings=replace(settings,
                                                               min_walking_speed_m_s=50.0))
