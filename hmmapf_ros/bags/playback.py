"""Bag playback without ROS: the player's settings, its schedule, and header restamping.

The ``player`` node (:mod:`hmmapf_ros.nodes.player`) maps its parameters onto
:class:`PlayerSettings`, asks :func:`playback_schedule` when each message is due, and
:class:`Restamper` for the bytes to publish; it only sleeps and publishes. Nothing here imports
rclpy, so the timing and restamping are unit-tested without DDS.

Timing: a message logged at ``t`` in a pass that starts at the window start ``t0`` is due
``(t - t0) / rate`` seconds of wall time after the pass starts.

Pacing (``pace_on_topic``): :class:`AnswerPacer` holds a set of images back until the set
before it has been answered (a message on that topic stamped at or after the set's images,
e.g. the tracker's /hmmapf/estimate) or ``pace_timeout_s`` has passed; the time waited shifts
the rest of the schedule. A set is the images published until an image topic repeats.
"""

from dataclasses import dataclass
import re
import threading
import time
from typing import NamedTuple

from hmmapf_ros.bags.reader import header_stamp_ns, with_header_stamp
from hmmapf_ros.errors import BagError, ConfigError

STAMP_MODES = ('recorded', 'now')
IMAGE_TYPES = ('sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage')
# A fully qualified ROS topic name: '/' separated tokens of letters, digits and underscores,
# not starting with a digit.
_TOPIC_RE = re.compile(r'^(/[A-Za-z_][A-Za-z0-9_]*)+$')


def check_topic_name(name, what):
    """Raise ConfigError unless ``name`` is an absolute ROS topic name."""
    if not isinstance(name, str) or not _TOPIC_RE.match(name) or '__' in name:
        raise ConfigError(f'{what} must be an absolute ROS topic name such as /cam0/image_raw, '
                          f'got {name!r}')


def parse_remaps(entries):
    """Parse ``'from:=to'`` strings into a dict.

    Parameters
    ----------
    entries : iterable of str
        Each ``'/from/topic:=/to/topic'``.

    Returns
    -------
    dict of str to str

    Raises
    ------
    ConfigError
        For a malformed entry, a name that is not an absolute topic name, a topic remapped
        twice, or two topics remapped onto one.
    """
    remaps = {}
    for entry in entries:
        if not isinstance(entry, str) or entry.count(':=') != 1:
            raise ConfigError(f'remap entries must look like /from:=/to, got {entry!r}')
        source, target = (part.strip() for part in entry.split(':='))
        check_topic_name(source, f'remap source in {entry!r}')
        check_topic_name(target, f'remap target in {entry!r}')
        if source in remaps:
            raise ConfigError(f'remap: {source} is remapped twice')
        remaps[source] = target
    targets = list(remaps.values())
    doubled = sorted({t for t in targets if targets.count(t) > 1})
    if doubled:
        raise ConfigError(f'remap: several topics remapped onto {", ".join(doubled)}')
    return remaps


