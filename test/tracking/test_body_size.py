"""Unknown body size: the tracker estimates a global scale of the body shape at initialisation.

People range from about 1.5 to 1.95 m; a tracker given no body shape starts from the default
one. Cone scenes of a walk by people 0.88 and 1.12 times the subject's size (exact evidence)
are tracked from automatic initialisation with the default shape.
"""

import numpy as np
import pytest

from helpers.cone_scenes import ConeScene, marker_error_mm, shipped_model
from hmmapf_ros.body import default_body_shape
from hmmapf_ros.filters.initialisation import (
    InitialisationSettings, model_height, standing_pelvis_height)
from hmmapf_ros.render.placement import WalkPlacement
from hmmapf_ros.tracking import Tracker, TrackerSettings
from hmmapf_ros.tracking.adaptation import AdaptationSettings


@pytest.fixture(scope='module')
def model():
    return shipped_model('walk_unknown_except_07.npz')


def _track(model, scene, shape, estimate, seed, n_frames=60, adaptation='auto'):
    settings = TrackerSettings(initialisation=InitialisationSettings(
        estimate_body_scale=estimate), adaptation=AdaptationSettings(mode=adaptation))
    tracker = Tracker(model, shape, settings, np.random.default_rng(seed))
    errors = []
    for i, item in enumerate(scene.evidence[:n_frames]):
        result = tracker.process(item)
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
