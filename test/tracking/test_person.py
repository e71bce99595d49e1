"""Tracking a person the model never saw: the walk's direction, the mean pose, left and right.

Render-and-recover tests on cone renderings of the held-out trial 07_01 (two cameras). Each
mechanism is tested with it switched on and off, so that a test fails when it stops working.
"""

import numpy as np
import pytest

from helpers.cone_scenes import ConeScene, marker_error_mm, shipped_model
from hmmapf_ros.activity.subspace import LEARNED_DOF_INDICES
from hmmapf_ros.body import DOF_NAMES
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.tracking import Tracker, TrackerSettings
from hmmapf_ros.tracking.adaptation import AdaptationSettings, BODY_PART_GROUPS
from hmmapf_ros.tracking.status import TrackStatus

LEARNED = list(LEARNED_DOF_INDICES)


@pytest.fixture(scope='module')
def unknown_model():
    return shipped_model()


@pytest.fixture(scope='module')
def scene():
    return ConeScene('07_01', n_frames=60, n_cameras=2)


def _heading_error_deg(estimate, truth_pose):
    return abs(np.degrees(np.angle(np.exp(1j * (estimate.mean_pose[2] - truth_pose[2])))))


def _track_from(model, scene, settings, seed, start):
    tracker = Tracker(model, scene.shape, settings, np.random.default_rng(seed))
    headings, errors = [], []
    for i, evidence in enumerate(scene.evidence):
        result = tracker.process(evidence, initial_pose=start if i == 0 else None)
        headings.append(_heading_error_deg(result.estimate, scene.poses[i]))
        errors.append(marker_error_mm(result.estimate.mean_markers, scene.true_markers[i]))
    return tracker, np.array(headings), np.array(errors)


def _facing_backwards(scene):
    start = scene.poses[0].copy()
    start[2] += np.pi
    return start


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_a_walker_started_facing_backwards_is_turned_to_face_the_walk(unknown_model, scene,
                                                                      seed):
    """Once the walk's direction is known (10 frames) the particles are seeded facing it."""
    tracker, headings, _ = _track_from(unknown_model, scene, TrackerSettings(), seed,
                                       _facing_backwards(scene))
    assert tracker.reorientations >= 1
    assert headings[12:20].max() < 25.0
    # Without it the walking-direction prior alone turns the body, but far more slowly.
    _, slow, _ = _track_from(unknown_model, scene, TrackerSettings(reorient_after_deg=180.0),
                             seed, _facing_backwards(scene))
    assert slow[12:20].max() > 90.0


@pytest.mark.parametrize('seed', [0, 1])
def test_the_walking_direction_prior_turns_a_body_that_backs_the_walk(unknown_model, scene,
                                                                       seed):
    """Without re-seeding, only the prior (travel_heading_weight) brings the heading round.

    The mean-pose adaptation is off here, so that the prior is all that differs.
    """
    off = AdaptationSettings(mode='off')
    settings = TrackerSettings(reorient_after_deg=180.0, adaptation=off)
    _, headings, errors = _track_from(unknown_model, scene, settings, seed,
                                      _facing_backwards(scene))
    assert headings[30:].max() < 20.0
    assert errors[30:].mean() < 60.0
    _, without, _ = _track_from(unknown_model, scene,
                                TrackerSettings(reorient_after_deg=180.0,
                                                travel_heading_weight=0.0, adaptation=off),
                                seed,
                                _facing_backwards(scene))
    assert np.median(without[30:]) > 90.0


def test_reorient_seeds_every_particle_near_the_heading_and_where_the_body_is(unknown_model,
                                                                            scene):
    tracker = Tracker(unknown_model, scene.shape, TrackerSettings(), np.random.default_rng(0))
    result = tracker.process(scene.evidence[0], initial_pose=scene.poses[0])
    from hmmapf_ros.tracking.tracker import FrameLikelihood
    likelihood = FrameLikelihood(tracker.shape, scene.evidence[1], tracker.settings.weighting)
    tracker.reorient(likelihood, 1.0)
    poses = tracker.filter.particle_poses()
    offsets = np.degrees(np.angle(np.exp(1j * (poses[:, 2] - 1.0))))
    assert np.all(np.abs(offsets) <= 30.0 + 1e-9)
    np.testing.assert_allclose(poses[:, 3:5], np.repeat(
        result.estimate.mean_pose[None, 3:5], len(poses), axis=0))
    assert tracker.reorientations == 1


