"""Evaluating a recorded run (hmmapf_ros.evaluation.recorded_run) on bags with known answers."""

import cv2
import numpy as np
import pytest

from hmmapf_ros.bags.dataset_writer import DatasetBagWriter
from hmmapf_ros.bags.recording import BagRecorder
from hmmapf_ros.bags.types import project_typestore
from hmmapf_ros.evaluation.recorded_run import analyse_run, error_plot, overlay_grid
from hmmapf_ros.tracking import TrackStatus
from hmmapf_ros.camera.rig import load_rig

N_BACKGROUND, N_PERSON = 3, 6
FPS = 60.0
RATE = 0.25
PERIOD_NS = int(1e9 / (FPS * RATE))       # wall time between sets, as a player at rate 0.25
T0_NS = 1_800_000_000 * 10**9             # when the restamping player published frame 0
OFFSET_M = np.array([0.01, 0.0, 0.0])     # every estimated marker 10 mm off in x


def _time(types, stamp_ns):
    return types['builtin_interfaces/msg/Time'](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)


def _marker_set(types, stamp_ns, markers):
    return types['hmmapf_ros/msg/MarkerSet'](
        header=types['std_msgs/msg/Header'](stamp=_time(types, stamp_ns), frame_id='world'),
        names=[f'm{i}' for i in range(15)],
        positions=[types['geometry_msgs/msg/Point'](x=float(x), y=float(y), z=float(z))
                   for x, y, z in markers], spread_m=np.zeros(0))


def _estimate(types, stamp_ns, status, markers):
    empty = np.zeros(0)
    pose = np.zeros(31) if markers is not None else empty
    marker_set = _marker_set(types, stamp_ns, markers if markers is not None
                             else np.zeros((0, 3)))
    return types['hmmapf_ros/msg/PoseEstimate'](
        header=types['std_msgs/msg/Header'](stamp=_time(types, stamp_ns), frame_id='world'),
        status=status, reinitialisations=0, filter='hmm_apf', n_particles=40, n_layers=5,
        n_cameras=2, joint_names=[], joint_positions=pose, best_joint_positions=pose,
        markers=marker_set, best_markers=marker_set, effective_sample_size=10.0,
        best_log_weight=-1.0, mean_log_weight=-2.0, annealing_betas=empty, hmm_state=-1,
        timing_names=[], timing_s=empty)


@pytest.fixture
def bags(tmp_path, rng):
    """A dataset bag and a run recorded from it with known stamps, latencies and errors."""
    return _write_bags(tmp_path, rng, n_gt_missed=2)


