"""The offline evaluation runner on a tiny rendered dataset bag (CMU trial 07_01, 2 cameras)."""

import numpy as np
import pytest

from hmmapf_ros.bags.dataset_reader import decode_image, open_dataset_bag
from hmmapf_ros.bags.dataset_writer import DatasetBagSettings
from hmmapf_ros.body import default_body_shape, forward_kinematics, MARKER_NAMES
from hmmapf_ros.errors import BagError, ConfigError
from hmmapf_ros.evaluation.experiments import run_tasks, Task
from hmmapf_ros.activity.model_file import ActivityModel
from hmmapf_ros.activity.training import TrainingSettings
from hmmapf_ros.evaluation.offline import (
    extract_evidence, model_training_trials, resolve_model, resolve_shape, run_tracker,
    RunConfig, train_run_model)
from hmmapf_ros.evidence import EvidenceSettings
from hmmapf_ros.filters import FilterSettings
from hmmapf_ros.mocap.dataset import load_motion_dataset
from hmmapf_ros.render.dataset import render_dataset_bag
from hmmapf_ros.camera.rig import load_rig
from hmmapf_ros.tracking import TrackerSettings

N_BACKGROUND = 4
N_PERSON = 5
EVIDENCE = EvidenceSettings(scale=1.0, min_blob_area_px=8)
PELVIS = MARKER_NAMES.index('pelvis')


@pytest.fixture(scope='module')
def tiny_bag(tmp_path_factory):
    """A 2-camera 160x120 bag: 4 empty-room frames, then 5 frames of trial 07_01."""
    dataset = load_motion_dataset()
    trial = dataset.trials['07_01']
    shape = default_body_shape().with_lengths(dataset.limb_lengths_m(trial.subject))
    path = tmp_path_factory.mktemp('eval') / 'tiny_07_01'
    rig = load_rig(None).subset(['cam0', 'cam1']).scaled(0.25)
    render_dataset_bag(trial, rig, path, seed=3, n_frames=N_PERSON,
                       n_background_frames=N_BACKGROUND,
                       bag_settings=DatasetBagSettings(compression='jpeg'), body_shape=shape)
    return str(path)


@pytest.fixture(scope='module')
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp('cache')


@pytest.fixture(scope='module')
def sequence(tiny_bag, cache_dir):
    return extract_evidence(tiny_bag, EVIDENCE, cache_dir=cache_dir)


def _config(kind='hmm_apf', n=12, **kw):
    return RunConfig('test', TrackerSettings(filter=FilterSettings(kind=kind, n_particles=n,
                                                                   n_layers=2)),
                     n_frames=N_PERSON, **kw)


def test_dataset_bag_reads_cameras_frames_and_ground_truth(tiny_bag):
    with open_dataset_bag(tiny_bag) as bag:
        assert bag.camera_names == ['cam0', 'cam1']
        assert bag.n_background_frames == N_BACKGROUND
        assert len(bag.stamps_ns) == N_BACKGROUND + N_PERSON
        truth = bag.ground_truth
        assert truth.markers.shape == (N_PERSON, 15, 3)
        np.testing.assert_array_equal(truth.stamps_ns, bag.stamps_ns[N_BACKGROUND:])
        frames = list(bag.frames(2, 6))
        assert [i for i, _ in frames] == [2, 3, 4, 5]
        assert all(f.image.shape == (120, 160, 3) for _, fs in frames for f in fs)
        # The fitted pose's markers lie near the mocap joints (the fit is good to a few cm).
        fitted = forward_kinematics(truth.poses, resolve_shape('subject', bag.description))
        assert np.linalg.norm(fitted.markers - truth.markers, axis=-1).mean() < 0.06


def test_decode_raw_image_with_padded_rows(rng):
    image = rng.integers(0, 256, (3, 4, 3), dtype=np.uint8)
    padded = np.zeros((3, 16), np.uint8)
    padded[:, :12] = image.reshape(3, 12)

    class Msg:
        encoding, height, width, step, data = 'rgb8', 3, 4, 16, padded.tobytes()
    decoded, encoding = decode_image(Msg, 'sensor_msgs/msg/Image')
    np.testing.assert_array_equal(decoded, image)
    assert encoding == 'rgb8'
    Msg.encoding = '16UC1'         # depth images are not read
    with pytest.raises(BagError, match='encoding'):
        decode_image(Msg, 'sensor_msgs/msg/Image')


def test_evidence_is_cached_losslessly(tiny_bag, sequence, cache_dir):
    assert sequence.extract_s > 0.0
    again = extract_evidence(tiny_bag, EVIDENCE, cache_dir=cache_dir)
    assert again.extract_s == 0.0      # read back, not extracted
    for k in range(N_PERSON):
        for a, b in zip(sequence.evidence(k), again.evidence(k)):
            np.testing.assert_array_equal(a.silhouette, b.silhouette)
            np.testing.assert_array_equal(a.edges, b.edges)
    # the person is seen: every frame has foreground in both cameras
    assert all(e.foreground_fraction > 0.002 for k in range(N_PERSON)
               for e in sequence.evidence(k))


