"""An approximate-time synchroniser of N cameras x several topics, in pure Python (no rclpy).

The tracker needs, per instant, each camera's image and camera_info. Messages arrive one at a
time, per *stream* (camera, topic), each with its header stamp. A *set* takes one message from
every stream, all stamps within ``slop_s`` of each other (max - min <= slop). The policy:

- a set is emitted as soon as it is complete (the message that completes it is the newest of
  its stream, so no newer set can exist yet);
- drop to newest: when a set is emitted, every queued message at or before the set's message
  of its stream is discarded (counted as dropped), so the output never goes back in time and
  stale partial sets never fire later;
- a message older than what its stream already contributed is refused (counted as late);
- queues are bounded (``queue_size`` per stream): a full queue drops its oldest message;
- every message is first judged by the rig's time base (:class:`TimeBase`): a message stamped
  0 (never stamped) is refused; one far from its stream's stamps (back by more than
  ``jump_back_s``, forward by more than ``jump_forward_s``) is held, and becomes a jump in time
  only when the evidence says so: ``jump_confirm_messages`` consecutive messages of its stream,
  or most of the rig's streams, at the new time base. The synchroniser then starts again from
  the held messages; a single outlier is dropped and counted instead.

:meth:`ApproximateTimeSynchronizer.diagnostics` says what is missing or late (streams never
heard from, streams whose newest stamp lags the newest of all by more than ``stall_after_s``,
the last stamps seen, the drop counts), so a node can warn with :class:`Throttle`, e.g.
"no camera_info from cam1 yet". :class:`StampRate` lets sets through at a rate of their stamps
(the tracker's visual outputs, ``visualization_rate_hz``).
"""

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

from hmmapf_ros.errors import ConfigError

NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class SyncSettings:
    """Settings of :class:`ApproximateTimeSynchronizer`.

    Attributes
    ----------
    slop_s : float
        Largest spread (max - min) of the stamps of one set, seconds (>= 0; 0 = exact).
    queue_size : int
        Messages kept per stream (>= 1).
    stall_after_s : float
        A stream whose newest stamp is older than the newest stamp of any stream by more than
        this (seconds, > 0) is reported as lagging.
    jump_back_s : float
        A message stamped more than this (seconds, > 0) before its stream's last one is a jump
        back in time (a bag looped or replayed, a driver restarted, a clock reset), not a late
        message: the synchroniser starts again from it (:attr:`ApproximateTimeSynchronizer.
        jumps`). Closer, it is a late message and is refused.
    jump_forward_s : float
        A message stamped more than this (seconds, > 0) after its stream's last one is a jump
        forward (a clock set forward, a camera back after a long silence, a player skipping a
        gap): counted and handled as a jump back is, so that the track starts again rather
        than carrying particles across the gap.
    jump_confirm_messages : int
        Consecutive messages of one stream, each beyond ``jump_back_s`` or ``jump_forward_s``
        of the stream's stamps and all at one new time base, that make a jump in time (>= 1).
        Fewer (a stray stamp, a second publisher on the topic) are dropped as outliers. Most of
        the rig's streams (more than half, at least two) at one new time base make a jump
        sooner: a bag looped, whose every stream starts again at once.
    """

    slop_s: float = 0.005
    queue_size: int = 10
    stall_after_s: float = 1.0
    jump_back_s: float = 0.5
    jump_forward_s: float = 10.0
    jump_confirm_messages: int = 3

    def __post_init__(self):
        if not (isinstance(self.slop_s, (int, float)) and 0.0 <= self.slop_s < float('inf')):
            raise ConfigError(f'slop_s must be a finite number >= 0, got {self.slop_s!r}')
        if isinstance(self.queue_size, bool) or not isinstance(self.queue_size, int) or \
                self.queue_size < 1:
            raise ConfigError(f'queue_size must be an integer >= 1, got {self.queue_size!r}')
        if isinstance(self.jump_confirm_messages, bool) or \
                not isinstance(self.jump_confirm_messages, int) or self.jump_confirm_messages < 1:
            raise ConfigError(f'jump_confirm_messages must be an integer >= 1, got '
                              f'{self.jump_confirm_messages!r}')
        for name in ('stall_after_s', 'jump_back_s', 'jump_forward_s'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 < value < float('inf')):
                raise ConfigError(f'{name} must be a finite number > 0, got {value!r}')


