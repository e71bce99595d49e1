"""Render-and-recover tests of the trackers, initialisation and recovery.

Sequences are rendered from the cone model at the poses of a trial held out from training
(07_01), seen by two cameras; the shipped unknown-subject model drives HMM-APF.
"""

import numpy as np
import pytest

from helpers.cone_scenes import ConeScene, marker_error_mm, shipped_model
from hmmapf_ros.body import forward_kinematics
from hmmapf_ros.filters import FilterSettings
from hmmapf_ros.filters.initialisation import (
    candidate_poses, locate_person, MonitorSettings, TrackMonitor)
from hmmapf_ros.mocap.dataset import HELD_OUT_TRIALS
from hmmapf_ros.tracking import Tracker, TrackerSettings
from hmmapf_ros.tracking.status import TrackStatus
from helpers.paths import REPO


@pytest.fixture(scope='module')
def model():
    return shipped_model()


@pytest.fixture(scope='module')
def scene():
    return ConeScene('07_01', n_frames=60, n_cameras=2)


def _track(model, scene, kind, seed, n_frames=60, initialise_from_truth=True):
    settings = TrackerSettings(filter=FilterSettings(kind=kind, n_particles=40, n_layers=5))
    tracker = Tracker(model, scene.shape, settings, np.random.default_rng(seed))
    errors, statuses = [], []
    for i, evidence in enumerate(scene.evidence[:n_frames]):
        start = scene.poses[0] if (i == 0 and initialise_from_truth) else None
        result = tracker.process(evidence, initial_pose=start)
        statuses.append(result.status)
        errors.append(np.nan if result.estimate is None
                      else marker_error_mm(result.estimate.mean_markers, scene.true_markers[i]))
    return np.array(errors), statuses


@pytest.mark.parametrize('n_cameras', [1, 2])
def test_the_tracker_draws_the_noise_its_rig_calls_for(model, scene, n_cameras):
    """translation_noise 'auto': the learned heading-frame noise with one camera, else isotropic."""
    tracker = Tracker(model, scene.shape, TrackerSettings(), np.random.default_rng(1))
    tracker.process(scene.evidence[0][:n_cameras], initial_pose=scene.poses[0])
    forward, left = tracker.filter.propagator.free_noise_std[3:5]
    learned = model.noise_std[3:5]
    if n_cameras == 1:
        np.testing.assert_array_equal([forward, left], learned)
    else:
        np.testing.assert_array_equal([forward, left], [learned.max()] * 2)
    tracker.process(scene.evidence[1][:1])           # a camera drops out: the track goes on
    assert tracker.filter.initialised
    assert tracker.filter.propagator.free_noise_std[4] == left


def test_the_test_trial_is_held_out_of_the_shipped_model(model):
    assert '07_01' in HELD_OUT_TRIALS
    assert not set(HELD_OUT_TRIALS) & set(model.provenance.training_trials)


def test_hmm_apf_tracks_a_held_out_walk_and_beats_apf_at_the_same_budget(model, scene):
    hmm = [np.mean(_track(model, scene, 'hmm_apf', seed)[0]) for seed in range(3)]
    apf = [np.mean(_track(model, scene, 'apf', seed)[0]) for seed in range(3)]
    print(f'mean marker error over 60 frames, 40 x 5 particles, 2 cameras: '
          f'HMM-APF {np.round(hmm, 1)} mm, APF {np.round(apf, 1)} mm')
    # Measured at the time of writing: HMM-APF ~42-44 mm, APF ~70-130 mm.
    assert np.mean(hmm) < 60.0
    assert max(hmm) < 75.0
    assert np.mean(apf) > 1.3 * np.mean(hmm)


def test_locate_person_from_silhouettes(scene):
    for i in (0, 30, 59):
        truth = scene.poses[i, 3:5]
        two = locate_person(scene.evidence[i])
        one = locate_person(scene.evidence[i][:1])
        assert np.linalg.norm(two - truth) < 0.10       # two cameras: centroid rays meet
        assert np.linalg.norm(one - truth) < 0.60       # one camera: feet ray on the floor
    empty = [type(e)(e.camera, np.zeros_like(e.silhouette), e.edges)
             for e in scene.evidence[0]]
    assert locate_person(empty) is None


def test_candidates_cover_headings_and_every_hmm_state(model):
    poses = candidate_poses(model, (1.0, 2.0), n_headings=4)
    assert poses.shape == (4 * model.n_states, 31)
    np.testing.assert_allclose(poses[:, 3:5], [[1.0, 2.0]] * len(poses), rtol=0, atol=0)
    assert len(np.unique(np.round(poses[:, 2], 9))) == 4


