"""Reading rosbag2 MCAP bags without rosbag2 or rclpy.

A :class:`BagReader` opens a rosbag2 bag directory (``metadata.yaml`` plus its ``.mcap`` file)
or a bare ``.mcap`` file, lists its topics, and iterates its messages in log-time order as raw
CDR bytes, optionally filtered by topic and by a time window. The CDR is deserialised into
rosbags message objects only on request (:meth:`BagReader.deserialize`), with a typestore built
from the bag's own type definitions (its MCAP schemas, ``ros2msg`` or ``ros2idl``), so bags of
types this package has never heard of still read. Types the bag does not define fall back to the
ROS 2 Jazzy definitions and this package's ``msg/`` files.

What the bag holds is read from the MCAP file's own summary (its CRC checked); ``metadata.yaml``
is only compared with it (:func:`metadata_disagreements`). Messages are read chunk by chunk, each
checked against its CRC; a corrupt chunk raises, or is skipped and reported if the caller asks
(:meth:`BagReader.messages`, ``on_corrupt``).

Every failure (missing path, not a bag, truncated, unfinished or corrupt file, a type whose
definition is nowhere to be found) raises :class:`hmmapf_ros.errors.BagError` whose message
names the file and says what is wrong; no exception of the underlying libraries escapes.
"""

from dataclasses import dataclass
import os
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


def _offers_transient_local(channel_metadata):
    """Return True if an MCAP channel's rosbag2 QoS metadata offers transient-local durability.

    ``offered_qos_profiles`` is YAML: a list of profiles whose ``durability`` is a name
    (metadata version 9) or rmw's number, 1 for transient local (version 8 and older).
    """
    import yaml
    text = (channel_metadata or {}).get('offered_qos_profiles', '')
    try:
        profiles = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return False
    return any(isinstance(p, dict) and p.get('durability') in ('transient_local', 1)
               for p in profiles or [] if isinstance(profiles, list))


def metadata_disagreements(metadata_path, reader):
    """Compare a bag's ``metadata.yaml`` with what its MCAP file holds.

    Parameters
    ----------
    metadata_path : pathlib.Path
    reader : BagReader
        Open on the same bag (its figures come from the MCAP summary).

    Returns
    -------
    list of str
        One line per disagreement (start time, duration, message counts, topics and their
        types), or one saying why the file cannot be read; empty if they agree.
    """
    import yaml
    name = metadata_path
    try:
        info = yaml.safe_load(metadata_path.read_text())['rosbag2_bagfile_information']
        start = int(info['starting_time']['nanoseconds_since_epoch'])
        duration = int(info['duration']['nanoseconds'])
        count = int(info['message_count'])
        listed = {t['topic_metadata']['name']: (t['topic_metadata']['type'],
                                                int(t['message_count']))
                  for t in info['topics_with_message_count']}
    except Exception as error:  # noqa: BLE001 - any malformed file is one warning
        return [f'{name} cannot be read ({_describe(error)}); the MCAP file is used as it is']
    found = []
    if reader.message_count and start != reader.start_time_ns:
        found.append(f'{name}: starting time {start} ns, but the first message is logged at '
                     f'{reader.start_time_ns} ns ({(start - reader.start_time_ns) * 1e-9:+.3f} '
                     f's)')
    actual = reader.end_time_ns - reader.start_time_ns
    if reader.message_count and abs(duration - actual) > 1_000_000:
        found.append(f'{name}: duration {duration * 1e-9:.3f} s, but the messages span '
                     f'{actual * 1e-9:.3f} s')
    if count != reader.message_count:
        found.append(f'{name}: {count} messages, but the MCAP file holds '
                     f'{reader.message_count}')
    topics = reader.topics
    for topic in sorted(set(listed) | set(topics)):
        if topic not in topics:
            found.append(f'{name}: lists topic {topic}, which the MCAP file does not hold')
        elif topic not in listed:
            found.append(f'{name}: does not list topic {topic} ({topics[topic].type_name}, '
                         f'{topics[topic].message_count} messages)')
        else:
            type_name, n = listed[topic]
            if type_name != topics[topic].type_name:
                found.append(f'{name}: {topic} is {type_name}, but the MCAP file stores '
                             f'{topics[topic].type_name}')
            if n != topics[topic].message_count:
                found.append(f'{name}: {topic} has {n} messages, but the MCAP file holds '
                             f'{topics[topic].message_count}')
    return [line + '; the MCAP file is trusted' for line in found]


