"""The fault suite: real processes over real DDS, killed, restarted and signalled mid-stream.

A short dataset bag (2 cameras at half size, 16 empty-room and 16 person frames) is played in a
loop with its recorded stamps, so every pass starts with the stamps jumping back. Each test
breaks one thing and asserts that the system comes back, and what it loses:

- the tracker killed (SIGKILL) and started again: it comes up mid-stream, maybe with the person
  in view, and with ``relearn_background_on_jump`` learns the background anew from the next
  pass's empty frames and tracks again;
- the player killed and started again (the only publisher gone from the graph and back): the
  tracker, which kept running, tracks again, having logged the jump back once;
- SIGINT or SIGTERM to the tracker during its start-up (from its first line of code on),
  before any input, while it learns the background and while it tracks: exit status 0, no
  traceback, within seconds;
- SIGTERM to the recorder mid-recording: a complete bag (metadata.yaml, MCAP footer);
- a second, static camera_info publisher (stamp 0, 5 Hz) beside the looped playback: no set
  lost, no jump of its own (the looped test, parametrised);
- SIGKILL to the recorder mid-recording, and after its input stopped (past the flush period):
  ``recover_bag`` gives back everything older than the flush period, and everything;
- one flipped byte in the first chunk of a recorder's bag: ``recover_bag`` keeps every other
  chunk and exits 3.

A camera that stops and returns is covered by ``test_tracker_node.py`` (feeder script
``bad_input``: cam1 silent for 25 sets, then back).
"""

import json
from pathlib import Path
import signal
import subprocess
import time

import pytest

from helpers.paths import HELPERS
from helpers.ros import executable, isolated_ros_env, PYTHON, render_small_bag

pytestmark = pytest.mark.ros
N_BACKGROUND, N_PERSON = 16, 16
RATE = 0.3                  # 18 sets/s at half size: well within the tracker's speed
TRACKING = 3
PASS_S = (N_BACKGROUND + N_PERSON) / (60.0 * RATE)


@pytest.fixture(scope='module')
def loop_bag(tmp_path_factory):
    return render_small_bag(tmp_path_factory.mktemp('loop_bag') / 'bag', N_BACKGROUND, N_PERSON)


class Graph:
    """The processes of one test, all stopped at the end (SIGINT, then SIGKILL)."""

    def __init__(self, tmp_path):
        self.env = isolated_ros_env()
        self.tmp = tmp_path
        self.estimates = tmp_path / 'estimates.jsonl'
        self.processes = []
        self.logs = {}
        self.listening = False

    def start(self, name, args):
        log = self.tmp / f'{name}.log'
        stream = open(log, 'a')
        process = subprocess.Popen(args, env=self.env, stdout=stream, stderr=subprocess.STDOUT)
        stream.close()
        self.processes.append(process)
        self.logs[process.pid] = log
        return process

    def tracker(self, name='tracker', *params):
        args = [executable('tracker'), '--ros-args', '-p', 'background_frames:=10', '-p',
                'n_particles:=20', '-p', 'init_mode:=ground_truth']
        return self.start(name, args + [a for p in params for a in ('-p', p)])

    def player(self, bag, name='player', wait=True, paced=False):
        # With a tracker: wait for its subscriptions, so that a tracker that is up learns its
        # background from the empty frames at the bag's start; with a listener, wait until it
        # has found the tracker's estimate publisher, so it misses none of those frames' output.
        if self.listening:
            ready = Path(f'{self.estimates}.ready')
            end = time.monotonic() + 60.0
            while not ready.exists():
                assert time.monotonic() < end, 'the listener found no estimate publisher'
                time.sleep(0.1)
        # paced: each set waits for the tracker's estimate of the one before (or 30 s)
        pace = ['-p', 'pace_on_topic:=/hmmapf/estimate', '-p', 'pace_timeout_s:=30.0'] \
            if paced else []
        return self.start(name, [executable('player'), '--ros-args', '-p', f'bag:={bag}', '-p',
                                 f'rate:={RATE}', '-p', 'loop:=true', '-p',
                                 f'wait_for_subscribers_s:={30.0 if wait else 0.0}'] + pace)

    def listener(self):
        self.listening = True
        return self.start('listener', [PYTHON, '-P', str(HELPERS / 'estimate_listener.py'),
                                       str(self.estimates)])

    def read(self):
        if not self.estimates.exists():
            return []
        return [json.loads(line) for line in self.estimates.read_text().splitlines()
                if line.endswith('}')]

    def wait_for(self, condition, timeout_s, what):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            estimates = self.read()
            if condition(estimates):
                return estimates
            time.sleep(0.2)
        raise AssertionError(f'{what} within {timeout_s} s; estimates: '
                             f'{[e["status"] for e in self.read()]}; logs: ' +
                             ' | '.join(log.read_text()[-1500:] for log in self.logs.values()))

    def log(self, process):
        return self.logs[process.pid].read_text()

    def close(self):
        for process in self.processes:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in self.processes:
            try:
                process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