def _offset_pose():
    """A person who carries the arms wider and more bent, the hips turned out."""
    offset = np.zeros(31)
    for name, degrees in (('lshoulder_rx', 15.0), ('rshoulder_rx', -15.0),
                          ('lelbow_ry', -20.0), ('relbow_ry', 20.0), ('lhip_rz', 10.0),
                          ('rhip_rz', -10.0), ('thorax_ry', 8.0)):
        offset[DOF_NAMES.index(name)] = np.deg2rad(degrees)
    return offset


@pytest.fixture(scope='module')
def known_model():
    return shipped_model('walk_known_07.npz')


def _track_person(model, scene, mode, seed):
    settings = TrackerSettings(adaptation=AdaptationSettings(mode=mode))
    tracker = Tracker(model, scene.shape, settings, np.random.default_rng(seed))
    errors = []
    for i, evidence in enumerate(scene.evidence):
        result = tracker.process(evidence, initial_pose=scene.poses[0] if i == 0 else None)
        errors.append(marker_error_mm(result.estimate.mean_markers, scene.true_markers[i]))
    return tracker, np.array(errors)


@pytest.fixture(scope='module')
def offset_scene():
    return ConeScene('07_01', n_frames=150, n_cameras=2, pose_offset=_offset_pose())


def test_the_mean_pose_of_a_person_unlike_the_model_is_learned_and_the_error_falls(
        known_model, offset_scene):
    """07's own model, a 07 whose mean pose is offset: Delta moves toward the offset."""
    truth = _offset_pose()[LEARNED]
    adapted, fixed = [], []
    for seed in range(3):
        tracker, errors = _track_person(known_model, offset_scene, 'on', seed)
        delta = tracker.adaptation.offset
        cosine = delta @ truth / (np.linalg.norm(delta) * np.linalg.norm(truth))
        print(f'seed {seed}: |Delta| {np.degrees(np.linalg.norm(delta)):.1f} deg of '
              f'{np.degrees(np.linalg.norm(truth)):.1f}, cosine {cosine:.2f}, '
              f'{tracker.adaptation.searches} searches')
        assert cosine > 0.3
        assert np.linalg.norm(delta - truth) < np.linalg.norm(truth)
        adapted.append(errors[-40:].mean())
        fixed.append(_track_person(known_model, offset_scene, 'off', seed)[1][-40:].mean())
    print(f'last 40 frames: adapted {np.round(adapted, 1)} mm, fixed {np.round(fixed, 1)} mm')
    assert np.mean(adapted) < 0.85 * np.mean(fixed)


def test_a_person_like_the_model_is_not_tracked_worse_with_adaptation(known_model, scene):
    adapted = [_track_person(known_model, scene, 'on', seed)[1].mean() for seed in range(3)]
    fixed = [_track_person(known_model, scene, 'off', seed)[1].mean() for seed in range(3)]
    print(f'known subject, 60 frames: adapted {np.round(adapted, 1)} mm, fixed '
          f'{np.round(fixed, 1)} mm')
    assert np.mean(adapted) <= 1.1 * np.mean(fixed) + 2.0


def test_adaptation_is_on_for_unknown_subject_models_only_by_default(known_model,
                                                                      unknown_model):
    settings = TrackerSettings()
    assert Tracker(unknown_model, None, settings, np.random.default_rng(0)).adaptation
    assert Tracker(known_model, None, settings, np.random.default_rng(0)).adaptation is None
    on = TrackerSettings(adaptation=AdaptationSettings(mode='on'))
    assert Tracker(known_model, None, on, np.random.default_rng(0)).adaptation
    apf = TrackerSettings(adaptation=AdaptationSettings(mode='on'))
    from dataclasses import replace
    apf = replace(apf, filter=replace(apf.filter, kind='apf'))
    assert Tracker(unknown_model, None, apf, np.random.default_rng(0)).adaptation is None


def test_the_adapted_mean_is_forgotten_when_the_person_leaves(unknown_model, offset_scene):
    tracker = Tracker(unknown_model, offset_scene.shape, TrackerSettings(),
                      np.random.default_rng(0))
    base = tracker.filter.space.mean_pose.copy()
    for i, evidence in enumerate(offset_scene.evidence[:60]):
        tracker.process(evidence, initial_pose=offset_scene.poses[0] if i == 0 else None)
    assert tracker.adaptation.searches > 0
    assert np.abs(tracker.filter.space.mean_pose - base).max() > 0
    np.testing.assert_allclose(tracker.filter.space.mean_pose[LEARNED] - base[LEARNED],
                               tracker.adaptation.offset)
    empty = [ev.__class__(ev.camera, np.zeros_like(ev.silhouette), ev.edges)
             for ev in offset_scene.evidence[0]]
    assert tracker.process(empty).status == TrackStatus.NO_PERSON
    assert not np.any(tracker.adaptation.offset)
    np.testing.assert_array_equal(tracker.filter.space.mean_pose, base)


