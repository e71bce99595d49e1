"""The body-shape adaptation (per-limb lengths and girths from Eq. 8 over tracked frames).

Off by default (docs/tracking.md, "The body's size"): these tests show what it does where the
evidence is exact (cone scenes), and that its prior and bounds hold.
"""

import numpy as np
import pytest

from helpers.cone_scenes import ConeScene, shipped_model
from hmmapf_ros.body import default_body_shape
from hmmapf_ros.body.shape import LENGTH_KEYS
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.filters.initialisation import InitialisationSettings
from hmmapf_ros.likelihood import FrameWeighting, WeightingSettings
from hmmapf_ros.render.placement import WalkPlacement
from hmmapf_ros.tracking import Tracker, TrackerSettings
from hmmapf_ros.tracking.adaptation import AdaptationSettings
from hmmapf_ros.tracking.body_adaptation import (
    adapted_shape, BodyAdaptationSettings, SHAPE_GROUP_NAMES)
from hmmapf_ros.tracking.online import ConfidenceGate

HEAD = LENGTH_KEYS.index('head')


@pytest.fixture(scope='module')
def model():
    return shipped_model('walk_unknown_except_07.npz')


@pytest.fixture(scope='module')
def scene():
    return ConeScene('07_01', n_frames=150, n_cameras=2,
                     placement=WalkPlacement(heading_deg=30.0))


def test_the_shape_groups_scale_their_own_limbs():
    start = default_body_shape()
    theta = np.zeros(len(SHAPE_GROUP_NAMES))
    theta[SHAPE_GROUP_NAMES.index('thighs')] = np.log(1.1)
    theta[SHAPE_GROUP_NAMES.index('arm_girth')] = np.log(0.9)
    shape = adapted_shape(start, theta)
    ratio = shape.lengths_m[start.lengths_m > 0] / start.lengths_m[start.lengths_m > 0]
    thighs = [LENGTH_KEYS.index('left_thigh'), LENGTH_KEYS.index('right_thigh')]
    assert shape.lengths_m[thighs] == pytest.approx(1.1 * start.lengths_m[thighs])
    assert np.sum(np.abs(ratio - 1.0) > 1e-12) == 2
    assert shape.radii_m[5:9] == pytest.approx(0.9 * start.radii_m[5:9])
    assert shape.radii_m[:5] == pytest.approx(start.radii_m[:5])
    size = np.zeros(len(SHAPE_GROUP_NAMES))
    size[0] = np.log(1.05)
    assert adapted_shape(start, size).lengths_m == pytest.approx(1.05 * start.lengths_m)
    assert adapted_shape(start, size).radii_m == pytest.approx(1.05 * start.radii_m)


@pytest.mark.parametrize('backend', ['native', 'numpy'])
def test_a_weighting_for_another_shape_is_that_shapes_weighting(scene, backend):
    shape = default_body_shape().scaled(1.07, 0.95)
    rng = np.random.default_rng(3)
    poses = scene.poses[10] + rng.normal(0.0, 0.03, (12, 31))
    base = FrameWeighting(default_body_shape(), scene.evidence[10], WeightingSettings(),
                          backend=backend)
    direct = FrameWeighting(shape, scene.evidence[10], WeightingSettings(), backend=backend)
    assert base.with_shape(shape)(poses) == pytest.approx(direct(poses), rel=1e-12)
    assert not np.allclose(base(poses), direct(poses))
    gamma = FrameWeighting(shape, scene.evidence[10], WeightingSettings(gamma=5.0),
                           backend=backend)
    assert base.with_shape(shape, 5.0)(poses) == pytest.approx(gamma(poses), rel=1e-12)
    assert base(poses) == pytest.approx(
        FrameWeighting(default_body_shape(), scene.evidence[10], WeightingSettings(),
                       backend=backend)(poses), rel=1e-12)     # the original is unchanged


def test_a_confident_frame_is_near_the_recent_best_log_weights():
    gate = ConfidenceGate(margin=0.1)
    assert all(gate(v) for v in (-1.0, -1.02, -0.98))
    assert gate(-1.05)
    assert not gate(-1.2)
    assert not gate(float('-inf'))
    gate.reset()
    assert gate(-5.0)


def _track(model, scene, start, body, n_frames=150):
    settings = TrackerSettings(
        initialisation=InitialisationSettings(estimate_body_scale=False),
        adaptation=AdaptationSettings(mode='off'), body_adaptation=body)
    tracker = Tracker(model, start, settings, np.random.default_rng(0))
    for i, evidence in enumerate(scene.evidence[:n_frames]):
        tracker.process(evidence, scene.poses[0] if i == 0 else None)
    return tracker


def test_a_head_too_long_is_shortened_from_the_tracked_frames(model, scene):
    """Started with the person's shape but a head 12 % too long, the search brings the head
    back toward its true length; with the prior's weight far above the frames seen, or with
    the adaptation off, the head stays as it started."""
    lengths = np.array(scene.shape.lengths_m)
    lengths[HEAD] *= 1.12
    start = scene.shape.with_lengths(lengths)
    adapted = _track(model, scene, start, BodyAdaptationSettings(mode='on'))
    ratio = adapted.shape.lengths_m[HEAD] / scene.shape.lengths_m[HEAD]
    print(f'head length estimated / true: {ratio:.3f} after {adapted.body_adaptation.searches} '
          f'searches; theta {np.round(adapted.body_adaptation.theta, 3)}')
    assert adapted.body_adaptation.searches >= 5
    assert ratio < 1.07
    bound = adapted.body_adaptation.settings.max_log_factor
    assert np.all(np.abs(adapted.body_adaptation.theta) <= bound + 1e-12)
    stiff = _track(model, scene, start, BodyAdaptationSettings(mode='on', prior_frames=1e6),
                   n_frames=90)
    assert stiff.shape.lengths_m[HEAD] == pytest.approx(start.lengths_m[HEAD], rel=2e-3)
    off = _track(model, scene, start, BodyAdaptationSettings(mode='off'), n_frames=30)
    assert off.body_adaptation is None and off.shape is start


def test_the_settings_refuse_nonsense():
    for bad in ({'mode': 'always'}, {'track_frames': 0}, {'max_log_factor': 0.9},
                {'buffer_frames': 2, 'min_buffer_frames': 3}, {'prior_frames': -1.0}):
        with pytest.raises(ConfigError):
            BodyAdaptationSettings(**bad)
    assert not BodyAdaptationSettings().applies_to(True)
    assert BodyAdaptationSettings(mode='auto').applies_to(True)
    assert not BodyAdaptationSettings(mode='auto').applies_to(False)
    assert BodyAdaptationSettings(mode='on').applies_to(False)
