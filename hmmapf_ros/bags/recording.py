"""Recording raw CDR messages into a rosbag2 MCAP bag (the ``recorder`` node's library side).

A :class:`BagRecorder` writes a rosbag2 bag directory (``metadata.yaml`` version 9 and one
``.mcap`` file with zstd-compressed chunks, like the dataset bags of docs/interfaces.md) with
rosbags, no rosbag2 needed. Messages are stored as the CDR bytes they arrived in, with the time
they were received as log time; the header stamps inside them are left as they are. Topics may
be added while recording (a topic whose type is only known once a publisher appears).

:class:`RecorderSettings` holds the ``recorder`` node's parameters: the bag to create, the
topics (``/topic`` to take the type from the ROS graph, or ``/topic:pkg/msg/Type``) and how long
to record.
"""

from dataclasses import dataclass, field
from pathlib import Path

from hmmapf_ros.bags.mcap_storage import rosbag2_writer, StorageSettings
from hmmapf_ros.errors import BagError, ConfigError


def normalise_type_name(type_name):
    """Return ``'pkg/msg/Name'`` for ``'pkg/msg/Name'`` or ``'pkg/Name'``.

    Raises
    ------
    ConfigError
        For anything else.
    """
    parts = str(type_name).strip().split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts) or parts[1] != 'msg' or not all(
            p.replace('_', '').isalnum() for p in parts):
        raise ConfigError(f'a message type must look like pkg/msg/Name (or pkg/Name), got '
                          f'{type_name!r}')
    return '/'.join(parts)


def parse_topic_spec(entry):
    """Split a ``topics`` entry into the topic name and its type (or None).

    Parameters
    ----------
    entry : str
        ``'/topic'`` (the type comes from the ROS graph) or ``'/topic:pkg/msg/Type'``.

    Returns
    -------
    tuple
        ``(topic, type_name)``; ``type_name`` is ``'pkg/msg/Name'`` or None.

    Raises
    ------
    ConfigError
        For a malformed topic name or type.
    """
    text = str(entry).strip()
    topic, _, type_name = text.partition(':')
    if not topic.startswith('/') or len(topic) < 2 or topic.endswith('/') or '//' in topic or \
            not all(c.isalnum() or c in '_/' for c in topic):
        raise ConfigError(f'topics: {entry!r} is not "/topic" or "/topic:pkg/msg/Type" (topic '
                          f'names are absolute: "/" then letters, digits, "_" and "/")')
    return topic, (normalise_type_name(type_name) if type_name else None)


@dataclass(frozen=True)
class RecorderSettings:
    """What the recorder records, where, and for how long.

    Attributes
    ----------
    out : str
        The bag directory to create; it must not exist, its parent must be writable.
    topics : tuple of str
        Entries ``'/topic'`` or ``'/topic:pkg/msg/Type'`` (see :func:`parse_topic_spec`).
    duration_s : float
        Seconds to record, >= 0; 0 records until interrupted.
    storage : hmmapf_ros.bags.mcap_storage.StorageSettings
        Chunk size and flush period: a recorder killed at any moment loses at most the
        messages of the last ``storage.flush_period_s`` (1 s) plus 0.1 s (the node's loop).
    """

    out: str = ''
    topics: tuple = ()
    duration_s: float = 0.0
    storage: StorageSettings = field(default_factory=StorageSettings)

    def __post_init__(self):
        if not self.out:
            raise ConfigError('out must be the path of the bag directory to create, got an '
                              'empty string')
        if not self.topics:
            raise ConfigError('topics must name at least one topic to record')
        if not self.duration_s >= 0.0:
            raise ConfigError(f'duration_s must be >= 0 (0 = until interrupted), got '
                              f'{self.duration_s}')
        names = [parse_topic_spec(t)[0] for t in self.topics]
        doubled = sorted({n for n in names if names.count(n) > 1})
        if doubled:
            raise ConfigError(f'topics: {", ".join(doubled)} listed more than once')

    @property
    def topic_types(self):
        """dict of str to (str or None): topic -> its type as given (None: from the graph)."""
        return dict(parse_topic_spec(t) for t in self.topics)


