"""Placing a recorded walk: heading, offset, curvature, pace, standstill, size, random rigs."""

import numpy as np
import pytest

from hmmapf_ros.body import default_body_shape, forward_kinematics
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.mocap.dataset import load_motion_dataset
from hmmapf_ros.render.placement import (
    place_trial, random_rig, scaled_body_shape, source_times, WalkPlacement)
from hmmapf_ros.render.sequence import centre_trial, PELVIS_MARKER

N = 120


@pytest.fixture(scope='module')
def dataset():
    return load_motion_dataset()


@pytest.fixture(scope='module')
def trial(dataset):
    return dataset.trials['07_01']


@pytest.fixture(scope='module')
def shape(dataset):
    return default_body_shape().with_lengths(dataset.limb_lengths_m('07'))


def _fit_residual_mm(placed, shape):
    """Our model's markers from the placed poses against the placed ground-truth markers."""
    fk = forward_kinematics(placed.poses, shape).markers
    return 1000.0 * np.linalg.norm(fk - placed.markers, axis=-1).mean()


def _pelvis(placed):
    return placed.markers[:, PELVIS_MARKER]


def test_the_identity_placement_is_the_centred_recording(trial):
    centred, placed = centre_trial(trial, N), place_trial(trial, WalkPlacement(), N)
    for name in ('poses', 'markers', 'bone_starts', 'bone_ends', 'offset_m'):
        np.testing.assert_array_equal(getattr(placed, name), getattr(centred, name))
    assert WalkPlacement().is_identity and not WalkPlacement(speed_factor=1.1).is_identity


@pytest.mark.parametrize('heading_deg, offset', [(0.0, (0.0, 0.0)), (135.0, (1.0, -0.5)),
                                                 (-60.0, (-2.0, 1.5))])
def test_heading_and_offset_move_everything_rigidly(trial, shape, heading_deg, offset):
    centred = centre_trial(trial, N)
    placed = place_trial(trial, WalkPlacement(heading_deg=heading_deg, offset_m=offset), N)
    travel = _pelvis(placed)[-1, :2] - _pelvis(placed)[0, :2]
    assert np.rad2deg(np.arctan2(travel[1], travel[0])) == pytest.approx(heading_deg, abs=1e-6)
    midpoint = 0.5 * (_pelvis(placed)[0, :2] + _pelvis(placed)[-1, :2])
    np.testing.assert_allclose(midpoint, offset, rtol=0, atol=1e-9)
    # rigid: distances between markers and bones of a frame are kept; the floor stays
    for a, b in ((placed.markers, centred.markers), (placed.bone_ends, centred.bone_ends)):
        da = np.linalg.norm(a[:, :, None] - a[:, None], axis=-1)
        db = np.linalg.norm(b[:, :, None] - b[:, None], axis=-1)
        np.testing.assert_allclose(da, db, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a[..., 2], b[..., 2], rtol=0, atol=1e-12)
    # the poses moved with the markers: our model still fits them as well as before
    assert _fit_residual_mm(placed, shape) == pytest.approx(_fit_residual_mm(centred, shape),
                                                            abs=1e-6)


@pytest.mark.parametrize('curvature', [30.0, -45.0])
def test_a_curved_walk_turns_by_the_curvature_times_the_distance(trial, shape, curvature):
    placed = place_trial(trial, WalkPlacement(curvature_deg_per_m=curvature), N)
    straight = centre_trial(trial, N)
    distance = np.linalg.norm(_pelvis(straight)[-1, :2] - _pelvis(straight)[0, :2])
    # the path's tangent turns by kappa * s: compare the directions of its first and last
    # 10 frames, whose midpoints lie s_end - s_start apart along the straight walk
    along = (_pelvis(straight)[-1, :2] - _pelvis(straight)[0, :2]) / distance
    s = _pelvis(straight)[:, :2] @ along
    path = _pelvis(placed)[:, :2]
    start, end = path[10] - path[0], path[-1] - path[-11]
    turned = np.rad2deg(np.angle(complex(*end) / complex(*start)))
    # (the pelvis sways by a few cm from side to side: +-15 degrees over 0.2 m segments)
    assert turned == pytest.approx(curvature * (s[-6] - s[5]), abs=15.0)
    # and the body turns with it
    heading_change = np.rad2deg(np.angle(np.exp(1j * (placed.poses[-1, 2] - placed.poses[0, 2]))))
    straight_change = np.rad2deg(np.angle(np.exp(1j * (straight.poses[-1, 2]
                                                        - straight.poses[0, 2]))))
    assert heading_change - straight_change == pytest.approx(curvature * distance, rel=0.1)
    assert _fit_residual_mm(placed, shape) == pytest.approx(_fit_residual_mm(straight, shape),
                                                            abs=1e-6)


@pytest.mark.parametrize('factor', [0.75, 1.3])
def test_the_pace_is_resampled_in_time(trial, shape, factor):
    straight = centre_trial(trial, N)
    placed = place_trial(trial, WalkPlacement(speed_factor=factor))
    assert placed.n_frames == int(np.floor((trial.poses.shape[0] - 1) / factor)) + 1
    speed = np.linalg.norm(np.diff(_pelvis(placed)[:, :2], axis=0), axis=1).mean()
    recorded = np.linalg.norm(np.diff(_pelvis(straight)[:, :2], axis=0), axis=1).mean()
    assert speed / recorded == pytest.approx(factor, rel=0.03)
    # interpolated poses stay consistent with interpolated markers (within a millimetre)
    assert _fit_residual_mm(placed, shape) < _fit_residual_mm(straight, shape) + 1.0


