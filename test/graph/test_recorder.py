"""The recorder: settings, the bag it writes, and the node over real DDS between processes."""

from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from hmmapf_ros.bags.reader import BagReader
from hmmapf_ros.bags.recording import (
    BagRecorder, check_output_path, normalise_type_name, parse_topic_spec, RecorderSettings)
from hmmapf_ros.errors import BagError, ConfigError
from helpers.paths import HELPERS

BURST = HELPERS / 'marker_burst.py'


# ------------------------------------------------------------------ library (no ROS needed)

def test_topic_specs_and_settings():
    assert parse_topic_spec('/hmmapf/estimate') == ('/hmmapf/estimate', None)
    assert parse_topic_spec('/a/b:hmmapf_ros/msg/MarkerSet') == ('/a/b',
                                                                'hmmapf_ros/msg/MarkerSet')
    assert parse_topic_spec('/clock:rosgraph_msgs/Clock') == ('/clock',
                                                             'rosgraph_msgs/msg/Clock')
    assert normalise_type_name('std_msgs/msg/String') == 'std_msgs/msg/String'
    for bad in ('estimate', '/a//b', '/a/', '/a b', '/a:Clock', '/a:pkg/srv/X'):
        with pytest.raises(ConfigError):
            parse_topic_spec(bad)
    settings = RecorderSettings(out='x', topics=('/a', '/b:std_msgs/msg/String'))
    assert settings.topic_types == {'/a': None, '/b': 'std_msgs/msg/String'}
    with pytest.raises(ConfigError, match='out must be'):
        RecorderSettings(out='', topics=('/a',))
    with pytest.raises(ConfigError, match='at least one topic'):
        RecorderSettings(out='x', topics=())
    with pytest.raises(ConfigError, match='duration_s must be >= 0'):
        RecorderSettings(out='x', topics=('/a',), duration_s=-1.0)
    with pytest.raises(ConfigError, match='more than once'):
        RecorderSettings(out='x', topics=('/a', '/a:std_msgs/msg/String'))


def test_output_path_checks(tmp_path):
    check_output_path(tmp_path / 'new' / 'deeper' / 'bag')     # parents are created
    (tmp_path / 'exists').mkdir()
    with pytest.raises(BagError, match='exists already'):
        check_output_path(tmp_path / 'exists')
    (tmp_path / 'file').write_text('x')
    with pytest.raises(BagError, match='is not a directory'):
        check_output_path(tmp_path / 'file' / 'bag')
    with pytest.raises(BagError, match='is not a directory'):
        BagRecorder(tmp_path / 'file' / 'bag').open()
    for too_long in (tmp_path / ('b' * 300), tmp_path / ('d' * 300) / 'bag',
                     tmp_path / 'ok' / ('b' * 252)):     # the .mcap file's name is longer still
        with pytest.raises(BagError, match='too long'):
            BagRecorder(too_long).open()


def test_bag_recorder_stores_bytes_and_log_times(tmp_path, rng):
    from hmmapf_ros.bags.types import project_typestore
    store = project_typestore()
    types = store.types
    sent = []
    with BagRecorder(tmp_path / 'bag') as bag:
        bag.add_topic('/markers', 'hmmapf_ros/msg/MarkerSet')
        bag.add_topic('/pose', 'geometry_msgs/msg/PoseStamped', transient_local=True)
        with pytest.raises(BagError, match='added twice'):
            bag.add_topic('/markers', 'hmmapf_ros/msg/MarkerSet')
        with pytest.raises(BagError, match='no definition of acme_msgs/msg/Widget'):
            bag.add_topic('/w', 'acme_msgs/msg/Widget')
        for index in range(7):
            positions = rng.normal(size=(15, 3))
            stamp = types['builtin_interfaces/msg/Time'](sec=100 + index, nanosec=index)
            msg = types['hmmapf_ros/msg/MarkerSet'](
                header=types['std_msgs/msg/Header'](stamp=stamp, frame_id='world'),
                names=[f'm{i}' for i in range(15)],
                positions=[types['geometry_msgs/msg/Point'](x=x, y=y, z=z)
                           for x, y, z in positions], spread_m=np.zeros(0))
            data = bytes(store.serialize_cdr(msg, 'hmmapf_ros/msg/MarkerSet'))
            # DDS hands over messages padded to 4 bytes: stored as they come.
            data += b'\x00' * (-len(data) % 4)
            log_ns = 5_000_000_000 + 1_000_000 * index
            bag.write('/markers', log_ns, data)
            sent.append((log_ns, data, positions))
        with pytest.raises(BagError, match='not being recorded'):
            bag.write('/nothing', 0, b'')
        assert bag.counts == {'/markers': 7, '/pose': 0}
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file()
    with BagReader(tmp_path / 'bag') as reader:
        assert reader.topics['/markers'].message_count == 7
        assert reader.topics['/pose'].transient_local
        assert not reader.topics['/markers'].transient_local
        got = list(reader.messages(topics=['/markers']))
        assert [m.log_time_ns for m in got] == [s[0] for s in sent]
        assert [m.data for m in got] == [s[1] for s in sent]
        for index, (message, (_, _, positions)) in enumerate(zip(got, sent)):
            msg = reader.deserialize(message)
            assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (100 + index, index)
            np.testing.assert_array_equal(
                [[p.x, p.y, p.z] for p in msg.positions], positions)