class SyncedSet(NamedTuple):
    """One synchronised set.

    Attributes
    ----------
    stamp_ns : int
        The stamp of the set: that of the first camera's first topic.
    spread_ns : int
        Max - min of the set's stamps.
    items : dict
        camera -> topic -> the item given to :meth:`ApproximateTimeSynchronizer.add`.
    stamps_ns : dict
        camera -> topic -> its stamp.
    """

    stamp_ns: int
    spread_ns: int
    items: dict
    stamps_ns: dict


@dataclass(frozen=True)
class StreamStatus:
    """What one stream (camera, topic) has done.

    Attributes
    ----------
    camera, topic : str
    n_received : int
        Messages given to ``add``.
    n_used : int
        Messages that went into a set.
    n_late : int
        Messages refused because their stream had already contributed a newer one.
    n_dropped : int
        Messages discarded unused (queue overflow, or overtaken by a newer set).
    last_stamp_ns : int or None
        The newest stamp received at the stream's time base (None if nothing yet).
    lag_s : float or None
        How far ``last_stamp_ns`` is behind the newest stamp of all streams.
    n_queued : int
    n_refused : int
        Messages refused for a stamp of 0 (never stamped: :class:`TimeBase`).
    n_outliers : int
        Messages dropped as single outliers, stamped far from the stream's time base.
    """

    camera: str
    topic: str
    n_received: int
    n_used: int
    n_late: int
    n_dropped: int
    last_stamp_ns: object
    lag_s: object
    n_queued: int
    n_refused: int = 0
    n_outliers: int = 0


@dataclass(frozen=True)
class SyncDiagnostics:
    """A snapshot of the synchroniser's state, for warnings and /diagnostics.

    Attributes
    ----------
    n_sets : int
    last_set_stamp_ns : int or None
    newest_stamp_ns : int or None
        The newest stamp received on any stream.
    streams : tuple of StreamStatus
    missing : tuple of (camera, topic)
        Streams never heard from.
    lagging : tuple of (camera, topic)
        Streams lagging by more than ``stall_after_s`` (a camera that stopped, or a slow one).
    """

    n_sets: int
    last_set_stamp_ns: object
    newest_stamp_ns: object
    streams: tuple
    missing: tuple
    lagging: tuple

    @property
    def ok(self):
        """bool: nothing missing and nothing lagging."""
        return not self.missing and not self.lagging

    def summary(self):
        """Return one line saying what is missing or late ('' if all is well)."""
        parts = []
        if self.missing:
            parts.append('nothing received yet on ' +
                         ', '.join(f'{c}/{t}' for c, t in self.missing))
        by_key = {(s.camera, s.topic): s for s in self.streams}
        for key in self.lagging:
            status = by_key[key]
            parts.append(f'{key[0]}/{key[1]} lags by {status.lag_s:.3f} s (last stamp '
                         f'{status.last_stamp_ns * 1e-9:.3f} s)')
        late = [s for s in self.streams if s.n_late]
        if late:
            parts.append('late messages refused: ' +
                         ', '.join(f'{s.camera}/{s.topic} {s.n_late}' for s in late))
        for what, count in (('stamped 0 refused', 'n_refused'),
                            ('stray stamps dropped', 'n_outliers')):
            streams = [s for s in self.streams if getattr(s, count)]
            if streams:
                parts.append(f'messages {what}: ' + ', '.join(
                    f'{s.camera}/{s.topic} {getattr(s, count)}' for s in streams))
        return '; '.join(parts)