def _local_typestore():
    from hmmapf_ros.bags.types import project_typestore
    return project_typestore()


class BagReader:
    """A rosbag2 MCAP bag opened for reading (a context manager).

    What the bag holds (topics, types, counts, start and end) is read from the MCAP file's own
    summary, whose CRC is checked; ``metadata.yaml``, where there is one, is only compared with
    it and every disagreement is listed in :attr:`warnings` (the file is trusted). Messages are
    read chunk by chunk, each checked against its CRC (:mod:`hmmapf_ros.bags.mcap_file`).

    Parameters
    ----------
    path : str or os.PathLike
        A bag directory (``metadata.yaml`` and one ``.mcap`` file; the metadata may be missing)
        or a bare ``.mcap`` file.

    Raises
    ------
    BagError
        On opening, if the path is missing, is not a bag, is truncated, unfinished (no MCAP
        footer: see ``python -m hmmapf_ros.cli.recover_bag``) or corrupt, or holds a topic whose
        type is defined neither in the bag nor in ROS 2 Jazzy nor in this package.

    Attributes
    ----------
    warnings : list of str
        What ``metadata.yaml`` says that the MCAP file does not (start time, counts, types, a
        file it cannot be parsed), one line each.
    corrupt_chunks : list of hmmapf_ros.bags.mcap_file.CorruptChunk
        The chunks :meth:`messages` skipped (with ``on_corrupt``).

    Examples
    --------
    >>> with BagReader('run1_bag') as bag:                       # doctest: +SKIP
    ...     for message in bag.messages(topics=['/cam0/image_raw'], duration_s=2.0):
    ...         image = bag.deserialize(message)
    """

    def __init__(self, path):
        self.path = Path(path)
        self.file_path = None
        self._stream = None
        self._size = 0
        self._summary = None
        self._topics = {}
        self._channels = {}
        self._typestore = None
        self._header_first = {}
        self._start_ns = self._end_ns = 0
        self.warnings = []
        self.corrupt_chunks = []

    # -- opening -------------------------------------------------------------------------

    def open(self):
        """Open the bag and read its summary and type definitions.

        Returns
        -------
        BagReader
            ``self``.
        """
        from hmmapf_ros.bags.mcap_file import chunks_without_crc, McapFileError, read_summary
        if self._stream is not None:
            return self
        path = self.path
        if not path.exists():
            raise BagError(f'bag {path}: no such file or directory')
        metadata = None
        if path.is_dir():
            files = sorted(path.glob('*.mcap'))
            if len(files) != 1:
                what = 'metadata.yaml' if (path / 'metadata.yaml').is_file() else \
                    'no metadata.yaml'
                raise BagError(f'bag {path}: not a rosbag2 MCAP bag directory ({what}, and '
                               f'{len(files)} .mcap files instead of one)')
            if (path / 'metadata.yaml').is_file():
                metadata = path / 'metadata.yaml'
            path = files[0]
        elif path.suffix != '.mcap':
            raise BagError(f'bag {path}: not a bag (expected a bag directory or a .mcap file)')
        self.file_path = path
        try:
            stream = open(path, 'rb')
        except OSError as error:
            raise BagError(f'bag {self.path}: cannot be opened ({error.strerror})') from None
        rebuilt = []
        try:
            self._size = os.fstat(stream.fileno()).st_size
            try:
                summary = read_summary(stream, self._size)
            except McapFileError as error:
                summary, rebuilt = self._summary_from_chunks(stream, error)
            if summary is None or summary.statistics is None:
                raise McapFileError('the file has no summary statistics (not written by a '
                                    'rosbag2 MCAP writer)')
            unchecked = chunks_without_crc(stream, self._size, summary)
        except McapFileError as error:
            stream.close()
            hint = (f'; `python -m hmmapf_ros.cli.recover_bag {self.path}` salvages its complete '
                    f'chunks' if error.unfinished else '')
            raise BagError(f'bag {self.path}: cannot be read, {error}{hint}') from None
        except OSError as error:
            stream.close()
            raise BagError(f'bag {self.path}: cannot be read ({error.strerror})') from None
        self._stream, self._summary = stream, summary
        try:
            self._index()
            self.warnings = list(rebuilt)
            if unchecked:
                self.warnings.append(
                    f'bag {self.path}: {unchecked} of {len(summary.chunk_indexes)} chunks carry '
                    f'no CRC (their writer stored none, as rosbags\' own MCAP writer does): '
                    f'altered data in them cannot be detected')
            if metadata is not None:
                self.warnings.extend(metadata_disagreements(metadata, self))
        except BaseException:
            self.close()
            raise
        return self

    def _summary_from_chunks(self, stream, error):
        """Return (summary, warnings) rebuilt from the chunks of a file whose summary failed.

        An unfinished file (no footer anywhere: a killed recording) is still refused, with the
        pointer to recover_bag; a file whose summary or footer is damaged, or that has bytes
        appended after its footer, is read from its chunks
        (:func:`hmmapf_ros.bags.mcap_file.survey_file`) with a warning.
        """
        from hmmapf_ros.bags.mcap_file import summary_from_survey, survey_file
        survey = survey_file(stream, self._size)
        if error.unfinished and not survey.footer:
            raise error
        intact = len(survey.intact)
        lines = [f'bag {self.path}: {error}; its messages are read from its chunks instead '
                 f'({intact} of {len(survey.chunks)} intact; `python -m '
                 f'hmmapf_ros.cli.recover_bag {self.path}` rebuilds its index)']
        lines.extend(f'bag {self.path}: {gap.describe()}' for gap in survey.gaps)
        if survey.loose:
            lines.append(f'bag {self.path}: {len(survey.loose)} messages stored outside chunks '
                         f'are not read')
        return summary_from_survey(survey), lines

    def _index(self):
        from rosbags.typesys import get_typestore, Stores
        path = self.path
        summary = self._summary
        statistics = summary.statistics
        counts = statistics.channel_message_counts
        bag_types = {}
        topics = {}
        for channel_id, channel in sorted(summary.channels.items()):
            schema = summary.schemas.get(channel.schema_id)
            if schema is None or not schema.name:
                raise BagError(f'bag {path}: topic {channel.topic} has no message type (its '
                               f'channel has no schema)')
            type_name = schema.name
            fmt = schema.encoding if schema.encoding in ('ros2msg', 'ros2idl') and \
                schema.data else ''
            if fmt and type_name not in bag_types:
                try:
                    bag_types.update(_types_from_definition(
                        fmt, schema.data.decode(), type_name))
                except Exception as error:  # noqa: BLE001
                    raise BagError(f'bag {path}: the definition of {type_name} (topic '
                                   f'{channel.topic}) cannot be parsed '
                                   f'({_describe(error)})') from None
            known = topics.get(channel.topic)
            count = counts.get(channel_id, 0) + (known.message_count if known else 0)
            topics[channel.topic] = TopicInfo(
                name=channel.topic, type_name=type_name, message_count=count,
                definition_format=fmt or (known.definition_format if known else ''),
                transient_local=_offers_transient_local(channel.metadata) or bool(
                    known and known.transient_local))
            self._channels.setdefault(channel.topic, set()).add(channel_id)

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
        if statistics.message_count:
            self._start_ns = statistics.message_start_time
            self._end_ns = statistics.message_end_time

    def close(self):
        """Close the bag (harmless if it is not open)."""
        stream, self._stream = self._stream, None
        if stream is not None:
            stream.close()

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc_info):
        self.close()
        return False

    def _require_open(self):
        if self._stream is None:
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
        return self._start_ns

    @property
    def end_time_ns(self):
        """int: the log time of the last message, in nanoseconds (0 for an empty bag)."""
        self._require_open()
        return self._end_ns

    @property
    def duration_s(self):
        """float: seconds from the first to the last message's log time."""
        return (self.end_time_ns - self.start_time_ns) * 1e-9

    @property
    def typestore(self):
        """rosbags Typestore of the bag's types (its own definitions first)."""
        self._require_open()
        return self._typestore

    def gaps(self, min_gap_s):
        """Return the stretches of at least ``min_gap_s`` without a message.

        Parameters
        ----------
        min_gap_s : float
            > 0.

        Returns
        -------
        list of tuple of int
            ``(last_ns_before, first_ns_after)`` per gap, in time order, from the file's
            message indexes (no message is decoded).
        """
        from hmmapf_ros.bags.mcap_file import message_times
        self._require_open()
        times = message_times(self._stream, self._size, self._summary)
        limit = min_gap_s * 1e9
        return [(a, b) for a, b in zip(times, times[1:]) if b - a >= limit]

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
                 stop_ns=None, on_corrupt=None):
        """Iterate over messages in log-time order (equal times in file order).

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics (None or empty: all). Names the bag lacks raise BagError.
        start_offset_s, duration_s : float
            The time window relative to the bag's first message (see :meth:`time_window_ns`).
        start_ns, stop_ns : int, optional
            An absolute window ``[start_ns, stop_ns)`` instead (overrides the relative one).
        on_corrupt : callable, optional
            Called with a one-line description of each corrupt chunk, which is then skipped
            (and added to :attr:`corrupt_chunks`). Without it a corrupt chunk raises BagError.

        Yields
        ------
        BagMessage
            ``(topic, type_name, log_time_ns, data)`` with ``data`` the raw CDR bytes.

        Raises
        ------
        BagError
            For an unknown topic, or a corrupt chunk (its byte offset, log-time range and
            topics in the message) when ``on_corrupt`` is not given.
        """
        from hmmapf_ros.bags.mcap_file import iter_messages, McapFileError
        self._require_open()
        selected = self._select(topics)
        if start_ns is None and stop_ns is None:
            start_ns, stop_ns = self.time_window_ns(start_offset_s, duration_s)
        if not selected:
            return
        channels = self._summary.channels
        by_id = {cid: (channels[cid].topic, self._topics[channels[cid].topic].type_name)
                 for topic in selected for cid in self._channels[topic]}
        whole = start_ns <= self.start_time_ns and stop_ns is None
        counts = dict.fromkeys(selected, 0)
        skipped = []

        def corrupt(chunk):
            skipped.append(chunk)
            self.corrupt_chunks.append(chunk)
            on_corrupt(f'bag {self.path}: {chunk.describe(self.start_time_ns)}; skipped')

        try:
            for channel_id, log_time_ns, data in iter_messages(
                    self._stream, self._size, self._summary, set(by_id), start_ns, stop_ns,
                    corrupt if on_corrupt is not None else None, self.start_time_ns):
                topic, type_name = by_id[channel_id]
                counts[topic] += 1
                yield BagMessage(topic, type_name, log_time_ns, bytes(data))
        except McapFileError as error:
            raise BagError(f'bag {self.path}: corrupt data: {error}') from None
        # A chunk that decodes but lost records would be caught by its CRC; the counts of the
        # summary tell of anything else.
        short = [f'{topic} ({counts[topic]} of {self._topics[topic].message_count})'
                 for topic in counts if whole and not skipped and
                 counts[topic] != self._topics[topic].message_count]
        if short:
            raise BagError(f'bag {self.path}: corrupt data: other numbers of messages than '
                           f'its summary lists on {", ".join(short)}')

    def _select(self, topics):
        if not topics:
            return list(self._topics)
        topics = list(dict.fromkeys(topics))
        unknown = [t for t in topics if t not in self._topics]
        if unknown:
            raise BagError(f'bag {self.path}: no topic {", ".join(unknown)} in the bag (it has '
                           f'{", ".join(self._topics) or "no topics"})')
        return topics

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