# ------------------------------------------------------------------ the node over DDS

def _recorder_exe():
    from ament_index_python.packages import get_package_prefix
    return str(Path(get_package_prefix('hmmapf_ros')) / 'lib' / 'hmmapf_ros' / 'recorder')


def _stop(proc, timeout=15):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.mark.ros
def test_recorder_records_markers_from_another_process(tmp_path):
    from helpers.ros import isolated_ros_env, PYTHON, require_built_package
    require_built_package()
    sys.path.insert(0, str(BURST.parent))
    from marker_burst import expected_message_fields
    env = isolated_ros_env()
    out = tmp_path / 'recorded'
    n_messages, seed = 25, 77
    before_ns = time.time_ns()
    # The type comes from the ROS graph once the publisher appears.
    log = tmp_path / 'recorder.log'
    with open(log, 'w') as handle:
        recorder = subprocess.Popen([_recorder_exe(), '--ros-args', '-p', f'out:={out}',
                                     '-p', "topics:=['/hmmapf/markers']"], env=env,
                                    stdout=handle, stderr=subprocess.STDOUT)
    try:
        publisher = subprocess.run([PYTHON, str(BURST), str(seed), str(n_messages), '30'],
                                   env=env, capture_output=True, text=True, timeout=60)
        assert publisher.returncode == 0, publisher.stderr
        time.sleep(0.5)
        assert recorder.poll() is None, log.read_text()
    finally:
        _stop(recorder)
    after_ns = time.time_ns()
    err = log.read_text()
    assert recorder.returncode == 0, err
    assert 'Traceback' not in err
    assert f'/hmmapf/markers {n_messages}' in err
    with BagReader(out) as reader:
        info = reader.topics['/hmmapf/markers']
        assert info.type_name == 'hmmapf_ros/msg/MarkerSet'
        assert info.message_count == n_messages
        messages = list(reader.messages())
        log_times = [m.log_time_ns for m in messages]
        assert log_times == sorted(log_times)
        # Receive times, not the (2023) header stamps.
        assert before_ns < log_times[0] and log_times[-1] < after_ns
        for index, message in enumerate(messages):
            msg = reader.deserialize(message)
            names, positions, stamp = expected_message_fields(seed, index)
            assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == stamp
            assert msg.header.frame_id == 'world'
            assert list(msg.names) == names
            np.testing.assert_array_equal([[p.x, p.y, p.z] for p in msg.positions], positions)