class StampOutlier(NamedTuple):
    """A message dropped as a single outlier: stamped far from its stream's time base.

    Attributes
    ----------
    camera, topic : str
    stamp_ns : int
        Its stamp.
    reference_ns : int
        The stamp of its stream (or of the rig, for a stream's first message) it lay far from.
    """

    camera: str
    topic: str
    stamp_ns: int
    reference_ns: int


class StampVerdict(NamedTuple):
    """What :meth:`TimeBase.judge` made of one message.

    Attributes
    ----------
    action : {'accept', 'refuse', 'hold', 'jump'}
        ``'accept'``: the message belongs to its stream's time base. ``'refuse'``: stamped 0,
        i.e. never stamped. ``'hold'``: far from its stream's stamps; kept until the messages
        after it show whether it is a jump in time or an outlier. ``'jump'``: it confirmed a
        new time base, which the messages of ``released`` start.
    released : tuple of (key, int, object)
        For ``'jump'``: the held messages of the new time base as ((camera, topic), stamp_ns,
        item), in arrival order, this one last.
    dropped : tuple of StampOutlier
        Held messages that this one showed to be single outliers, now dropped.
    left_ns : int or None
        For ``'jump'``: the stamp of the time base it left (the first released message's
        stream's, or the rig's).
    """

    action: str
    released: tuple = ()
    dropped: tuple = ()
    left_ns: object = None


