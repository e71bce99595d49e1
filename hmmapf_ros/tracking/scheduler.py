"""The tracker's two-stage pipeline and the rule that drops sets when it falls behind (no rclpy).

:class:`TwoStagePipeline`: a set's evidence runs in the evidence threads while the worker
filters the set before it and publishes. Complete sets that arrive while the evidence stage is
busy wait in a :class:`SetQueue`. The tracker must never queue stale frames (when it falls
behind it goes on with the newest set and counts the others as dropped), but dropping every
set overtaken by a newer one would throw away a burst that a tracker with spare capacity
catches up on in a few frames (a host stall of 30-130 ms delivers 2-8 sets at once).

The rule, with one parameter ``max_wait_s`` (:class:`QueueSettings`):

- a set that a newer one has overtaken is **stale** once it has waited longer than
  ``max_wait_s`` since it completed (with ``max_wait_s`` 0, at once: newest only);
- and at once while the queue **stands**: when every set the worker took within the last
  ``standing_window_s`` had waited more than ``max_wait_s / 4``, the tracker is not catching
  up after a burst but falling behind, and letting sets wait would only add that wait to the
  latency of every output. This is the idea of CoDel (Nichols and Jacobson, "Controlling queue
  delay", ACM Queue 10(5), 2012): judge a queue by the smallest delay it has had lately, which
  a burst does not raise for long and a standing queue does.

The target is a quarter of ``max_wait_s`` (25 ms at the default 0.1 s), not CoDel's fixed
10 ms: on a busy host waits of 10-20 ms are normal, and a fixed 10 ms judged the queue standing
and dropped sets whose evidence had been computed (``benchmarks/bench_ros_pipeline.py``
compares the two through ROS; docs/tracking.md has the figures).

Stale sets are dropped from the front of the queue (the newest set always stays), and the
worker drops a prepared set that is stale when it takes it, if a newer one waits.
"""

from collections import deque
from dataclasses import dataclass
import math
import threading
import time

from hmmapf_ros.errors import ConfigError
from hmmapf_ros.threads import name_native_thread


def _check_wait(name, value, low_open):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value) or value < 0 or (low_open and value == 0):
        raise ConfigError(f'{name} must be a finite number {">" if low_open else ">="}'
                          f' 0, got {value!r}')


@dataclass(frozen=True)
class QueueSettings:
    """The drop rule's settings (see the module docstring).

    Attributes
    ----------
    max_wait_s : float
        How long an overtaken set may wait (s, >= 0; 0 keeps only the newest set).
    standing_window_s : float
        The window over which the queue is judged to stand (s, > 0).
    """

    max_wait_s: float = 0.1
    standing_window_s: float = 0.2

    def __post_init__(self):
        _check_wait('max_wait_s', self.max_wait_s, False)
        _check_wait('standing_window_s', self.standing_window_s, True)


class SetQueue:
    """Complete sets waiting for the evidence stage, and the drop rule (see module doc).

    Parameters
    ----------
    max_wait_s : float
        How long an overtaken set may wait (s, >= 0; 0 keeps only the newest set).
    standing_window_s : float
        The window over which the queue is judged to stand (s, > 0).

    Attributes
    ----------
    dropped : int
        Sets dropped so far (by :meth:`add`, :meth:`drop_stale` and :meth:`take_over`).

    Examples
    --------
    >>> queue = SetQueue(0.04)
    >>> queue.add('set 1', received=0.000, now=0.000)
    >>> queue.add('set 2', received=0.010, now=0.010)
    >>> queue.pop()                       # set 1 waited 10 ms: still fresh
    'set 1'
    """

    def __init__(self, max_wait_s, standing_window_s=QueueSettings.standing_window_s):
        QueueSettings(max_wait_s, standing_window_s)            # validates
        self.max_wait_s = float(max_wait_s)
        self.standing_window_s = float(standing_window_s)
        self.dropped = 0
        self._pending = deque()          # (item, received)
        self._taken = deque()            # (when, how long the set had waited) per set taken

    def __len__(self):
        return len(self._pending)

    def standing(self, now):
        """bool: whether every set taken within the window waited more than max_wait_s / 4."""
        while self._taken and self._taken[0][0] < now - self.standing_window_s:
            self._taken.popleft()
        return bool(self._taken) and min(w for _, w in self._taken) > self.max_wait_s / 4.0

    def stale(self, received, now):
        """bool: whether a set completed at ``received``, once overtaken, is stale at ``now``."""
        if self.max_wait_s == 0.0 or now - received > self.max_wait_s:
            return True
        return self.standing(now)

    def add(self, item, received, now):
        """Queue a complete set (``received``: when it completed) and drop what is stale."""
        self._pending.append((item, received))
        self.drop_stale(now)

    def drop_stale(self, now):
        """Drop stale sets from the front, always keeping the newest; returns how many."""
        count = 0
        while len(self._pending) > 1 and self.stale(self._pending[0][1], now):
            self._pending.popleft()
            count += 1
        self.dropped += count
        return count

    def pop(self):
        """The oldest waiting set (item), or None when none waits."""
        return self._pending.popleft()[0] if self._pending else None

    def take_over(self, received, now):
        """Whether the worker should drop the prepared set it takes for a waiting one.

        True (counted as a drop) when a set waits and the prepared one, completed at
        ``received``, is stale; the caller then goes on with :meth:`pop`.
        """
        self.drop_stale(now)
        if self._pending and self.stale(received, now):
            self.dropped += 1
            return True
        return False

    def taken(self, received, now):
        """Record that the worker took a set completed at ``received`` (for :meth:`standing`)."""
        self._taken.append((now, now - received))


