"""hmmapf_ros.bags.playback: settings, schedule and restamping, without DDS."""

import itertools
import threading

import pytest

from helpers.bags import T0_NS, write_test_bag
from hmmapf_ros.bags.playback import (
    AnswerPacer, parse_remaps, playback_schedule, PlayerSettings, Restamper)
from hmmapf_ros.bags.reader import BagReader, header_stamp_ns
from hmmapf_ros.errors import ConfigError

FPS = 10.0
LATCHED = ('/dataset/description', '/cam0/camera_pose', '/cam1/camera_pose')


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return write_test_bag(tmp_path_factory.mktemp('playback') / 'bag', n_frames=6, fps=FPS)


def test_settings_validation():
    assert PlayerSettings(bag='b').rate == 1.0
    for kwargs, message in [
            ({'bag': ''}, 'bag must be the path'),
            ({'bag': 'b', 'rate': 0.0}, 'rate must be a finite factor > 0, got 0.0'),
            ({'bag': 'b', 'rate': float('inf')}, 'rate must be a finite factor'),
            ({'bag': 'b', 'start_offset_s': -1.0}, 'start_offset_s must be a finite number'),
            ({'bag': 'b', 'duration_s': float('nan')}, 'duration_s must be'),
            ({'bag': 'b', 'stamp_mode': 'wall'}, "stamp_mode must be one of recorded, now"),
            ({'bag': 'b', 'topics': ('cam0/image_raw',)}, 'absolute ROS topic name'),
            ({'bag': 'b', 'topics': ('/a', '/a')}, 'lists a topic twice'),
            ({'bag': 'b', 'remap': ('/a:/b',)}, 'remap entries must look like /from:=/to'),
            ({'bag': 'b', 'wait_for_topics': ('ground_truth',)}, 'absolute ROS topic name'),
            ({'bag': 'b', 'max_gap_s': -1.0}, 'max_gap_s must be a finite number'),
            ({'bag': 'b', 'skip_gaps': True, 'max_gap_s': 0.0}, 'skip_gaps needs max_gap_s'),
            ({'bag': 'b', 'pace_on_topic': 'hmmapf/estimate'}, 'absolute ROS topic name'),
            ({'bag': 'b', 'pace_timeout_s': 0.0}, 'pace_timeout_s must be a finite number > 0')]:
        with pytest.raises(ConfigError, match=message):
            PlayerSettings(**kwargs)


def _ticking_clock(step_s=1.0):
    """A clock that moves step_s per reading: waits time out after a few readings."""
    ticks = itertools.count()
    return lambda: next(ticks) * step_s


def test_the_pacer_holds_a_set_until_the_one_before_is_answered():
    pacer = AnswerPacer(timeout_s=600.0)
    assert pacer.before_image('/cam0/image_raw') == 0.0          # nothing published yet
    pacer.published('/cam0/image_raw', 1_000)
    assert pacer.before_image('/cam1/image_raw') == 0.0          # the same set
    pacer.published('/cam1/image_raw', 1_002)                    # stamps may differ in a set
    # the tracker answers with its set's stamp (here cam0's), from another thread
    threading.Timer(0.05, pacer.answer, args=(1_000,)).start()
    pacer.before_image('/cam0/image_raw')                        # cam0 again: a new set
    assert (pacer.n_sets, pacer.n_answered, pacer.n_timed_out) == (1, 1, 0)
    pacer.published('/cam0/image_raw', 2_000)
    pacer.answer(1_000)                                          # a late answer to the old set
    pacer.answer(1_999)
    stopped = []
    pacer.before_image('/cam0/image_raw', stop=lambda: stopped.append(1) or len(stopped) > 3)
    assert (pacer.n_sets, pacer.n_answered, pacer.n_timed_out) == (2, 1, 0)   # stopped
    assert pacer.finish_set() == 0.0                             # no set left to wait for


def test_the_pacer_times_out_and_counts_only_answers_since_the_set_was_published():
    pacer = AnswerPacer(timeout_s=5.0, clock=_ticking_clock())
    pacer.answer(7_000)                                          # before anything was published
    pacer.published('/cam0/image_raw', 5_000)
    assert pacer.finish_set() >= 5.0
    assert (pacer.n_sets, pacer.n_answered, pacer.n_timed_out) == (1, 0, 1)
    # a looped bag: the stamps start again, and so do the answers
    pacer.published('/cam0/image_raw', 5_000)
    pacer.answer(5_000)
    assert pacer.finish_set() < 5.0
    assert (pacer.n_sets, pacer.n_answered, pacer.n_timed_out) == (2, 1, 1)


def test_parse_remaps():
    assert parse_remaps(['/a:=/b', ' /c/d := /e ']) == {'/a': '/b', '/c/d': '/e'}
    with pytest.raises(ConfigError, match='remapped twice'):
        parse_remaps(['/a:=/b', '/a:=/c'])
    with pytest.raises(ConfigError, match='several topics remapped onto /b'):
        parse_remaps(['/a:=/b', '/c:=/b'])
    with pytest.raises(ConfigError, match='remap target'):
        parse_remaps(['/a:=b'])
    settings = PlayerSettings(bag='b', remap=('/cam0/image_raw:=/left/image_raw',))
    assert settings.output_topic('/cam0/image_raw') == '/left/image_raw'
    assert settings.output_topic('/cam1/image_raw') == '/cam1/image_raw'


