"""The filter's layers in C (hmmapf_ros.filters.native_step) against the numpy reference.

Both paths draw the same random numbers with numpy, so from one seed they must make the same
particles, weights and estimates, step after step, up to the rounding of sums taken in another
order (1e-12 here; HMM-APF and APF, several particle counts, with rejected particles).
"""

import os

import numpy as np
import pytest

from helpers.cone_scenes import ConeScene, marker_error_mm
from hmmapf_ros import native
from hmmapf_ros.activity.model_file import ActivityModel
from hmmapf_ros.body import default_body_shape, forward_kinematics
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.evaluation.offline import DATA_DIR
from hmmapf_ros.filters import AnnealedParticleFilter, FilterSettings, make_filter
from hmmapf_ros.filters.propagation import DiffusionPropagator
from hmmapf_ros.filters.state_space import PoseStateSpace
from hmmapf_ros.likelihood import WeightingSettings
from hmmapf_ros.tracking import FrameLikelihood

pytestmark = pytest.mark.skipif(
    not native.available() and os.environ.get('HMMAPF_NATIVE', '1') == '0',
    reason='native library disabled by HMMAPF_NATIVE=0')

SHAPE = default_body_shape()
MODEL_FILE = DATA_DIR / 'walk_known_07.npz'
TOLERANCE = 1e-12
FIELDS = ('particle_poses', 'weights', 'log_likelihoods', 'mean_pose', 'best_pose',
          'mean_markers', 'best_markers', 'betas')


def _start_pose(model):
    pose = np.array(model.subspace.mean_pose, dtype=np.float64, copy=True)
    pose[3:6] = (0.2, -0.1, 0.95)
    return pose


class _Likelihood:
    """Markers near a target pose's, with the poses past a knee angle rejected (NaN or -inf)."""

    def __init__(self, target_pose, sigma_m=0.05):
        self.target = forward_kinematics(target_pose, SHAPE).markers[0]
        self.knee = target_pose[9]
        self.sigma = sigma_m

    def __call__(self, poses):
        markers = forward_kinematics(poses, SHAPE).markers
        log_w = -0.5 * (((markers - self.target) / self.sigma) ** 2).sum(axis=(1, 2))
        log_w[poses[:, 9] > self.knee + 0.05] = np.nan
        log_w[poses[:, 9] < self.knee - 0.08] = -np.inf
        return log_w


def _run(kind, n_particles, backend, seed, n_steps=6, change=None):
    model = ActivityModel.load(MODEL_FILE)     # one model per filter: ``change`` edits it
    settings = FilterSettings(kind=kind, n_particles=n_particles, backend=backend)
    tracker = make_filter(model, SHAPE, settings, np.random.default_rng(seed), n_cameras=2)
    assert tracker.backend == backend
    start = _start_pose(model)
    tracker.initialise(start)
    target = start.copy()
    estimates = []
    for step in range(n_steps):
        target[3] += 0.02                      # the person walks 2 cm per frame along x
        if change is not None:
            change(step, tracker)
        estimates.append(tracker.step(_Likelihood(target)))
    return estimates


def _assert_same(first, second):
    for a, b in zip(first, second):
        for name in FIELDS:
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0,
                                       atol=TOLERANCE, err_msg=name)
        assert a.hmm_state == b.hmm_state
        assert a.effective_sample_size == pytest.approx(b.effective_sample_size, abs=1e-9)
        assert a.best_log_weight == pytest.approx(b.best_log_weight, abs=1e-9)


@pytest.mark.parametrize('kind', ['hmm_apf', 'apf'])
@pytest.mark.parametrize('n_particles', [7, 40, 200])
def test_native_layers_make_the_numpy_particles_from_the_same_seed(kind, n_particles):
    reference = _run(kind, n_particles, 'numpy', seed=11)
    ported = _run(kind, n_particles, 'native', seed=11)
    _assert_same(reference, ported)
    # Not vacuous: the particles moved, some were rejected, and another seed differs.
    assert not np.allclose(reference[0].particle_poses, reference[-1].particle_poses)
    assert any(np.any(~np.isfinite(e.log_likelihoods)) for e in reference)
    other = _run(kind, n_particles, 'native', seed=12, n_steps=1)
    assert not np.allclose(other[0].particle_poses, ported[0].particle_poses)


@pytest.mark.parametrize('kind', ['hmm_apf', 'apf'])
def test_a_step_with_every_particle_rejected_is_followed_the_same_way(kind):
    def run(backend):
        model = ActivityModel.load(MODEL_FILE)
        tracker = make_filter(model, SHAPE, FilterSettings(kind=kind, backend=backend),
                              np.random.default_rng(3), n_cameras=2)
        tracker.initialise(_start_pose(model))
        likelihood = _Likelihood(_start_pose(model))
        return [tracker.step(likelihood),
                tracker.step(lambda poses: np.full(len(poses), -np.inf)),
                tracker.step(likelihood), tracker.step(likelihood)]

    reference, ported = run('numpy'), run('native')
    _assert_same(reference, ported)
    assert ported[1].best_log_weight == -np.inf
    assert np.all(np.isfinite(ported[1].mean_pose))
    np.testing.assert_allclose(ported[1].weights, 1.0 / len(ported[1].weights))


