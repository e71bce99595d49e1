"""Scale-out: player -> one evidence node per camera -> tracker (input_mode evidence), over DDS.

The same bag is tracked twice with the same seed: once by the all-in-one tracker, once by a
tracker that only filters the maps of two ``evidence`` nodes (separate processes). The
estimates must be the same, set for set: the evidence nodes compute exactly the maps the
all-in-one tracker computes, and they reach the filter unchanged (32FC1).
"""

import json
import signal
import subprocess
import time

import numpy as np
import pytest

from helpers.paths import HELPERS
from helpers.ros import executable, isolated_ros_env, PYTHON, render_small_bag

pytestmark = pytest.mark.ros
N_BACKGROUND, N_PERSON = 14, 16
RATE = 0.15                 # 9 sets/s: both pipelines keep up, so no set is dropped
TRACKING = 3


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return render_small_bag(tmp_path_factory.mktemp('bag') / 'bag', N_BACKGROUND, N_PERSON)


def _first_person_pose(bag):
    """The ground-truth pose of the bag's first person frame, as a ROS parameter value."""
    from hmmapf_ros.bags.dataset_reader import open_dataset_bag
    with open_dataset_bag(bag) as reader:
        pose = reader.ground_truth.poses[0]
    return '[' + ', '.join(repr(float(v)) for v in pose) + ']'


def _run(tmp_path, bag, evidence_nodes):
    env = isolated_ros_env()
    tmp_path.mkdir()
    out = tmp_path / 'estimates.jsonl'
    common = ['-p', 'background_frames:=10']
    processes, logs = [], []

    def start(name, args):
        log = tmp_path / f'{name}.log'
        with open(log, 'w') as stream:
            processes.append(subprocess.Popen(args, env=env, stdout=stream,
                                              stderr=subprocess.STDOUT))
        logs.append(log)
        return processes[-1]

    try:
        start('listener', [PYTHON, '-P', str(HELPERS / 'estimate_listener.py'), str(out)])
        if evidence_nodes:
            for cam in ('cam0', 'cam1'):
                start(f'evidence_{cam}', [executable('evidence'), '--ros-args', '-p',
                                          f'camera:={cam}', *common])
        # From the first person frame's true pose (init_mode pose), not from the ground-truth
        # topic: whether that frame's ground truth comes before its images is a race, and a
        # pipeline that misses it starts one frame later, with other estimates from then on.
        tracker = start('tracker', [
            executable('tracker'), '--ros-args', '-p', 'n_particles:=20', '-p', 'seed:=3', '-p',
            'init_mode:=pose', '-p', f'initial_pose:={_first_person_pose(bag)}',
            '-p', 'camera_timeout_s:=30.0', *common] +
            (['-p', 'input_mode:=evidence'] if evidence_nodes else []))
        time.sleep(3.0)
        player = start('player', [executable('player'), '--ros-args', '-p', f'bag:={bag}', '-p',
                                  f'rate:={RATE}', '-p', 'wait_for_subscribers_s:=20.0',
                                  # each set once the tracker has answered the one before, so
                                  # both runs filter every set, however busy the machine
                                  '-p', 'pace_on_topic:=/hmmapf/estimate'])
        assert player.wait(timeout=120) == 0
        time.sleep(3.0)
    finally:
        for process in reversed(processes):
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in processes:
            try:
                process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
    text = ' | '.join(log.read_text() for log in logs)
    assert 'Traceback' not in text, text
    assert tracker.returncode == 0, text
    return [json.loads(line) for line in out.read_text().splitlines()], text


def test_evidence_nodes_give_the_all_in_one_trackers_estimates(tmp_path, bag):
    alone, _ = _run(tmp_path / 'alone', bag, evidence_nodes=False)
    spread, text = _run(tmp_path / 'spread', bag, evidence_nodes=True)
    assert 'background learned; publishing evidence' in text
    tracked = {e['stamp']: e for e in alone if e['status'] == TRACKING}
    tracked_spread = {e['stamp']: e for e in spread if e['status'] == TRACKING}
    assert len(tracked) >= N_PERSON - 3, [e['status'] for e in alone]
    assert sorted(tracked_spread) == sorted(tracked)
    for stamp, estimate in tracked.items():
        assert tracked_spread[stamp]['n_cameras'] == estimate['n_cameras'] == 2
        np.testing.assert_array_equal(tracked_spread[stamp]['joints'], estimate['joints'])


def test_evidence_nodes_republish_the_calibration_of_their_maps_for_every_lens(tmp_path):
    """Evidence nodes for a rational_polynomial camera and a cropped, binned fisheye (the
    tracker_feeder 'lenses' script, under a namespace): each republishes the calibration of its
    maps' pixel grid (the delivered image's camera at evidence_scale 0.5, so no roi and no
    binning, the lens unchanged), and a tracker filtering those maps tracks with both."""
    from hmmapf_ros.camera import Camera
    env = isolated_ros_env()
    ns = '/lens_rig'
    common = ['-r', f'__ns:={ns}', '-p', 'background_frames:=5']
    processes = []
    try:
        for cam in ('cam0', 'cam1'):
            processes.append(subprocess.Popen(
                [executable('evidence'), '--ros-args', '-p', f'camera:={cam}', *common],
                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        processes.append(subprocess.Popen(
            [executable('tracker'), '--ros-args', '-p', 'input_mode:=evidence', '-p',
             'n_particles:=20', '-p', 'init_mode:=auto', *common],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        feeder = subprocess.run([PYTHON, str(HELPERS / 'tracker_feeder.py'), 'lenses', ns],
                                env=env, capture_output=True, text=True, timeout=180)
    finally:
        for process in processes:
            process.send_signal(signal.SIGINT)
        for process in processes:
            try:
                process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
    assert feeder.returncode == 0, feeder.stderr
    lines = [json.loads(line) for line in feeder.stdout.splitlines()]
    estimates, summary = lines[:-1], lines[-1]['summary']
    assert [p.returncode for p in processes] == [0, 0, 0]
    infos = summary['evidence_infos']
    assert sorted(infos) == ['cam0', 'cam1']
    for cam, model in (('cam0', 'rational_polynomial'), ('cam1', 'equidistant')):
        delivered = summary['delivered_cameras'][cam]
        expected = Camera(cam, np.reshape(delivered['k'], (3, 3)), delivered['d'],
                          delivered['width'], delivered['height'], np.eye(3), np.zeros(3),
                          delivered['distortion_model']).scaled(0.5)
        info = infos[cam]
        assert info['distortion_model'] == model
        assert (info['width'], info['height']) == (expected.width, expected.height)
        np.testing.assert_allclose(info['k'], expected.K.ravel(), rtol=0, atol=1e-9)
        np.testing.assert_array_equal(info['d'], expected.D)
        assert info['binning'] == [0, 0] and info['roi'] == [0, 0, 0, 0]
    assert (infos['cam1']['width'], infos['cam1']['height']) == (152, 116)  # 608x464 / 2 / 2
    assert any(e['status'] == TRACKING and e['n_cameras'] == 2 for e in estimates)
