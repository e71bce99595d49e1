"""Nothing the tracker does may depend on where the world frame's axes point.

Moving a whole scene (cameras, person, ground truth) by a rigid motion of the ground plane
leaves every image unchanged, so the same images with the moved cameras must give, from the
same seed, the same estimates moved the same way. And a walk in any direction, curved,
faster, slower or with a standstill, is tracked from automatic initialisation.
"""

import numpy as np
import pytest

from helpers.cone_scenes import ConeScene, marker_error_mm, shipped_model
from hmmapf_ros.body.ground_plane import (
    heading_to_world_frame, move_camera, move_points, move_poses, world_to_heading_frame)
from hmmapf_ros.evidence import CameraEvidence
from hmmapf_ros.filters import FilterSettings
from hmmapf_ros.render.placement import WalkPlacement
from hmmapf_ros.tracking import Tracker, TrackerSettings


@pytest.fixture(scope='module')
def model():
    return shipped_model()


@pytest.fixture(scope='module')
def scene():
    return ConeScene('07_01', n_frames=25, n_cameras=2)


def _track(model, shape, evidence, initial_pose, kind, seed=3):
    settings = TrackerSettings(filter=FilterSettings(kind=kind))
    tracker = Tracker(model, shape, settings, np.random.default_rng(seed))
    markers, poses = [], []
    for i, item in enumerate(evidence):
        result = tracker.process(item, initial_pose=initial_pose if i == 0 else None)
        markers.append(result.estimate.mean_markers)
        poses.append(result.estimate.mean_pose)
    return np.array(markers), np.array(poses)


def test_heading_frame_round_trip_and_known_answer(rng):
    v = rng.normal(size=(50, 3))
    heading = rng.uniform(-np.pi, np.pi, 50)
    np.testing.assert_allclose(heading_to_world_frame(world_to_heading_frame(v, heading),
                                                      heading), v, rtol=0, atol=1e-12)
    # facing +y, a step along +y is forward, a step along -x is to the left
    np.testing.assert_allclose(world_to_heading_frame([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]],
                                                      np.pi / 2),
                               [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], rtol=0, atol=1e-15)


@pytest.mark.parametrize('kind', ['hmm_apf', 'apf'])
@pytest.mark.parametrize('start', ['ground_truth', 'auto'])
@pytest.mark.parametrize('yaw_deg, shift', [(90.0, (1.5, -2.0)), (37.0, (-0.7, 0.4))])
def test_moving_the_whole_scene_moves_the_estimates_the_same_way(model, scene, kind, start,
                                                                 yaw_deg, shift):
    yaw = np.deg2rad(yaw_deg)
    moved = [[CameraEvidence(move_camera(e.camera, yaw, shift), e.silhouette, e.edges)
              for e in item] for item in scene.evidence]
    first = scene.poses[0] if start == 'ground_truth' else None
    first_moved = move_poses(scene.poses[0], yaw, shift) if start == 'ground_truth' else None
    markers, poses = _track(model, scene.shape, scene.evidence, first, kind)
    markers_moved, poses_moved = _track(model, scene.shape, moved, first_moved, kind)
    np.testing.assert_allclose(markers_moved, move_points(markers, yaw, shift),
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(poses_moved, move_poses(poses, yaw, shift), rtol=0, atol=1e-9)
    # and the track is a real one, not a frozen start
    assert np.mean([marker_error_mm(m, t) for m, t in
                    zip(markers, scene.true_markers)]) < 80.0


@pytest.mark.parametrize('placement', [
    WalkPlacement(heading_deg=0.0), WalkPlacement(heading_deg=90.0),
    WalkPlacement(heading_deg=180.0), WalkPlacement(heading_deg=270.0),
    WalkPlacement(curvature_deg_per_m=40.0), WalkPlacement(speed_factor=1.4),
    WalkPlacement(speed_factor=0.7), WalkPlacement(stop_s=0.6),
], ids=['heading0', 'heading90', 'heading180', 'heading270', 'curved', 'fast', 'slow',
        'stop'])
def test_any_walk_is_tracked_from_automatic_initialisation(model, placement):
    scene = ConeScene('07_01', n_frames=90, n_cameras=2, placement=placement)
    means = []
    for seed in range(2):
        tracker = Tracker(model, scene.shape, TrackerSettings(), np.random.default_rng(seed))
        errors = []
        for i, item in enumerate(scene.evidence):
            result = tracker.process(item)
            errors.append(marker_error_mm(result.estimate.mean_markers, scene.true_markers[i]))
        errors = np.array(errors[10:])
        assert errors.max() < 250.0, f'seed {seed}: lost the person (max {errors.max():.0f} mm)'
        means.append(errors.mean())
    print(f'{placement.to_dict()}: mean error after frame 10 {np.round(means, 1)} mm')
    # Measured with the defaults (seeds 0-1, -s prints them): 34-77 mm per run. Without the
    # walking-direction prior these exact-evidence scenes score 35-46 mm, but rendered curved
    # and diagonal 2-camera walks were lost (docs/tracking.md).
    assert np.mean(means) < 70.0


def test_the_walking_direction_prior_is_kappa_one_minus_cos(model, scene):
    from hmmapf_ros.likelihood import WeightingSettings
    from hmmapf_ros.tracking import FrameLikelihood
    poses = np.repeat(scene.poses[:1], 5, axis=0)
    poses[:, 2] = np.deg2rad([0.0, 30.0, 90.0, 180.0, -90.0])
    plain = FrameLikelihood(scene.shape, scene.evidence[0], WeightingSettings())(poses)
    prior = FrameLikelihood(scene.shape, scene.evidence[0], WeightingSettings(),
                            travel_heading_rad=np.deg2rad(30.0), travel_weight=0.7)(poses)
    np.testing.assert_allclose(plain - prior, 0.7 * (1 - np.cos(poses[:, 2] - np.pi / 6)),
                               rtol=0, atol=1e-12)


def test_the_travel_direction_comes_from_the_estimate_and_needs_speed(model, scene):
    settings = TrackerSettings(travel_window=5, travel_min_speed_m_s=0.3)
    tracker = Tracker(model, scene.shape, settings, np.random.default_rng(0))
    assert tracker.travel_heading() is None
    tracker._travel = [np.array([0.0, 0.0]) + k * np.array([0.0, -0.02]) for k in range(5)]
    assert tracker.travel_heading() == pytest.approx(-np.pi / 2)      # 1.2 m/s along -y
    tracker._travel = [np.array([0.0, 0.0]) + k * np.array([0.003, 0.0]) for k in range(5)]
    assert tracker.travel_heading() is None                           # 0.18 m/s: standing
    assert Tracker(model, scene.shape, TrackerSettings(travel_heading_weight=0.0),
                   np.random.default_rng(0)).travel_heading() is None
    with pytest.raises(Exception, match='travel_window'):
        TrackerSettings(travel_window=1)
