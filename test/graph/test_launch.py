"""The launch files' processes over real DDS: play_and_track plays a bag, tracks it and ends
with it.

`launch` and `launch_ros` have no Jazzy wheels (pip finds no ros-jazzy-launch or
ros-jazzy-launch-ros), so ``ros2 launch`` cannot run here: the first test runs the processes of
the launch file's plan (hmmapf_ros.ros.launch_plan) with the command lines ``ros2 launch``
gives them, and ends them as its OnProcessExit handler does; the second runs the launch file
itself wherever launch_ros is installed.
"""

import json
from pathlib import Path
import signal
import subprocess
import time

import pytest

from helpers.paths import HELPERS, REPO
from helpers.ros import executable, isolated_ros_env, PYTHON, render_small_bag, \
    require_built_package

pytestmark = pytest.mark.ros
N_BACKGROUND, N_PERSON = 6, 8


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return render_small_bag(tmp_path_factory.mktemp('launch') / 'bag', N_BACKGROUND, N_PERSON)


def _params_file(tmp_path):
    # a light tracker that learns its background from the bag's empty-room frames
    path = tmp_path / 'tracker.yaml'
    path.write_text(json.dumps({'hmmapf_tracker': {'ros__parameters': {
        'background_frames': N_BACKGROUND - 2, 'n_particles': 20, 'n_layers': 3}}}))
    return path


def _stop(process, timeout=20):
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
    try:
        return process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        return None


def test_play_and_track_tracks_the_bag_and_ends_when_the_bag_ends(bag, tmp_path):
    require_built_package()
    from hmmapf_ros.ros.launch_plan import command_line, play_and_track_plan
    env = isolated_ros_env()
    plans = play_and_track_plan({'bag': str(bag), 'rate': '0.5', 'params_file':
                                 str(_params_file(tmp_path)), 'cameras': 'cam0,cam1',
                                 'world_frame': 'world', 'init_mode': 'ground_truth'})
    estimates = tmp_path / 'estimates.jsonl'
    listener = subprocess.Popen([PYTHON, str(HELPERS / 'estimate_listener.py'),
                                 str(estimates)], env=env)
    logs, processes = {}, {}
    (ender,) = [p for p in plans if p.ends_launch]
    try:
        # the player last, once this test's listener has found the tracker's estimates (it
        # waits for the tracker's image subscriptions itself, as under ros2 launch)
        for plan in sorted(plans, key=lambda p: p.ends_launch):
            if plan is ender:
                deadline = time.monotonic() + 60
                while not Path(f'{estimates}.ready').exists() and time.monotonic() < deadline:
                    time.sleep(0.1)
            logs[plan.name] = open(tmp_path / f'{plan.name}.log', 'w')
            processes[plan.name] = subprocess.Popen(
                command_line(plan, executable(plan.executable)), env=env,
                stdout=logs[plan.name], stderr=subprocess.STDOUT)
        # the player plays the bag once and exits 0 by itself ...
        assert processes[ender.name].wait(timeout=240) == 0
        time.sleep(2.0)                     # the tracker's last set
    finally:
        # ... whereupon the launch shuts the others down (SIGINT), each exiting 0
        codes = {name: _stop(p) for name, p in processes.items()}
        _stop(listener)
        for stream in logs.values():
            stream.close()
    assert codes == {'player': 0, 'hmmapf_tracker': 0}
    tracker_log = (tmp_path / 'hmmapf_tracker.log').read_text()
    assert 'Traceback' not in tracker_log and "cameras ['cam0', 'cam1']" in tracker_log
    # the tracker subscribed before the player played (no 10 s wait for /clock to start)
    assert 'every image topic has a subscriber' in (tmp_path / 'player.log').read_text()
    lines = [json.loads(line) for line in estimates.read_text().splitlines()]
    assert lines and any(e['status'] == 3 for e in lines), [e['status'] for e in lines]


def test_the_launch_files_run_under_ros2_launch(bag, tmp_path, monkeypatch):
    pytest.importorskip('launch_ros', reason='launch and launch_ros have no ROS 2 Jazzy '
                        'wheels on PyPI (ros-jazzy-launch, ros-jazzy-launch-ros), so the '
                        'launch files cannot run here; the test above runs their processes')
    from launch import LaunchDescription, LaunchService
    from launch.actions import IncludeLaunchDescription
    from launch.launch_description_sources import PythonLaunchDescriptionSource
    for name, value in isolated_ros_env().items():      # its own ROS_DOMAIN_ID
        monkeypatch.setenv(name, value)
    include = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(str(REPO / 'launch' / 'play_and_track.launch.py')),
        launch_arguments={'bag': str(bag), 'rate': '0.5', 'init_mode': 'ground_truth',
                          'params_file': str(_params_file(tmp_path))}.items())
    service = LaunchService()
    service.include_launch_description(LaunchDescription([include]))
    # returns (0) once the player has played the bag and the launch has shut down
    assert service.run() == 0
