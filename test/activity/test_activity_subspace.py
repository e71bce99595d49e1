"""Tests of the PCA subspace (Eqs. 1-3), hmmapf_ros.activity.subspace."""

import numpy as np
import pytest

from helpers.activity_synth import LSHOULDER_RZ, synth_trials
from hmmapf_ros.activity import subspace as sub
from hmmapf_ros.activity.subspace import (circular_mean, fit_subspace, join_state, PcaSubspace,
                                          pose_mean, split_state, wrap_angle)
from hmmapf_ros.errors import ConfigError


def _by_subject(trials):
    out = {}
    for t in trials:
        out.setdefault(t.subject, []).append(t.poses)
    return out


def test_pose_layout_is_the_papers():
    # Eq. 3: omega' = global rotation and translation (0-5) and the head (28-30).
    assert sub.FREE_DOF_INDICES == (0, 1, 2, 3, 4, 5, 28, 29, 30)
    assert sub.LEARNED_DOF_INDICES == tuple(range(6, 28))
    assert sub.N_LEARNED == 22 and sub.N_DOF == 31
    assert sub.TRANSLATION_DOF_INDICES == (3, 4, 5) and sub.HEADING_DOF_INDEX == 2


def test_wrap_angle_known_answers():
    a = np.array([0.0, np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 0.5 + 2 * np.pi, -0.5 - 4 * np.pi,
                  np.pi + 1e-9, -np.pi + 1e-9])
    expected = np.array([0.0, np.pi, np.pi, np.pi, np.pi, 0.5, -0.5, -np.pi + 1e-9,
                         -np.pi + 1e-9])
    np.testing.assert_allclose(wrap_angle(a), expected, rtol=0, atol=1e-12)
    w = wrap_angle(np.linspace(-20, 20, 1001))
    assert np.all(w > -np.pi) and np.all(w <= np.pi)


def test_circular_mean_and_difference_across_the_pi_seam():
    deg = np.deg2rad
    angles = deg(np.array([179.0, -179.0, 178.0, -178.0]))
    np.testing.assert_allclose(abs(circular_mean(angles)), np.pi, rtol=0, atol=1e-12)
    poses = np.zeros((4, 31))
    poses[:, LSHOULDER_RZ] = angles
    poses[:, 3] = [1.0, 2.0, 3.0, 4.0]  # translation: arithmetic mean
    mean = pose_mean(poses)
    assert mean[3] == pytest.approx(2.5, rel=0, abs=1e-12)
    sp = fit_subspace({'01': poses}, eta=1)
    eps = sp.epsilon(poses)[:, sub.LEARNED_DOF_INDICES.index(LSHOULDER_RZ)]
    # Differences are +-1 and +-2 degrees, not +-358.
    np.testing.assert_allclose(np.sort(np.abs(eps)), deg([1.0, 1.0, 2.0, 2.0]), rtol=0,
                               atol=1e-12)


