"""Reading rosbag2 MCAP bags without rosbag2 or rclpy.

A :class:`BagReader` opens a rosbag2 bag directory (``metadata.yaml`` plus its ``.mcap`` file)
or a bare ``.mcap`` file, lists its topics, and iterates its messages in log-time order as raw
CDR bytes, optionally filtered by topic and by a time window. The CDR is deserialised into
rosbags message objects only on request (:meth:`BagReader.deserialize`), with a typestore built
from the bag's own type definitions (its MCAP schemas, ``ros2msg`` or ``ros2idl``), so bags of
types this package has never heard of still read. Types the bag does not define fall back to the
ROS 2 Jazzy definitions and this package's ``msg/`` files.

Every failure (missing path, not a bag, truncated or corrupt file, a type whose definition is
nowhere to be found) raises :class:`hmmapf_ros.errors.BagError` whose message names the file
and says what is wrong; no exception of the underlying libraries escapes.
"""

from dataclasses import dataclass
from pathlib import Path
import struct
from typing import NamedTuple

from hmmapf_ros.errors import BagError

IDL_SEPARATOR = '=' * 80 + '\n'
# A message whose first field is a std_msgs/Header starts, after the 4-byte CDR encapsulation
# header, with the stamp: int32 sec, uint32 nanosec.
_STAMP_OFFSET = 4
_STAMP_LE = struct.Struct('<iI')
_STAMP_BE = struct.Struct('>iI')
HEADER_TYPE = 'std_msgs/msg/Header'


class BagMessage(NamedTuple):
    """One message of a bag, as stored.

    Attributes
    ----------
    topic : str
        The topic name.
    type_name : str
        The message type, ``'pkg/msg/Name'``.
    log_time_ns : int
        The log (receive) time in nanoseconds since the epoch.
    data : bytes
        The CDR-serialised message, encapsulation header included.
    """

    topic: str
    type_name: str
    log_time_ns: int
    data: bytes


@dataclass(frozen=True)
class TopicInfo:
    """What a bag holds on one topic.

    Attributes
    ----------
    name : str
        The topic name.
    type_name : str
        The message type, ``'pkg/msg/Name'``.
    message_count : int
        The number of messages on the topic.
    definition_format : str
        ``'ros2msg'`` or ``'ros2idl'`` if the bag carries the type's definition, else ``''``.
    transient_local : bool
        True if the recorded publisher offered transient-local durability.
    """

    name: str
    type_name: str
    message_count: int
    definition_format: str
    transient_local: bool


def _describe(error):
    """Return a one-line description of an exception of a library."""
    text = str(error).strip() or type(error).__name__
    return text.splitlines()[0] if text else type(error).__name__


def _types_from_definition(fmt, text, type_name):
    """Parse one schema of a bag into a rosbags types dict."""
    from rosbags.typesys import get_types_from_idl, get_types_from_msg
    if fmt == 'ros2msg':
        return get_types_from_msg(text, type_name)
    types = {}
    if text.startswith(f'{IDL_SEPARATOR}IDL: '):
        for block in text.split(IDL_SEPARATOR)[1:]:
            _, idl = block.split('\n', 1)
            types.update(get_types_from_idl(idl))
    else:
        types.update(get_types_from_idl(text))
    return types


def _dependency_closure(fielddefs, names):
    """Return ``names`` and every type their fields reference, recursively, in ``fielddefs``."""
    todo = [n for n in names if n in fielddefs]
    seen = set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        stack = [field for _, field in fielddefs[name][1]]
        while stack:
            item = stack.pop()
            if isinstance(item, str):
                if item in fielddefs and item not in seen:
                    todo.append(item)
            elif isinstance(item, tuple):
                stack.extend(item)
    return seen


def _local_typestore():
    from hmmapf_ros.bags.types import project_typestore
    return project_typestore()