def test_the_model_is_read_at_every_step():
    # The mean pose and the HMM's means may change while tracking (adaptation): the C layers
    # must use them as they are at each step, replaced or changed in place.
    def adapt(step, tracker):
        if step == 2:
            tracker.space.mean_pose = tracker.space.mean_pose + 0.03
        if step == 3:
            tracker.space.mean_pose[10] -= 0.05
        if step == 4:
            hmm = tracker.propagator.hmm
            hmm.means_ = hmm.means_ + 0.2
        if step == 5:                          # a strided view (copied for C) ...
            tracker.space.mean_pose = np.repeat(tracker.space.mean_pose, 2)[::2]
        if step == 6:                          # ... then changed in place
            tracker.space.mean_pose[12] += 0.05

    reference = _run('hmm_apf', 40, 'numpy', seed=5, n_steps=8, change=adapt)
    ported = _run('hmm_apf', 40, 'native', seed=5, n_steps=8, change=adapt)
    _assert_same(reference, ported)
    unchanged = _run('hmm_apf', 40, 'native', seed=5, n_steps=8)
    _assert_same(reference[:2], unchanged[:2])
    for late in (2, 3, 5, 7):
        assert not np.allclose(reference[late].particle_poses, unchanged[late].particle_poses)


def test_the_backend_setting():
    with pytest.raises(ConfigError, match='backend must be one of'):
        FilterSettings(backend='fortran')
    model = ActivityModel.load(MODEL_FILE)
    for backend in ('numpy', 'native'):
        tracker = make_filter(model, SHAPE, FilterSettings(backend=backend),
                              np.random.default_rng(0), n_cameras=2)
        assert tracker.backend == backend
    tracker = make_filter(model, SHAPE, FilterSettings(), np.random.default_rng(0), n_cameras=2)
    assert tracker.backend == ('native' if native.available() else 'numpy')

    class Drift(DiffusionPropagator):
        """A propagator the C layer does not know: 'auto' runs it on numpy, 'native' refuses."""

    noise = np.full(31, 0.01)
    tracker = AnnealedParticleFilter(PoseStateSpace(), Drift(noise), SHAPE,
                                     FilterSettings(kind='apf'), np.random.default_rng(0))
    assert tracker.backend == 'numpy'
    with pytest.raises(ConfigError, match='backend native runs'):
        AnnealedParticleFilter(PoseStateSpace(), Drift(noise), SHAPE,
                               FilterSettings(kind='apf', backend='native'),
                               np.random.default_rng(0))


def test_native_markers_are_the_forward_kinematics_markers(rng):
    poses = rng.normal(scale=0.8, size=(50, 31))
    poses[:, 3:6] += (1.0, -2.0, 0.9)
    shape = SHAPE.scaled(1.1)
    expected = forward_kinematics(poses, shape).markers
    np.testing.assert_allclose(native.markers(poses, shape), expected, rtol=0, atol=1e-12)
    # Each marker is where it belongs: a pose with a bent left knee moves only the left ankle.
    bent = poses[:1].copy()
    bent[0, 9] += 0.5
    moved = np.abs(native.markers(bent, shape) - native.markers(poses[:1], shape)).max(axis=2)
    assert np.flatnonzero(moved[0] > 1e-9).tolist() == [10]


@pytest.mark.parametrize('kind', ['hmm_apf', 'apf'])
def test_both_backends_track_a_rendered_walk_alike(kind):
    # The real weighting function on rendered evidence, 40 frames: rounding differences must
    # not grow into different tracks (the evaluation's figures are the numpy path's).
    scene = ConeScene('07_01', n_frames=40, n_cameras=2)
    model = ActivityModel.load(DATA_DIR / 'walk_unknown.npz')
    tracks = {}
    for backend in ('numpy', 'native'):
        tracker = make_filter(model, scene.shape, FilterSettings(kind=kind, backend=backend),
                              np.random.default_rng(21), n_cameras=2)
        tracker.initialise(scene.poses[0])
        tracks[backend] = [tracker.step(FrameLikelihood(scene.shape, evidence,
                                                        WeightingSettings()))
                           for evidence in scene.evidence[1:]]
    for a, b in zip(tracks['numpy'], tracks['native']):
        np.testing.assert_allclose(a.mean_markers, b.mean_markers, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.particle_poses, b.particle_poses, rtol=0, atol=1e-9)
    errors = [marker_error_mm(e.mean_markers, truth)
              for e, truth in zip(tracks['native'], scene.true_markers[1:])]
    assert np.mean(errors) < 100.0            # it tracked (42 and 66 mm): a lost track drifts far