def test_pca_keeps_the_stated_variance_of_the_training_data(rng):
    trials = synth_trials(rng)
    by_subject = _by_subject(trials)
    for eta in (1, 4, 8):
        sp = fit_subspace(by_subject, eta=eta)
        eps = np.concatenate([sp.epsilon(np.concatenate(p), sp.subject_mean_pose(s))
                              for s, p in sorted(by_subject.items())])
        centred = eps - sp.epsilon_mean
        f = centred @ sp.components
        resid = centred - f @ sp.components.T
        kept = 1.0 - (resid ** 2).sum() / (centred ** 2).sum()
        assert kept == pytest.approx(sp.variance_kept, rel=1e-10, abs=0)
        # The eigenvalues are those of the sample covariance S of E.
        np.testing.assert_allclose(sp.eigenvalues, np.linalg.eigvalsh(np.cov(eps.T))[::-1],
                                   rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(sp.components.T @ sp.components, np.eye(eta), rtol=0,
                                   atol=1e-12)
        # Eq. 2 through project() gives the same features.
        free, f_proj = sp.project(by_subject['01'][0], sp.subject_mean_pose('01'))
        np.testing.assert_allclose(f_proj, f[:by_subject['01'][0].shape[0]], rtol=0,
                                   atol=1e-12)
    assert fit_subspace(by_subject, eta=8).variance_kept > fit_subspace(by_subject,
                                                                        eta=4).variance_kept


def test_exact_low_rank_data_is_reconstructed_exactly(rng):
    n, rank = 300, 3
    basis = np.linalg.qr(rng.normal(size=(22, rank)))[0]
    mean = rng.uniform(-np.pi, np.pi, 31)
    mean[LSHOULDER_RZ] = np.pi - 0.01
    poses = np.tile(mean, (n, 1))
    poses[:, sub.LEARNED_DOF_INDICES] += rng.normal(size=(n, rank)) * 0.2 @ basis.T
    poses[:, sub.FREE_DOF_INDICES] = rng.normal(size=(n, 9))
    poses = np.where(np.isin(np.arange(31), (3, 4, 5)), poses, wrap_angle(poses))
    sp = fit_subspace({'07': poses}, eta=rank)
    assert sp.variance_kept == pytest.approx(1.0, rel=0, abs=1e-12)
    free, f = sp.project(poses)
    back = sp.reconstruct(free, f)
    np.testing.assert_array_equal(back[:, sub.FREE_DOF_INDICES], poses[:, sub.FREE_DOF_INDICES])
    # Learned angles come back continuous about the mean: equal modulo 2 pi.
    np.testing.assert_allclose(wrap_angle(back - poses), 0.0, rtol=0, atol=1e-10)
    # The shoulder twist stays near the mean instead of jumping to -pi.
    assert np.all(np.abs(back[:, LSHOULDER_RZ] - sp.mean_pose[LSHOULDER_RZ]) < np.pi)
    # Eq. 3: x = omega' || f and back.
    x = sp.to_state(poses)
    assert x.shape == (n, 9 + rank)
    np.testing.assert_array_equal(x[:, :9], free)
    np.testing.assert_array_equal(sp.from_state(x), back)
    f2, g2 = split_state(join_state(free, f))
    np.testing.assert_array_equal(f2, free)
    np.testing.assert_array_equal(g2, f)


def test_known_and_unknown_subject_mean_poses(rng):
    trials = synth_trials(rng, subjects=('07', '35', '39'), trials_per_subject=1)
    by_subject = _by_subject(trials)
    unknown = fit_subspace(by_subject, eta=4)
    assert unknown.subject_ids == ('07', '35', '39')
    for s in unknown.subject_ids:
        np.testing.assert_allclose(unknown.subject_mean_pose(s),
                                   pose_mean(np.concatenate(by_subject[s])), rtol=0, atol=1e-12)
    means = unknown.subject_mean_poses
    np.testing.assert_allclose(unknown.mean_pose, pose_mean(means), rtol=0, atol=1e-12)
    # The averaged shoulder twist is on the seam, not near 0 (a plain mean would give ~0).
    assert abs(abs(unknown.mean_pose[LSHOULDER_RZ]) - np.pi) < 0.2
    known = fit_subspace({'35': by_subject['35']}, eta=4)
    np.testing.assert_array_equal(known.mean_pose, known.subject_mean_pose('35'))
    with pytest.raises(ConfigError, match='not one of'):
        known.subject_mean_pose('07')


def test_projection_is_vectorised_and_validated(rng):
    sp = fit_subspace(_by_subject(synth_trials(rng)), eta=4)
    poses = synth_trials(rng, subjects=('09',), trials_per_subject=1, n_frames=50)[0].poses
    free, f = sp.project(poses)
    for i in (0, 17, 49):
        fi, gi = sp.project(poses[i])
        np.testing.assert_allclose(gi[0], f[i], rtol=0, atol=1e-13)
        np.testing.assert_array_equal(fi[0], free[i])
    with pytest.raises(ConfigError, match=r'shape \(n, 31\)'):
        sp.project(np.zeros((3, 30)))
    with pytest.raises(ConfigError, match='same number of rows'):
        sp.reconstruct(np.zeros((2, 9)), np.zeros((3, 4)))
    with pytest.raises(ConfigError, match='eta'):
        fit_subspace({'01': poses}, eta=0)
    with pytest.raises(ConfigError):
        PcaSubspace(subject_ids=('01',), subject_mean_poses=np.zeros((1, 31)),
                    mean_pose=np.zeros(31), epsilon_mean=np.zeros(22),
                    components=np.zeros((22, 4)), eigenvalues=np.arange(22.0))
    assert not sp.components.flags.writeable
