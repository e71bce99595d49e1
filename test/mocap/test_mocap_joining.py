"""A walk, then a jog, then a walk: trials joined into one motion without pose jumps."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from helpers.mocap_data import cmu_dir, walkjog_file
from helpers.paths import REPO
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.mocap.dataset import load_motion_dataset
from hmmapf_ros.mocap.joining import blend_poses, DIRECTION_FRAMES, join_trials
from hmmapf_ros.mocap.walkjog import import_walkjog


def _steps_mm(markers):
    """The largest marker displacement from each frame to the next (mm)."""
    return 1000.0 * np.linalg.norm(np.diff(markers, axis=0), axis=-1).max(axis=1)


def _direction(xy):
    step = xy[-1] - xy[0]
    return np.arctan2(step[1], step[0])


@pytest.fixture(scope='module')
def walks_and_a_jog():
    dataset = import_walkjog(walkjog_file(), cmu_dir() / '35' / '35.asf',
                             trials=['35_01', '35_19', '35_02'])
    return [dataset.trials[n] for n in ('35_01', '35_19', '35_02')]


def test_a_walk_a_jog_and_a_walk_join_without_jumps(walks_and_a_jog):
    walk, jog, walk2 = walks_and_a_jog
    joined, segments = join_trials(walks_and_a_jog, blend_frames=6)
    assert [s.trial for s in segments] == ['35_01', '35_19', '35_02']
    assert segments[0].first == 0 and all(
        a.first + a.n_frames == b.first for a, b in zip(segments, segments[1:]))
    assert segments[-1].first + segments[-1].n_frames == joined.n_frames
    # The first trial stands as recorded up to its blend; the joined motion moves no faster
    # at a join than its fastest trial (the jog) does on its own, give or take a fifth.
    np.testing.assert_array_equal(joined.poses[:walk.n_frames - 6], walk.poses[:-6])
    own = max(_steps_mm(t.markers).max() for t in walks_and_a_jog)
    steps = _steps_mm(joined.markers)
    print(f'largest step per frame: {steps.max():.0f} mm joined, {own:.0f} mm in the trials')
    assert steps.max() < 1.25 * own
    # Each trial goes on the way the one before it went.
    for before, after in zip(segments, segments[1:]):
        ending = joined.poses[after.first - DIRECTION_FRAMES:after.first, 3:5]
        going = joined.poses[after.first:after.first + DIRECTION_FRAMES, 3:5]
        turn = np.angle(np.exp(1j * (_direction(going) - _direction(ending))))
        assert abs(np.rad2deg(turn)) < 20.0
    # The jog is faster than the walks around it.
    speed = [np.hypot(*np.diff(joined.poses[s.first:s.first + s.n_frames, 3:5], axis=0).T)
             .mean() for s in segments]
    assert speed[1] > 1.3 * max(speed[0], speed[2])


def test_poses_blend_on_the_rotation_group():
    axis = np.array([0.2, 0.9, 0.4]) / np.linalg.norm([0.2, 0.9, 0.4])
    a, b = np.zeros((1, 31)), np.zeros((1, 31))
    a[0, 5] = b[0, 5] = 0.9
    az, ax, ay = Rotation.from_rotvec(1.2 * axis).as_euler('ZXY')
    b[0, [22, 23, 24]] = ax, ay, az                    # the right shoulder, 3 DOF
    b[0, 25] = 0.8                                     # the right elbow, 1 DOF
    b[0, 3] = 0.5
    np.testing.assert_allclose(blend_poses(a, b, [0.0]), a, atol=1e-12)
    np.testing.assert_allclose(blend_poses(a, b, [1.0]), b, atol=1e-9)
    half = blend_poses(a, b, [0.5])[0]
    turned = Rotation.from_euler('ZXY', half[[24, 22, 23]])
    assert (turned * Rotation.from_rotvec(0.6 * axis).inv()).magnitude() < 1e-9
    assert half[25] == pytest.approx(0.4) and half[3] == pytest.approx(0.25)


def test_trials_that_cannot_be_joined_are_refused():
    dataset = load_motion_dataset()
    with pytest.raises(ConfigError, match='another subject'):
        join_trials([dataset.trials['07_01'], dataset.trials['35_01']])
    short = dataset.trials['35_01']
    with pytest.raises(ConfigError, match='blend_frames'):
        join_trials([short, short], blend_frames=0)
    with pytest.raises(ConfigError):
        join_trials([])
    joined, segments = join_trials([short])
    assert joined.n_frames == short.n_frames and len(segments) == 1


def test_render_dataset_records_which_frames_show_which_activity(tmp_path, capsys):
    from hmmapf_ros.bags.dataset_reader import open_dataset_bag
    from hmmapf_ros.cli.render_dataset import main
    from hmmapf_ros.mocap.dataset import save_motion_dataset
    dataset_path = tmp_path / 'walkjog.npz'
    save_motion_dataset(dataset_path, import_walkjog(
        walkjog_file(), cmu_dir() / '35' / '35.asf', trials=['35_01', '35_19']))
    bag = tmp_path / 'walk_then_jog'
    assert main(['--trial', '35_01', '--then', '35_19', '--dataset', str(dataset_path),
                 '--first-frame', '170', '--frames', '12', '--background-frames', '1',
                 '--rig', str(REPO / 'config' / 'rig_2cam.yaml'), '--scale', '0.25', '--quiet',
                 '--out', str(bag)]) == 0
    with open_dataset_bag(bag) as reader:
        segments = reader.description['segments']
    assert [(s['trial'], s['activity']) for s in segments] == [('35_01', 'walk'),
                                                               ('35_19', 'jog')]
    assert segments[0]['first_frame'] == 0 and sum(s['n_frames'] for s in segments) == 12
    assert main(['--trial', '35_01', '--then', '35_99', '--dataset', str(dataset_path),
                 '--out', str(tmp_path / 'x'), '--quiet']) == 2
    assert '35_99' in capsys.readouterr().err
