"""The MCAP storage every bag of this package is written with: chunk CRCs, bounded loss on a crash.

rosbags' :class:`~rosbags.rosbag2.Writer` writes the rosbag2 side of a bag (``metadata.yaml``,
the message definitions, type hashes and QoS profiles); the ``.mcap`` file itself is written by
:class:`CheckedMcapStorage` with the ``mcap`` library's writer instead of rosbags' own, because
that one stores a CRC of 0 for every chunk (so corruption goes unnoticed) and keeps up to 1 MiB
of messages in memory until the bag is closed (so a killed recorder loses them).

Here every chunk carries the CRC-32 of its uncompressed records and the summary section carries
its own CRC (MCAP specification, Chunk and Footer records); :class:`hmmapf_ros.bags.reader.
BagReader` checks both. A chunk is closed and written out, with ``fsync``, once it holds
:attr:`StorageSettings.chunk_bytes` of records or its first message is
:attr:`StorageSettings.flush_period_s` old, whichever comes first; :meth:`CheckedMcapStorage.
flush_due` lets a timer close it when no further message arrives. A process killed at any moment
therefore leaves an MCAP file whose complete chunks hold every message written more than
``flush_period_s`` (plus the timer's period) before the kill; ``python -m
hmmapf_ros.cli.recover_bag`` turns such a file back into a complete bag.
"""

from dataclasses import dataclass
import os
import time

from hmmapf_ros.errors import ConfigError


# The library writer's own chunk limit, never reached: CheckedMcapStorage closes chunks itself.
MAX_OPEN_CHUNK_BYTES = 1 << 62
# A Message record's bytes besides its data: opcode, length, channel id, sequence, two times.
_MESSAGE_RECORD_BYTES = 1 + 8 + 2 + 4 + 8 + 8


@dataclass(frozen=True)
class StorageSettings:
    """How a bag's MCAP file is written.

    Attributes
    ----------
    chunk_bytes : int
        Uncompressed bytes of records at which a chunk is closed (>= 1024). rosbag2's MCAP
        plugin and rosbags use 1 MiB.
    flush_period_s : float
        A chunk whose first message was written this many seconds ago (wall time) is closed,
        written and synced at the next write or :meth:`CheckedMcapStorage.flush_due`; 0 closes
        chunks by size only. This is the most a crash can lose (plus the period of the timer
        that calls ``flush_due``).
    compress : bool
        zstd-compress each chunk.
    fsync : bool
        ``os.fsync`` the file after each closed chunk, so the bound also holds for a crash of
        the machine, not only of the process.
    low_space_bytes : int
        :class:`hmmapf_ros.bags.recording.BagRecorder` warns when the bag's file system has
        less than this free (checked after each chunk), and again each time the free space
        halves; 0 never warns.
    """

    chunk_bytes: int = 1 << 20
    flush_period_s: float = 1.0
    compress: bool = True
    fsync: bool = True
    low_space_bytes: int = 1 << 30

    def __post_init__(self):
        if not (isinstance(self.chunk_bytes, int) and self.chunk_bytes >= 1024):
            raise ConfigError(f'chunk_bytes must be an integer >= 1024, got {self.chunk_bytes!r}')
        if not self.flush_period_s >= 0.0:
            raise ConfigError(f'flush_period_s must be >= 0 (0 = chunks closed by size only), '
                              f'got {self.flush_period_s}')
        if not (isinstance(self.low_space_bytes, int) and self.low_space_bytes >= 0):
            raise ConfigError(f'low_space_bytes must be an integer >= 0 (0 = no warning), got '
                              f'{self.low_space_bytes!r}')