def test_schedule_scales_log_time_by_rate(bag):
    with BagReader(bag.path) as reader:
        due = list(playback_schedule(reader, PlayerSettings(bag='b', rate=2.0)))
    assert [d.message.log_time_ns for d in due] == [m[2] for m in bag.messages]
    for item in due:
        assert item.wall_offset_s == pytest.approx((item.message.log_time_ns - T0_NS) * 1e-9 / 2)
        assert not item.preamble
    assert due[-1].wall_offset_s == pytest.approx(5 / FPS / 2)


def test_window_with_latched_preamble(bag):
    settings = PlayerSettings(bag='b', start_offset_s=2 / FPS, duration_s=2.5 / FPS,
                              topics=('/cam0/image_raw', '/cam0/camera_pose',
                                      '/dataset/description'))
    with BagReader(bag.path) as reader:
        due = list(playback_schedule(reader, settings, latched_topics=LATCHED))
    preamble = [d for d in due if d.preamble]
    assert {d.message.topic for d in preamble} == {'/cam0/camera_pose', '/dataset/description'}
    assert all(d.wall_offset_s == 0.0 for d in preamble)
    played = [d for d in due if not d.preamble]
    assert [d.message.log_time_ns for d in played] == list(bag.frame_stamps_ns[2:5])
    assert [d.wall_offset_s for d in played] == pytest.approx([0.0, 0.1, 0.2])
    # From the start of the bag there is no preamble: the latched messages are in the window.
    with BagReader(bag.path) as reader:
        due = list(playback_schedule(reader, PlayerSettings(bag='b'), latched_topics=LATCHED))
    assert not any(d.preamble for d in due)


def test_restamp_one_new_stamp_per_recorded_stamp(bag):
    clock = itertools.count(5_000_000_000_000, 1_000)
    with BagReader(bag.path) as reader:
        restamper = Restamper(reader, lambda: next(clock))
        messages = list(reader.messages())
        out = {}
        for message in messages:
            data = restamper.restamp(message)
            assert len(data) == len(message.data)
            if restamper.kind(message.type_name) == 'none':
                assert data == message.data
                continue
            new = header_stamp_ns(data)
            assert new != header_stamp_ns(message.data)
            out.setdefault(header_stamp_ns(message.data), set()).add(new)
            decoded = reader.deserialize(message._replace(data=data))
            original = reader.deserialize(message)
            assert decoded.header.frame_id == original.header.frame_id
    # Every topic of one recorded instant got the same new stamp, and new stamps increase.
    assert all(len(v) == 1 for v in out.values())
    news = [next(iter(out[s])) for s in sorted(out)]
    assert news == sorted(news) and len(set(news)) == len(news)


def test_restamp_header_that_is_not_the_first_field(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg('int32 id\nstd_msgs/Header header\n',
                                      'acme_msgs/msg/Tagged'))
    t = store.types
    path = tmp_path / 'tagged'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/tagged', 'acme_msgs/msg/Tagged', typestore=store)
        for index in range(3):
            stamp = t['builtin_interfaces/msg/Time'](sec=100 + index // 2, nanosec=0)
            msg = t['acme_msgs/msg/Tagged'](id=index, header=t['std_msgs/msg/Header'](
                stamp=stamp, frame_id='world'))
            writer.write(connection, (100 + index) * 10**9,
                         store.serialize_cdr(msg, 'acme_msgs/msg/Tagged'))
    clock = itertools.count(7 * 10**9, 10**9)
    with BagReader(path) as reader:
        restamper = Restamper(reader, lambda: next(clock))
        assert restamper.kind('acme_msgs/msg/Tagged') == 'nested'
        decoded = [reader.deserialize(m._replace(data=restamper.restamp(m)))
                   for m in reader.messages()]
    assert [d.id for d in decoded] == [0, 1, 2]
    # Recorded stamps 100, 100, 101 s -> new stamps 7, 7, 8 s.
    assert [d.header.stamp.sec for d in decoded] == [7, 7, 8]


def test_skip_gaps_takes_every_gap_of_max_gap_s_or_more_out_of_the_wall_offsets(bag):
    # The test bag's frames are 0.1 s apart: with max_gap_s 0.1 every step between frames is a
    # gap, and messages of one frame (equal log times) are never apart.
    with BagReader(bag.path) as reader:
        plain = list(playback_schedule(reader, PlayerSettings(bag='b')))
        skipped = list(playback_schedule(reader, PlayerSettings(bag='b', max_gap_s=0.1,
                                                                skip_gaps=True)))
        assert reader.gaps(0.1) and reader.gaps(0.2) == []
    assert [d.message for d in skipped] == [d.message for d in plain]
    assert all(d.wall_offset_s == 0.0 for d in skipped)
    assert plain[-1].wall_offset_s == pytest.approx(5 / FPS)