@dataclass(frozen=True)
class PlayerSettings:
    """Settings of the player (the node's parameters; config/player.yaml documents them).

    Attributes
    ----------
    bag : str
        The bag directory or bare ``.mcap`` file.
    rate : float
        Playback speed factor (> 0): 2.0 plays twice as fast as recorded.
    start_offset_s : float
        Start this many seconds after the bag's first message (>= 0).
    duration_s : float
        Play this many seconds of the bag (>= 0; 0 = to the end).
    loop : bool
        Start again at the window's start after its end, until interrupted.
    topics : tuple of str
        The bag topics to play (empty = all).
    remap : tuple of str
        ``'from:=to'`` topic renames, applied to the bag's topic names.
    stamp_mode : str
        ``'recorded'`` keeps header stamps; ``'now'`` restamps every top-level std_msgs/Header
        to the current time, one stamp per recorded stamp (so all topics of one instant agree).
    publish_clock : bool
        Publish ``/clock`` with the bag's log time.
    wait_for_subscribers_s : float
        Before playing, wait up to this long for a subscriber on every image topic and every
        topic of ``wait_for_topics`` (0 = no wait).
    wait_for_topics : tuple of str
        Published (after remapping) topic names that must also have a subscriber before
        playing, e.g. a recorder's ground truth.
    skip_corrupt : bool
        Skip a chunk that fails its CRC (with a warning naming its byte offset, time and
        topics) instead of stopping with exit status 1.
    max_gap_s : float
        A recorded stretch of at least this many seconds without a message is reported before
        playing, and the player says so when it waits through one (0: no gap is reported).
    skip_gaps : bool
        Play on at once across such a gap instead of waiting it out (the wall time between the
        message before and after it is dropped; /clock still jumps by the gap).
    pace_on_topic : str
        A topic that answers each set of images (e.g. ``/hmmapf/estimate``, whose messages
        carry their input set's stamp): the next set is published only once a message stamped
        at or after the previous set's images has come on it, or after ``pace_timeout_s``
        (:class:`AnswerPacer`). '' plays with the recorded timing alone.
    pace_timeout_s : float
        The longest wait (s, > 0) for an answer before the next set is published anyway.
    """

    bag: str = ''
    rate: float = 1.0
    start_offset_s: float = 0.0
    duration_s: float = 0.0
    loop: bool = False
    topics: tuple = ()
    remap: tuple = ()
    stamp_mode: str = 'recorded'
    publish_clock: bool = True
    wait_for_subscribers_s: float = 0.0
    wait_for_topics: tuple = ()
    skip_corrupt: bool = False
    max_gap_s: float = 5.0
    skip_gaps: bool = False
    pace_on_topic: str = ''
    pace_timeout_s: float = 10.0

    def __post_init__(self):
        if not isinstance(self.bag, str) or not self.bag.strip():
            raise ConfigError('bag must be the path of a rosbag2 bag directory or .mcap file, '
                              f'got {self.bag!r}')
        if not (isinstance(self.rate, (int, float)) and 0.0 < self.rate < float('inf')):
            raise ConfigError(f'rate must be a finite factor > 0, got {self.rate!r}')
        for name in ('start_offset_s', 'duration_s', 'wait_for_subscribers_s', 'max_gap_s'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 <= value < float('inf')):
                raise ConfigError(f'{name} must be a finite number >= 0, got {value!r}')
        if self.stamp_mode not in STAMP_MODES:
            raise ConfigError(f'stamp_mode must be one of {", ".join(STAMP_MODES)}, '
                              f'got {self.stamp_mode!r}')
        object.__setattr__(self, 'topics', tuple(self.topics))
        object.__setattr__(self, 'remap', tuple(self.remap))
        object.__setattr__(self, 'wait_for_topics', tuple(self.wait_for_topics))
        for topic in self.topics:
            check_topic_name(topic, 'every entry of topics')
        for topic in self.wait_for_topics:
            check_topic_name(topic, 'every entry of wait_for_topics')
        if len(set(self.topics)) != len(self.topics):
            raise ConfigError(f'topics lists a topic twice: {list(self.topics)}')
        parse_remaps(self.remap)
        if self.skip_gaps and not self.max_gap_s > 0.0:
            raise ConfigError('skip_gaps needs max_gap_s > 0 (the length of a gap to skip)')
        if self.pace_on_topic:
            check_topic_name(self.pace_on_topic, 'pace_on_topic')
        if not (isinstance(self.pace_timeout_s, (int, float)) and
                0.0 < self.pace_timeout_s < float('inf')):
            raise ConfigError(f'pace_timeout_s must be a finite number > 0, got '
                              f'{self.pace_timeout_s!r}')

    @property
    def remaps(self):
        """dict of str to str: the parsed :attr:`remap`."""
        return parse_remaps(self.remap)

    def output_topic(self, topic):
        """Return the name a bag topic is published under."""
        return self.remaps.get(topic, topic)


