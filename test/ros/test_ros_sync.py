"""hmmapf_ros.ros.sync: the approximate-time synchroniser, with known inputs."""

import pytest

from hmmapf_ros.errors import ConfigError
from hmmapf_ros.ros.sync import ApproximateTimeSynchronizer, StampOutlier, SyncSettings, \
    Throttle, TimeBase

MS = 1_000_000
PERIOD = 33 * MS  # ~30 fps
T0 = 1000 * PERIOD  # frame 0's stamp (a stamp of 0 is refused: never stamped)
CAMS = ('cam0', 'cam1')
TOPICS = ('image', 'camera_info')


def _sync(**settings):
    return ApproximateTimeSynchronizer(CAMS, TOPICS, SyncSettings(**settings))


def _feed(sync, arrivals):
    """Add (camera, topic, stamp) arrivals; return the sets emitted."""
    sets = []
    for camera, topic, stamp in arrivals:
        result = sync.add(camera, topic, stamp, (camera, topic, stamp))
        if result is not None:
            sets.append(result)
    return sets


def _frame(index, offsets=None):
    offsets = offsets or {}
    return [(c, t, T0 + index * PERIOD + offsets.get(c, 0)) for c in CAMS for t in TOPICS]


def test_in_order_exact_stamps():
    sync = _sync(slop_s=0.0)
    sets = _feed(sync, [a for i in range(5) for a in _frame(i)])
    assert [s.stamp_ns for s in sets] == [T0 + i * PERIOD for i in range(5)]
    for index, synced in enumerate(sets):
        assert synced.spread_ns == 0
        assert synced.items['cam1']['camera_info'] == ('cam1', 'camera_info',
                                                       T0 + index * PERIOD)
        assert synced.stamps_ns == {c: {t: T0 + index * PERIOD for t in TOPICS} for c in CAMS}
    diagnostics = sync.diagnostics()
    assert diagnostics.ok and diagnostics.summary() == ''
    assert diagnostics.n_sets == 5
    assert all(s.n_used == 5 and s.n_dropped == 0 and s.n_queued == 0
               for s in diagnostics.streams)


def test_out_of_order_within_and_across_frames():
    # Frame i+1 of cam0 arrives before the last message of frame i of cam1.
    arrivals = []
    for index in range(4):
        arrivals += [('cam1', 'camera_info', T0 + index * PERIOD),
                     ('cam0', 'camera_info', T0 + index * PERIOD),
                     ('cam0', 'image', T0 + index * PERIOD)]
    late_images = [('cam1', 'image', T0 + index * PERIOD) for index in range(4)]
    order = arrivals[:3] + arrivals[3:6] + late_images[:1] + arrivals[6:9] + late_images[1:2] \
        + arrivals[9:] + late_images[2:]
    sets = _feed(_sync(slop_s=0.0), order)
    assert [s.stamp_ns - T0 for s in sets] == [0, PERIOD, 2 * PERIOD, 3 * PERIOD]


def test_missing_camera_never_fires_and_says_so():
    sync = _sync()
    sets = _feed(sync, [a for i in range(5) for a in _frame(i) if a[0] == 'cam0'])
    assert sets == []
    diagnostics = sync.diagnostics()
    assert diagnostics.missing == (('cam1', 'image'), ('cam1', 'camera_info'))
    assert not diagnostics.ok
    assert 'nothing received yet on cam1/image, cam1/camera_info' in diagnostics.summary()
    cam0 = [s for s in diagnostics.streams if s.camera == 'cam0']
    assert all(s.last_stamp_ns == T0 + 4 * PERIOD and s.n_received == 5 for s in cam0)