def test_automatic_initialisation_finds_the_walker(model, scene):
    successes = 0
    for seed in range(3):
        errors, statuses = _track(model, scene, 'hmm_apf', seed, n_frames=31,
                                  initialise_from_truth=False)
        assert statuses[0] == 'initialising' and set(statuses[1:]) == {'tracking'}
        print(f'seed {seed}: after initialisation {errors[0]:.0f} mm, '
              f'after 30 frames {errors[30]:.0f} mm')
        successes += errors[30] < 100.0
    assert successes == 3


def test_a_lost_track_is_detected_and_recovered(model, scene):
    # The person jumps 1.5 m sideways after frame 10: the filter cannot follow by diffusion.
    shifted = scene.poses.copy()
    shifted[:, 3] += 1.5
    evidence = scene.evidence[:10] + [scene.evidence_at(p) for p in shifted[10:40]]
    truth = np.concatenate([scene.true_markers[:10],
                            forward_kinematics(shifted[10:40], scene.shape).markers])
    tracker = Tracker(model, scene.shape, TrackerSettings(), np.random.default_rng(0))
    statuses, errors = [], []
    for i, item in enumerate(evidence):
        result = tracker.process(item, initial_pose=scene.poses[0] if i == 0 else None)
        statuses.append(result.status)
        if result.estimate is not None:
            errors.append(marker_error_mm(result.estimate.mean_markers, truth[i]))
    lost_at = statuses.index('lost')
    assert 10 < lost_at <= 10 + MonitorSettings().patience + 1
    assert statuses[lost_at + 1] == 'initialising'
    assert result.reinitialisations == 1
    assert np.mean(errors[-10:]) < 80.0


def test_no_person_is_reported_and_then_reacquired(model, scene):
    tracker = Tracker(model, scene.shape, TrackerSettings(), np.random.default_rng(1))
    empty = [type(e)(e.camera, np.zeros_like(e.silhouette), e.edges) for e in scene.evidence[0]]
    assert tracker.process(empty).status == 'no_person'
    assert tracker.process(scene.evidence[0]).status == 'initialising'
    assert tracker.process(scene.evidence[1]).status == 'tracking'
    assert tracker.process(empty).status == 'no_person'
    assert tracker.process(scene.evidence[3]).status == 'initialising'


def test_track_monitor_needs_sustained_collapse():
    monitor = TrackMonitor(MonitorSettings(floor=-0.7, margin=0.25, patience=3))
    good = [-0.40, -0.35, -0.38, -0.42]
    assert not any(monitor.update(v) for v in good)
    # two poor frames, a good one, two poor: no loss; three in a row: lost
    assert not any(monitor.update(v) for v in [-1.4, -1.5, -0.4, -1.4, -1.3])
    assert monitor.update(-1.2)
    monitor.reset()
    assert not monitor.update(-np.inf) and not monitor.update(-np.inf)
    assert monitor.update(-np.inf)


def test_the_track_status_codes_are_the_messages_constants():
    from hmmapf_ros.tracking import TrackStatus
    definition = (REPO / 'msg' / 'PoseEstimate.msg').read_text()
    constants = {}
    for line in definition.splitlines():
        words = line.split('#')[0].split()
        if len(words) == 4 and words[1].startswith('STATUS_') and words[2] == '=':
            constants[words[1][len('STATUS_'):].lower()] = int(words[3])
    assert constants == {s.value: s.code for s in TrackStatus}
    assert all(TrackStatus.from_code(s.code) is s for s in TrackStatus)
    assert TrackStatus.TRACKING == 'tracking' and f'{TrackStatus.LOST}' == 'lost'
    with pytest.raises(ValueError):
        TrackStatus.from_code(5)


def test_a_pose_given_for_a_frame_without_the_person_starts_nothing():
    """The node hands ~/initial_pose's pose with every set until a track starts: an empty
    room's frame must not use it up (the track would then start from nothing and, without
    automatic initialisation, never again)."""
    from hmmapf_ros.evidence import CameraEvidence
    scene = ConeScene('07_01', n_frames=3, n_cameras=2)
    empty = [CameraEvidence(e.camera, np.zeros_like(e.silhouette), np.zeros_like(e.edges))
             for e in scene.evidence[0]]
    settings = TrackerSettings(auto_initialise=False, auto_reinitialise=False)
    tracker = Tracker(shipped_model(), scene.shape, settings, np.random.default_rng(2))
    result = tracker.process(empty, initial_pose=scene.poses[0])
    assert result.status == TrackStatus.NO_PERSON and not tracker.filter.initialised
    result = tracker.process(scene.evidence[1], initial_pose=scene.poses[1])
    assert result.status == TrackStatus.TRACKING and tracker.filter.initialised
