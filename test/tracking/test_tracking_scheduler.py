"""hmmapf_ros.tracking.scheduler: the drop rule with known inputs and a simulated pipeline, and
the two-stage pipeline with real threads."""

import numpy as np
import pytest

from hmmapf_ros.errors import ConfigError
from hmmapf_ros.tracking.scheduler import SetQueue

MS = 1e-3
PERIOD = 1.0 / 60.0


def test_max_wait_zero_keeps_only_the_newest_set():
    queue = SetQueue(0.0)
    for i in range(3):
        queue.add(i, received=i * MS, now=i * MS)
    assert len(queue) == 1 and queue.dropped == 2
    assert queue.pop() == 2 and queue.pop() is None


def test_a_burst_waits_and_a_set_that_waited_too_long_is_dropped():
    queue = SetQueue(0.04)
    for i in range(3):
        queue.add(i, received=i * MS, now=i * MS)
    assert len(queue) == 3 and queue.dropped == 0
    queue.drop_stale(now=0.0405)            # set 0 waited 40.5 ms, set 1 39.5 ms
    assert queue.dropped == 1 and queue.pop() == 1
    queue.drop_stale(now=1.0)               # the newest set always stays
    assert queue.pop() == 2 and queue.dropped == 1


def test_take_over_drops_a_stale_prepared_set_only_for_a_waiting_one():
    queue = SetQueue(0.04)
    assert not queue.take_over(received=0.0, now=0.1)      # nothing newer waits: keep it
    queue.add('newer', received=0.09, now=0.09)
    assert not queue.take_over(received=0.07, now=0.1)     # waited 30 ms: still fresh
    assert queue.take_over(received=0.0, now=0.1)           # waited 100 ms: stale
    assert queue.dropped == 1 and queue.pop() == 'newer'


def test_a_standing_queue_drops_at_once():
    queue = SetQueue(0.04, standing_window_s=0.2)
    # every set taken in the last 0.2 s had waited 15 ms (> 40 ms / 4): the queue stands
    for t in np.arange(0.0, 0.25, PERIOD):
        queue.taken(received=t - 0.015, now=t)
    now = 0.25
    assert queue.standing(now)
    assert queue.stale(received=now - 0.005, now=now)
    # one set taken without waiting ends it
    queue.taken(received=now, now=now)
    assert not queue.standing(now) and not queue.stale(received=now - 0.005, now=now)
    # ... until it leaves the window
    later = now + 0.21
    queue.taken(received=later - 0.02, now=later)
    assert queue.standing(later)


@pytest.mark.parametrize('kwargs', [dict(max_wait_s=-0.1), dict(max_wait_s=float('nan')),
                                    dict(max_wait_s=True), dict(max_wait_s='1'),
                                    dict(max_wait_s=0.1, standing_window_s=0.0)])
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ConfigError):
        SetQueue(**kwargs)


def simulate(arrivals, service_s, max_wait_s):
    """The node's pipeline, event by event: one prepared slot, one worker of fixed service time.

    Returns (the arrival indices processed, their latencies (s), sets dropped).
    """
    queue = SetQueue(max_wait_s)
    prepared = None
    free_at = 0.0
    done, latency = [], []
    i = 0
    while True:
        # the worker takes the prepared set when it is free; arrivals before that come first
        if prepared is not None and (i == len(arrivals) or free_at <= arrivals[i]):
            now = max(free_at, prepared[1])
            current, prepared = prepared, None
            while queue.take_over(current[1], now):
                current = queue.pop()
            queue.taken(current[1], now)
            if len(queue):
                prepared = queue.pop()
            free_at = now + service_s
            done.append(current[0])
            latency.append(free_at - arrivals[current[0]])
            continue
        if i == len(arrivals):
            return done, np.array(latency), queue.dropped
        queue.add((i, arrivals[i]), arrivals[i], arrivals[i])
        if prepared is None:
            prepared = queue.pop()
        i += 1


def _arrivals_with_a_stall(n=120, stall_at=60, stall_s=0.06):
    """60 fps arrivals; a stall delivers the sets due during it at its end, all at once."""
    due = np.arange(n) * PERIOD
    end = due[stall_at] + stall_s
    return np.where((due >= due[stall_at]) & (due < end), end, due)


@pytest.mark.parametrize('max_wait_s, stall_s', [(0.04, 0.06), (0.1, 0.13)])
def test_a_burst_after_a_stall_is_caught_up_without_drops(max_wait_s, stall_s):
    # 0.1 s is the node's default; stalls of 40-130 ms are what the 2-core machine shows.
    arrivals = _arrivals_with_a_stall(stall_s=stall_s)
    kept, latency, dropped = simulate(arrivals, 0.009, max_wait_s)
    assert dropped == 0 and kept == list(range(len(arrivals)))
    assert latency.max() < max_wait_s + 0.009 * 4
    # newest-only drops the burst
    kept0, _, dropped0 = simulate(arrivals, 0.009, 0.0)
    assert dropped0 >= 2 and len(kept0) == len(arrivals) - dropped0