@pytest.mark.ros
def test_recorder_duration_and_errors(tmp_path):
    from helpers.ros import isolated_ros_env, require_built_package
    require_built_package()
    env = isolated_ros_env()

    def run(*params, timeout=30):
        args = [_recorder_exe(), '--ros-args']
        for param in params:
            args += ['-p', param]
        return subprocess.run(args, env=env, capture_output=True, text=True, timeout=timeout)

    # duration_s ends the recording by itself; the bag is complete even with no message.
    out = tmp_path / 'quiet'
    start = time.monotonic()
    result = run(f'out:={out}', "topics:=['/nobody:std_msgs/msg/String', '/typeless']",
                 'duration_s:=1.0')
    assert result.returncode == 0, result.stderr
    assert 1.0 <= time.monotonic() - start < 20
    assert 'never published: /typeless' in result.stderr
    with BagReader(out) as reader:
        assert reader.topics['/nobody'].message_count == 0
    # An unwritable path, an existing bag, bad topics: clear errors, no traceback.
    (tmp_path / 'file').write_text('x')
    for params, status, pattern in (
            ([f'out:={tmp_path / "file" / "bag"}', "topics:=['/a:std_msgs/msg/String']"], 1,
             'is not a directory'),
            ([f'out:={out}', "topics:=['/a:std_msgs/msg/String']"], 1, 'exists already'),
            ([f'out:={tmp_path / "b"}', "topics:=['no_slash']"], 2, 'is not "/topic"'),
            ([f'out:={tmp_path / "b"}', "topics:=['/a:acme_msgs/msg/Widget']"], 2,
             'no definition of acme_msgs/msg/Widget'),
            ([f'out:={tmp_path / "b"}'], 2, 'at least one topic'),
            (["topics:=['/a']"], 2, 'out must be')):
        result = run(*params)
        assert result.returncode == status, (params, result.stderr)
        assert pattern in result.stderr, result.stderr
        assert 'Traceback' not in result.stderr
    assert not (tmp_path / 'b').exists()


@pytest.mark.ros
def test_recorder_on_a_full_disk_says_so_in_one_line_and_exits_1(tmp_path):
    """Real DDS input into a recorder whose bag is on a 64 KiB tmpfs (root only): a low-space
    warning first, then one error line with the count of messages in complete chunks and the
    recover_bag command, exit 1, no traceback; recover_bag gives back exactly those messages,
    the first ones published."""
    import re
    from helpers.ros import isolated_ros_env, PYTHON, require_built_package
    from helpers.tmpfs import small_tmpfs
    from hmmapf_ros.bags.salvage import recover_bag
    require_built_package()
    sys.path.insert(0, str(BURST.parent))
    from marker_burst import expected_message_fields
    env = isolated_ros_env()
    seed = 5
    log = tmp_path / 'recorder.log'
    with small_tmpfs(tmp_path / 'disk', '64k') as disk:
        out = disk / 'bag'
        with open(log, 'w') as handle:
            recorder = subprocess.Popen(
                [_recorder_exe(), '--ros-args', '-p', f'out:={out}', '-p',
                 "topics:=['/hmmapf/markers:hmmapf_ros/msg/MarkerSet']", '-p',
                 'chunk_bytes:=4096', '-p', 'flush_period_s:=0.2'],
                env=env, stdout=handle, stderr=subprocess.STDOUT)
        try:
            # 600 messages of ~0.7 kB (~0.3 kB compressed): more than the disk holds.
            subprocess.run([PYTHON, str(BURST), str(seed), '600', '30'], env=env,
                           capture_output=True, text=True, timeout=90)
            recorder.wait(timeout=30)
        finally:
            _stop(recorder)
        text = log.read_text()
        assert recorder.returncode == 1, text
        assert 'Traceback' not in text and 'OSError' not in text
        errors = [line for line in text.splitlines() if 'disk full at' in line]
        assert len(errors) == 1, text
        found = re.search(rf'disk full at {re.escape(str(out))}; (\d+) messages in complete '
                          rf'chunks; run recover_bag {re.escape(str(out))} ', errors[0])
        assert found, errors[0]
        n = int(found.group(1))
        warning = text.find('KiB left on its file system')
        assert 0 <= warning < text.find('disk full at'), text
        recovery = recover_bag(out, tmp_path / 'recovered')
    assert 0 < n < 600
    with BagReader(recovery.out) as reader:
        stamps = [(m.header.stamp.sec, m.header.stamp.nanosec)
                  for m in map(reader.deserialize, reader.messages())]
    assert stamps == [expected_message_fields(seed, index)[2] for index in range(n)]
