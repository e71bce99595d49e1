"""The player node over real DDS on loopback: content, order, stamps, rate, latching, errors."""

import json
from pathlib import Path
import shutil
import signal
import subprocess
import time

import numpy as np
import pytest

from helpers.bags import write_mcap_without_schemas, write_test_bag
from helpers.ros import isolated_ros_env, PYTHON, require_built_package
from helpers.paths import HELPERS

pytestmark = pytest.mark.ros
SUBSCRIBER = HELPERS / 'bag_subscriber.py'
N_FRAMES = 20
FPS = 20.0
SPAN_S = (N_FRAMES - 1) / FPS
CAMERAS = ('cam0', 'cam1')
# Everything but the latched topics, which test_latched_topics_reach_a_late_subscriber covers.
FRAME_TOPICS = {
    **{f'/{c}/image_raw': 'sensor_msgs/msg/Image' for c in CAMERAS},
    **{f'/{c}/camera_info': 'sensor_msgs/msg/CameraInfo' for c in CAMERAS},
    '/ground_truth/markers': 'hmmapf_ros/msg/MarkerSet',
    '/ground_truth/joint_states': 'sensor_msgs/msg/JointState',
}


def _player():
    from ament_index_python.packages import get_package_prefix
    return str(Path(get_package_prefix('hmmapf_ros')) / 'lib' / 'hmmapf_ros' / 'player')


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    require_built_package()
    return write_test_bag(tmp_path_factory.mktemp('player') / 'bag', n_frames=N_FRAMES,
                          width=640, height=480, fps=FPS)


def _expected(bag, topic):
    return [m for m in bag.messages if m[0] == topic]