def test_the_body_parts_cover_every_learned_angle_once():
    covered = sorted(i for group in BODY_PART_GROUPS for i in group)
    assert covered == list(range(len(LEARNED)))


@pytest.mark.parametrize('bad', [dict(mode='sometimes'), dict(buffer_frames=0),
                                 dict(prior_frames=-1.0), dict(min_buffer_frames=9),
                                 dict(step_deg=float('nan'))])
def test_bad_adaptation_settings_are_refused(bad):
    with pytest.raises(ConfigError):
        AdaptationSettings(**bad)


@pytest.mark.parametrize('bad', [dict(reorient_after_deg=-1.0), dict(reorient_after_deg=181.0),
                                 dict(mirror_fraction=0.6)])
def test_bad_tracker_settings_are_refused(bad):
    with pytest.raises(ConfigError):
        TrackerSettings(**bad)


def test_the_state_means_move_toward_the_person_and_the_filter_walks_them(known_model,
                                                                          offset_scene):
    """adapt_state_means: MAP means (Gauvain & Lee), the filter's propagator uses them."""
    settings = TrackerSettings(adaptation=AdaptationSettings(mode='on', adapt_state_means=True))
    tracker = Tracker(known_model, offset_scene.shape, settings, np.random.default_rng(0))
    for i, evidence in enumerate(offset_scene.evidence[:80]):
        tracker.process(evidence, initial_pose=offset_scene.poses[0] if i == 0 else None)
    adapted = tracker.adaptation.hmm
    assert adapted is not known_model.hmm
    assert tracker.filter.hmm is adapted and tracker.filter.propagator.hmm is adapted
    moved = np.linalg.norm(adapted.means_ - known_model.hmm.means_, axis=1)
    assert moved.max() > 0.01
    np.testing.assert_array_equal(adapted.covars_, known_model.hmm.covars_)
    np.testing.assert_array_equal(adapted.transmat_, known_model.hmm.transmat_)
    # Delta keeps only its part outside the PCA subspace: the state means carry the rest.
    phi = known_model.subspace.components
    np.testing.assert_allclose(phi.T @ tracker.adaptation.offset, 0.0, atol=1e-12)


def test_the_state_means_are_the_map_estimate_of_the_frames_features(known_model):
    """Known answer: frames emitted at mu_k + c pull state k's mean to (tau mu_k + n (mu_k + c))
    / (tau + n), n the frames' posterior mass on k."""
    from types import SimpleNamespace
    from hmmapf_ros.tracking.adaptation import MeanPoseAdaptation
    hmm, subspace = known_model.hmm, known_model.subspace
    base = subspace.mean_pose
    settings = AdaptationSettings(mode='on', adapt_state_means=True, state_prior_frames=10.0,
                                  every_n_frames=5, min_buffer_frames=1, frame_spacing=1,
                                  n_iterations=1)
    adaptation = MeanPoseAdaptation(settings, np.random.default_rng(0), subspace, hmm, base)
    shift = np.array([0.02, -0.01, 0.015, 0.0])[:hmm.means_.shape[1]]
    k = 7
    pose = subspace.reconstruct(base[[0, 1, 2, 3, 4, 5, 28, 29, 30]], hmm.means_[k] + shift,
                                base)[0]
    estimate = SimpleNamespace(best_log_weight=-0.2, mean_pose=pose)
    for _ in range(5):
        changed = adaptation.observe(estimate, lambda poses: np.zeros(len(poses)))
    assert changed
    log_b = hmm.log_emission(hmm.means_[k] + shift)[0]
    gamma = np.exp(log_b - log_b.max())
    gamma /= gamma.sum()
    n = 5 * gamma
    expected = (10.0 * hmm.means_ + n[:, None] * (hmm.means_[k] + shift)) / (10.0 + n)[:, None]
    np.testing.assert_allclose(adaptation.hmm.means_, expected, atol=1e-9)
    adaptation.reset()
    assert adaptation.hmm is hmm and not np.any(adaptation.offset)
