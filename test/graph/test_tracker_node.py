"""The tracker node over real DDS: bad input never stops it, and its parameters are checked."""

import json
import os
from pathlib import Path
import signal
import subprocess

import numpy as np
import pytest

from helpers.ros import isolated_ros_env, PYTHON, require_built_package
from helpers.paths import HELPERS

pytestmark = pytest.mark.ros


def _tracker_exe():
    from ament_index_python.packages import get_package_prefix
    return str(Path(get_package_prefix('hmmapf_ros')) / 'lib' / 'hmmapf_ros' / 'tracker')


def _stop(process, timeout=20):
    process.send_signal(signal.SIGINT)
    try:
        return process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        return None


def _feed(tracker_args, script, log=None):
    """Run the tracker, feed it a tracker_feeder.py script, stop it (exit 0); the JSON lines.

    ``log``: a path for the tracker's stdout and stderr (default: discarded).
    """
    env = isolated_ros_env()
    with open(log or os.devnull, 'w') as stream:
        tracker = subprocess.Popen(tracker_args, env=env, stdout=stream,
                                   stderr=subprocess.STDOUT)
        try:
            feeder = subprocess.run([PYTHON, str(HELPERS / 'tracker_feeder.py'), script],
                                    env=env, capture_output=True, text=True, timeout=180)
        finally:
            assert _stop(tracker) == 0
    assert feeder.returncode == 0, feeder.stderr
    print(feeder.stdout)                     # shown when a test fails
    return [json.loads(line) for line in feeder.stdout.splitlines()]


# A paced feeder script (tracker_feeder.py) sends a set only once the tracker has answered the
# one before, so that every set is processed whatever the machine's speed. Meanwhile the
# cameras are silent: on a busy machine longer than the default camera_timeout_s, and such a
# pause is not a camera gone.
PACED = ['-p', 'camera_timeout_s:=30.0']
FIRST_STAMP = 1_000_000_000_000
SET_NS = 50_000_000


def _answered(lines, n_sets):
    """The estimates and summary of a paced run; every one of its n_sets sets answered once."""
    estimates, summary = lines[:-1], lines[-1]['summary']
    assert summary['unanswered'] == [], summary['unanswered']
    assert len(estimates) == n_sets, [e['status'] for e in estimates]
    return estimates, summary


def test_bad_input_is_logged_and_the_node_carries_on(tmp_path):
    require_built_package()
    env = isolated_ros_env()
    log = tmp_path / 'tracker.log'
    args = [_tracker_exe(), '--ros-args', '-p', 'cameras:=[cam0, cam1, cam2]',
            '-p', 'background_frames:=5', '-p', 'n_particles:=20', '-p', 'evidence_scale:=1.0',
            '-p', 'camera_timeout_s:=2.0', '-p', 'init_mode:=auto']
    with open(log, 'w') as stream:
        tracker = subprocess.Popen(args, env=env, stdout=stream, stderr=subprocess.STDOUT)
        try:
            feeder = subprocess.run([PYTHON, str(HELPERS / 'tracker_feeder.py'),
                                     'bad_input'], env=env, capture_output=True, text=True,
                                    timeout=180)
            alive = tracker.poll() is None
        finally:
            code = _stop(tracker)
    text = log.read_text()
    print(text)
    assert feeder.returncode == 0, feeder.stderr
    assert alive, 'the tracker died during the bad input'
    assert code == 0, f'SIGINT exit code {code}'
    assert 'Traceback' not in text
    lines = [json.loads(line) for line in feeder.stdout.splitlines()]
    estimates, summary = lines[:-1], lines[-1]['summary']
    statuses = [e['status'] for e in estimates]
    # every set but those of the stopped camera paced, and answered (with cam0 alone if need be)
    assert summary['unanswered'] == [], summary['unanswered']
    # raw and compressed both offered: the raw images only, never both
    assert summary['raw_subscribers'] == ['hmmapf_tracker']
    assert summary['compressed_subscribers'] == []
    # the figure in RViz is cleared when the person leaves; joint states carry no frame
    assert summary['visualizations'] >= 1 and summary['vis_cleared'] >= 1
    assert summary['joint_frame_ids'] == ['']
    # each bad case is named once in the log
    for expected in ("got '16UC1'", 'the camera expects 320x240', 'K is singular',
                     'must be finite', 'no /cam2/camera_pose',
                     "['cam1'] stopped publishing", "['cam1'] publishing again"):
        assert expected in text, f'no warning mentioning {expected!r}'
    # it tracked, lost the person when they left, and re-acquired them
    assert 3 in statuses
    first_empty = statuses.index(1, statuses.index(3))
    assert 3 in statuses[first_empty:]
    # sets with a bad cam1 frame went on with cam0 alone; at the end both cameras are used
    assert any(e['n_cameras'] == 1 and e['has_pose'] for e in estimates)
    assert estimates[-1]['n_cameras'] == 2 and estimates[-1]['status'] == 3
    stamps = [e['stamp'] for e in estimates]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)