def test_a_standstill_stops_the_walk_and_it_goes_on(trial):
    placement = WalkPlacement(stop_s=1.0)
    times = source_times(200, 60.0, 1.0, 1.0)
    assert np.all(np.diff(times) >= 0) and np.diff(times)[95:105].max() < 1e-9
    placed = place_trial(trial, placement)
    step = np.linalg.norm(np.diff(_pelvis(placed)[:, :2], axis=0), axis=1)
    middle = placed.n_frames // 2
    assert step[middle - 20:middle + 20].max() < 1e-9            # standing
    assert step[:20].mean() > 0.01 and step[-20:].mean() > 0.01   # walking before and after


def test_a_scaled_person_is_taller_with_longer_strides(trial, shape):
    straight = centre_trial(trial, N)
    placed = place_trial(trial, WalkPlacement(body_scale=1.1), N)
    head = 14
    assert placed.markers[:, head, 2].mean() / straight.markers[:, head, 2].mean() == \
        pytest.approx(1.1, rel=1e-9)
    big = scaled_body_shape(shape, 1.1)
    np.testing.assert_allclose(big.lengths_m, 1.1 * shape.lengths_m, rtol=1e-12)
    assert _fit_residual_mm(placed, big) == pytest.approx(1.1 * _fit_residual_mm(straight, shape),
                                                          rel=1e-6)


def test_bad_placements_are_refused(trial):
    for kwargs in ({'speed_factor': 0.0}, {'body_scale': 3.0}, {'stop_s': -1.0},
                   {'offset_m': (1.0,)}, {'curvature_deg_per_m': float('nan')}):
        with pytest.raises(ConfigError):
            WalkPlacement(**kwargs)
    with pytest.raises(ConfigError, match='frames'):
        place_trial(trial, WalkPlacement(speed_factor=1.3), N + 30)


@pytest.mark.parametrize('n_cameras', [1, 2, 3, 4])
def test_a_random_rig_sees_the_whole_walk_and_is_reproducible(trial, n_cameras):
    placed = place_trial(trial, WalkPlacement(heading_deg=30.0, offset_m=(0.5, 0.5)), N)
    rig = random_rig(np.random.default_rng(5), n_cameras, placed.markers, centre_xy=(0.5, 0.5))
    again = random_rig(np.random.default_rng(5), n_cameras, placed.markers,
                       centre_xy=(0.5, 0.5))
    assert rig.names == tuple(f'cam{i}' for i in range(n_cameras))
    for cam, twin in zip(rig.cameras, again.cameras):
        np.testing.assert_array_equal(cam.K, twin.K)
        np.testing.assert_array_equal(cam.t_world_cam, twin.t_world_cam)
        assert np.all(np.abs(cam.t_world_cam[:2]) <= 4.4)
        uv, in_front = cam.project(placed.markers.reshape(-1, 3))
        assert in_front.all()
        assert np.all((uv >= 0) & (uv < [cam.width, cam.height]))
    focal = {round(c.fx) for c in rig.cameras}
    assert len(focal) == n_cameras                       # the cameras differ


def test_render_dataset_places_the_walk_and_lays_out_a_random_rig(tmp_path, capsys):
    from hmmapf_ros.bags.dataset_reader import open_dataset_bag
    from hmmapf_ros.cli.render_dataset import main
    bag = tmp_path / 'placed'
    assert main(['--trial', '07_01', '--out', str(bag), '--frames', '4', '--background-frames',
                 '1', '--scale', '0.25', '--compression', 'png', '--quiet', '--heading-deg',
                 '0', '--offset', '0.5', '-0.5', '--speed', '1.2', '--body-scale', '0.9',
                 '--build', '1.2', '--clothes-seed', '3', '--random-rig', '3',
                 '--rig-seed', '2']) == 0
    with open_dataset_bag(bag) as reader:
        d = reader.description
        assert d['placement']['heading_deg'] == 0.0 and d['placement']['speed_factor'] == 1.2
        assert d['placement']['offset_m'] == [0.5, -0.5]
        assert reader.camera_names == ['cam0', 'cam1', 'cam2']
        markers = reader.ground_truth.markers
        assert markers.shape == (4, 15, 3)
        # walking along +x: the pelvis moves forward in x, hardly in y
        step = markers[-1, PELVIS_MARKER] - markers[0, PELVIS_MARKER]
        assert step[0] > 0.05 and abs(step[1]) < 0.5 * step[0]
        from hmmapf_ros.body import BodyShape
        recorded = BodyShape.from_dict(d['body_shape'])
        subject = default_body_shape().with_lengths(load_motion_dataset().limb_lengths_m('07'))
        np.testing.assert_allclose(recorded.lengths_m, 0.9 * subject.lengths_m, rtol=1e-9)
        np.testing.assert_allclose(recorded.radii_m, 0.9 * 1.2 * subject.radii_m, rtol=1e-9)
    # --rig and --random-rig together are refused
    assert main(['--trial', '07_01', '--out', str(tmp_path / 'x'), '--quiet', '--rig',
                 'config/rig_2cam.yaml', '--random-rig', '2']) == 2
    assert 'not both' in capsys.readouterr().err