class BagReader:
    """A rosbag2 MCAP bag opened for reading (a context manager).

    Parameters
    ----------
    path : str or os.PathLike
        A bag directory (``metadata.yaml`` and ``.mcap`` files) or a bare ``.mcap`` file.

    Raises
    ------
    BagError
        On opening, if the path is missing, is not a bag, is truncated or corrupt, or holds a
        topic whose type is defined neither in the bag nor in ROS 2 Jazzy nor in this package.

    Examples
    --------
    >>> with BagReader('run1_bag') as bag:                       # doctest: +SKIP
    ...     for message in bag.messages(topics=['/cam0/image_raw'], duration_s=2.0):
    ...         image = bag.deserialize(message)
    """

    def __init__(self, path):
        self.path = Path(path)
        self._reader = None
        self._topics = {}
        self._connections = {}
        self._typestore = None
        self._header_first = {}

    # -- opening -------------------------------------------------------------------------

    def open(self):
        """Open the bag and read its index and type definitions.

        Returns
        -------
        BagReader
            ``self``.
        """
        if self._reader is not None:
            return self
        path = self.path
        if not path.exists():
            raise BagError(f'bag {path}: no such file or directory')
        if path.is_dir():
            if not (path / 'metadata.yaml').is_file():
                # A recording that ended without writing its metadata: read its one file.
                files = sorted(path.glob('*.mcap'))
                if len(files) != 1:
                    raise BagError(f'bag {path}: not a rosbag2 bag directory (no metadata.yaml'
                                   f', and {len(files)} .mcap files instead of one)')
                path = files[0]
        elif path.suffix != '.mcap':
            raise BagError(f'bag {path}: not a bag (expected a bag directory or a .mcap file)')
        try:
            from rosbags.rosbag2 import Reader
            reader = Reader(path)
            reader.open()
        except BagError:
            raise
        except Exception as error:  # noqa: BLE001 - any library failure is a bad bag
            raise BagError(f'bag {path}: cannot be read, the file is truncated, corrupt or '
                           f'not a rosbag2 MCAP bag ({_describe(error)})') from None
        self._reader = reader
        try:
            self._index()
        except BaseException:
            self.close()
            raise
        return self

    def _index(self):
        from rosbags.interfaces import MessageDefinitionFormat
        from rosbags.typesys import get_typestore, Stores
        path = self.path
        formats = {MessageDefinitionFormat.MSG: 'ros2msg', MessageDefinitionFormat.IDL: 'ros2idl'}
        try:
            connections = list(self._reader.connections)
            counts = {}
            for connection in connections:
                counts[connection.topic] = counts.get(connection.topic, 0) + connection.msgcount
            bag_types = {}
            topics = {}
            for connection in connections:
                fmt = formats.get(connection.msgdef.format, '')
                if fmt and connection.msgtype not in bag_types:
                    try:
                        bag_types.update(_types_from_definition(
                            fmt, connection.msgdef.data, connection.msgtype))
                    except Exception as error:  # noqa: BLE001
                        raise BagError(f'bag {path}: the definition of {connection.msgtype} '
                                       f'(topic {connection.topic}) cannot be parsed '
                                       f'({_describe(error)})') from None
                durability = [getattr(q, 'durability', None)
                              for q in getattr(connection.ext, 'offered_qos_profiles', [])]
                topics[connection.topic] = TopicInfo(
                    name=connection.topic, type_name=connection.msgtype,
                    message_count=counts[connection.topic], definition_format=fmt,
                    transient_local=any(getattr(d, 'name', '') == 'TRANSIENT_LOCAL'
                                        for d in durability))
        except BagError:
            raise
        except Exception as error:  # noqa: BLE001
            raise BagError(f'bag {path}: corrupt index or metadata ({_describe(error)})') from None

        local = _local_typestore()
        missing = sorted({t.type_name for t in topics.values()} - set(bag_types))
        unknown = [name for name in missing if name not in local.fielddefs]
        if unknown:
            where = ', '.join(f'{t.name} ({t.type_name})' for t in topics.values()
                              if t.type_name in unknown)
            raise BagError(f'bag {path}: no definition of the message type of {where}: the bag '
                           f'carries none and the type is not a ROS 2 Jazzy or hmmapf_ros type')
        store = get_typestore(Stores.EMPTY)
        try:
            store.register(bag_types)
            fallback = _dependency_closure(local.fielddefs, missing)
            store.register({name: local.fielddefs[name] for name in fallback
                            if name not in store.fielddefs})
        except Exception as error:  # noqa: BLE001
            raise BagError(f'bag {path}: inconsistent type definitions '
                           f'({_describe(error)})') from None
        self._typestore = store
        self._topics = dict(sorted(topics.items()))
        self._connections = {}
        for connection in connections:
            self._connections.setdefault(connection.topic, []).append(connection)

    def close(self):
        """Close the bag (harmless if it is not open)."""
        reader, self._reader = self._reader, None
        if reader is not None:
            try:
                reader.close()
            except Exception:  # noqa: BLE001, S110 - closing a broken file: nothing to report
                pass

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc_info):
        self.close()
        return False

    def _require_open(self):
        if self._reader is None:
            raise BagError(f'bag {self.path}: not open (use BagReader as a context manager or '
                           f'call open())')

    # -- what the bag holds -------------------------------------------------------------

    @property
    def topics(self):
        """dict of str to TopicInfo: the bag's topics, sorted by name."""
        self._require_open()
        return dict(self._topics)

    @property
    def message_count(self):
        """int: the number of messages in the bag."""
        self._require_open()
        return sum(t.message_count for t in self._topics.values())

    @property
    def start_time_ns(self):
        """int: the log time of the first message, in nanoseconds (0 for an empty bag)."""
        self._require_open()
        return self._reader.start_time if self.message_count else 0

    @property
    def end_time_ns(self):
        """int: the log time of the last message, in nanoseconds (0 for an empty bag)."""
        self._require_open()
        return self._reader.end_time - 1 if self.message_count else 0

    @property
    def duration_s(self):
        """float: seconds from the first to the last message's log time."""
        return (self.end_time_ns - self.start_time_ns) * 1e-9

    @property
    def typestore(self):
        """rosbags Typestore of the bag's types (its own definitions first)."""
        self._require_open()
        return self._typestore

    # -- messages -----------------------------------------------------------------------

    def time_window_ns(self, start_offset_s=0.0, duration_s=0.0):
        """Return the absolute log-time window ``[start, stop)`` of an offset and a duration.

        Parameters
        ----------
        start_offset_s : float
            Seconds after the bag's first message; >= 0.
        duration_s : float
            Seconds of the window; 0 means to the end of the bag.

        Returns
        -------
        tuple of int
            ``(start_ns, stop_ns)``; ``stop_ns`` is None for "to the end".
        """
        self._require_open()
        if not start_offset_s >= 0.0:
            raise BagError(f'bag {self.path}: start_offset_s must be >= 0, got {start_offset_s}')
        if not duration_s >= 0.0:
            raise BagError(f'bag {self.path}: duration_s must be >= 0 (0 = to the end), '
                           f'got {duration_s}')
        start = self.start_time_ns + int(round(start_offset_s * 1e9))
        stop = start + int(round(duration_s * 1e9)) if duration_s > 0 else None
        return start, stop

    def messages(self, topics=None, start_offset_s=0.0, duration_s=0.0, start_ns=None,
                 stop_ns=None):
        """Iterate over messages in log-time order.

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics (None or empty: all). Names the bag lacks raise BagError.
        start_offset_s, duration_s : float
            The time window relative to the bag's first message (see :meth:`time_window_ns`).
        start_ns, stop_ns : int, optional
            An absolute window ``[start_ns, stop_ns)`` instead (overrides the relative one).

        Yields
        ------
        BagMessage
            ``(topic, type_name, log_time_ns, data)`` with ``data`` the raw CDR bytes.

        Raises
        ------
        BagError
            For an unknown topic, or if the file turns out corrupt while reading.
        """
        self._require_open()
        connections = self._select(topics)
        if start_ns is None and stop_ns is None:
            start_ns, stop_ns = self.time_window_ns(start_offset_s, duration_s)
        if not connections:
            return
        whole = start_ns <= self.start_time_ns and stop_ns is None
        counts = dict.fromkeys((c.topic for c in connections), 0)
        try:
            for connection, log_time_ns, data in self._reader.messages(
                    connections, start=start_ns, stop=stop_ns):
                counts[connection.topic] += 1
                yield BagMessage(connection.topic, connection.msgtype, log_time_ns, bytes(data))
            # A damaged record inside a chunk can make the storage reader skip messages
            # silently: the index's counts tell.
            short = [f'{topic} ({counts[topic]} of {self._topics[topic].message_count})'
                     for topic in counts if whole and
                     counts[topic] != self._topics[topic].message_count]
            if short:
                raise BagError(f'bag {self.path}: corrupt data: fewer messages than its index '
                               f'lists on {", ".join(short)}')
        except BagError:
            raise
        except GeneratorExit:
            raise
        except Exception as error:  # noqa: BLE001
            raise BagError(f'bag {self.path}: corrupt data while reading messages '
                           f'({_describe(error)})') from None

    def _select(self, topics):
        if not topics:
            return [c for group in self._connections.values() for c in group]
        topics = list(topics)
        unknown = [t for t in topics if t not in self._connections]
        if unknown:
            raise BagError(f'bag {self.path}: no topic {", ".join(unknown)} in the bag (it has '
                           f'{", ".join(self._connections) or "no topics"})')
        return [c for t in dict.fromkeys(topics) for c in self._connections[t]]

    def deserialize(self, message):
        """Deserialise a message into a rosbags message object.

        Parameters
        ----------
        message : BagMessage
            A message of this bag.

        Returns
        -------
        object
            A rosbags dataclass of ``message.type_name``.
        """
        self._require_open()
        try:
            return self._typestore.deserialize_cdr(message.data, message.type_name)
        except Exception as error:  # noqa: BLE001
            raise BagError(f'bag {self.path}: message of {message.topic} at '
                           f'{message.log_time_ns} ns does not deserialise as '
                           f'{message.type_name} ({_describe(error)})') from None

    def header_is_first_field(self, type_name):
        """Return True if ``type_name``'s first field is a ``std_msgs/Header`` named header.

        Such messages carry the header stamp at a fixed place in the CDR bytes, which
        :func:`header_stamp_ns` and :func:`with_header_stamp` use.
        """
        self._require_open()
        if type_name not in self._header_first:
            fields = self._typestore.fielddefs.get(type_name, ((), ()))[1]
            self._header_first[type_name] = bool(fields) and fields[0][0] == 'header' and (
                fields[0][1][1] == HEADER_TYPE)
        return self._header_first[type_name]

    def has_header(self, type_name):
        """Return True if ``type_name`` has a top-level field ``header`` of std_msgs/Header."""
        self._require_open()
        fields = self._typestore.fielddefs.get(type_name, ((), ()))[1]
        return any(name == 'header' and field[1] == HEADER_TYPE for name, field in fields)