@pytest.mark.parametrize('max_wait_s', [1.0, 0.0])
def test_a_burst_of_sets_is_caught_up_or_dropped_to_the_newest(max_wait_s):
    # Bursts of 5 sets arrive at once. With a generous max_wait_s every set gets its
    # estimate (the node catches up); with 0 only the newest may wait, so some are dropped.
    require_built_package()
    args = [_tracker_exe(), '--ros-args', '-p', 'background_frames:=5',
            '-p', 'n_particles:=20', '-p', 'init_mode:=auto', '-p', f'max_wait_s:={max_wait_s}']
    estimates = _feed(args, 'bursts')[:-1]
    stamps = [e['stamp'] for e in estimates]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    # the feeder's sets are 50 ms apart in stamp: 6 background, 6 person, 5 burst, 3, 5, 3
    first = 1_000_000_000_000 + 50_000_000
    set_stamps = [first + 50_000_000 * i for i in range(28)]
    bursts = set_stamps[12:17] + set_stamps[20:25]
    answered = [s for s in bursts if s in stamps]
    # The rule itself (every set of a burst caught up within max_wait_s, a standing queue
    # dropped) is held by test/tracking/test_tracking_scheduler.py without ROS; here, that the
    # node applies it whatever the machine's speed: each burst's newest set is answered; with
    # a second to wait, sets a newer one overtook inside a burst are answered too; with none,
    # some of a burst is dropped.
    assert set_stamps[16] in stamps and set_stamps[24] in stamps        # each burst's newest
    overtaken = set_stamps[13:16] + set_stamps[21:24]
    if max_wait_s > 0:
        assert any(s in stamps for s in overtaken)
        assert estimates[-1]['status'] == 3
    else:
        assert len(answered) < len(bursts)


def test_compressed_images_are_read_when_no_raw_ones_are_offered(tmp_path):
    require_built_package()
    env = isolated_ros_env()
    log = tmp_path / 'tracker.log'
    args = [_tracker_exe(), '--ros-args', '-p', 'background_frames:=5', '-p', 'n_particles:=20',
            '-p', 'evidence_scale:=1.0', '-p', 'init_mode:=auto'] + PACED
    with open(log, 'w') as stream:
        tracker = subprocess.Popen(args, env=env, stdout=stream, stderr=subprocess.STDOUT)
        try:
            feeder = subprocess.run([PYTHON, str(HELPERS / 'tracker_feeder.py'),
                                     'compressed_only'], env=env, capture_output=True,
                                    text=True, timeout=180)
        finally:
            assert _stop(tracker) == 0
    assert feeder.returncode == 0, feeder.stderr
    # the sets with a corrupt cam1 frame are answered too, from cam0 alone
    estimates, summary = _answered([json.loads(line) for line in feeder.stdout.splitlines()],
                                   16)
    assert summary['compressed_subscribers'] == ['hmmapf_tracker']
    assert summary['raw_subscribers'] == []
    assert sum(e['status'] == 3 and e['n_cameras'] == 2 for e in estimates) >= 4
    text = log.read_text()
    assert 'does not decode' in text and 'Traceback' not in text   # the corrupt frames
    assert any(e['n_cameras'] == 1 and e['has_pose'] for e in estimates)