def check_output_path(path):
    """Raise BagError unless a bag directory can be created at ``path``.

    Parameters
    ----------
    path : str or os.PathLike

    Raises
    ------
    BagError
        If the path exists, or its nearest existing parent is not a writable directory.
    """
    import os
    path = Path(path)
    try:
        if path.exists():
            raise BagError(f'cannot create bag {path}: it exists already (the recorder never '
                           f'overwrites)')
        parent = path.parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        limit = os.pathconf(parent, 'PC_NAME_MAX') if parent.is_dir() else 255
    except OSError as error:   # ENAMETOOLONG, EACCES on a parent, ...
        raise BagError(f'cannot create bag {path}: {error.strerror}') from None
    too_long = [part for part in path.parts if len(os.fsencode(part)) > limit]
    mcap_name = len(os.fsencode(path.name)) + len('.mcap')     # <name>/<name>.mcap
    if too_long or mcap_name > limit or \
            len(os.fsencode(str(path.absolute()))) + mcap_name + 1 > 4095:
        raise BagError(f'cannot create bag {path}: the name is too long (at most {limit} bytes '
                       f'a component, 4095 in all with its .mcap file)')
    if not parent.is_dir():
        raise BagError(f'cannot create bag {path}: {parent} is not a directory')
    if not os.access(parent, os.W_OK | os.X_OK):
        raise BagError(f'cannot create bag {path}: directory {parent} is not writable')