@pytest.fixture
def graph(tmp_path):
    g = Graph(tmp_path)
    yield g
    g.close()


def _wait_for_log(graph, process, text, timeout_s=60):
    """Wait until a process has logged ``text`` (a recorder learns its topics' types late)."""
    end = time.monotonic() + timeout_s
    while text not in graph.log(process):
        assert time.monotonic() < end, graph.log(process)
        time.sleep(0.2)


def _tracked_after(wall, n=3):
    return lambda estimates: sum(e['status'] == TRACKING and e['wall'] > wall
                                 for e in estimates) >= n


@pytest.mark.parametrize('stray', [False, True], ids=['alone', 'stray_stamp_0_publisher'])
def test_looped_playback_with_recorded_stamps_is_tracked_in_every_pass(graph, loop_bag, stray):
    # The player paced on the estimates: every set of every pass is processed, whatever the
    # machine's speed (the cameras are silent meanwhile: not for camera_timeout_s). stray: a
    # second, static camera_info publisher (stamp 0, 5 Hz) on /cam0/camera_info throughout,
    # which must cost no set and make no jump of its own.
    graph.listener()
    tracker = graph.tracker('tracker', 'camera_timeout_s:=30.0')
    if stray:
        graph.start('stray', [PYTHON, '-P', str(HELPERS / 'stray_camera_info.py'),
                              '/cam0/camera_info', '5.0'])
    time.sleep(2.0)
    graph.player(loop_bag, paced=True)

    def passes(estimates):
        found, last = [], None
        for e in estimates:
            if last is None or e['stamp'] < last:      # the stamps start again: a new pass
                found.append([])
            found[-1].append(e)
            last = e['stamp']
        return found

    estimates = graph.wait_for(lambda e: len(passes(e)) >= 4, 8 * PASS_S + 30,
                               'four passes')
    done = passes(estimates)[:3]                         # the fourth may have just begun
    assert [len(one) for one in done] == [N_BACKGROUND + N_PERSON] * 3   # every set answered
    assert all(sum(e['status'] == TRACKING for e in one) >= N_PERSON // 2 for one in done), \
        [[e['status'] for e in one] for one in done]
    text = graph.log(tracker)
    # one jump per pass begun (the log read first: no more jumps than passes seen after it)
    assert 3 <= text.count('time jumped back') <= len(passes(graph.read())), text[-3000:]
    assert 'Traceback' not in text
    assert ('/cam0/camera_info: a message stamped 0 refused' in text) == stray


def test_a_tracker_killed_and_started_again_tracks_again(graph, loop_bag):
    graph.listener()
    first = graph.tracker('tracker_1')
    time.sleep(2.0)
    graph.player(loop_bag)
    graph.wait_for(_tracked_after(0.0), 60, 'the first tracker tracks')
    first.kill()                                        # SIGKILL: no clean-up at all
    first.wait(timeout=10)
    killed = time.monotonic()
    # Started mid-stream, it may learn its background while the person is in view; at the next
    # pass (the stamps jump back) it learns it anew from the empty frames.
    second = graph.tracker('tracker_2', 'relearn_background_on_jump:=true')
    estimates = graph.wait_for(_tracked_after(killed), 6 * PASS_S + 30,
                               'the restarted tracker tracks again')
    back = min(e['wall'] for e in estimates if e['wall'] > killed and e['status'] == TRACKING)
    # What it loses: its start-up, the rest of the pass it came up in and the next pass's
    # background frames (a pass more under load).
    assert back - killed < 4 * PASS_S + 20, (back - killed, PASS_S)
    assert 'Traceback' not in graph.log(second)


def test_a_player_killed_and_started_again_is_tracked_again(graph, loop_bag):
    graph.listener()
    tracker = graph.tracker()
    time.sleep(2.0)
    player = graph.player(loop_bag, 'player_1')
    graph.wait_for(_tracked_after(0.0), 60, 'the tracker tracks')
    player.kill()                                       # the only publisher leaves the graph
    player.wait(timeout=10)
    time.sleep(2.0)                                     # the tracker sees its cameras go
    restarted = time.monotonic()
    graph.player(loop_bag, 'player_2')                  # ... and come back, stamps from 0
    graph.wait_for(_tracked_after(restarted), 3 * PASS_S + 30, 'tracked again')
    text = graph.log(tracker)
    assert 'stopped publishing' in text and 'publishing again' in text
    assert 'Traceback' not in text and tracker.poll() is None


@pytest.mark.parametrize('stage, signal_number', [
    ('before any input', signal.SIGINT),
    ('learning the background', signal.SIGTERM),
    ('tracking', signal.SIGINT),
    ('tracking', signal.SIGTERM)])
def test_the_tracker_exits_cleanly_on_a_signal_at_each_stage(graph, loop_bag, stage,
                                                             signal_number):
    graph.listener()
    tracker = graph.tracker()
    time.sleep(2.0)
    if stage != 'before any input':
        graph.player(loop_bag)
        if stage == 'learning the background':
            graph.wait_for(lambda e: any(x['status'] == 0 for x in e), 60, 'learning')
        else:
            graph.wait_for(_tracked_after(0.0), 60, 'tracking')
    sent = time.monotonic()
    tracker.send_signal(signal_number)
    assert tracker.wait(timeout=15) == 0
    assert time.monotonic() - sent < 10
    assert 'Traceback' not in graph.log(tracker)


def _handles(pid, signal_number):
    """Whether the process has a handler of its own for the signal (SigCgt of /proc)."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('SigCgt:'):
            return bool(int(line.split()[1], 16) >> (signal_number - 1) & 1)
    return False


@pytest.mark.parametrize('delay_s', [0.0, 0.2, 0.5, 1.0, 2.0, 3.5])
@pytest.mark.parametrize('signal_number', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_at_any_moment_of_the_start_up_exits_0_without_a_traceback(
        graph, signal_number, delay_s):
    # From the moment the executable's own code runs (it then handles SIGTERM: before that is
    # the interpreter's start-up), whatever it is doing: importing numpy, OpenCV or rclpy,
    # building the model, declaring parameters, creating the node, or spinning.
    tracker = graph.tracker()
    end = time.monotonic() + 60
    while not _handles(tracker.pid, signal.SIGTERM):
        assert tracker.poll() is None and time.monotonic() < end, graph.log(tracker)
        time.sleep(0.005)
    time.sleep(delay_s)
    tracker.send_signal(signal_number)
    assert tracker.wait(timeout=30) == 0, graph.log(tracker)
    assert 'Traceback' not in graph.log(tracker)


def test_a_recorder_stopped_by_sigterm_leaves_a_complete_bag(graph, loop_bag, tmp_path):
    from hmmapf_ros.bags.reader import BagReader
    out = tmp_path / 'recorded'
    recorder = graph.start('recorder', [
        executable('recorder'), '--ros-args', '-p', f'out:={out}', '-p',
        'topics:=[/cam0/camera_info, /ground_truth/markers]'])
    time.sleep(2.0)
    graph.player(loop_bag, wait=False)
    _wait_for_log(graph, recorder, 'recording 2 topics')
    time.sleep(PASS_S + 2.0)
    recorder.send_signal(signal.SIGTERM)
    assert recorder.wait(timeout=15) == 0
    assert (out / 'metadata.yaml').is_file()
    with BagReader(out) as bag:
        assert bag.warnings == []
        counts = {t: info.message_count for t, info in bag.topics.items()}
        assert counts['/cam0/camera_info'] >= N_BACKGROUND + N_PERSON
        assert len(list(bag.messages())) == bag.message_count
    assert 'Traceback' not in graph.log(recorder)


def test_a_recorder_killed_by_sigkill_loses_at_most_its_flush_period(graph, loop_bag, tmp_path):
    """The recorder node itself (real DDS input), SIGKILLed: recover_bag gets back every
    message received more than flush_period_s (+ 0.1 s loop + slack) before the kill."""
    from hmmapf_ros.bags.reader import BagReader
    from hmmapf_ros.bags.salvage import recover_bag
    from hmmapf_ros.errors import BagError
    out = tmp_path / 'killed'
    recorder = graph.start('recorder', [
        executable('recorder'), '--ros-args', '-p', f'out:={out}', '-p',
        'topics:=[/cam0/camera_info]', '-p', 'flush_period_s:=0.5'])
    time.sleep(2.0)
    graph.player(loop_bag, wait=False)
    _wait_for_log(graph, recorder, 'recording 1 topics')
    time.sleep(2 * PASS_S)
    recorder.kill()
    killed_wall_ns = time.time_ns()
    recorder.wait(timeout=10)
    with pytest.raises(BagError, match='recover_bag'):
        BagReader(out).open()
    recovery = recover_bag(out)
    with BagReader(recovery.out) as bag:
        log_times = [m.log_time_ns for m in bag.messages()]
    assert log_times == sorted(log_times) and len(log_times) > N_BACKGROUND
    # camera_info comes at 18 Hz: the newest recovered one is at most the bound old
    assert killed_wall_ns - log_times[-1] < (0.5 + 0.1 + 0.5) * 1e9, \
        (killed_wall_ns - log_times[-1]) / 1e9


def test_a_stream_that_stops_is_flushed_and_survives_a_sigkill(graph, loop_bag, tmp_path):
    """Issue 30: the player plays the bag once and ends; past the recorder's flush period
    (the default, 1 s) it is SIGKILLed: recover_bag gives back every message played."""
    from hmmapf_ros.bags.mcap_storage import StorageSettings
    from hmmapf_ros.bags.reader import BagReader
    from hmmapf_ros.bags.salvage import recover_bag
    out = tmp_path / 'stopped'
    topics = ['/cam0/camera_info', '/ground_truth/markers']
    recorder = graph.start('recorder', [
        executable('recorder'), '--ros-args', '-p', f'out:={out}', '-p',
        f'topics:=[{", ".join(topics)}]'])
    # Once: the player waits for the recorder's subscriptions, then plays to the end.
    player = graph.start('player', [
        executable('player'), '--ros-args', '-p', f'bag:={loop_bag}', '-p', f'rate:={RATE}',
        '-p', 'wait_for_subscribers_s:=60.0', '-p', f'wait_for_topics:=[{", ".join(topics)}]'])
    assert player.wait(timeout=PASS_S + 90) == 0, graph.log(player)
    assert 'recording 2 topics' in graph.log(recorder)
    time.sleep(StorageSettings().flush_period_s + 1.0)   # no message since the last one
    recorder.kill()
    recorder.wait(timeout=10)
    recovery = recover_bag(out)
    with BagReader(loop_bag) as bag:
        played = {t: info.message_count for t, info in bag.topics.items() if t in topics}
    assert played == {'/cam0/camera_info': N_BACKGROUND + N_PERSON,
                      '/ground_truth/markers': N_PERSON}
    assert recovery.counts == played, recovery.describe()
    assert recovery.skipped == () and 'Traceback' not in graph.log(recorder)


def test_a_flipped_byte_in_the_first_chunk_of_a_recorders_bag_costs_only_that_chunk(
        graph, loop_bag, tmp_path):
    """The outside check of issue 30: one byte of chunk 0 of a bag the recorder node wrote
    (stopped by SIGTERM, so complete) flipped; recover_bag keeps every other chunk, names the
    one it skipped and exits 3."""
    from mcap.reader import make_reader
    from hmmapf_ros.bags.reader import BagReader
    from hmmapf_ros.cli import recover_bag as recover_cli
    out = tmp_path / 'recorded'
    recorder = graph.start('recorder', [
        executable('recorder'), '--ros-args', '-p', f'out:={out}', '-p',
        'topics:=[/cam0/camera_info, /ground_truth/markers]', '-p', 'flush_period_s:=0.3'])
    time.sleep(2.0)
    graph.player(loop_bag, wait=False)
    _wait_for_log(graph, recorder, 'recording 2 topics')
    time.sleep(PASS_S + 2.0)
    recorder.send_signal(signal.SIGTERM)
    assert recorder.wait(timeout=15) == 0
    mcap = next(out.glob('*.mcap'))
    with BagReader(out) as bag:
        intact = [tuple(m) for m in bag.messages()]
    with open(mcap, 'rb') as stream:
        chunks = sorted(make_reader(stream).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 3
    first = chunks[0]
    in_first = [m for m in intact
                if first.message_start_time <= m[2] <= first.message_end_time]
    data = bytearray(mcap.read_bytes())
    # the middle of chunk 0's records (opcode, length, 4 times, size, CRC, compression name)
    records = first.chunk_start_offset + 9 + 8 + 8 + 8 + 4 + 4 + len(first.compression) + 8
    data[records + first.compressed_size // 2] ^= 0x10
    mcap.write_bytes(bytes(data))
    recovered = tmp_path / 'recovered'
    status = recover_cli.main([str(out), '--out', str(recovered)])
    assert status == recover_cli.EXIT_INCOMPLETE
    with BagReader(recovered) as bag:
        kept = [tuple(m) for m in bag.messages()]
    assert in_first and kept == [m for m in intact if m not in in_first]