def test_a_burst_longer_than_max_wait_drops_what_waited_too_long():
    # The 8 sets of a 130 ms stall take 72 ms to catch up: with max_wait_s 40 ms the
    # last ones have waited too long when their turn comes and are dropped.
    arrivals = _arrivals_with_a_stall(stall_s=0.13)
    kept, latency, dropped = simulate(arrivals, 0.009, 0.04)
    assert dropped > 0 and len(kept) == len(arrivals) - dropped
    assert latency.max() < 0.04 + 0.009 * 2


def test_a_standing_queue_does_not_raise_the_latency():
    # Service barely slower than the input: sets pile up. The standing rule must keep the
    # median latency near newest-only's, well under max_wait_s + service.
    arrivals = np.arange(300) * PERIOD
    _, latency, dropped = simulate(arrivals, 0.018, 0.04)
    _, latency0, dropped0 = simulate(arrivals, 0.018, 0.0)
    assert dropped > 0 and dropped0 > 0
    assert np.median(latency) < np.median(latency0) + 0.01
    assert np.median(latency) < 0.04


def test_a_standing_queue_at_the_default_wait_stays_far_below_it():
    # At the node's default 0.1 s the standing target is 25 ms: sets that pile up wait about
    # that long (median latency 41 ms, longest 57 ms here), not max_wait_s (without the rule:
    # 107 ms and 118 ms).
    arrivals = np.arange(300) * PERIOD
    _, latency, dropped = simulate(arrivals, 0.018, 0.1)
    assert dropped > 0
    assert np.median(latency) < 0.1 / 4 + 0.018 + PERIOD
    assert latency.max() < 0.07


def _run_pipeline(n_sets, period_s, finish_s, fail=(), max_wait_s=0.1):
    """Feed n_sets through a TwoStagePipeline whose stages sleep; return what happened."""
    import threading
    import time
    from hmmapf_ros.tracking.scheduler import QueueSettings, TwoStagePipeline
    log, errors, done = [], [], threading.Event()
    lock = threading.Lock()

    def prepare(item):
        if item in fail:
            raise ValueError(f'bad set {item}')
        with lock:
            log.append(('prepare', item, time.monotonic()))
        return item

    def finish(prepared):
        with lock:
            log.append(('finish start', prepared.work, time.monotonic()))
        time.sleep(finish_s)
        with lock:
            log.append(('finish end', prepared.work, time.monotonic()))
        if prepared.work == n_sets - 1:
            done.set()

    pipeline = TwoStagePipeline(prepare, finish, QueueSettings(max_wait_s=max_wait_s),
                                lambda stamp, error: errors.append((stamp, str(error))))
    try:
        for i in range(n_sets):
            pipeline.submit(i, stamp_ns=i)
            time.sleep(period_s)
        done.wait(timeout=10.0)
    finally:
        pipeline.stop()
    return log, errors, pipeline


def test_the_pipeline_overlaps_the_next_sets_evidence_with_the_filter_step():
    log, errors, pipeline = _run_pipeline(6, period_s=0.015, finish_s=0.02)
    finished = [item for kind, item, _ in log if kind == 'finish end']
    assert finished == list(range(6)) and pipeline.dropped == 0 and not errors
    # set n + 1 was prepared before set n's filter step ended, whenever it had arrived
    when = {(kind, item): t for kind, item, t in log}
    prepared_early = sum(when[('prepare', i + 1)] < when[('finish end', i)] for i in range(5))
    assert prepared_early >= 1


def test_when_behind_the_pipeline_drops_old_sets_and_ends_with_the_newest():
    # Sets every 5 ms, 30 ms of filtering each: it must drop and still end with the last set.
    log, errors, pipeline = _run_pipeline(20, period_s=0.005, finish_s=0.03,
                                          max_wait_s=0.0)
    finished = [item for kind, item, _ in log if kind == 'finish end']
    assert finished[-1] == 19 and finished == sorted(finished)
    assert pipeline.dropped >= 10 and len(finished) + pipeline.dropped == 20


def test_a_failing_stage_is_reported_and_the_pipeline_goes_on():
    log, errors, pipeline = _run_pipeline(5, period_s=0.03, finish_s=0.0,
                                          fail=(1, 3))
    finished = [item for kind, item, _ in log if kind == 'finish end']
    assert finished == [0, 2, 4]
    assert errors == [(1, 'bad set 1'), (3, 'bad set 3')] and pipeline.errors == 2