class AnswerPacer:
    """Holds each set of images back until the one before it is answered, or a timeout.

    The player calls :meth:`before_image` before publishing an image and :meth:`published`
    after; a subscription of the answering topic calls :meth:`answer` (from any thread) with
    each answer's header stamp. A set is the images published until an image topic repeats
    (so the cameras' stamps may differ within a set); it is answered by an answer stamped at
    or after its earliest image, received since that image was published (a looped bag
    repeats its stamps: earlier answers do not count).

    Parameters
    ----------
    timeout_s : float
        The longest wait for an answer (s, > 0).
    clock : callable, optional
        Monotonic seconds (default ``time.monotonic``).
    """

    def __init__(self, timeout_s, clock=time.monotonic):
        self.timeout_s = timeout_s
        self._clock = clock
        self._condition = threading.Condition()
        self._topics = set()            # image topics of the set being published
        self._first_stamp_ns = None     # its earliest published image stamp
        self._answered = False
        self.n_sets = 0
        self.n_answered = 0
        self.n_timed_out = 0

    def answer(self, stamp_ns):
        """An answer stamped ``stamp_ns`` came (any thread)."""
        with self._condition:
            if self._first_stamp_ns is not None and stamp_ns >= self._first_stamp_ns:
                self._answered = True
                self._condition.notify_all()

    def before_image(self, topic, stop=lambda: False):
        """Wait, if ``topic`` starts a new set, until the set before is answered.

        Parameters
        ----------
        topic : str
            The image topic about to be published.
        stop : callable, optional
            Polled while waiting; True ends the wait (e.g. the node is shutting down).

        Returns
        -------
        float
            Seconds waited (the player shifts the rest of its schedule by them).
        """
        if topic not in self._topics:
            return 0.0
        return self.finish_set(stop)

    def finish_set(self, stop=lambda: False):
        """Wait until the set published last is answered (or the timeout); seconds waited."""
        start = self._clock()
        with self._condition:
            if self._first_stamp_ns is None:
                return 0.0
            end = start + self.timeout_s
            while not self._answered and not stop():
                left = end - self._clock()
                if left <= 0.0:
                    break
                self._condition.wait(min(left, 0.05))
            self.n_sets += 1
            if self._answered:
                self.n_answered += 1
            elif not stop():
                self.n_timed_out += 1
            self._topics = set()
            self._first_stamp_ns = None
            self._answered = False
        return self._clock() - start

    def published(self, topic, stamp_ns):
        """An image of the current set was published on ``topic``, stamped ``stamp_ns``."""
        with self._condition:
            self._topics.add(topic)
            if self._first_stamp_ns is None or stamp_ns < self._first_stamp_ns:
                self._first_stamp_ns = stamp_ns
                self._answered = False


class Due(NamedTuple):
    """A message and when it is due.

    Attributes
    ----------
    wall_offset_s : float
        Seconds of wall time after the start of the pass.
    message : hmmapf_ros.bags.reader.BagMessage
    preamble : bool
        True for a latched message from before the window, played at the window's start.
    """

    wall_offset_s: float
    message: object
    preamble: bool