def test_a_camera_publishing_best_effort_feeds_the_tracker():
    """Many drivers publish with the sensor-data QoS (best effort): the tracker must match."""
    require_built_package()
    args = [_tracker_exe(), '--ros-args', '-p', 'background_frames:=5', '-p', 'n_particles:=20',
            '-p', 'init_mode:=auto'] + PACED
    estimates, summary = _answered(_feed(args, 'best_effort'), 22)
    assert {'node': 'hmmapf_tracker', 'reliability': 'best_effort'} in \
        summary['image_subscriptions']
    # the body's URDF, latched, with the 31 JointState names as its moving joints
    assert summary['descriptions'] >= 1 and summary['description_joints'] == 31
    assert summary['description_root'] == 'world'
    # and the body's frames on /tf for tf2 lookups (where is the head?)
    assert 'head' in summary['tf_frames'] and summary['tf_parents'] == ['world']
    tracked = [e for e in estimates if e['status'] == 3]
    assert len(tracked) >= 5 and all(e['n_cameras'] == 2 for e in tracked)
    # every estimate's markers carry the particles' spread of each, in metres
    for e in tracked:
        spread = np.asarray(e['marker_spread_m'])
        assert spread.shape == (15,) and np.all(np.isfinite(spread)) and np.all(spread >= 0)
        assert 0.0 < spread.max() < 1.0


def test_a_tracker_on_sim_time_subscribes_to_images_before_any_clock():
    """use_sim_time and no /clock yet (a player waits for the image subscriptions before it
    sends one): the tracker still finds the cameras' publishers and subscribes."""
    require_built_package()
    args = [_tracker_exe(), '--ros-args', '-p', 'use_sim_time:=true', '-p',
            'background_frames:=5', '-p', 'n_particles:=20', '-p', 'init_mode:=auto'] + PACED
    estimates, summary = _answered(_feed(args, 'best_effort'), 22)
    assert summary['image_subscriptions'] == [{'node': 'hmmapf_tracker',
                                              'reliability': 'best_effort'}]
    assert sum(e['status'] == 3 for e in estimates) >= 5