class BagRecorder:
    """A rosbag2 MCAP bag being recorded (a context manager).

    Parameters
    ----------
    path : str or os.PathLike
        The bag directory to create (it must not exist).
    typestore : rosbags Typestore, optional
        Where the types' definitions come from (default: ROS 2 Jazzy plus this package's).
    storage : hmmapf_ros.bags.mcap_storage.StorageSettings, optional
        Chunk size, flush period (the most a crash loses) and compression; default
        ``StorageSettings()``: 1 MiB, 1 s, zstd.
    on_warning : callable, optional
        Called with each line added to :attr:`warnings` (a node passes its logger).

    Raises
    ------
    BagError
        From :meth:`open` if the bag cannot be created; from :meth:`write` and
        :meth:`flush_due` if a chunk cannot be written (a full disk): the recording is then
        over, :attr:`failure` says why and how many messages its complete chunks hold.

    Attributes
    ----------
    counts : dict of str to int
        Messages written per topic.
    warnings : list of str
        Low free space on the bag's file system (below ``storage.low_space_bytes``, then each
        time it halves).
    failure : str or None
        Why the recording stopped (its file could not be written), or None.
    """

    def __init__(self, path, typestore=None, storage=None, on_warning=None):
        self.path = Path(path)
        self._typestore = typestore
        self.storage_settings = storage or StorageSettings()
        self._writer = None
        self._connections = {}
        self._on_warning = on_warning
        self._warn_below = self.storage_settings.low_space_bytes
        self._checked_flushes = -1
        self.counts = {}
        self.warnings = []
        self.failure = None

    def open(self):
        """Create the bag directory and its MCAP file.

        Returns
        -------
        BagRecorder
            ``self``.
        """
        if self._writer is not None:
            return self
        check_output_path(self.path)
        if self._typestore is None:
            from hmmapf_ros.bags.types import project_typestore
            self._typestore = project_typestore()
        try:
            writer = rosbag2_writer(self.path, self.storage_settings)
            writer.open()
        except Exception as error:  # noqa: BLE001 - WriterError, OSError: say which file
            text = str(error).strip() or type(error).__name__
            raise BagError(f'cannot create bag {self.path}: {text}') from None
        self._writer = writer
        self._check_space()
        return self

    def knows_type(self, type_name):
        """Return True if the typestore has a definition of ``type_name`` to store."""
        if self._typestore is None:
            from hmmapf_ros.bags.types import project_typestore
            self._typestore = project_typestore()
        return type_name in self._typestore.fielddefs

    def add_topic(self, topic, type_name, transient_local=False):
        """Add a topic to the bag (before its first message).

        Parameters
        ----------
        topic : str
        type_name : str
            ``'pkg/msg/Name'``.
        transient_local : bool
            Record the topic's offered QoS as transient local (players then latch it).

        Raises
        ------
        BagError
            If the bag is not open, the topic is already added, or the type is unknown.
        """
        from rosbags.interfaces import (
            Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)
        if self._writer is None:
            raise BagError(f'bag {self.path}: add_topic on a bag that is not open')
        if topic in self._connections:
            raise BagError(f'bag {self.path}: topic {topic} added twice')
        if not self.knows_type(type_name):
            raise BagError(f'bag {self.path}: no definition of {type_name} (topic {topic}): '
                           f'only ROS 2 Jazzy and hmmapf_ros types can be recorded')
        forever = QosTime(sec=0, nsec=0)
        qos = Qos(history=QosHistory.KEEP_LAST, depth=1 if transient_local else 10,
                  reliability=QosReliability.RELIABLE,
                  durability=(QosDurability.TRANSIENT_LOCAL if transient_local
                              else QosDurability.VOLATILE),
                  deadline=forever, lifespan=forever, liveliness=QosLiveliness.AUTOMATIC,
                  liveliness_lease_duration=forever, avoid_ros_namespace_conventions=False)
        try:
            self._connections[topic] = self._writer.add_connection(
                topic, type_name, typestore=self._typestore, offered_qos_profiles=[qos])
        except Exception as error:  # noqa: BLE001
            raise BagError(f'bag {self.path}: cannot add topic {topic} ({type_name}): '
                           f'{error}') from None
        self.counts[topic] = 0

    def write(self, topic, log_time_ns, data):
        """Store one message.

        Parameters
        ----------
        topic : str
            A topic added with :meth:`add_topic`.
        log_time_ns : int
            Receive time, nanoseconds since the epoch.
        data : bytes
            The CDR bytes, encapsulation header included, as received.
        """
        connection = self._connections.get(topic)
        if connection is None or self._writer is None:
            why = f' ({self.failure})' if self.failure else ''
            raise BagError(f'bag {self.path}: write to {topic}, which is not being '
                           f'recorded{why}')
        try:
            self._writer.write(connection, int(log_time_ns), bytes(data))
        except OSError as error:
            raise self._failed(error) from None
        self.counts[topic] += 1
        self._check_space()

    def flush_due(self):
        """Write the open chunk out if its first message is ``flush_period_s`` old.

        A recorder calls this from a timer so that the bound of :class:`StorageSettings` holds
        when messages stop arriving. Returns True if a chunk was written.
        """
        if self._writer is None:
            return False
        try:
            written = self._writer.storage.flush_due()
        except OSError as error:
            raise self._failed(error) from None
        self._check_space()
        return written

    def _failed(self, error):
        """End the recording after a failed write; return the BagError that says so.

        The file is closed as it is (what a crash leaves: complete chunks, no summary), so no
        second attempt to write the summary fails again on the same full disk.
        """
        import errno
        writer, self._writer = self._writer, None
        storage = writer.storage
        if storage is not None:
            n = storage.discard()
        else:       # the MCAP file was finished; writing metadata.yaml failed
            n = sum(self.counts.values())
        what = 'disk full' if error.errno in (errno.ENOSPC, errno.EDQUOT) else \
            f'cannot write ({error.strerror or error})'
        self.failure = (f'{what} at {self.path}; {n} messages in complete chunks; run '
                        f'recover_bag {self.path} (python -m hmmapf_ros.cli.recover_bag) to '
                        f'complete the bag')
        return BagError(self.failure)

    def _check_space(self):
        """Warn when the bag's file system is low on space (after each chunk written)."""
        import os
        storage = self._writer.storage if self._writer is not None else None
        if storage is None or storage.flushes == self._checked_flushes or not self._warn_below:
            return
        self._checked_flushes = storage.flushes
        try:
            stats = os.statvfs(self.path)
        except OSError:
            return
        free = stats.f_bavail * stats.f_frsize
        if free < self._warn_below:
            self._warn_below = free // 2
            left = f'{free / 2**20:.1f} MiB' if free >= 2**20 else f'{free / 1024:.0f} KiB'
            line = (f'bag {self.path}: only {left} left on its file system; the recording '
                    f'stops when it is full (its complete chunks are kept)')
            self.warnings.append(line)
            if self._on_warning is not None:
                self._on_warning(line)

    @property
    def is_open(self):
        """bool: True between :meth:`open` and :meth:`close`."""
        return self._writer is not None

    def close(self):
        """Finish the bag: the MCAP summary and ``metadata.yaml`` (harmless if not open).

        Raises
        ------
        BagError
            If they cannot be written (a full disk); the file then holds its complete chunks.
        """
        writer, self._writer = self._writer, None
        if writer is not None:
            self._writer = writer
            try:
                writer.close()
            except OSError as error:
                raise self._failed(error) from None
            self._writer = None

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc_info):
        self.close()
        return False