def _write_bags(tmp_path, rng, n_gt_missed):
    store = project_typestore()
    types = store.types
    rig = load_rig('rig_2cam.yaml').scaled(0.125)
    truth = {}
    dataset = tmp_path / 'dataset'
    description = {'cameras': [c.name for c in rig.cameras], 'fps': FPS,
                   'n_background_frames': N_BACKGROUND}
    with DatasetBagWriter(dataset, rig.cameras, FPS, description) as writer:
        for k in range(N_BACKGROUND + N_PERSON):
            images = [rng.integers(0, 255, (c.height, c.width, 3), dtype=np.uint8)
                      for c in rig.cameras]
            if k < N_BACKGROUND:
                writer.write_frame(k, images)
            else:
                truth[k] = rng.normal(size=(15, 3)) * 0.3 + [0.0, 0.0, 1.0]
                writer.write_frame(k, images, np.zeros(31), truth[k])
    recorded = tmp_path / 'recorded'
    jitter_ns = rng.integers(0, PERIOD_NS // 10, N_BACKGROUND + N_PERSON)
    new_stamp = [T0_NS + k * PERIOD_NS + int(jitter_ns[k])
                 for k in range(N_BACKGROUND + N_PERSON)]
    latency_ns = {}
    with BagRecorder(recorded) as bag:
        for topic, type_name in (('/hmmapf/estimate', 'hmmapf_ros/msg/PoseEstimate'),
                                 ('/ground_truth/markers', 'hmmapf_ros/msg/MarkerSet'),
                                 ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')):
            bag.add_topic(topic, type_name)
        # The recorder missed the ground truth of the first person frames.
        for k in sorted(truth)[n_gt_missed:]:
            data = store.serialize_cdr(_marker_set(types, new_stamp[k], truth[k]),
                                       'hmmapf_ros/msg/MarkerSet')
            bag.write('/ground_truth/markers', new_stamp[k] + 1000, data)
        # Estimates for every frame but the first; the person frames tracked.
        for k in range(1, N_BACKGROUND + N_PERSON):
            person = k in truth
            latency_ns[k] = 20_000_000 + 1_000_000 * k
            msg = _estimate(types, new_stamp[k], TrackStatus.TRACKING.code if person else 0,
                            truth[k] + OFFSET_M if person else None)
            bag.write('/hmmapf/estimate', new_stamp[k] + latency_ns[k],
                      store.serialize_cdr(msg, 'hmmapf_ros/msg/PoseEstimate'))
        # Diagnostics while the sets arrive (before the last estimate), and after the end.
        last_estimate_ns = new_stamp[-1] + latency_ns[N_BACKGROUND + N_PERSON - 1]
        for log_ns, level, rate in ((last_estimate_ns - PERIOD_NS, 1, '14.90'),
                                    (last_estimate_ns, 0, '15.10'),
                                    (T0_NS + 10**10, 0, '0.00')):
            values = [types['diagnostic_msgs/msg/KeyValue'](key=key, value=value)
                      for key, value in (('dropped_sets', '0'), ('processing_rate_hz', rate))]
            status = types['diagnostic_msgs/msg/DiagnosticStatus'](
                level=level, name='hmmapf_tracker: tracking', message='tracking',
                hardware_id='x', values=values)
            array = types['diagnostic_msgs/msg/DiagnosticArray'](
                header=types['std_msgs/msg/Header'](stamp=_time(types, log_ns), frame_id=''),
                status=[status])
            bag.write('/diagnostics', log_ns, store.serialize_cdr(
                array, 'diagnostic_msgs/msg/DiagnosticArray'))
    return dataset, recorded, latency_ns


def test_frames_errors_latencies_and_rate(bags):
    dataset, recorded, latency_ns = bags
    analysis = analyse_run(dataset, recorded)
    assert analysis.n_sets_played == N_BACKGROUND + N_PERSON
    assert analysis.n_person_frames == N_PERSON
    assert analysis.cameras == ['cam0', 'cam1']
    assert len(analysis.estimates) == N_BACKGROUND + N_PERSON - 1
    assert analysis.gt_matched == N_PERSON - 2
    # The two person frames without recorded ground truth are placed by timing.
    assert analysis.n_frames_by_time >= 2
    person = analysis.person_estimates
    assert [e.frame for e in person] == list(range(N_BACKGROUND, N_BACKGROUND + N_PERSON))
    np.testing.assert_allclose(analysis.errors_mm(), 10.0, rtol=1e-9)
    np.testing.assert_allclose(analysis.latencies_ms(),
                               [latency_ns[e.frame] * 1e-6 for e in person], rtol=1e-12)
    # Person estimates arrive one period (plus jitter and growing latency) apart.
    assert analysis.processing_rate_hz() == pytest.approx(FPS * RATE, rel=0.1)
    assert analysis.status_counts() == {'waiting_for_background': N_BACKGROUND - 1,
                                        'tracking': N_PERSON}
    # The last status, and the last one recorded by the time the last estimate was.
    assert analysis.diagnostics == {'dropped_sets': '0', 'processing_rate_hz': '0.00'}
    assert analysis.diagnostics_level == 0
    assert analysis.diagnostics_while_running == {'dropped_sets': '0',
                                                  'processing_rate_hz': '15.10'}


def test_frames_from_the_playback_schedule_without_ground_truth(tmp_path, rng):
    dataset, recorded, _ = _write_bags(tmp_path, rng, n_gt_missed=N_PERSON)
    assert analyse_run(dataset, recorded).person_estimates == []
    # Frame k (stamp epoch + (k + 1) / fps) was published (k + 1) periods after the start.
    analysis = analyse_run(dataset, recorded, playback_start_ns=T0_NS - PERIOD_NS, rate=RATE)
    assert analysis.gt_matched == 0
    assert analysis.n_frames_by_time == N_BACKGROUND + N_PERSON - 1
    assert [e.frame for e in analysis.person_estimates] == list(
        range(N_BACKGROUND, N_BACKGROUND + N_PERSON))
    np.testing.assert_allclose(analysis.errors_mm(), 10.0, rtol=1e-9)
    # A schedule one frame off shifts every frame: the errors show it.
    shifted = analyse_run(dataset, recorded, playback_start_ns=T0_NS, rate=RATE)
    assert np.all(shifted.errors_mm() > 50.0)


def test_pictures(bags, tmp_path):
    dataset, recorded, _ = bags
    analysis = analyse_run(dataset, recorded)
    grid = tmp_path / 'grid.png'
    frames = overlay_grid(dataset, analysis, grid, n_frames=3, scale=1.0)
    # First, middle and last of the six tracked frames.
    assert frames == [N_BACKGROUND, N_BACKGROUND + 2, N_BACKGROUND + N_PERSON - 1]
    image = cv2.imread(str(grid))
    camera = load_rig('rig_2cam.yaml').scaled(0.125).cameras[0]
    assert image.shape == (3 * camera.height, 2 * camera.width, 3)
    plot = tmp_path / 'plot.png'
    error_plot(analysis, plot, 'title')
    assert cv2.imread(str(plot)) is not None
