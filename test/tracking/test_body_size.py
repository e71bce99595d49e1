"""Unknown body size: the tracker estimates a global scale of the body shape from the stature.

People range from about 1.5 to 1.95 m; a tracker given no body shape starts from the default
one. Cone scenes of a walk by people 0.88 and 1.12 times the subject's size (exact evidence)
are tracked from automatic initialisation with the default shape. The cone model has no crown
above its head top, so these trackers measure with ``crown_above_head_m = 0``.
"""

import numpy as np
import pytest

from helpers.cone_scenes import ConeScene, marker_error_mm, shipped_model
from hmmapf_ros.body import default_body_shape, forward_kinematics, MARKER_NAMES
from hmmapf_ros.filters.initialisation import (
    InitialisationSettings, locate_person, measure_stature, model_height, standing_pelvis_height)
from hmmapf_ros.render.placement import WalkPlacement
from hmmapf_ros.tracking import Tracker, TrackerSettings
from hmmapf_ros.tracking.adaptation import AdaptationSettings


@pytest.fixture(scope='module')
def model():
    return shipped_model('walk_unknown_except_07.npz')


def _track(model, scene, shape, estimate, seed, n_frames=60, adaptation='auto',
           initial_pose=None, **initialisation):
    settings = TrackerSettings(initialisation=InitialisationSettings(
        estimate_body_scale=estimate, crown_above_head_m=0.0, **initialisation),
        adaptation=AdaptationSettings(mode=adaptation))
    tracker = Tracker(model, shape, settings, np.random.default_rng(seed))
    errors = []
    for i, item in enumerate(scene.evidence[:n_frames]):
        result = tracker.process(item, initial_pose if i == 0 else None)
        errors.append(marker_error_mm(result.estimate.mean_markers, scene.true_markers[i]))
    return tracker, np.array(errors)


def test_a_scaled_shape_stands_on_the_floor(model):
    shape = default_body_shape()
    mean_z = model.subspace.mean_pose[5]
    assert standing_pelvis_height(model, shape) == pytest.approx(mean_z, abs=1e-12)
    tall = standing_pelvis_height(model, shape.scaled(1.1))
    assert tall == pytest.approx(1.1 * mean_z, rel=0.02)
    assert model_height(model, shape.scaled(1.1)) == pytest.approx(
        1.1 * model_height(model, shape), rel=1e-9)


@pytest.mark.parametrize('size', [0.88, 1.12])
def test_the_body_scale_is_estimated_and_the_person_tracked(model, size):
    scene = ConeScene('07_01', n_frames=60, n_cameras=2,
                      placement=WalkPlacement(heading_deg=30.0, body_scale=size))
    default = default_body_shape()
    true_height = model_height(model, scene.shape)
    for seed in range(2):
        tracker, errors = _track(model, scene, default, True, seed)
        height_error_mm = 1000 * (model_height(model, tracker.shape) - true_height)
        print(f'size {size}, seed {seed}: scale {tracker.body_scale:.3f}, height error '
              f'{height_error_mm:.0f} mm, mean error after frame 10 {errors[10:].mean():.0f} mm')
        assert abs(height_error_mm) < 50.0
        assert errors[10:].mean() < 70.0
    # The same person tracked with the default shape, not estimated, is followed far worse
    # (without the mean-pose adaptation, which makes up for part of a wrong size).
    _, estimated = _track(model, scene, default, True, 0, adaptation='off')
    _, fixed = _track(model, scene, default, False, 0, adaptation='off')
    assert fixed[10:].mean() > 1.5 * estimated[10:].mean()


@pytest.mark.parametrize('size', [0.88, 1.12])
def test_the_stature_is_measured_from_the_silhouettes_top(model, size):
    scene = ConeScene('07_01', n_frames=31, n_cameras=2,
                      placement=WalkPlacement(heading_deg=30.0, body_scale=size))
    head = forward_kinematics(scene.poses, scene.shape).markers[:, MARKER_NAMES.index('head')]
    for k in (0, 15, 30):
        evidence = scene.evidence[k]
        position = locate_person(evidence)
        assert np.linalg.norm(position - scene.poses[k, 3:5]) < 0.15
        stature = measure_stature(evidence, position)
        assert stature == pytest.approx(head[k, 2], abs=0.02)
    assert measure_stature(evidence, position, min_foreground_px=10 ** 7) is None


@pytest.mark.parametrize('size', [0.88, 1.12])
def test_the_size_follows_the_stature_over_the_first_frames(model, size):
    """Started from the true pose with the default shape (scale 1), the tracker rescales the
    body to the person's size from the stature it measures over the track's first frames;
    with that pooling off (stature_frames 0) the size stays wrong."""
    scene = ConeScene('07_01', n_frames=60, n_cameras=2,
                      placement=WalkPlacement(heading_deg=30.0, body_scale=size))
    default = default_body_shape()
    true_height = model_height(model, scene.shape)
    tracker, errors = _track(model, scene, default, True, 0, adaptation='off',
                             initial_pose=scene.poses[0])
    height_error_mm = 1000 * (model_height(model, tracker.shape) - true_height)
    print(f'size {size}: scale {tracker.body_scale:.3f}, height error {height_error_mm:.0f} mm,'
          f' error after frame 30 {errors[30:].mean():.0f} mm')
    assert abs(height_error_mm) < 30.0
    frozen, frozen_errors = _track(model, scene, default, True, 0, adaptation='off',
                                   initial_pose=scene.poses[0], stature_frames=0)
    frozen_error_mm = 1000 * (model_height(model, frozen.shape) - true_height)
    print(f'  without pooling: scale {frozen.body_scale:.3f}, height error '
          f'{frozen_error_mm:.0f} mm, error after frame 30 {frozen_errors[30:].mean():.0f} mm, '
          f'{frozen.reinitialisations} re-initialisations')
    assert abs(frozen_error_mm) > abs(height_error_mm) + 50.0
    assert frozen_errors[30:].mean() > errors[30:].mean() + 10.0
