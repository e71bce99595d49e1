"""Which complete sets the tracker processes and which it drops, in pure Python (no rclpy).

The tracker node is a two-stage pipeline: a set's evidence runs in the evidence threads, then
the worker filters it and publishes. Complete sets that arrive while the evidence stage is
busy wait in a :class:`SetQueue`. The node must never queue stale frames (when it falls behind
it goes on with the newest set and counts the others as dropped), but dropping every set
overtaken by a newer one throws away a burst that a tracker with spare capacity would catch
up on in a few frames: on the 2-core machine, a stall of 30-130 ms (which the machine shows
now and then, in every process at once) delivers 2-8 sets at once.

The rule, with one parameter ``max_wait_s``:

- a set that a newer one has overtaken is **stale** once it has waited longer than
  ``max_wait_s`` since it completed (with ``max_wait_s`` 0, at once: newest only);
- and at once while the queue **stands**: when every set the worker took within the last
  ``standing_window_s`` had waited more than ``max_wait_s / 4``, the tracker is not catching
  up after a burst but falling behind, and letting sets wait would only add that wait to the
  latency of every output. This is the idea of CoDel (Nichols and Jacobson, "Controlling queue
  delay", ACM Queue 10(5), 2012): judge a queue by the smallest delay it has had lately, which
  a burst does not raise for long and a standing queue does.

The target is a quarter of ``max_wait_s`` (25 ms at the node's default 0.1 s), not a fixed
10 ms as CoDel's would be: in 6 interleaved pairs of runs through ROS at 60 fps
(``benchmarks/bench_ros_pipeline.py``, 2 cameras, 40 x 5, a busy host), a fixed 10 ms dropped
0-36 sets per run (124 in 11 runs with an earlier batch) and a quarter 0-2 (44 in 11). When the
host is busy, waits of 10-20 ms are normal there, so a 10 ms target judged the queue standing
and dropped sets whose evidence had been computed, which cost throughput. In a simulated
pipeline with no evidence stage (``test/test_ros_set_queue.py``) the quarter lets a queue that
really stands reach a higher median latency (41 ms against newest-only's 26 ms, with 18 ms of
service per set at 60 fps), still bounded well below ``max_wait_s``.

Stale sets are dropped from the front of the queue (the newest set always stays), and the
worker drops a prepared set that is stale when it takes it, if a newer one waits.
"""

from collections import deque
from dataclasses import dataclass
import math

from hmmapf_ros.errors import ConfigError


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