class CheckedMcapStorage:
    """A rosbags storage writer (``StorageWriter`` protocol) over the ``mcap`` library's writer.

    Parameters
    ----------
    path : pathlib.Path
        The bag directory (rosbags creates it); the file is ``<path>/<path.name>.mcap``.
    compression : rosbags.rosbag2.enums.CompressionMode
        Ignored: :attr:`StorageSettings.compress` decides (rosbags passes STORAGE or NONE).
    settings : StorageSettings
    clock : callable, optional
        Monotonic seconds (default :func:`time.monotonic`); tests pass their own.
    file_stem : str, optional
        The MCAP file's name without ``.mcap`` (default ``path.name``; a bag written under a
        temporary name and renamed afterwards gives its final name).
    """

    def __init__(self, path, compression=None, settings=None, clock=time.monotonic,
                 file_stem=None):
        from mcap.writer import CompressionType, Writer
        del compression
        self.settings = settings or StorageSettings()
        self.path = path / f'{file_stem or path.name}.mcap'
        self._clock = clock
        self._file = self.path.open('xb')
        # Chunks are closed here (write, flush_due), never inside the library's writer: every
        # chunk then goes through flush(), is synced, and messages_in_chunks stays exact.
        self._writer = Writer(
            self._file, chunk_size=MAX_OPEN_CHUNK_BYTES,
            compression=CompressionType.ZSTD if self.settings.compress else CompressionType.NONE,
            enable_crcs=True)
        from hmmapf_ros import __version__
        self._writer.start(profile='ros2', library=f'hmmapf_ros-{__version__}')
        self._file.flush()     # a recording killed before its first chunk is still MCAP
        self._synced_offset = self._file.tell()
        self._schemas = {}
        self._channels = {}
        self._pending_since = None
        self._pending_messages = 0
        self._pending_bytes = 0
        self.flushes = 0
        self.messages_in_chunks = 0

    def add_msgtype(self, connection):
        """Store the message definition of ``connection``'s type (once per type)."""
        from rosbags.interfaces import MessageDefinitionFormat
        encoding = 'ros2idl' if connection.msgdef.format == MessageDefinitionFormat.IDL \
            else 'ros2msg'
        from mcap.records import Schema
        data = connection.msgdef.data.encode()
        schema_id = self._writer.register_schema(name=connection.msgtype, encoding=encoding,
                                                 data=data)
        self._schemas[connection.msgtype] = schema_id
        self._write_outside_chunks(Schema(id=schema_id, name=connection.msgtype,
                                          encoding=encoding, data=data))

    def add_connection(self, connection, offered_qos_profiles):
        """Add a channel for ``connection`` with rosbag2's ``offered_qos_profiles`` metadata."""
        from mcap.records import Channel
        metadata = {'offered_qos_profiles': offered_qos_profiles}
        channel_id = self._writer.register_channel(
            topic=connection.topic, message_encoding=connection.ext.serialization_format,
            schema_id=self._schemas[connection.msgtype], metadata=metadata)
        self._channels[connection.id] = channel_id
        self._write_outside_chunks(Channel(
            id=channel_id, topic=connection.topic,
            message_encoding=connection.ext.serialization_format,
            schema_id=self._schemas[connection.msgtype], metadata=metadata))

    def _write_outside_chunks(self, record):
        """Write a Schema or Channel record into the data section, between chunks.

        The library's writer puts definitions only into the next chunk, so without a summary
        (a killed recording) a corrupt first chunk would take every topic's definition with
        it; this copy (MCAP allows identical repeats) lets recover_bag read the other chunks.
        An open chunk is closed first, so the record lands between two chunks.
        """
        from mcap.data_stream import RecordBuilder
        if self._pending_messages:
            self.flush()
        else:
            self._writer.flush()
        builder = RecordBuilder()
        record.write(builder)
        self._file.write(builder.end())
        self._file.flush()

    def write(self, connection, timestamp, data):
        """Add one message (log and publish time ``timestamp``); close the chunk once it holds
        ``chunk_bytes`` of records or is due (:meth:`flush_due`).

        Raises
        ------
        OSError
            From writing a chunk out (ENOSPC on a full disk): the file holds the chunks
            counted in :attr:`messages_in_chunks` and possibly part of the next.
        """
        now = self._clock()
        if self._pending_since is None:
            self._pending_since = now
        self._writer.add_message(self._channels[connection.id], log_time=int(timestamp),
                                 data=bytes(data), publish_time=int(timestamp))
        self._pending_messages += 1
        self._pending_bytes += _MESSAGE_RECORD_BYTES + len(data)
        if self._pending_bytes >= self.settings.chunk_bytes:
            self.flush()
        else:
            self.flush_due(now)

    def flush_due(self, now=None):
        """Close and write the open chunk if its first message is ``flush_period_s`` old.

        Returns
        -------
        bool
            True if a chunk was written.
        """
        period = self.settings.flush_period_s
        if self._pending_since is None or period <= 0.0:
            return False
        now = self._clock() if now is None else now
        if now - self._pending_since < period:
            return False
        self.flush()
        return True

    def flush(self):
        """Close the open chunk (if it holds a message), write it and sync the file.

        Once it returns, the chunk's messages count in :attr:`messages_in_chunks`.
        """
        self._writer.flush()
        if self.settings.fsync:
            os.fsync(self._file.fileno())
        self._pending_since = None
        self.messages_in_chunks += self._pending_messages
        self._pending_messages = self._pending_bytes = 0
        self._synced_offset = self._file.tell()
        self.flushes += 1

    def close(self, version, metadata):
        """Write the last chunk, rosbag2's metadata record, the summary and the footer."""
        del version
        self._writer.add_metadata('rosbag2', {'serialized_metadata': metadata})
        self._writer.finish()
        self._file.flush()
        if self.settings.fsync:
            os.fsync(self._file.fileno())
        self._file.close()

    def discard(self):
        """Close the file after a failed write, dropping what is still buffered (harmless if
        closed); return how many messages its complete chunks hold.

        A write that failed part-way may still have put a whole chunk into the file (only its
        message index failed): the bytes after the last successful :meth:`flush` are read
        back to count it.
        """
        from hmmapf_ros.bags.mcap_file import survey_file
        try:
            self._file.close()
        except OSError:
            pass    # the buffered bytes could not be written either (ENOSPC): dropped
        extra = 0
        try:
            with open(self.path, 'rb') as stream:
                size = os.fstat(stream.fileno()).st_size
                for chunk in survey_file(stream, size, start=self._synced_offset).intact:
                    extra += sum(chunk.counts.values())
        except OSError:
            pass
        return self.messages_in_chunks + extra

    def abort(self):
        """Close the file without a summary (what a crash leaves, minus the open chunk)."""
        try:
            self._writer.flush()
        finally:
            self._file.close()


def rosbag2_writer(path, settings=None, file_stem=None):
    """Return an unopened rosbags rosbag2 ``Writer`` (version 9) storing into CheckedMcapStorage.

    Parameters
    ----------
    path : str or os.PathLike
        The bag directory to create.
    settings : StorageSettings, optional
    file_stem : str, optional
        The MCAP file's name without ``.mcap`` (default: the directory's name).

    Returns
    -------
    rosbags.rosbag2.Writer
        Its ``storage`` attribute, once opened, is the :class:`CheckedMcapStorage`.
    """
    from pathlib import Path
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    settings = settings or StorageSettings()

    class _Writer(Writer):
        STORAGE_PLUGINS = {StoragePlugin.MCAP: lambda p, c: CheckedMcapStorage(
            p, c, settings, file_stem=file_stem)}

    writer = _Writer(Path(path), version=9, storage_plugin=StoragePlugin.MCAP)
    if settings.compress:
        # Recorded in metadata.yaml as rosbag2 does for storage-level (per chunk) compression.
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    return writer