class TimeBase:
    """Decides, message by message, whether a rig's time base changed: a jump needs evidence.

    Each stream (camera, topic) has a time base, the newest stamp it was accepted with. A
    message is accepted when its stamp lies within ``[t - jump_back_s, t + jump_forward_s]`` of
    its stream's (for a stream's first message: of the newest of the rig). A stamp of 0 is
    never a time: it is refused. Any other stamp beyond that window is held, and it is judged
    by the messages that follow:

    - ``jump_confirm_messages`` consecutive messages of its stream at one new time base (each
      within the window of the one before), or messages of most of the streams (more than
      half, at least two) at it, make a jump in time: every held message of the new time
      base is released to start it (:class:`StampVerdict` ``'jump'``);
    - a message of its stream accepted at the old time base shows it to be a single outlier
      (a glitched stamp, a second publisher on the topic): it is dropped and counted;
    - a held message at yet another time base drops the ones held before it.

    After a jump, a stream not yet at the new time base is accepted at either: at the new one
    it follows the jump (the rest of a looped bag's streams), at its old one it goes on (a
    camera whose driver alone restarted leaves the others where they are).

    Pure Python, no rclpy: the tracker and evidence nodes use it through
    :class:`ApproximateTimeSynchronizer`.

    Parameters
    ----------
    keys : sequence of (str, str)
        The streams, (camera, topic).
    settings : SyncSettings, optional
        ``jump_back_s``, ``jump_forward_s`` and ``jump_confirm_messages`` are used.

    Examples
    --------
    >>> base = TimeBase([('cam0', 'image')])
    >>> [base.judge(('cam0', 'image'), t).action for t in (10**9, 0, 2 * 10**9)]
    ['accept', 'refuse', 'accept']
    """

    def __init__(self, keys, settings=None):
        self.settings = SyncSettings() if settings is None else settings
        self._keys = tuple(keys)
        self._back_ns = int(round(self.settings.jump_back_s * NS_PER_S))
        self._forward_ns = int(round(self.settings.jump_forward_s * NS_PER_S))
        self._majority = max(2, len(self._keys) // 2 + 1)
        #: Messages refused (stamped 0) and dropped as outliers, per stream.
        self.n_refused = dict.fromkeys(self._keys, 0)
        self.n_outliers = dict.fromkeys(self._keys, 0)
        self.reset()

    def reset(self):
        """Forget every time base and held message (the counts are kept)."""
        self._last = dict.fromkeys(self._keys)
        self._held = []                 # (key, stamp_ns, item, reference_ns), arrival order
        self._jump_base = None          # the newest stamp released by the last jump
        self._followers = set()         # streams not yet at the last jump's time base

    def carry_over(self, previous):
        """Take the time base of every stream ``previous`` (a TimeBase) shares with this one.

        For a synchroniser built anew for other cameras (one left or came back): the streams
        that stayed keep their time base, so a stray stamp that happens to come first is not
        taken for it; a stream new to the rig starts from the rig's newest stamp.
        """
        for key, stamp in previous._last.items():
            if key in self._last and stamp is not None:
                self._last[key] = stamp

    def _near(self, stamp_ns, reference_ns):
        return reference_ns - self._back_ns <= stamp_ns <= reference_ns + self._forward_ns

    def judge(self, key, stamp_ns, item=None):
        """Judge one message of stream ``key`` stamped ``stamp_ns``; return a StampVerdict.

        ``item`` is what a jump releases of a held message (the message itself, usually).
        """
        if key not in self._last:
            raise ConfigError(f'unknown stream {key}: streams are {list(self._keys)}')
        stamp_ns = int(stamp_ns)
        if stamp_ns <= 0:
            self.n_refused[key] += 1
            return StampVerdict('refuse')
        reference = self._last[key]
        if reference is None:
            seen = [t for t in self._last.values() if t is not None]
            reference = max(seen) if seen else None
        if reference is None or self._near(stamp_ns, reference):
            dropped = self._drop(lambda k: k == key)
            self._last[key] = stamp_ns if self._last[key] is None else max(self._last[key],
                                                                         stamp_ns)
            return StampVerdict('accept', dropped=dropped)
        if key in self._followers and self._near(stamp_ns, self._jump_base):
            dropped = self._drop(lambda k: k == key)
            self._last[key] = stamp_ns
            self._followers.discard(key)
            return StampVerdict('accept', dropped=dropped)
        dropped = ()
        if self._held and not self._near(stamp_ns, self._held[-1][1]):
            dropped = self._drop(lambda k: True)        # they and this one disagree
        self._held.append((key, stamp_ns, item, reference))
        same_stream = sum(k == key for k, _, _, _ in self._held)
        streams = len({k for k, _, _, _ in self._held})
        if same_stream < self.settings.jump_confirm_messages and streams < self._majority:
            return StampVerdict('hold', dropped=dropped)
        released = tuple((k, t, i) for k, t, i, _ in self._held)
        left_ns = self._held[0][3]
        self._held = []
        jumped = {k for k, _, _ in released}
        for k in jumped:
            self._last[k] = max(t for r, t, _ in released if r == k)
        self._jump_base = max(t for _, t, _ in released)
        self._followers = set(self._keys) - jumped
        return StampVerdict('jump', released=released, dropped=dropped, left_ns=left_ns)

    def _drop(self, which):
        """Drop the held messages of the streams ``which(key)`` is True for, as outliers."""
        dropped = tuple(StampOutlier(k[0], k[1], t, r) for k, t, _, r in self._held if which(k))
        if dropped:
            self._held = [h for h in self._held if not which(h[0])]
            for outlier in dropped:
                self.n_outliers[(outlier.camera, outlier.topic)] += 1
        return dropped

    @property
    def n_held(self):
        """int: messages held, waiting to be judged."""
        return len(self._held)


class ApproximateTimeSynchronizer:
    """Groups messages of N cameras x topics into sets by header stamp.

    Parameters
    ----------
    cameras : sequence of str
        Camera names (``cam0``, ...), in the order sets report them.
    topics : sequence of str, or mapping of str to sequence of str
        The topics every camera contributes (default ``('image', 'camera_info')``), or each
        camera's own (a camera whose camera_info is paired by arrival: its images only).
    settings : SyncSettings, optional

    Examples
    --------
    >>> sync = ApproximateTimeSynchronizer(['cam0', 'cam1'], ['image'])
    >>> sync.add('cam0', 'image', 100, 'a') is None
    True
    >>> sync.add('cam1', 'image', 100, 'b').items
    {'cam0': {'image': 'a'}, 'cam1': {'image': 'b'}}
    """

    def __init__(self, cameras, topics=('image', 'camera_info'), settings=None):
        self.settings = SyncSettings() if settings is None else settings
        self.cameras = tuple(cameras)
        if not self.cameras or len(set(self.cameras)) != len(self.cameras):
            raise ConfigError(f'cameras must be distinct names, at least one, got '
                              f'{list(self.cameras)}')
        if isinstance(topics, Mapping):
            missing = [c for c in self.cameras if c not in topics]
            if missing:
                raise ConfigError(f'topics names no topics for the cameras {missing}')
            per_camera = {c: tuple(topics[c]) for c in self.cameras}
        else:
            per_camera = dict.fromkeys(self.cameras, tuple(topics))
        for camera, own in per_camera.items():
            if not own or len(set(own)) != len(own):
                raise ConfigError(f'topics must be distinct names, at least one, got '
                                  f'{list(own)} for {camera}')
        #: Every topic of any camera, in order; and the topics of each camera.
        self.topics = tuple(dict.fromkeys(t for c in self.cameras for t in per_camera[c]))
        self.camera_topics = per_camera
        self._keys = [(c, t) for c in self.cameras for t in per_camera[c]]
        self._slop_ns = int(round(self.settings.slop_s * NS_PER_S))
        self._queues = {k: deque() for k in self._keys}
        self._floor = dict.fromkeys(self._keys)  # stamp each stream last contributed
        self._received = dict.fromkeys(self._keys, 0)
        self._used = dict.fromkeys(self._keys, 0)
        self._late = dict.fromkeys(self._keys, 0)
        self._dropped = dict.fromkeys(self._keys, 0)
        self._last = dict.fromkeys(self._keys)
        self._n_sets = 0
        self._last_set_stamp = None
        self.time_base = TimeBase(self._keys, self.settings)
        #: Jumps in time (back, or forward beyond jump_forward_s) confirmed so far, and the
        #: last as (camera, topic, from_ns, to_ns): the first message of the new time base.
        self.jumps = 0
        self.last_jump = None
        #: The :class:`StampVerdict` of the last message added (refused, held, jumped, and
        #: the outliers it dropped), for a node's warnings.
        self.last_verdict = None

    def add(self, camera, topic, stamp_ns, item):
        """Add one message; return the set it completes, or None.

        Parameters
        ----------
        camera, topic : str
            The stream, one of the cameras and topics given at construction.
        stamp_ns : int
            The message's header stamp, nanoseconds.
        item : object
            What the set carries for this message (the message itself, usually).

        Returns
        -------
        SyncedSet or None
            None too for a message the time base refused or holds (:attr:`last_verdict`).
            A message that confirms a jump in time starts the synchroniser again from every
            message of the new time base (:attr:`jumps`, :attr:`last_jump`), and returns the
            newest set they complete.

        Raises
        ------
        ConfigError
            For a camera or topic that is not one of the synchroniser's.
        """
        key = (camera, topic)
        if key not in self._queues:
            raise ConfigError(f'unknown stream {camera}/{topic}: cameras are '
                              f'{list(self.cameras)}, topics {list(self.topics)}')
        stamp_ns = int(stamp_ns)
        self._received[key] += 1
        verdict = self.time_base.judge(key, stamp_ns, item)
        self.last_verdict = verdict
        if verdict.action == 'accept':
            return self._add_accepted(key, stamp_ns, item)
        if verdict.action != 'jump':
            return None
        # A new time base: every queue and floor is stale. Start again from the held
        # messages that confirmed it, in the order they came.
        first_key, first_stamp, _ = verdict.released[0]
        self.jumps += 1
        self.last_jump = (first_key[0], first_key[1], verdict.left_ns, first_stamp)
        self._clear()
        result = None
        for other, stamp, held in verdict.released:
            result = self._add_accepted(other, stamp, held) or result
        return result

    def _add_accepted(self, key, stamp_ns, item):
        queue = self._queues[key]
        if self._last[key] is None or stamp_ns > self._last[key]:
            self._last[key] = stamp_ns
        floor = self._floor[key]
        if floor is not None and stamp_ns <= floor:
            self._late[key] += 1
            return None
        # Keep the queue sorted by stamp (out-of-order arrivals are inserted in place).
        index = len(queue)
        while index > 0 and queue[index - 1][0] > stamp_ns:
            index -= 1
        queue.insert(index, (stamp_ns, item))
        if len(queue) > self.settings.queue_size:
            queue.popleft()
            self._dropped[key] += 1
        return self._try_complete(key, stamp_ns)

    def _try_complete(self, key, stamp_ns):
        if any(not q for q in self._queues.values()):
            return None
        slop = self._slop_ns
        # Any new set contains the new message: its window [a - slop, a] holds stamp_ns, so
        # the window's top a lies in [stamp_ns, stamp_ns + slop]. Try the newest first.
        anchors = sorted({s for q in self._queues.values() for s, _ in q
                          if stamp_ns <= s <= stamp_ns + slop} | {stamp_ns}, reverse=True)
        for top in anchors:
            chosen = {}
            for other, queue in self._queues.items():
                if other == key:
                    candidates = [(s, i) for s, i in queue if s == stamp_ns][:1]
                else:
                    candidates = [(s, i) for s, i in queue if top - slop <= s <= top]
                if not candidates:
                    break
                # The message nearest the new one in time (ties: the newer).
                chosen[other] = min(candidates, key=lambda c: (abs(c[0] - stamp_ns), -c[0]))
            else:
                return self._emit(chosen)
        return None

    def _emit(self, chosen):
        for key, (stamp, _) in chosen.items():
            queue = self._queues[key]
            kept = deque((s, i) for s, i in queue if s > stamp)
            self._dropped[key] += len(queue) - len(kept) - 1
            self._queues[key] = kept
            self._floor[key] = stamp
            self._used[key] += 1
        stamps = [s for s, _ in chosen.values()]
        items = {c: {} for c in self.cameras}
        stamps_ns = {c: {} for c in self.cameras}
        for (camera, topic), (stamp, item) in chosen.items():
            items[camera][topic] = item
            stamps_ns[camera][topic] = stamp
        reference = chosen[self._keys[0]][0]
        self._n_sets += 1
        self._last_set_stamp = reference
        return SyncedSet(reference, max(stamps) - min(stamps), items, stamps_ns)

    def diagnostics(self):
        """Return a :class:`SyncDiagnostics` snapshot."""
        seen = [s for s in self._last.values() if s is not None]
        newest = max(seen) if seen else None
        streams = []
        missing = []
        lagging = []
        for key in self._keys:
            last = self._last[key]
            lag = None if last is None else (newest - last) / NS_PER_S
            if last is None:
                missing.append(key)
            elif lag > self.settings.stall_after_s:
                lagging.append(key)
            streams.append(StreamStatus(
                camera=key[0], topic=key[1], n_received=self._received[key],
                n_used=self._used[key], n_late=self._late[key], n_dropped=self._dropped[key],
                last_stamp_ns=last, lag_s=lag, n_queued=len(self._queues[key]),
                n_refused=self.time_base.n_refused[key],
                n_outliers=self.time_base.n_outliers[key]))
        return SyncDiagnostics(n_sets=self._n_sets, last_set_stamp_ns=self._last_set_stamp,
                               newest_stamp_ns=newest, streams=tuple(streams),
                               missing=tuple(missing), lagging=tuple(lagging))

    def reset(self):
        """Forget every queued message and stamp, and the time base."""
        self._clear()
        self.time_base.reset()

    def _clear(self):
        for key in self._keys:
            self._queues[key].clear()
            self._floor[key] = None
            self._last[key] = None


class StampOffsets:
    """How far each camera's camera_info stamps lie from its image stamps.

    A driver that stamps camera_info differently from its image (8 ms later, say, with a slop
    of 5 ms) makes every set of that camera incomplete, and with it every set of the rig. This
    keeps each camera's recent image stamps and, for each of its recent camera_info stamps, the
    signed distance to the nearest image stamp; :meth:`mismatched` names the cameras whose
    distances all exceed the slop.

    Parameters
    ----------
    slop_s : float
        The synchroniser's slop.
    memory : int
        camera_info messages judged per camera (the most recent).
    """

    def __init__(self, slop_s, memory=10):
        self.slop_ns = int(round(slop_s * NS_PER_S))
        self.memory = int(memory)
        self._images = {}
        self._infos = {}

    def add(self, camera, topic, stamp_ns):
        """Record one message's stamp (``topic`` ``'image'`` or ``'camera_info'``)."""
        store = self._images if topic == 'image' else self._infos
        size = 4 * self.memory if topic == 'image' else self.memory
        store.setdefault(camera, deque(maxlen=size)).append(stamp_ns)

    def mismatched(self):
        """dict of str to int: camera -> median offset (ns, camera_info minus the nearest
        image, whichever arrived first) of the cameras whose last ``memory`` camera_info
        messages all lie beyond the slop of every image stamp kept."""
        found = {}
        for camera, infos in self._infos.items():
            images = self._images.get(camera)
            if not images or len(infos) < self.memory:
                continue
            offsets = sorted(info - min(images, key=lambda t: abs(info - t)) for info in infos)
            if all(abs(o) > self.slop_ns for o in offsets):
                found[camera] = offsets[len(offsets) // 2]
        return found

    def reset(self):
        """Forget every stamp (after a jump in time)."""
        self._images.clear()
        self._infos.clear()


class Throttle:
    """Lets something happen at most once per period (for warnings), by a clock you pass.

    Parameters
    ----------
    period_s : float
        Seconds (> 0).
    """

    def __init__(self, period_s):
        if not period_s > 0:
            raise ConfigError(f'period_s must be > 0, got {period_s!r}')
        self.period_s = float(period_s)
        self._last = {}

    def ready(self, now_s, key=None):
        """Return True (and start a new period) if ``key`` has not fired in the last period."""
        last = self._last.get(key)
        if last is None or now_s - last >= self.period_s:
            self._last[key] = now_s
            return True
        return False


class StampRate:
    """Lets a set through at most ``rate_hz`` times a second of its stamps (the visual outputs).

    A set passes when its stamp is at least the period, less 5 % (so that sets stamped at a
    camera's rate, which divides the period only to within a nanosecond, are not held back
    by one more set), after the last set that passed; a stamp behind that one (a bag looped,
    a clock reset) passes and starts again from there. Stamps, not arrival, so that a bag
    played at any speed shows the same sets.

    Parameters
    ----------
    rate_hz : float
        >= 0; 0 lets every set through.
    """

    TOLERANCE = 0.05

    def __init__(self, rate_hz):
        if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or \
                not rate_hz >= 0 or rate_hz == float('inf'):
            raise ConfigError(f'rate_hz must be a finite number >= 0, got {rate_hz!r}')
        self.rate_hz = float(rate_hz)
        self._min_gap_ns = (0 if rate_hz == 0 else
                            int(1e9 / self.rate_hz * (1.0 - self.TOLERANCE)))
        self._last_ns = None

    def due(self, stamp_ns):
        """Whether a set stamped ``stamp_ns`` may pass now (it does not yet count as passed)."""
        last = self._last_ns
        return last is None or stamp_ns < last or stamp_ns - last >= self._min_gap_ns

    def passed(self, stamp_ns):
        """Record that the set stamped ``stamp_ns`` passed (its outputs were sent)."""
        self._last_ns = int(stamp_ns)