@dataclass(frozen=True)
class PreparedSet:
    """A set whose evidence has been started and that waits for the filter.

    Attributes
    ----------
    stamp_ns : int
        The set's stamp.
    received : float
        When the set completed (``time.monotonic()``), for the drop rule.
    work : object
        What the pipeline's ``prepare`` returned for it.
    """

    stamp_ns: int
    received: float
    work: object


class TwoStagePipeline:
    """Sets in, one at a time through two overlapping stages, newest first when behind.

    A set's first stage (``prepare``: start its evidence in the evidence threads) runs as soon
    as it arrives if no other set's evidence waits for the filter; the worker thread runs the
    second stage (``finish``: the filter step and the outputs). So the filter step of set n
    overlaps the evidence of set n + 1. Sets that arrive meanwhile wait in a :class:`SetQueue`,
    which drops those a newer set has overtaken once they are stale. If the prepared set is
    stale when the worker takes it and a newer one waits, the worker is behind: it drops it
    and goes on with the oldest waiting set (filtering stale sets anyway doubled the median
    latency in the node, measured with ``benchmarks/bench_ros_pipeline.py``).

    Parameters
    ----------
    prepare : callable
        ``prepare(item) -> work or None`` (None: nothing to do for this set). Called with the
        pipeline's lock held, from :meth:`submit`'s thread or the worker: it should start work
        and return, not wait for it.
    finish : callable
        ``finish(prepared)`` with the :class:`PreparedSet`, in the worker thread.
    settings : QueueSettings
    on_error : callable, optional
        ``on_error(stamp_ns, error)`` when a stage raises; the set is skipped and the pipeline
        goes on. Default: ignore.
    thread_name : str
        The worker thread's name (also its kernel name, for top -H).
    """

    def __init__(self, prepare, finish, settings=None, on_error=None,
                 thread_name='tracker-worker'):
        settings = QueueSettings() if settings is None else settings
        self._prepare_item, self._finish_work = prepare, finish
        self._on_error = on_error or (lambda stamp_ns, error: None)
        self._queue = SetQueue(settings.max_wait_s, settings.standing_window_s)
        self._prepared = None            # a PreparedSet waiting for the worker
        self._condition = threading.Condition()
        self._running = True
        self.errors = 0
        self._worker = threading.Thread(target=self._work, name=thread_name, daemon=True)
        self._worker.start()

    @property
    def dropped(self):
        """int: sets dropped so far by the drop rule."""
        return self._queue.dropped

    def set_max_wait(self, max_wait_s):
        """Change the drop rule's ``max_wait_s`` while running."""
        QueueSettings(max_wait_s, self._queue.standing_window_s)       # validates
        with self._condition:
            self._queue.max_wait_s = float(max_wait_s)

    def submit(self, item, stamp_ns, received=None):
        """A complete set arrives (``received``: when, default now)."""
        received = time.monotonic() if received is None else received
        with self._condition:
            self._queue.add((item, stamp_ns, received), received, received)
            # If the evidence stage is free, start this set's evidence now, while the worker
            # may still be filtering the last set.
            self._start_next()
            self._condition.notify()

    def stop(self, timeout_s=10.0):
        """Stop the worker (the set it is finishing completes first)."""
        with self._condition:
            self._running = False
            self._condition.notify_all()
        self._worker.join(timeout=timeout_s)

    def _guarded(self, step, argument, stamp_ns):
        try:
            return step(argument)
        except Exception as error:  # noqa: BLE001 - the pipeline must keep running
            self.errors += 1
            self._on_error(stamp_ns, error)
        return None

    def _prepare(self, queued):
        item, stamp_ns, received = queued
        work = self._guarded(self._prepare_item, item, stamp_ns)
        return None if work is None else PreparedSet(stamp_ns, received, work)

    def _start_next(self):
        # With the condition held: if no set's evidence runs or waits for the filter, start
        # the oldest pending set's.
        while self._prepared is None and len(self._queue):
            self._prepared = self._prepare(self._queue.pop())

    def _work(self):
        name_native_thread()
        while True:
            with self._condition:
                while self._running and self._prepared is None:
                    self._condition.wait(timeout=0.5)
                if not self._running:
                    return
                current, self._prepared = self._prepared, None
                now = time.monotonic()
                while current is not None and self._queue.take_over(current.received, now):
                    current = self._prepare(self._queue.pop())
                if current is not None:
                    self._queue.taken(current.received, now)
                # The next set's evidence overlaps this set's filter step.
                self._start_next()
            if current is not None:
                self._guarded(self._finish_work, current, current.stamp_ns)