def _play(bag_path, params, spec, timeout_s=60):
    """Start the subscriber, then the player; return (player result, records by topic)."""
    env = isolated_ros_env()
    subscriber = subprocess.Popen([PYTHON, str(SUBSCRIBER), json.dumps(spec)], env=env,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        args = [_player(), '--ros-args', '-p', f'bag:={bag_path}',
                '-p', 'wait_for_subscribers_s:=30.0']
        for name, value in params.items():
            args += ['-p', f'{name}:={value}']
        player = subprocess.run(args, env=env, capture_output=True, text=True,
                                timeout=timeout_s)
        out, err = subscriber.communicate(timeout=timeout_s)
    finally:
        if subscriber.poll() is None:
            subscriber.send_signal(signal.SIGINT)
            try:
                subscriber.wait(timeout=10)
            except subprocess.TimeoutExpired:
                subscriber.kill()
                subscriber.wait()
    assert subscriber.returncode == 0, f'subscriber: {err}\nplayer: {player.stderr}'
    records = {}
    for line in out.splitlines():
        record = json.loads(line)
        records.setdefault(record['topic'], []).append(record)
    return player, records


def _same_bytes(record, expected):
    """True if a received message has the bytes of a bag message (DDS pads to 4 bytes)."""
    return record['crcs'].get(str(expected[3]['size'])) == expected[3]['crc']


def _frame_spec(**extra):
    return {'topics': {t: [ty, N_FRAMES] for t, ty in FRAME_TOPICS.items()},
            'timeout_s': 40.0, **extra}


def test_every_message_in_order_with_recorded_stamps_and_clock(bag):
    player, records = _play(bag.path, {'rate': 1.0}, _frame_spec(clock=True))
    assert player.returncode == 0, player.stderr
    assert 'Traceback' not in player.stderr
    assert 'skipping /acme/widget' in player.stderr  # a type with no Python class here
    assert 'done: ' in player.stderr
    for topic in FRAME_TOPICS:
        got = records[topic]
        want = _expected(bag, topic)
        assert len(got) == len(want) == N_FRAMES, topic
        # The bytes are the bag's (raw republishing), in order, with the recorded stamps.
        assert all(_same_bytes(r, m) for r, m in zip(got, want)), topic
        assert [r['stamp'] for r in got] == list(bag.frame_stamps_ns), topic
    # /clock (best effort) carries the bag's log times, in order.
    clock = [r['stamp'] for r in records.get('/clock', [])]
    assert len(clock) >= N_FRAMES // 2
    assert clock == sorted(clock)
    assert set(clock) <= set(bag.frame_stamps_ns)
    # Relative timing at rate 1: the images span the bag's span of wall time.
    arrivals = [r['t'] for r in records['/cam0/image_raw']]
    np.testing.assert_allclose(arrivals[-1] - arrivals[0], SPAN_S, rtol=0.25)
    gaps = np.diff(arrivals)
    assert np.median(gaps) == pytest.approx(1 / FPS, rel=0.3)


def test_rate_two_halves_the_wall_time_and_now_restamps_consistently(bag):
    before_ns = time.time_ns()
    player, records = _play(bag.path, {'rate': 2.0, 'stamp_mode': 'now'}, _frame_spec())
    after_ns = time.time_ns()
    assert player.returncode == 0, player.stderr
    arrivals = [r['t'] for r in records['/cam0/image_raw']]
    np.testing.assert_allclose(arrivals[-1] - arrivals[0], SPAN_S / 2, rtol=0.3)
    stamps = {topic: [r['stamp'] for r in records[topic]] for topic in FRAME_TOPICS}
    reference = stamps['/cam0/image_raw']
    # One new stamp per recorded instant, shared by every topic of that instant.
    for topic, values in stamps.items():
        assert values == reference, topic
    assert len(set(reference)) == N_FRAMES
    assert all(before_ns < s < after_ns for s in reference)
    assert set(reference).isdisjoint(bag.frame_stamps_ns)
    # The new stamps advance like the wall time of playback at rate 2.
    np.testing.assert_allclose((reference[-1] - reference[0]) * 1e-9, SPAN_S / 2, rtol=0.3)
    # Only the stamp changed: the message sizes are the recorded ones.
    for record, message in zip(records['/cam1/camera_info'], _expected(bag, '/cam1/camera_info')):
        assert record['size'] - message[3]['size'] in range(4)


@pytest.mark.parametrize('wait_for_gt', [True, False])
def test_wait_for_topics_holds_playback_for_a_late_subscriber(bag, wait_for_gt):
    """A subscriber of only /ground_truth/markers that starts 2 s after the player gets every
    message when the player waits for it, and (the control) none when it does not."""
    env = isolated_ros_env()
    images = {f'/{c}/image_raw': ['sensor_msgs/msg/Image', N_FRAMES] for c in CAMERAS}
    gt = {'/ground_truth/markers': ['hmmapf_ros/msg/MarkerSet', N_FRAMES]}
    image_sub = subprocess.Popen([PYTHON, str(SUBSCRIBER), json.dumps(
        {'topics': images, 'timeout_s': 30.0})], env=env, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL)
    args = [_player(), '--ros-args', '-p', f'bag:={bag.path}',
            '-p', 'wait_for_subscribers_s:=30.0']
    if wait_for_gt:
        args += ['-p', "wait_for_topics:=['/ground_truth/markers']"]
    player = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(2.0)
        late = subprocess.run([PYTHON, str(SUBSCRIBER), json.dumps(
            {'topics': gt, 'timeout_s': 8.0})], env=env, capture_output=True, text=True,
            timeout=60)
        _, player_err = player.communicate(timeout=60)
    finally:
        for process in (player, image_sub):
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
                process.wait(timeout=10)
    assert player.returncode == 0, player_err
    received = [json.loads(line) for line in late.stdout.splitlines()]
    if wait_for_gt:
        assert late.returncode == 0
        assert [r['stamp'] for r in received] == list(bag.frame_stamps_ns)
    else:
        assert len(received) < N_FRAMES     # played before the subscriber was there


def test_latched_topics_reach_a_late_subscriber(bag):
    spec = {'topics': {'/cam0/image_raw': ['sensor_msgs/msg/Image', N_FRAMES]},
            'late': {'/cam1/camera_pose': ['geometry_msgs/msg/PoseStamped', 1, 3],
                     '/dataset/description': ['std_msgs/msg/String', 1, 3]},
            'timeout_s': 40.0}
    player, records = _play(bag.path, {'rate': 0.5, 'topics': "['/cam0/image_raw', "
                                       "'/cam1/camera_pose', '/dataset/description']"}, spec)
    assert player.returncode == 0, player.stderr
    pose = records['/cam1/camera_pose']
    assert len(pose) == 1
    assert _same_bytes(pose[0], _expected(bag, '/cam1/camera_pose')[0])
    # It arrived after the images had started: a late subscriber, served by durability.
    assert pose[0]['t'] > records['/cam0/image_raw'][2]['t']
    assert _same_bytes(records['/dataset/description'][0],
                       _expected(bag, '/dataset/description')[0])


def test_remap_and_window(bag):
    spec = {'topics': {'/left/image_raw': ['sensor_msgs/msg/Image', 10]}, 'timeout_s': 40.0}
    player, records = _play(
        bag.path, {'rate': 4.0, 'start_offset_s': 5 / FPS, 'duration_s': 9.5 / FPS,
                   'topics': "['/cam0/image_raw']",
                   'remap': "['/cam0/image_raw:=/left/image_raw']",
                   'publish_clock': 'false'}, spec)
    assert player.returncode == 0, player.stderr
    assert [r['stamp'] for r in records['/left/image_raw']] == list(bag.frame_stamps_ns[5:15])


def _run_player(*params, timeout=30):
    args = [_player(), '--ros-args']
    for param in params:
        args += ['-p', param]
    return subprocess.run(args, env=isolated_ros_env(), capture_output=True, text=True,
                          timeout=timeout)


def _assert_clean_failure(result, status, pattern):
    assert result.returncode == status, result.stderr
    assert 'Traceback' not in result.stderr + result.stdout
    assert pattern in result.stderr, result.stderr


def test_truncated_and_corrupt_bags_fail_cleanly(tmp_path, bag):
    truncated = tmp_path / 'truncated'
    shutil.copytree(bag.path, truncated)
    mcap = next(truncated.glob('*.mcap'))
    mcap.write_bytes(mcap.read_bytes()[:mcap.stat().st_size // 2])
    _assert_clean_failure(_run_player(f'bag:={truncated}'), 1,
                          f'bag {truncated}: cannot be read, the file is truncated')
    small = write_test_bag(tmp_path / 'small', n_frames=2)
    mcap = next(small.path.glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    start = data.index(bytes.fromhex('28b52ffd'))
    data[start:start + 16] = b'\xff' * 16
    mcap.write_bytes(bytes(data))
    _assert_clean_failure(_run_player(f'bag:={small.path}'), 1,
                          f'bag {small.path}: corrupt data: the chunk at byte')
    _assert_clean_failure(_run_player(f'bag:={tmp_path / "missing"}'), 1,
                          'missing: no such file or directory')


def test_unknown_type_and_bad_parameters_fail_cleanly(tmp_path, bag):
    mystery = tmp_path / 'mystery.mcap'
    write_mcap_without_schemas(mystery, 'acme_msgs/msg/Widget', b'\x00\x01\x00\x00')
    _assert_clean_failure(_run_player(f'bag:={mystery}'), 1,
                          'no definition of the message type of /mystery')
    _assert_clean_failure(_run_player(f'bag:={bag.path}', 'rate:=0.0'), 2, 'rate')
    _assert_clean_failure(_run_player(f'bag:={bag.path}', 'stamp_mode:=later'), 2,
                          'stamp_mode must be one of recorded, now')
    _assert_clean_failure(_run_player(f'bag:={bag.path}', "topics:=['/acme/widget']"), 2,
                          'topic /acme/widget cannot be played')
    _assert_clean_failure(_run_player(f'bag:={bag.path}', "topics:=['/nope']"), 2,
                          'topics: /nope not in the bag')
    _assert_clean_failure(_run_player(), 2, 'bag must be the path')
    _assert_clean_failure(_run_player(f'bag:={bag.path}', 'remap:=[/a:=b]'), 2,
                          'player: bad ROS arguments')


def test_sigint_exits_zero(bag):
    env = isolated_ros_env()
    player = subprocess.Popen([_player(), '--ros-args', '-p', f'bag:={bag.path}',
                               '-p', 'loop:=true'], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    try:
        # Interrupted once it plays (its start-up takes seconds on a busy machine): the bag
        # lasts 1 s, so it has looped by then.
        head = []
        for line in player.stderr:
            head.append(line)
            if 'playing ' in line:
                break
        time.sleep(2.5)
        assert player.poll() is None, 'a looping player should still be running'
        player.send_signal(signal.SIGINT)
        _, err = player.communicate(timeout=15)
        err = ''.join(head) + err
    finally:
        if player.poll() is None:
            player.kill()
            player.wait()
    assert player.returncode == 0, err
    assert 'Traceback' not in err
    assert 'interrupted: ' in err and ' passes in ' in err  # it looped, then summed up


def test_a_type_defined_differently_in_the_bag_is_skipped(tmp_path):
    """A bag's MarkerSet of another layout would be garbage to subscribers: not replayed."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    require_built_package()
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg('std_msgs/Header header\nfloat32[] xyz\n',
                                      'hmmapf_ros/msg/MarkerSet'))
    path = tmp_path / 'old_layout'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        markers = writer.add_connection('/ground_truth/markers', 'hmmapf_ros/msg/MarkerSet',
                                        typestore=store)
        chatter = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=store)
        header = store.types['std_msgs/msg/Header'](
            stamp=store.types['builtin_interfaces/msg/Time'](sec=1, nanosec=0), frame_id='')
        writer.write(markers, 10**9, store.serialize_cdr(
            store.types['hmmapf_ros/msg/MarkerSet'](header=header, xyz=np.zeros(3, np.float32)),
            'hmmapf_ros/msg/MarkerSet'))
        writer.write(chatter, 10**9, store.serialize_cdr(
            store.types['std_msgs/msg/String'](data='hi'), 'std_msgs/msg/String'))
    result = _run_player(f'bag:={path}')
    assert result.returncode == 0, result.stderr
    assert ('skipping /ground_truth/markers: the bag defines hmmapf_ros/msg/MarkerSet '
            'differently from the installed type') in result.stderr
    assert '/chatter 1' in result.stderr


def _recorded_bag(path, stamps_ns, chunk_bytes=4096):
    """A bag of std_msgs/String '<k>' on /count at the given log times, several chunks."""
    from hmmapf_ros.bags.mcap_storage import StorageSettings
    from hmmapf_ros.bags.recording import BagRecorder
    from hmmapf_ros.bags.types import project_typestore
    store = project_typestore()
    string = store.types['std_msgs/msg/String']
    with BagRecorder(path, storage=StorageSettings(chunk_bytes=chunk_bytes, fsync=False)) as bag:
        bag.add_topic('/count', 'std_msgs/msg/String')
        for k, stamp in enumerate(stamps_ns):
            bag.write('/count', stamp, store.serialize_cdr(string(data=f'{k}' + 'x' * 300),
                                                           'std_msgs/msg/String'))
    return path


def test_corrupt_chunks_metadata_and_gaps_are_reported_and_never_waited_on(tmp_path):
    from mcap.reader import make_reader
    require_built_package()
    t0 = 1_700_000_000 * 10**9
    bag = _recorded_bag(tmp_path / 'chunks', [t0 + k * 2_000_000 for k in range(200)])
    mcap = next(bag.glob('*.mcap'))
    with open(mcap, 'rb') as stream:
        chunks = sorted(make_reader(stream).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    bad = chunks[2]
    data = bytearray(mcap.read_bytes())
    data[bad.chunk_start_offset + bad.chunk_length // 2] ^= 0x40
    mcap.write_bytes(bytes(data))
    _assert_clean_failure(_run_player(f'bag:={bag}'), 1,
                          f'corrupt data: the chunk at byte {bad.chunk_start_offset} (log time ')
    result = _run_player(f'bag:={bag}', 'skip_corrupt:=true')
    assert result.returncode == 0, result.stderr
    assert f'the chunk at byte {bad.chunk_start_offset} ' in result.stderr
    assert 'is corrupt' in result.stderr and '; skipped' in result.stderr
    lost = sum(1 for k in range(200)
               if bad.message_start_time <= t0 + k * 2_000_000 <= bad.message_end_time)
    assert f'done: {200 - lost} messages' in result.stderr, result.stderr

    # metadata.yaml that moves the start 1e8 s (about 3 years): the file is trusted, no wait.
    shifted = _recorded_bag(tmp_path / 'shifted', [t0 + k * 10_000_000 for k in range(20)])
    meta = shifted / 'metadata.yaml'
    meta.write_text(meta.read_text().replace(str(t0), str(t0 + 10**17)))
    started = time.monotonic()
    result = _run_player(f'bag:={shifted}')
    assert result.returncode == 0 and time.monotonic() - started < 20, result.stderr
    assert 'starting time' in result.stderr and 'the MCAP file is trusted' in result.stderr
    assert 'done: 20 messages' in result.stderr

    # A recorded gap of 2 s: reported before playing; skipped with skip_gaps.
    gap = _recorded_bag(tmp_path / 'gap', [t0 + k * 10_000_000 for k in range(10)] +
                        [t0 + 2_090_000_000 + k * 10_000_000 for k in range(10)], 1 << 20)
    result = _run_player(f'bag:={gap}', 'max_gap_s:=1.0')
    assert result.returncode == 0, result.stderr
    assert 'the bag has no message for 2.000 s from 0.090 s after its start' in result.stderr
    assert 'waiting 1.9' in result.stderr or 'waiting 2.0' in result.stderr, result.stderr
    started = time.monotonic()
    result = _run_player(f'bag:={gap}', 'max_gap_s:=1.0', 'skip_gaps:=true')
    assert result.returncode == 0 and 'skipped (skip_gaps)' in result.stderr, result.stderr
    assert 'waiting' not in result.stderr
    assert 'done: 20 messages' in result.stderr


def test_a_topic_whose_name_is_not_valid_is_skipped_and_the_rest_played(tmp_path):
    """A bag of a camera named ../../evil (any writer accepts it) must not crash the player."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    require_built_package()
    store = get_typestore(Stores.ROS2_JAZZY)
    path = tmp_path / 'evil'
    string = store.types['std_msgs/msg/String']
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        evil = writer.add_connection('/../../evil/image_raw', 'std_msgs/msg/String',
                                     typestore=store)
        chatter = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=store)
        writer.write(evil, 10**9, store.serialize_cdr(string(data='x'), 'std_msgs/msg/String'))
        writer.write(chatter, 10**9, store.serialize_cdr(string(data='hi'),
                                                         'std_msgs/msg/String'))
    result = _run_player(f'bag:={path}')
    assert result.returncode == 0, result.stderr
    assert ("skipping /../../evil/image_raw: '/../../evil/image_raw' is not a valid ROS topic "
            "name") in result.stderr
    assert '/chatter 1' in result.stderr and 'Traceback' not in result.stderr


def _tracker_behind_a_player(tmp_path, bag_path, player_params, tracker_params, n_sets):
    """Listener, tracker, then the player; (player result, estimates) once the player is done
    and n_sets estimates have come in (or no more for 2 s, or 30 s passed)."""
    from helpers.ros import executable
    env = isolated_ros_env()
    tmp_path.mkdir()
    out = tmp_path / 'estimates.jsonl'
    processes = []

    def start(args):
        processes.append(subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL))

    try:
        start([PYTHON, '-P', str(HELPERS / 'estimate_listener.py'), str(out)])
        start([executable('tracker'), '--ros-args', '-p', 'background_frames:=5', '-p',
               'n_particles:=20', '-p', 'init_mode:=ground_truth'] +
              [a for p in tracker_params for a in ('-p', p)])
        end = time.monotonic() + 60
        while not Path(f'{out}.ready').exists():         # the listener found the tracker
            assert time.monotonic() < end, 'the listener found no estimate publisher'
            time.sleep(0.1)
        player = subprocess.run(
            [executable('player'), '--ros-args', '-p', f'bag:={bag_path}', '-p',
             'wait_for_subscribers_s:=30.0'] + [a for p in player_params for a in ('-p', p)],
            env=env, capture_output=True, text=True, timeout=300)
        def read():
            return [json.loads(line) for line in out.read_text().splitlines()
                    if line.endswith('}')] if out.exists() else []

        # until n_sets estimates, or none more for 2 s (the sets the tracker dropped)
        end = time.monotonic() + 30
        seen, quiet_since = -1, time.monotonic()
        while len(read()) < n_sets and time.monotonic() < end:
            if len(read()) != seen:
                seen, quiet_since = len(read()), time.monotonic()
            elif time.monotonic() - quiet_since > 2.0:
                break
            time.sleep(0.2)
        return player, read()
    finally:
        for process in processes:
            process.send_signal(signal.SIGINT)
        for process in processes:
            try:
                process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def test_paced_on_the_estimates_every_set_is_tracked_as_fast_as_the_tracker_answers(tmp_path):
    """pace_on_topic: a bag played through ROS at full quality whatever the machine's speed."""
    require_built_package()
    from helpers.ros import render_small_bag
    from hmmapf_ros.bags.reader import BagReader, header_stamp_ns
    n_background, n_person = 8, 16
    bag_path = render_small_bag(tmp_path / 'bag', n_background, n_person)
    with BagReader(bag_path) as reader:
        stamps = [header_stamp_ns(m.data) for m in reader.messages(
                      topics=['/cam0/image_raw/compressed'])]
    assert len(stamps) == n_background + n_person
    # The tracker drops every overtaken set at once (max_wait_s 0): without pacing, a bag
    # played at 1000 times its speed loses sets; paced on the estimates, none.
    common = ['max_wait_s:=0.0', 'camera_timeout_s:=60.0']
    player, unpaced = _tracker_behind_a_player(tmp_path / 'unpaced', bag_path,
                                               ['rate:=1000.0'], common, len(stamps))
    assert player.returncode == 0, player.stderr
    assert len(unpaced) < len(stamps), [e['stamp'] for e in unpaced]
    player, paced = _tracker_behind_a_player(
        tmp_path / 'paced', bag_path,
        ['rate:=1000.0', 'pace_on_topic:=/hmmapf/estimate', 'pace_timeout_s:=60.0'], common,
        len(stamps))
    assert player.returncode == 0, player.stderr
    assert f'paced on /hmmapf/estimate: {len(stamps)} sets, {len(stamps)} answered, ' \
        '0 timed out' in player.stderr, player.stderr
    assert [e['stamp'] for e in paced] == stamps, [e['status'] for e in paced]
    statuses = [e['status'] for e in paced]
    assert statuses[:5] == [0] * 5                       # learning the background
    assert sum(s == 3 for s in statuses[n_background:]) >= n_person - 2, statuses
    assert 'Traceback' not in player.stderr