def _stamp_struct(data):
    if len(data) < _STAMP_OFFSET + _STAMP_LE.size:
        raise BagError(f'a CDR message of {len(data)} bytes is too short to hold a header')
    # The second byte of the encapsulation header is odd for little-endian CDR.
    return _STAMP_LE if data[1] & 1 else _STAMP_BE


def header_stamp_ns(data):
    """Return the header stamp of CDR bytes of a message whose first field is a Header.

    Parameters
    ----------
    data : bytes
        CDR-serialised message (encapsulation header included).

    Returns
    -------
    int
        ``sec * 1e9 + nanosec``.
    """
    sec, nanosec = _stamp_struct(data).unpack_from(data, _STAMP_OFFSET)
    return sec * 1_000_000_000 + nanosec


def with_header_stamp(data, stamp_ns):
    """Return a copy of CDR bytes with the leading header's stamp replaced.

    Parameters
    ----------
    data : bytes
        CDR-serialised message whose first field is a std_msgs/Header.
    stamp_ns : int
        The new stamp in nanoseconds (>= 0).

    Returns
    -------
    bytes
    """
    layout = _stamp_struct(data)
    out = bytearray(data)
    layout.pack_into(out, _STAMP_OFFSET, *divmod(int(stamp_ns), 1_000_000_000))
    return bytes(out)
