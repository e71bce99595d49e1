"""player -> tracker -> recorder in separate processes over real DDS on loopback.

A short bag (2 cameras at half size, 20 empty-room + 20 person frames of trial 07_01) is
played slowly enough that the tracker keeps up; ground-truth initialisation.
"""

import numpy as np
import pytest

from helpers.ros import require_built_package

pytestmark = pytest.mark.ros
N_BACKGROUND, N_PERSON = 20, 20
RATE = 0.15                  # 9 sets/s: far below what the tracker manages at half size
TRACKER_BACKGROUND = 14
# The tracker ignores sets until its camera watchdog (0.25 s timer) first sees the cameras:
# at 9 sets/s 1-3 sets at the start are never synchronised (reported to the tracker owner);
# 5 allows for a late timer under load and still keeps person frames out of the background.
STARTUP_LOSS_MAX = 5
# Mean absolute marker error bound on the tracked frames. Measured: 70.0, 72.9 and 101.6 mm
# (first synchronised set 2, 1 and 3: the background model differs) when the first person set
# starts from ground truth, 111 mm once when it started without (see below). A lost track is
# far above (standard APF on the demo bag: 216-242 mm over 2 s). (The tracker's default body
# shape alone puts the true pose 15 mm off the subject's markers.)
ERROR_BOUND_MM = 150.0
# Sets the tracker may drop although it keeps up on average: the shared machine sometimes
# stalls the process (once, a 0.47 s pause in 6 runs dropped 2 sets). Each drop must be
# counted in /diagnostics; every processed set keeps its stamp and order.
MAX_DROPPED = 2


@pytest.fixture(scope='module')
def small_bag(tmp_path_factory):
    require_built_package()
    from hmmapf_ros.cli import render_dataset
    path = tmp_path_factory.mktemp('pipeline') / 'bag'
    status = render_dataset.main([
        '--trial', '07_01', '--rig', 'rig_2cam.yaml', '--scale', '0.5',
        '--frames', str(N_PERSON), '--background-frames', str(N_BACKGROUND),
        '--out', str(path), '--quiet'])
    assert status == 0
    return path


def test_one_estimate_per_set_with_its_stamp_and_a_small_error(small_bag, tmp_path):
    from hmmapf_ros.bags.reader import BagReader
    from hmmapf_ros.cli.demo import Processes, ros_environment, run_nodes
    from hmmapf_ros.evaluation.recorded_run import analyse_run, read_dataset_index
    from hmmapf_ros.tracking import TrackStatus
    TRACKING = TrackStatus.TRACKING.code
    recorded = tmp_path / 'outputs'
    with Processes(ros_environment(tmp_path), tmp_path) as procs:
        run_nodes(procs, small_bag, recorded,
                  {'cameras': '[cam0, cam1]', 'background_frames': str(TRACKER_BACKGROUND),
                   'init_mode': 'ground_truth'},
                  {'rate': str(RATE)}, 60.0)
        assert all(p.returncode == 0 for p in procs.procs.values())

    stamps = read_dataset_index(small_bag)['frame_stamps']
    assert len(stamps) == N_BACKGROUND + N_PERSON
    analysis = analyse_run(small_bag, recorded)
    assert analysis.gt_matched == N_PERSON     # the recorder got all the ground truth played
    got = [e.stamp_ns for e in analysis.estimates]      # in receive order
    assert got and got[0] in stamps
    first = stamps.index(got[0])
    assert first <= STARTUP_LOSS_MAX
    # From the first synchronised set on: one estimate per processed set, in order, with its
    # stamp; a set without an estimate was dropped and counted so.
    assert got == [s for s in stamps[first:] if s in set(got)]
    missing = len(stamps[first:]) - len(got)
    diagnostics = analysis.diagnostics
    assert int(diagnostics['dropped_sets']) == missing <= MAX_DROPPED
    assert int(diagnostics['sets']) == int(diagnostics['processed']) + missing
    assert int(diagnostics['processed']) == len(got)
    assert diagnostics['errors'] == '0'
    # Person frames tracked from ground-truth initialisation, close to the truth.
    person = analysis.person_estimates
    assert len(person) >= N_PERSON - MAX_DROPPED
    frames = [e.frame for e in person]
    assert frames == sorted(set(frames))
    assert N_BACKGROUND <= frames[0] <= N_BACKGROUND + MAX_DROPPED
    assert frames[-1] < N_BACKGROUND + N_PERSON
    # The bag publishes a frame's ground truth after its images: the tracker may take the
    # first person set before it arrives (it then waits, 'initialising'). Every later one is
    # tracked.
    assert all(e.status == TRACKING for e in person[1:]), [e.status for e in person]
    errors = analysis.errors_mm()
    assert errors.size >= N_PERSON - 1 - MAX_DROPPED
    print(f'first synchronised set {first}, first person status {person[0].status}, '
          f'mean error {np.mean(errors):.1f} mm', np.round(errors))
    assert float(np.mean(errors)) < ERROR_BOUND_MM, errors
    # Markers and joint states: one per tracked set (a set still waiting for its ground truth
    # has no pose), with the estimates' stamps.
    tracked = [e.stamp_ns for e in person if e.status == TRACKING]
    with BagReader(recorded) as reader:
        for topic in ('/hmmapf/markers', '/hmmapf/joint_states'):
            out = [reader.deserialize(m).header.stamp for m in reader.messages(topics=[topic])]
            assert [s.sec * 10**9 + s.nanosec for s in out] == tracked