def playback_schedule(reader, settings, topics=None, latched_topics=(), on_corrupt=None):
    """Yield the messages of one pass of playback with the wall time they are due.

    Parameters
    ----------
    reader : hmmapf_ros.bags.reader.BagReader
        The open bag.
    settings : PlayerSettings
    topics : list of str, optional
        The bag topics to play (default: ``settings.topics`` or all).
    latched_topics : iterable of str
        Bag topics published transient local: when the window starts after the bag's start,
        the last message of each of them before the window is played first, at offset 0 (so a
        tracker still receives the camera poses that dataset bags hold at their start).
    on_corrupt : callable, optional
        Given to :meth:`BagReader.messages`: called with a description of each corrupt chunk,
        which is skipped (None: a corrupt chunk raises BagError).

    Yields
    ------
    Due
        In log-time order (the preamble first). With ``settings.skip_gaps``, every gap of at
        least ``settings.max_gap_s`` between two messages is taken out of the wall offsets.
    """
    topics = list(topics if topics is not None else settings.topics) or None
    start_ns, stop_ns = reader.time_window_ns(settings.start_offset_s, settings.duration_s)
    selected = set(topics) if topics else set(reader.topics)
    latched = [t for t in latched_topics if t in selected]
    if latched and start_ns > reader.start_time_ns:
        last = {}
        for message in reader.messages(topics=latched, start_ns=reader.start_time_ns,
                                       stop_ns=start_ns):
            last[message.topic] = message
        for message in sorted(last.values(), key=lambda m: m.log_time_ns):
            yield Due(0.0, message, True)
    skipped_ns = 0
    previous_ns = None
    gap_ns = settings.max_gap_s * 1e9
    for message in reader.messages(topics=topics, start_ns=start_ns, stop_ns=stop_ns,
                                   on_corrupt=on_corrupt):
        if settings.skip_gaps and previous_ns is not None and \
                message.log_time_ns - previous_ns >= gap_ns:
            skipped_ns += message.log_time_ns - previous_ns
        previous_ns = message.log_time_ns
        yield Due((message.log_time_ns - start_ns - skipped_ns) * 1e-9 / settings.rate, message,
                  False)


class Restamper:
    """Replaces header stamps by the current time, one new stamp per recorded stamp.

    Messages whose first field is a std_msgs/Header are patched in their CDR bytes (no
    deserialisation); other messages with a top-level ``header`` go through the bag's
    typestore; messages without a header pass unchanged.

    Parameters
    ----------
    reader : hmmapf_ros.bags.reader.BagReader
        The open bag (for its type definitions).
    now_ns : callable
        Returns the current time in nanoseconds.
    memory : int
        How many recorded stamps to remember.
    """

    def __init__(self, reader, now_ns, memory=4096):
        self._reader = reader
        self._now_ns = now_ns
        self._memory = memory
        self._stamps = {}
        self._kind = {}

    def _new_stamp(self, recorded_ns):
        stamp = self._stamps.get(recorded_ns)
        if stamp is None:
            if len(self._stamps) >= self._memory:
                self._stamps.pop(next(iter(self._stamps)))
            stamp = self._stamps[recorded_ns] = int(self._now_ns())
        return stamp

    def reset(self):
        """Forget the recorded stamps seen (a new pass of a loop restamps afresh)."""
        self._stamps.clear()

    def kind(self, type_name):
        """Return ``'first'``, ``'nested'`` or ``'none'``: where the type's header is."""
        if type_name not in self._kind:
            if self._reader.header_is_first_field(type_name):
                self._kind[type_name] = 'first'
            elif self._reader.has_header(type_name):
                self._kind[type_name] = 'nested'
            else:
                self._kind[type_name] = 'none'
        return self._kind[type_name]

    def restamp(self, message):
        """Return the CDR bytes of ``message`` with its header stamp replaced.

        Parameters
        ----------
        message : hmmapf_ros.bags.reader.BagMessage

        Returns
        -------
        bytes
        """
        kind = self.kind(message.type_name)
        if kind == 'none':
            return message.data
        if kind == 'first':
            return with_header_stamp(message.data,
                                     self._new_stamp(header_stamp_ns(message.data)))
        msg = self._reader.deserialize(message)
        stamp = msg.header.stamp
        new = self._new_stamp(stamp.sec * 1_000_000_000 + stamp.nanosec)
        stamp.sec, stamp.nanosec = divmod(new, 1_000_000_000)
        try:
            return bytes(self._reader.typestore.serialize_cdr(msg, message.type_name))
        except Exception as error:  # noqa: BLE001
            raise BagError(f'cannot restamp a message of {message.type_name} on '
                           f'{message.topic}: {error}') from None