def test_two_trackers_in_their_own_namespaces_run_side_by_side():
    """Under -r __ns:=/left and /right every input and output moves: no crosstalk."""
    require_built_package()
    env = isolated_ros_env()
    common = ['-p', 'background_frames:=5', '-p', 'n_particles:=20', '-p', 'init_mode:=auto',
              '-p', 'diagnostics_period_s:=0.2'] + PACED
    # frame_prefix left at its default, 'auto': the namespace
    trackers = [subprocess.Popen([_tracker_exe(), '--ros-args', '-r', f'__ns:=/{side}'] + common,
                                 env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                for side in ('left', 'right')]
    try:
        feeders = {side: subprocess.Popen(
            [PYTHON, str(HELPERS / 'tracker_feeder.py'), script, f'/{side}'], env=env,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for side, script in (('left', 'best_effort'), ('right', 'empty_room'))}
        out = {side: f.communicate(timeout=180) for side, f in feeders.items()}
    finally:
        codes = [_stop(t) for t in trackers]
    assert codes == [0, 0]
    lines = {}
    for side, (stdout, stderr) in out.items():
        assert feeders[side].returncode == 0, stderr
        lines[side] = [json.loads(line) for line in stdout.splitlines()]
    left, _ = _answered(lines['left'], 22)          # each feeder paced on its own tracker
    right, _ = _answered(lines['right'], 16)
    # the left tracker saw only the walk, the right one only its empty room
    assert sum(e['status'] == 3 for e in left) >= 5
    assert right and not any(e['status'] == 3 or e['has_pose'] for e in right)
    names = lines['left'][-1]['summary']['diagnostics']
    assert '/left/hmmapf_tracker: tracking' in names and '/right/hmmapf_tracker: tracking' in names
    # each URDF hangs its own prefixed links from the shared world frame
    assert lines['left'][-1]['summary']['description_root'] == 'world'
    # the left body's 10 parts and 16 marker frames on /tf, under its prefix; none from the right
    tf = lines['left'][-1]['summary']
    assert tf['tf_parents'] == ['world'] and len(tf['tf_frames']) == 26
    assert all(f.startswith('left/') for f in tf['tf_frames'])
    assert {'left/pelvis', 'left/head', 'left/marker_right_ankle'} <= set(tf['tf_frames'])
    subscribers = lines['left'][-1]['summary']['image_subscriptions']
    assert subscribers == [{'node': 'hmmapf_tracker', 'reliability': 'best_effort'}]


def _run_side_by_side(extra_args, script='best_effort'):
    """Trackers in /left and /right, each fed ``script`` by its own feeder; their JSON lines."""
    env = isolated_ros_env()
    common = ['-p', 'background_frames:=5', '-p', 'n_particles:=20', '-p', 'init_mode:=auto'] \
        + PACED
    trackers = [subprocess.Popen([_tracker_exe(), '--ros-args', '-r', f'__ns:=/{side}']
                                 + common + extra_args, env=env, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
                for side in ('left', 'right')]
    try:
        feeders = {side: subprocess.Popen(
            [PYTHON, str(HELPERS / 'tracker_feeder.py'), script, f'/{side}'], env=env,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for side in ('left', 'right')}
        out = {side: f.communicate(timeout=180) for side, f in feeders.items()}
    finally:
        codes = [_stop(t) for t in trackers]
    assert codes == [0, 0]
    lines = {}
    for side, (stdout, stderr) in out.items():
        assert feeders[side].returncode == 0, stderr
        print(stdout)                              # shown when a test fails
        lines[side] = [json.loads(line) for line in stdout.splitlines()]
    return lines


def test_two_namespaced_trackers_publish_disjoint_frames_named_as_in_their_urdfs():
    """Both track; frame_prefix defaults to the namespace, so /tf holds two disjoint bodies,
    and each body's frames on /tf are the ones its URDF names (the same marker frames)."""
    require_built_package()
    from hmmapf_ros.body.urdf import part_frame_names
    lines = _run_side_by_side([])
    frames = {}
    for side in ('left', 'right'):
        estimates, summary = _answered(lines[side], 22)
        assert sum(e['status'] == 3 for e in estimates) >= 5
        links = summary['description_links']
        assert links[0] == 'world' and all(n.startswith(f'{side}/') for n in links[1:])
        # /tf is global: each feeder sees both bodies; this side's are its own URDF's links
        frames[side] = {f for f in summary['tf_frames'] if f.startswith(f'{side}/')}
        assert frames[side] == set(part_frame_names(f'{side}/')) and len(frames[side]) == 26
        assert frames[side] <= set(links)
        assert {n for n in links if '/marker_' in n} == {f for f in frames[side]
                                                         if '/marker_' in f}
        assert summary['tf_parents'] == ['world']
    assert not frames['left'] & frames['right']
    # nothing but the two prefixed bodies on /tf (no unprefixed pelvis, head, ...)
    assert set(lines['left'][-1]['summary']['tf_frames']) <= frames['left'] | frames['right']


def test_the_urdf_is_handed_to_robot_state_publisher_as_its_parameter():
    """With robot_state_publisher set, the tracker sets that node's robot_description
    parameter (resolved in its namespace, links prefixed by it) and publishes neither the
    robot_description topic nor /tf: the body's TF has one source. The node that receives it
    stands in for robot_state_publisher, which has no wheel here (test/helpers/
    description_target.py)."""
    require_built_package()
    env = isolated_ros_env()
    tracker = subprocess.Popen([_tracker_exe(), '--ros-args', '-r', '__ns:=/left', '-p',
                                'robot_state_publisher:=robot_state_publisher'], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        target = subprocess.run([PYTHON, str(HELPERS / 'description_target.py'), '/left'],
                                env=env, capture_output=True, text=True, timeout=120)
    finally:
        assert _stop(tracker) == 0
    assert target.returncode == 0, target.stderr
    print(target.stdout)
    result = json.loads(target.stdout.splitlines()[-1])
    assert result['descriptions'], 'the tracker never set robot_description'
    links = result['descriptions'][-1]
    assert links[0] == 'world' and 'left/pelvis' in links and 'left/marker_chest' in links
    assert all(n.startswith('left/') for n in links[1:])
    assert 'hmmapf_tracker' not in result['publishers']['/tf']
    assert 'hmmapf_tracker' not in result['publishers']['/left/robot_description']


def test_every_lens_model_with_roi_and_binning_is_tracked_under_a_namespace(tmp_path):
    """A rational_polynomial camera and a fisheye one whose driver crops and bins, under a
    namespace; then a lens model the tracker does not know, named in a warning.

    This checks the wiring (the calibrations are accepted, the binned image fits its camera):
    with the person near the image centres, a tracker that dropped the lenses tracks about
    as well; test/render/test_render_lenses.py shows the lens in the weights."""
    require_built_package()
    env = isolated_ros_env()
    log = tmp_path / 'tracker.log'
    args = [_tracker_exe(), '--ros-args', '-r', '__ns:=/lens_rig', '-p', 'background_frames:=5',
            '-p', 'n_particles:=20', '-p', 'init_mode:=auto']
    with open(log, 'w') as stream:
        tracker = subprocess.Popen(args, env=env, stdout=stream, stderr=subprocess.STDOUT)
        try:
            feeder = subprocess.run([PYTHON, str(HELPERS / 'tracker_feeder.py'), 'lenses',
                                     '/lens_rig'], env=env, capture_output=True, text=True,
                                    timeout=180)
            alive = tracker.poll() is None
        finally:
            code = _stop(tracker)
    text = log.read_text()
    print(text)
    assert feeder.returncode == 0, feeder.stderr
    assert alive and code == 0 and 'Traceback' not in text
    estimates = [json.loads(line) for line in feeder.stdout.splitlines()][:-1]
    # Both cameras' frames are used: the fisheye's 304x232 image matches the camera its
    # full-resolution calibration, roi and binning make (no 'the camera expects' warning).
    both = [e for e in estimates if e['status'] == 3 and e['n_cameras'] == 2]
    assert len(both) >= 5
    assert 'the camera expects' not in text
    errors = [e['pelvis_error_m'] for e in both if 'pelvis_error_m' in e]
    print('pelvis errors (m):', np.round(errors, 3).tolist())
    assert errors and np.median(errors) < 0.1
    # The unknown model is named; the sets go on with cam0 alone, then with both again.
    assert "distortion model 'fov' is not supported" in text
    assert any(e['n_cameras'] == 1 and e['has_pose'] for e in estimates)
    assert estimates[-1]['n_cameras'] == 2 and estimates[-1]['status'] == 3


def test_camera_extrinsics_come_from_tf_static_in_the_world_frame():
    """No camera_pose topic, no rig file: each optical frame's pose in world_frame on TF."""
    require_built_package()
    args = [_tracker_exe(), '--ros-args', '-p', 'world_frame:=map', '-p', 'background_frames:=5',
            '-p', 'n_particles:=20', '-p', 'init_mode:=auto'] + PACED
    estimates, summary = _answered(_feed(args, 'tf_extrinsics'), 16)
    tracked = [e for e in estimates if e['status'] == 3]
    assert len(tracked) >= 5 and all(e['n_cameras'] == 2 for e in tracked)
    assert summary['tf_parents'] == ['map']          # the body's frames in that world frame


@pytest.mark.parametrize('moving', [True, False])
def test_moving_cameras_take_their_extrinsics_from_tf_only_when_asked(tmp_path, moving):
    """The rig's frame in the world on /tf only (as a robot's odometry), the optical frames
    on the rig on /tf_static: tracked with moving_cameras; without it /tf is not read, so no
    camera has a pose (and the node says so)."""
    require_built_package()
    log = tmp_path / 'tracker.log'
    args = [_tracker_exe(), '--ros-args', '-p', 'world_frame:=map', '-p', 'background_frames:=5',
            '-p', 'n_particles:=20', '-p', 'init_mode:=auto', '-p', f'moving_cameras:={moving}']
    estimates = _feed(args, 'tf_moving', log)[:-1]
    text = log.read_text()
    tracked = [e for e in estimates if e['status'] == 3]
    if moving:
        assert len(tracked) >= 5 and all(e['n_cameras'] == 2 for e in tracked)
    else:
        assert estimates == [] and 'no transform map -> cam0_optical' in text, text
    assert 'Traceback' not in text


def test_a_replayed_input_whose_stamps_jump_back_is_tracked_again(tmp_path):
    require_built_package()
    log = tmp_path / 'tracker.log'
    args = [_tracker_exe(), '--ros-args', '-p', 'background_frames:=5', '-p', 'n_particles:=20',
            '-p', 'init_mode:=auto'] + PACED
    estimates, _ = _answered(_feed(args, 'replayed', log), 28)
    # each pass: 6 background sets, then 8 person sets stamped 7..14 sets after the start
    stamps = [FIRST_STAMP + SET_NS * k for k in range(1, 15)]
    assert [e['stamp'] for e in estimates] == stamps + stamps
    person = set(stamps[6:])
    passes = estimates[:14], estimates[14:]
    tracked = [[e['stamp'] for e in one if e['status'] == 3 and e['stamp'] in person]
               for one in passes]
    # Tracked in both passes, after the jump as before it: automatic initialisation takes the
    # first person set or two of a pass, and the rest are tracked.
    assert all(len(one) >= 5 for one in tracked), tracked
    text = log.read_text()
    assert text.count('time jumped back') == 1 and 'Traceback' not in text


def test_a_second_camera_info_publisher_stamping_0_neither_resets_nor_costs_frames(tmp_path):
    """The issue-30 case: a static camera_info publisher (stamp 0, 5 Hz) beside cam0's driver
    made 40 resets in 4 s; its messages are refused, named and counted, the track goes on."""
    require_built_package()
    args = [_tracker_exe(), '--ros-args', '-p', 'background_frames:=5', '-p', 'n_particles:=20',
            '-p', 'init_mode:=auto', '-p', 'diagnostics_period_s:=0.5'] + PACED
    runs = {}
    for script in ('walk', 'walk_stray_info'):
        log = tmp_path / f'{script}.log'
        estimates, summary = _answered(_feed(args, script, log), 22)
        runs[script] = (sum(e['status'] == 3 for e in estimates), summary, log.read_text())
    tracked, summary, text = runs['walk_stray_info']
    # the stray publisher ran throughout (22 paced sets take seconds), and the tracker lost
    # no set to it and tracked as without it
    assert summary['stray_infos_sent'] >= 5
    assert tracked >= runs['walk'][0] - 2 and tracked >= 10, (tracked, runs['walk'][0])
    diagnostics = summary['tracker_diagnostics']
    assert diagnostics['time_jumps'] == '0' and diagnostics['stamp_outliers'] == '0'
    assert int(diagnostics['stamps_refused']) >= 5, diagnostics
    assert '/cam0/camera_info: a message stamped 0 refused' in text, text
    assert 'time jumped' not in text and 'Traceback' not in text
    assert runs['walk'][1]['tracker_diagnostics']['stamps_refused'] == '0'


def test_a_background_learned_with_the_person_in_view_is_learned_anew_after_a_jump(tmp_path):
    require_built_package()
    log = tmp_path / 'tracker.log'
    args = [_tracker_exe(), '--ros-args', '-p', 'background_frames:=5', '-p', 'n_particles:=20',
            '-p', 'init_mode:=auto', '-p', 'relearn_background_on_jump:=true'] + PACED
    estimates, _ = _answered(_feed(args, 'person_first', log), 28)
    # after the rewind: 6 empty sets (the new background), then 8 person sets
    person = {FIRST_STAMP + SET_NS * k for k in range(7, 15)}
    jumped = next(i for i in range(1, len(estimates))
                  if estimates[i]['stamp'] < estimates[i - 1]['stamp'])
    assert jumped == 14 and estimates[jumped]['stamp'] == FIRST_STAMP + SET_NS
    # the background learned anew from the first 5 empty sets, then the person tracked
    assert [e['status'] for e in estimates[jumped:jumped + 5]] == [0] * 5
    tracked = [e for e in estimates[jumped:] if e['status'] == 3 and e['stamp'] in person]
    assert len(tracked) >= 3, [e['status'] for e in estimates]
    text = log.read_text()
    assert 'learning the background anew' in text and 'Traceback' not in text


def test_camera_info_stamped_off_its_image_is_named_and_that_camera_paired_by_arrival(tmp_path):
    """Paired by stamp, cam1's camera_info 8 ms off its images would stall every set of the
    rig: the tracker names the camera and the offset and pairs that camera's camera_info by
    arrival; camera_info_pairing:=arrival does so for every camera from the start."""
    require_built_package()
    base = [_tracker_exe(), '--ros-args', '-p', 'background_frames:=5', '-p',
            'n_particles:=20', '-p', 'init_mode:=auto'] + PACED
    runs = {}
    for pairing, script in (('stamp', 'info_offset'), ('arrival', 'info_offset_paced')):
        log = tmp_path / f'{pairing}.log'
        lines = _feed(base + ['-p', f'camera_info_pairing:={pairing}'], script, log)
        runs[pairing] = (lines[:-1], lines[-1]['summary'], log.read_text())
        if pairing == 'arrival':
            _answered(lines, 36)
    estimates, summary, text = runs['stamp']
    assert summary['unanswered'] == [], summary['unanswered']     # every paced set answered
    person = {FIRST_STAMP + SET_NS * k for k in range(21, 37)}
    tracked = [e for e in estimates if e['status'] == 3 and e['stamp'] in person]
    assert len(tracked) >= 10 and all(e['n_cameras'] == 2 for e in tracked), estimates
    assert 'cam1: camera_info is stamped +8.0 ms from its image, beyond sync_slop_s (5 ms)' \
        in text and "so cam1's images take its latest camera_info" in text, text
    assert text.count('camera_info is stamped') == 1 and 'Traceback' not in text
    estimates, _, text = runs['arrival']
    assert sum(e['status'] == 3 for e in estimates) >= 10, estimates
    assert 'camera_info is stamped' not in text and 'Traceback' not in text


def test_a_camera_info_whose_frame_id_changes_is_reported_and_placed_by_its_new_frame(
        tmp_path):
    require_built_package()
    log = tmp_path / 'tracker.log'
    args = [_tracker_exe(), '--ros-args', '-p', 'background_frames:=5', '-p', 'n_particles:=20',
            '-p', 'init_mode:=auto', '-p', 'world_frame:=map'] + PACED
    estimates, _ = _answered(_feed(args, 'frame_change', log), 22)
    text = log.read_text()
    assert "cam1: camera_info frame_id changed from 'cam1_optical' to 'cam1_elsewhere': the " \
        'camera is placed by cam1_elsewhere from now on' in text, text
    assert "cam1: camera_info frame_id changed from 'cam1_elsewhere' to 'cam1_optical'" in text
    # cam1's 4 sets in a frame nowhere on TF: left out (named), never placed by its old pose
    by_stamp = {e['stamp']: e for e in estimates}
    moved = [by_stamp[FIRST_STAMP + SET_NS * k] for k in range(13, 17)]
    assert all(e['n_cameras'] == 1 for e in moved), moved
    assert 'no transform map -> cam1_elsewhere' in text, text
    after = [by_stamp[FIRST_STAMP + SET_NS * k] for k in range(17, 23)]
    assert sum(e['status'] == 3 and e['n_cameras'] == 2 for e in after) >= 3, after
    assert 'Traceback' not in text


def test_camera_names_may_hold_a_namespace():
    require_built_package()
    args = [_tracker_exe(), '--ros-args', '-p', 'cameras:=[rig/left, rig/right]',
            '-p', 'background_frames:=5', '-p', 'n_particles:=20', '-p', 'init_mode:=auto'] + PACED
    estimates, _ = _answered(_feed(args, 'rig_names'), 16)
    tracked = [e for e in estimates if e['status'] == 3]
    assert len(tracked) >= 5 and all(e['n_cameras'] == 2 for e in tracked)


def test_calibration_from_a_rig_file_and_the_visual_outputs_at_their_rate(tmp_path):
    require_built_package()
    import yaml
    from helpers.cone_scenes import ConeScene
    from hmmapf_ros.camera.rig import CameraRig, rig_to_dict
    rig = tmp_path / 'rig.yaml'
    rig.write_text(yaml.safe_dump(rig_to_dict(CameraRig(ConeScene('07_01', n_frames=30).cameras))))
    args = [_tracker_exe(), '--ros-args', '-p', f'calibration_file:={rig}',
            '-p', 'background_frames:=5', '-p', 'n_particles:=20', '-p', 'evidence_scale:=1.0',
            '-p', 'publish_debug_images:=true', '-p', 'init_mode:=auto',
            '-p', 'visualization_rate_hz:=5.0', '-p', 'diagnostics_period_s:=0.2'] + PACED
    estimates, summary = _answered(_feed(args, 'calibration_file'), 26)
    tracked = [e for e in estimates if e['status'] == 3]
    assert len(tracked) >= 5 and all(e['n_cameras'] == 2 for e in tracked)
    # the model overlaid on cam0's image, and 10 cones + a stick figure for RViz
    assert summary['debug_images'] >= 2 and summary['debug_size'] == [320, 240, 'rgb8']
    assert summary['visualizations'] >= 2 and summary['vis_markers'] == 11
    # at 5 Hz of the sets' stamps (they are 50 ms apart): never two within 200 ms (less the
    # 5 % StampRate allows), where every set would give them 50 ms apart
    for key in ('vis_stamps', 'debug_stamps'):
        gaps = [b - a for a, b in zip(summary[key], summary[key][1:])]
        assert gaps and min(gaps) >= 190_000_000, (key, gaps)
    # debug images of cam0 only, whose topic the feeder subscribes to, not of cam1: every
    # one the node made was received
    published = summary['tracker_diagnostics']
    assert int(published['debug_images_published']) == summary['debug_images']
    assert int(published['visualizations_published']) == summary['visualizations']
    assert float(published['publish_ms']) > 0.0


@pytest.mark.parametrize('override, reason', [
    ('n_particles:=1', 'n_particles'),
    ('filter:=sir', 'filter must be one of'),
    ('cameras:=[cam0, cam0]', 'distinct'),
    ('initial_pose:=[0.0, 1.0]', 'initial_pose must be 31'),
    ('model_file:=/no/such/model.npz', 'no such file'),
    ('temperature:=1.5', 'temperature'),
    ('max_wait_s:=-0.5', 'max_wait_s'),
])
def test_bad_parameters_are_refused_with_a_reason(override, reason):
    require_built_package()
    result = subprocess.run([_tracker_exe(), '--ros-args', '-p', override],
                            env=isolated_ros_env(), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert reason in result.stderr
    assert 'Traceback' not in result.stderr


def test_parameters_change_at_run_time_only_when_allowed(tmp_path):
    require_built_package()
    env = isolated_ros_env()
    tracker = subprocess.Popen([_tracker_exe()], env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    try:
        result = subprocess.run([PYTHON, str(HELPERS / 'set_parameters.py'),
                                 '/hmmapf_tracker'], env=env, capture_output=True, text=True,
                                timeout=60)
    finally:
        assert _stop(tracker) == 0
    assert result.returncode == 0, result.stderr
    outcome = json.loads(result.stdout)
    assert outcome['sync_slop_s=0.02']['successful']
    assert not outcome['sync_slop_s=5.0']['successful']          # out of range
    assert outcome['max_wait_s=0.0']['successful']
    assert not outcome['max_wait_s=2.0']['successful']
    assert not outcome['n_particles=100']['successful']          # read-only
    assert 'read-only' in outcome['n_particles=100']['reason'].lower() or \
        'read only' in outcome['n_particles=100']['reason'].lower()
