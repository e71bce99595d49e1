"""The tracker as a managed (lifecycle) node over real DDS: its transitions, ~/reset and
~/initial_pose. (With autostart, the default, every other graph test runs it as before.)"""

import json
import signal
import subprocess

import numpy as np
import pytest

from helpers.paths import HELPERS
from helpers.ros import executable, isolated_ros_env, PYTHON, require_built_package

pytestmark = pytest.mark.ros
# as test_tracker_node.py's paced scripts: a pause between paced sets is not a camera gone
COMMON = ['-p', 'background_frames:=5', '-p', 'n_particles:=20', '-p', 'camera_timeout_s:=30.0']


def _stop(process, timeout=20):
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
    try:
        return process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        return None


def _run(args, env, timeout=180):
    done = subprocess.run(args, env=env, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr
    print(done.stdout)                          # shown when a test fails
    return [json.loads(line) for line in done.stdout.splitlines()]


def test_without_autostart_the_node_waits_and_follows_its_transitions(tmp_path):
    require_built_package()
    env = isolated_ros_env()
    log = tmp_path / 'tracker.log'
    with open(log, 'w') as stream:
        tracker = subprocess.Popen([executable('tracker'), '--ros-args', '-p',
                                    'autostart:=false'] + COMMON, env=env, stdout=stream,
                                   stderr=subprocess.STDOUT)
        try:
            steps = _run([PYTHON, str(HELPERS / 'lifecycle_client.py'), '/hmmapf_tracker',
                          'configure', 'activate', 'deactivate', 'cleanup', 'configure',
                          'activate'], env)
        finally:
            code = _stop(tracker)
    assert code == 0, log.read_text()
    seen = [(s['transition'], s['success'], s['state'], s['info_subscribers'] > 0,
             s['reset_service']) for s in steps]
    assert seen == [
        ('start', True, 'unconfigured', False, False),      # nothing loaded, nothing read
        ('configure', True, 'inactive', False, True),       # loaded, outputs, ~/reset
        ('activate', True, 'active', True, True),           # subscribed: tracking
        ('deactivate', True, 'inactive', False, True),
        ('cleanup', True, 'unconfigured', False, False),
        ('configure', True, 'inactive', False, True),       # and again
        ('activate', True, 'active', True, True)]
    assert 'Traceback' not in log.read_text()


def test_a_configuration_that_cannot_load_fails_configure_and_the_node_stays(tmp_path):
    """Without autostart a bad file fails the transition (the node keeps running); with it,
    the process ends with status 2 and one line, as before."""
    require_built_package()
    env = isolated_ros_env()
    bad = ['-p', f'model_file:={tmp_path / "missing.npz"}']
    tracker = subprocess.Popen([executable('tracker'), '--ros-args', '-p', 'autostart:=false']
                               + bad, env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    try:
        steps = _run([PYTHON, str(HELPERS / 'lifecycle_client.py'), '/hmmapf_tracker',
                      'configure'], env)
        assert tracker.poll() is None
    finally:
        assert _stop(tracker) == 0
    assert [(s['transition'], s['success'], s['state']) for s in steps] == [
        ('start', True, 'unconfigured'), ('configure', False, 'unconfigured')]
    started = subprocess.run([executable('tracker'), '--ros-args'] + bad, env=env,
                             capture_output=True, text=True, timeout=120)
    assert started.returncode == 2 and 'missing.npz' in started.stderr
    assert 'Traceback' not in started.stderr


def test_reset_forgets_the_track_and_the_background():
    require_built_package()
    env = isolated_ros_env()
    tracker = subprocess.Popen([executable('tracker'), '--ros-args', '-p', 'init_mode:=auto']
                               + COMMON, env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    try:
        first = _run([PYTHON, str(HELPERS / 'tracker_feeder.py'), 'best_effort'], env)
        (reset,) = _run([PYTHON, str(HELPERS / 'tracker_requests.py'), 'reset',
                         '/hmmapf_tracker'], env)
        second = _run([PYTHON, str(HELPERS / 'tracker_feeder.py'), 'best_effort'], env)
    finally:
        assert _stop(tracker) == 0
    assert reset['success'] and 'background anew' in reset['message']
    for lines in (first, second):
        assert lines[-1]['summary']['unanswered'] == []
        assert sum(e['status'] == 3 for e in lines[:-1]) >= 5
    # the first run learned the background, tracked; after the reset the background is learned
    # again (status 0, WAITING_FOR_BACKGROUND), where a replay alone keeps it
    assert first[0]['status'] == 0 and second[0]['status'] == 0


def test_an_initial_pose_starts_the_track_from_it():
    """init_mode ground_truth and no ground truth: nothing would start the track but the pose
    sent on ~/initial_pose (the first person frame's true pose)."""
    require_built_package()
    from helpers.cone_scenes import ConeScene
    pose = ConeScene('07_01', n_frames=30, n_cameras=2).poses[0]   # tracker_feeder's scene
    env = isolated_ros_env()
    tracker = subprocess.Popen([executable('tracker'), '--ros-args', '-p',
                                'init_mode:=ground_truth'] + COMMON, env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    sender = None
    try:
        sender = subprocess.Popen([PYTHON, str(HELPERS / 'tracker_requests.py'),
                                   'initial_pose', '/hmmapf_tracker',
                                   json.dumps(pose.tolist())], env=env,
                                  stdout=subprocess.PIPE, text=True)
        assert json.loads(sender.stdout.readline()) == {'published': True}
        lines = _run([PYTHON, str(HELPERS / 'tracker_feeder.py'), 'best_effort'], env)
    finally:
        if sender is not None:
            _stop(sender)
            sender.stdout.close()
        assert _stop(tracker) == 0
    estimates = lines[:-1]
    tracked = [e for e in estimates if e['status'] == 3]
    assert len(tracked) >= 5, [e['status'] for e in estimates]
    # started where it was told (as init_mode pose, once the background is learned): the
    # pelvis of the first tracked person sets within 0.1 m of the truth
    person = [e for e in tracked if 'pelvis_error_m' in e]
    assert len(person) >= 5
    assert np.median([e['pelvis_error_m'] for e in person[:5]]) < 0.1