def test_per_frame_errors_agree_with_a_direct_computation(sequence):
    config = _config()
    result = run_tracker(sequence, config, seed=5, keep_particles=True)
    shape = resolve_shape('subject', sequence.description)
    assert len(result.particles) == N_PERSON
    for k, (poses, weights) in enumerate(result.particles):
        truth = sequence.truth_markers[k]
        markers = forward_kinematics(poses, shape).markers
        # plain loops over particles and markers
        per_particle = [np.mean([np.linalg.norm(m[j] - truth[j]) for j in range(15)])
                        for m in markers]
        relative = []
        for m in markers:
            d = [np.linalg.norm((m[j] - m[PELVIS]) - (truth[j] - truth[PELVIS]))
                 for j in range(15) if j != PELVIS]
            relative.append(np.mean(d))
        mean = result.mean_markers[k]
        absolute = np.mean([np.linalg.norm(mean[j] - truth[j]) for j in range(15)])
        assert result.absolute_mm[k] == pytest.approx(1000 * absolute, rel=1e-9)
        assert result.optimistic_mm[k] == pytest.approx(1000 * min(per_particle), rel=1e-9)
        assert result.weighted_relative_mm[k] == pytest.approx(
            1000 * np.dot(weights, relative) / weights.sum(), rel=1e-9)
    assert result.status == ['tracking'] * N_PERSON


def test_ground_truth_initialisation_gives_a_small_first_frame_error(sequence):
    known = run_tracker(sequence, _config(), seed=1)
    # the fit of our model to the CMU skeleton is good to a few cm; one step barely moves it
    assert known.absolute_mm[0] < 60.0
    assert known.optimistic_mm[0] < 60.0
    # an unknown subject's shape (the other subjects' average) fits less well but still close
    unknown = run_tracker(sequence, _config(model='unknown_except', shape='others_mean'), 1)
    assert unknown.absolute_mm[0] < 120.0


def test_same_seed_same_result_and_parallel_equals_serial(tiny_bag, sequence, cache_dir):
    config = _config(kind='apf', n=10)
    a = run_tracker(sequence, config, seed=2)
    b = run_tracker(sequence, config, seed=2)
    np.testing.assert_array_equal(a.optimistic_mm, b.optimistic_mm)
    tasks = [Task(tiny_bag, config, s, 'x', str(cache_dir), EVIDENCE) for s in (2, 3)]
    serial = run_tasks(tasks, processes=1)
    parallel = run_tasks(tasks, processes=2)
    for (_, s), (_, p) in zip(serial, parallel):
        assert s.seed == p.seed
        np.testing.assert_array_equal(s.absolute_mm, p.absolute_mm)
        np.testing.assert_array_equal(s.weighted_relative_mm, p.weighted_relative_mm)
    np.testing.assert_array_equal(serial[0][1].absolute_mm, a.absolute_mm)


def test_run_config_is_validated():
    with pytest.raises(ConfigError, match='init_mode'):
        RunConfig('x', init_mode='magic')
    with pytest.raises(ConfigError, match='shape'):
        RunConfig('x', shape='tall')
    with pytest.raises(ConfigError, match='n_frames'):
        RunConfig('x', n_frames=0)
    with pytest.raises(ConfigError, match='retrain must be'):
        RunConfig('x', retrain={'seed': 1})
    with pytest.raises(ConfigError, match='retrain needs'):
        RunConfig('x', model='/some/file.npz', retrain=TrainingSettings())


def test_a_run_model_of_seed_0_is_the_shipped_model_and_other_seeds_differ(tmp_path):
    """Sec. 7 re-estimates the HMM for every run; seed 0 is how the shipped file was made."""
    shipped = resolve_model('known', '07')
    again = train_run_model('known', '07', TrainingSettings(), 0, cache_dir=tmp_path)
    assert again.provenance.training_trials == shipped.provenance.training_trials
    # Equal to rounding: BLAS kernels differ between CPUs (the shipped files were trained on
    # an Intel Xeon; on an AMD EPYC the means differ in the last bits), the same machine
    # reproduces them bit for bit.
    np.testing.assert_allclose(again.hmm.means_, shipped.hmm.means_, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(again.hmm.transmat_, shipped.hmm.transmat_, rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_allclose(again.noise_std, shipped.noise_std, rtol=1e-9, atol=1e-12)
    other = train_run_model('known', '07', TrainingSettings(), 1, cache_dir=tmp_path)
    assert other.provenance.seed == 1
    assert not np.allclose(other.hmm.means_, shipped.hmm.means_)
    np.testing.assert_array_equal(other.subspace.mean_pose, shipped.subspace.mean_pose)
    cached = sorted((tmp_path / 'models').glob('known_07_*.npz'))
    assert len(cached) == 2
    assert ActivityModel.load(cached[0]).provenance.seed in (0, 1)
    trials, mode = model_training_trials('unknown_except', '07', load_motion_dataset())
    assert mode == 'unknown' and {t.subject for t in trials} == {'35', '39'}
    assert not {'35_01', '39_01'} & {t.name for t in trials}


def test_runs_with_retrain_use_their_own_seed_s_model(sequence, tmp_path):
    config = _config(retrain=TrainingSettings(max_iter=3))
    a = run_tracker(sequence, config, seed=4, model_cache_dir=tmp_path)
    b = run_tracker(sequence, config, seed=4, model_cache_dir=tmp_path)   # read from the cache
    np.testing.assert_array_equal(a.optimistic_mm, b.optimistic_mm)
    assert len(list((tmp_path / 'models').glob('*.npz'))) == 1