def test_jitter_within_slop_pairs_and_beyond_slop_does_not():
    jitter = [3 * MS, -4 * MS, 0, 5 * MS, -2 * MS]
    sync = _sync(slop_s=0.006)
    sets = _feed(sync, [a for i, j in enumerate(jitter) for a in _frame(i, {'cam1': j})])
    assert len(sets) == 5
    assert [s.spread_ns for s in sets] == [abs(j) for j in jitter]
    assert [s.stamps_ns['cam1']['image'] - s.stamp_ns for s in sets] == jitter
    # Beyond the slop: frames 1 and 3 (7 ms and 12 ms apart) do not pair; the others do.
    jitter = [3 * MS, 7 * MS, 0, -12 * MS, 6 * MS]
    sync = _sync(slop_s=0.006)
    sets = _feed(sync, [a for i, j in enumerate(jitter) for a in _frame(i, {'cam1': j})])
    assert [(s.stamp_ns - T0) // PERIOD for s in sets] == [0, 2, 4]
    streams = {(s.camera, s.topic): s for s in sync.diagnostics().streams}
    assert streams[('cam0', 'image')].n_used == 3
    assert streams[('cam0', 'image')].n_dropped == 2  # frames 1 and 3, overtaken


def test_slop_is_on_the_spread_of_the_whole_set():
    # cam0 image at 0, cam1 at +5 ms, cam0 camera_info at -5 ms: each within 6 ms of the
    # image, but the set spans 10 ms.
    sync = _sync(slop_s=0.006)
    sets = _feed(sync, [('cam0', 'image', 100 * MS), ('cam1', 'image', 105 * MS),
                        ('cam1', 'camera_info', 105 * MS), ('cam0', 'camera_info', 95 * MS)])
    assert sets == []
    sets = _feed(sync, [('cam0', 'camera_info', 101 * MS)])
    assert len(sets) == 1 and sets[0].spread_ns == 5 * MS


def test_camera_that_stops_is_reported_lagging():
    sync = _sync(stall_after_s=0.1)
    arrivals = [a for i in range(10) for a in _frame(i) if a[0] == 'cam0' or i <= 3]
    sets = _feed(sync, arrivals)
    assert [(s.stamp_ns - T0) // PERIOD for s in sets] == [0, 1, 2, 3]
    diagnostics = sync.diagnostics()
    assert diagnostics.lagging == (('cam1', 'image'), ('cam1', 'camera_info'))
    status = {(s.camera, s.topic): s for s in diagnostics.streams}[('cam1', 'image')]
    assert status.lag_s == pytest.approx(6 * PERIOD / 1e9, abs=1e-12)
    assert status.last_stamp_ns == T0 + 3 * PERIOD
    assert 'cam1/image lags by 0.198 s' in diagnostics.summary()
    # The camera before it stopped lagged by less than stall_after_s: not reported.
    sync = _sync(stall_after_s=0.25)
    _feed(sync, arrivals)
    assert sync.diagnostics().lagging == ()


def test_bounded_queue_drops_oldest_then_pairs_with_newest():
    sync = _sync(queue_size=3)
    _feed(sync, [a for i in range(10) for a in _frame(i) if a[0] == 'cam0'])
    status = {(s.camera, s.topic): s for s in sync.diagnostics().streams}
    assert status[('cam0', 'image')].n_queued == 3
    assert status[('cam0', 'image')].n_dropped == 7
    # cam1's frame 5 is gone from cam0's queue: no set; its frame 8 pairs.
    assert _feed(sync, [('cam1', 'image', T0 + 5 * PERIOD),
                        ('cam1', 'camera_info', T0 + 5 * PERIOD)]) == []
    sets = _feed(sync, [('cam1', 'image', T0 + 8 * PERIOD),
                        ('cam1', 'camera_info', T0 + 8 * PERIOD)])
    assert [s.stamp_ns for s in sets] == [T0 + 8 * PERIOD]


def test_drop_to_newest_never_goes_back_in_time():
    sync = _sync()
    _feed(sync, [a for i in range(5) for a in _frame(i) if a[0] == 'cam0'])
    sets = _feed(sync, _frame(4)[2:])  # cam1's frame 4
    assert [s.stamp_ns for s in sets] == [T0 + 4 * PERIOD]
    status = {(s.camera, s.topic): s for s in sync.diagnostics().streams}
    assert status[('cam0', 'image')].n_dropped == 4  # frames 0-3, overtaken
    assert status[('cam0', 'image')].n_queued == 0
    # An older frame of cam1 now arrives: refused as late, nothing emitted.
    assert _feed(sync, _frame(2)) == []
    diagnostics = sync.diagnostics()
    status = {(s.camera, s.topic): s for s in diagnostics.streams}
    assert status[('cam1', 'image')].n_late == 1
    assert 'late messages refused: cam0/image 1' in diagnostics.summary()


def test_random_arrivals_keep_the_invariants(rng):
    sync = _sync(slop_s=0.004, queue_size=5)
    arrivals = [(c, t, T0 + i * PERIOD + int(rng.integers(-2, 3)) * MS)
                for i in range(60) for c in CAMS for t in TOPICS]
    # Local shuffling: each message arrives up to ~6 positions from its place.
    keys = [i + rng.uniform(0, 6) for i in range(len(arrivals))]
    order = [arrivals[i] for i in sorted(range(len(arrivals)), key=keys.__getitem__)]
    sets = _feed(sync, order)
    assert len(sets) > 30
    stamps = [s.stamp_ns for s in sets]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    used = set()
    for synced in sets:
        assert synced.spread_ns <= 4 * MS
        values = [synced.items[c][t] for c in CAMS for t in TOPICS]
        assert all(v[2] == synced.stamps_ns[v[0]][v[1]] for v in values)
        # All four messages of a set come from the same frame (jitter << period).
        assert len({round(v[2] / PERIOD) for v in values}) == 1
        assert not used & set(values)
        used |= set(values)
    received = sum(s.n_received for s in sync.diagnostics().streams)
    assert received == len(arrivals)


def test_settings_and_streams_are_validated():
    with pytest.raises(ConfigError, match='slop_s must be a finite number >= 0, got -1'):
        SyncSettings(slop_s=-1)
    with pytest.raises(ConfigError, match='queue_size must be an integer >= 1, got 0'):
        SyncSettings(queue_size=0)
    with pytest.raises(ConfigError, match='stall_after_s must be a finite number > 0'):
        SyncSettings(stall_after_s=0.0)
    with pytest.raises(ConfigError, match='cameras must be distinct'):
        ApproximateTimeSynchronizer(['cam0', 'cam0'])
    sync = _sync()
    with pytest.raises(ConfigError, match='unknown stream cam9/image'):
        sync.add('cam9', 'image', 0, None)


def test_reset_forgets_the_past():
    sync = _sync()
    _feed(sync, _frame(5))
    assert _feed(sync, _frame(1)) == []  # late
    sync.reset()
    assert [s.stamp_ns for s in _feed(sync, _frame(1))] == [T0 + PERIOD]


def test_throttle():
    throttle = Throttle(2.0)
    assert [throttle.ready(t) for t in (0.0, 1.0, 1.99, 2.0, 3.0, 4.5)] == \
        [True, False, False, True, False, True]
    assert throttle.ready(0.5, key='cam1') and not throttle.ready(1.0, key='cam1')
    with pytest.raises(ConfigError):
        Throttle(0)


def test_a_jump_back_in_time_starts_the_synchroniser_again():
    """A looped bag or restarted driver: stamps go back by more than jump_back_s."""
    sync = _sync(slop_s=0.0, jump_back_s=0.5)
    sets = []
    for stamp in (10_000, 10_050, 10_100):                       # ms
        for cam in CAMS:
            for topic in TOPICS:
                got = sync.add(cam, topic, stamp * 10**6, (cam, topic, stamp))
                if got is not None:
                    sets.append(got.stamp_ns // 10**6)
    # a message 30 ms late is refused as late, not a jump
    assert sync.add('cam0', 'image', 10_070 * 10**6, 'late') is None and sync.jumps == 0
    for stamp in (1_000, 1_050):                                  # the bag starts again
        for cam in CAMS:
            for topic in TOPICS:
                got = sync.add(cam, topic, stamp * 10**6, (cam, topic, stamp))
                if got is not None:
                    sets.append(got.stamp_ns // 10**6)
    assert sets == [10_000, 10_050, 10_100, 1_000, 1_050]
    assert sync.jumps == 1 and sync.last_jump[2:] == (10_100 * 10**6, 1_000 * 10**6)
    with pytest.raises(ConfigError, match='jump_back_s'):
        SyncSettings(jump_back_s=0.0)


def test_stamp_offsets_name_a_camera_whose_camera_info_is_stamped_beyond_the_slop():
    from hmmapf_ros.ros.sync import StampOffsets
    offsets = StampOffsets(0.005, memory=5)
    t = 10**12
    for k in range(5):
        stamp = t + k * 33_000_000
        for cam, info_offset in (('cam0', 0), ('cam1', 8_000_000), ('cam2', -3_000_000)):
            offsets.add(cam, 'image', stamp)
            offsets.add(cam, 'camera_info', stamp + info_offset)
        if k < 4:
            assert offsets.mismatched() == {}            # not judged before `memory` infos
    assert offsets.mismatched() == {'cam1': 8_000_000}
    # one camera_info back within the slop clears it: the offsets must all be beyond
    offsets.add('cam1', 'camera_info', t + 4 * 33_000_000 + 1_000_000)
    assert offsets.mismatched() == {}
    offsets.reset()
    offsets.add('cam1', 'camera_info', t)                 # no image yet: nothing to judge
    assert offsets.mismatched() == {}


def test_a_jump_forward_beyond_jump_forward_s_starts_the_synchroniser_again():
    """A clock set forward: sets go on from the new stamps, the jump is counted once."""
    sync = _sync(slop_s=0.0, jump_forward_s=10.0)
    sets = []
    for stamp in (1_000, 1_050, 9_000, 9_050, 60_000, 60_050):    # ms: 7.9 s, then 50.9 s
        for cam in CAMS:
            for topic in TOPICS:
                got = sync.add(cam, topic, stamp * 10**6, (cam, topic, stamp))
                if got is not None:
                    sets.append(got.stamp_ns // 10**6)
    assert sets == [1_000, 1_050, 9_000, 9_050, 60_000, 60_050]
    assert sync.jumps == 1 and sync.last_jump[2:] == (9_050 * 10**6, 60_000 * 10**6)
    with pytest.raises(ConfigError, match='jump_forward_s'):
        SyncSettings(jump_forward_s=-1.0)


def test_stamp_rate_lets_sets_through_at_the_rate_of_their_stamps():
    from hmmapf_ros.ros.sync import StampRate
    period_ns = 1_000_000_000 // 60          # a 60 fps camera: 16.666666 ms
    stamps = [10**12 + round(k * 1e9 / 60) for k in range(121)]
    for rate_hz, every in ((15.0, 4), (10.0, 6), (0.0, 1)):
        gate = StampRate(rate_hz)
        shown = []
        for stamp in stamps:
            if gate.due(stamp):
                gate.passed(stamp)
                shown.append(stamp)
        assert shown == stamps[::every], rate_hz
    # a set that was due but not sent (nobody subscribed) does not count
    gate = StampRate(10.0)
    assert gate.due(stamps[0]) and gate.due(stamps[1])
    gate.passed(stamps[1])
    assert not gate.due(stamps[2]) and gate.due(stamps[1] + 6 * period_ns)
    # a stamp behind the last one shown (a bag looped) passes at once
    assert gate.due(stamps[0])
    for bad in (-1.0, float('nan'), float('inf'), True, '10'):
        with pytest.raises(ConfigError, match='rate_hz'):
            StampRate(bad)


# ---------------------------------------------------------------- the time base (TimeBase)
S = 10**9
B = 7_200_000  # ms: a rig's stamps, two hours into its clock


def _frames(sync, stamps_ms, streams=None):
    """Feed every stream (or ``streams``) one message per stamp (ms); the sets' stamps (ms)."""
    sets = []
    for stamp in stamps_ms:
        for cam, topic in streams or [(c, t) for c in CAMS for t in TOPICS]:
            got = sync.add(cam, topic, stamp * MS, (cam, topic, stamp))
            if got is not None:
                sets.append(got.stamp_ns // MS)
    return sets


def test_a_message_stamped_0_is_refused_and_counted_not_a_jump():
    """A second, static camera_info publisher (stamp 0) beside the driver's."""
    sync = _sync(slop_s=0.0)
    sets = []
    for k in range(30):
        sets += _frames(sync, [10_000 + 50 * k])
        if k % 3 == 0:                          # the stray publisher, every third frame
            assert sync.add('cam0', 'camera_info', 0, 'stray') is None
            assert sync.last_verdict.action == 'refuse'
    assert sets == [10_000 + 50 * k for k in range(30)]          # every frame, none lost
    assert sync.jumps == 0
    streams = {(s.camera, s.topic): s for s in sync.diagnostics().streams}
    assert streams[('cam0', 'camera_info')].n_refused == 10
    assert sum(s.n_refused for s in streams.values()) == 10
    assert 'messages stamped 0 refused: cam0/camera_info 10' in sync.diagnostics().summary()


@pytest.mark.parametrize('glitch_ms', [B - 3_600_000, B + 3_600_000, 1])
def test_one_glitched_stamp_is_dropped_as_an_outlier_and_costs_only_its_set(glitch_ms):
    sync = _sync(slop_s=0.0)
    sets = _frames(sync, [B + 50 * k for k in range(5)])
    # frame 5: cam1's image carries a glitched stamp (an hour back or forward, or 1 ms)
    stamp = B + 250
    for cam, topic in [(c, t) for c in CAMS for t in TOPICS]:
        value = glitch_ms if (cam, topic) == ('cam1', 'image') else stamp
        assert sync.add(cam, topic, value * MS, (cam, topic, value)) is None
    assert sync.last_verdict.action == 'accept' and sync.time_base.n_held == 1
    sets += _frames(sync, [B + 300 + 50 * k for k in range(5)])
    assert sets == [B + 50 * k for k in range(11) if k != 5]
    assert sync.jumps == 0 and sync.time_base.n_held == 0
    streams = {(s.camera, s.topic): s for s in sync.diagnostics().streams}
    assert streams[('cam1', 'image')].n_outliers == 1
    assert sum(s.n_outliers for s in streams.values()) == 1
    assert 'stray stamps dropped: cam1/image 1' in sync.diagnostics().summary()


def test_the_outlier_dropped_is_reported_with_its_stream_and_reference():
    base = TimeBase([('cam0', 'image')], SyncSettings())
    key = ('cam0', 'image')
    assert base.judge(key, 5 * S).action == 'accept'
    assert base.judge(key, 500 * S).action == 'hold'
    verdict = base.judge(key, 5 * S + 50 * MS)
    assert verdict.action == 'accept'
    assert verdict.dropped == (StampOutlier('cam0', 'image', 500 * S, 5 * S),)
    assert base.n_outliers == {key: 1} and base.n_refused == {key: 0}


@pytest.mark.parametrize('direction', ['back', 'forward'])
def test_a_real_jump_of_one_stream_takes_jump_confirm_messages_and_loses_nothing(direction):
    """One camera, images only (the arrival pairing): only consecutive messages can tell."""
    sync = ApproximateTimeSynchronizer(['cam0'], ['image'], SyncSettings(slop_s=0.0))
    before = [100_000 + 50 * k for k in range(4)]
    after = [(1_000 if direction == 'back' else 500_000) + 50 * k for k in range(5)]
    sets = _frames(sync, before, [('cam0', 'image')])
    actions = []
    for stamp in after:
        got = sync.add('cam0', 'image', stamp * MS, stamp)
        actions.append(sync.last_verdict.action)
        if got is not None:
            sets.append(got.stamp_ns // MS)
    assert actions == ['hold', 'hold', 'jump', 'accept', 'accept']
    # the three messages that confirmed it start the new time base: the last of them is a set
    # (drop to newest), and the two before it are what a one-stream rig loses to a jump
    assert sets == before + after[2:]
    assert sync.jumps == 1 and sync.last_jump == ('cam0', 'image', before[-1] * MS,
                                                  after[0] * MS)
    assert sync.time_base.n_outliers == {('cam0', 'image'): 0}


@pytest.mark.parametrize('direction', ['back', 'forward'])
def test_all_streams_jumping_together_restart_at_once_without_losing_a_set(direction):
    """A bag looped (back) or a clock set forward: most streams at one new time base."""
    sync = _sync(slop_s=0.0)
    before = [100_000 + 50 * k for k in range(4)]
    after = [(1_000 if direction == 'back' else 500_000) + 50 * k for k in range(4)]
    sets = _frames(sync, before)
    first = []
    for cam, topic in [(c, t) for c in CAMS for t in TOPICS]:
        sync.add(cam, topic, after[0] * MS, after[0])
        first.append(sync.last_verdict.action)
    # 4 streams: the third at the new time base is most of them
    assert first == ['hold', 'hold', 'jump', 'accept']
    sets += [after[0]] + _frames(sync, after[1:])
    assert sync.diagnostics().n_sets == len(before) + len(after)
    assert sets == before + after and sync.jumps == 1


def test_a_second_publisher_with_its_own_clock_never_makes_a_jump():
    """A stray publisher on cam0/camera_info stamping by another clock (sim time from 5 s)."""
    sync = _sync(slop_s=0.0)
    sets = []
    for k in range(60):
        sets += _frames(sync, [1_700_000_000 + 50 * k])
        if k % 12 == 5:
            sync.add('cam0', 'camera_info', 5 * S + k * 17 * MS, 'stray')
    assert sets == [1_700_000_000 + 50 * k for k in range(60)]
    assert sync.jumps == 0
    assert sync.time_base.n_outliers[('cam0', 'camera_info')] == 5


def test_one_camera_restarting_moves_its_streams_only():
    """cam1's driver restarts with its clock from 2 s: 3 consecutive messages of each of its
    streams make the jump; cam0 goes on at its own time base (no second jump)."""
    sync = _sync(slop_s=0.0)
    _frames(sync, [100_000 + 50 * k for k in range(3)])
    for k in range(4):
        for cam, topic in [(c, t) for c in CAMS for t in TOPICS]:
            stamp = (100_150 if cam == 'cam0' else 2_000) + 50 * k
            assert sync.add(cam, topic, stamp * MS, None) is None
    assert sync.jumps == 1          # cam1's streams at their new time base, cam0 at its own
    streams = {(s.camera, s.topic): s.last_stamp_ns // MS for s in sync.diagnostics().streams}
    assert streams == {('cam0', 'image'): 100_300, ('cam0', 'camera_info'): 100_300,
                       ('cam1', 'image'): 2_150, ('cam1', 'camera_info'): 2_150}
    assert sum(sync.time_base.n_outliers.values()) == 0


def test_jump_confirm_messages_1_makes_every_stray_stamp_a_jump():
    sync = _sync(slop_s=0.0, jump_confirm_messages=1)
    _frames(sync, [100_000, 100_050])
    sync.add('cam0', 'image', 1 * MS, None)
    assert sync.last_verdict.action == 'jump' and sync.jumps == 1
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ConfigError, match='jump_confirm_messages must be an integer >= 1'):
            SyncSettings(jump_confirm_messages=bad)


def test_each_camera_may_have_topics_of_its_own():
    """cam1's camera_info paired by arrival: its images alone join cam0's image and info."""
    sync = ApproximateTimeSynchronizer(CAMS, {'cam0': TOPICS, 'cam1': ('image',)},
                                       SyncSettings(slop_s=0.0))
    assert sync.topics == TOPICS and sync.camera_topics['cam1'] == ('image',)
    sets = _feed(sync, [a for i in range(3) for a in _frame(i)
                        if a[:2] != ('cam1', 'camera_info')])
    assert [s.stamp_ns for s in sets] == [T0 + i * PERIOD for i in range(3)]
    assert set(sets[0].items['cam1']) == {'image'} and set(sets[0].items['cam0']) == set(TOPICS)
    with pytest.raises(ConfigError, match='unknown stream cam1/camera_info'):
        sync.add('cam1', 'camera_info', T0, None)
    with pytest.raises(ConfigError, match=r"no topics for the cameras \['cam1'\]"):
        ApproximateTimeSynchronizer(CAMS, {'cam0': TOPICS})


def test_a_synchroniser_built_anew_keeps_the_time_base_of_the_streams_that_stayed():
    """cam1 left (the node builds a synchroniser for cam0 alone): a stray stamp arriving first
    is held, not taken for the time base; cam1, back later, starts from the rig's stamps."""
    old = _sync(slop_s=0.0)
    _frames(old, [B + 50 * k for k in range(3)])
    alone = ApproximateTimeSynchronizer(['cam0'], TOPICS, SyncSettings(slop_s=0.0))
    alone.time_base.carry_over(old.time_base)
    alone.add('cam0', 'image', 5 * S, 'stray')
    assert alone.last_verdict.action == 'hold'
    sets = _frames(alone, [B + 150, B + 200], [('cam0', 'image'), ('cam0', 'camera_info')])
    assert sets == [B + 150, B + 200] and alone.time_base.n_outliers[('cam0', 'image')] == 1
    both = _sync(slop_s=0.0)
    both.time_base.carry_over(alone.time_base)      # cam1 back, 2 s later in stamp
    assert _frames(both, [B + 2_000]) == [B + 2_000] and both.jumps == 0
    # 20 s later: beyond jump_forward_s for every stream, a jump, from cam0's last stamp
    later = _sync(slop_s=0.0)
    later.time_base.carry_over(both.time_base)
    assert _frames(later, [B + 22_000]) == [B + 22_000] and later.jumps == 1
    assert later.last_jump == ('cam0', 'image', (B + 2_000) * MS, (B + 22_000) * MS)
