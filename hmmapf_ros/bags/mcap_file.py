"""Low-level reading of one MCAP file: its summary, its chunks checked one by one, and salvage.

:class:`hmmapf_ros.bags.reader.BagReader` reads bags through this module and the ``mcap``
library's record parsers. What it adds to the library's own readers:

* the summary's CRC (Footer record) is checked, so a flipped byte in a schema, channel or index
  is not read as a different type, topic or count;
* chunks are read one at a time, each checked against its CRC (Chunk record), so a corrupt
  chunk is named (byte offset, log-time range, the topics it holds) and can be skipped while the
  rest of the file still plays;
* :func:`salvage_records` reads a file that has no summary or footer (a recording that was
  killed) record by record up to its first incomplete or corrupt record.

Every failure raises :class:`McapFileError` (the reader turns it into a ``BagError`` naming the
bag); no exception of the ``mcap`` library or of zstd escapes.
"""

import heapq
import io
from typing import NamedTuple
import zlib

MAGIC = b'\x89MCAP0\r\n'
# Footer record: opcode (1), length (8), summary_start (8), summary_offset_start (8),
# summary_crc (4); then the closing magic.
_FOOTER_BYTES = 1 + 8 + 8 + 8 + 4
# A chunk whose index claims more than this many uncompressed bytes is corrupt (the mcap
# library's own record size limit).
MAX_CHUNK_BYTES = 4 * 2**30
OP_CHUNK = 0x06
OP_FOOTER = 0x02


class McapFileError(Exception):
    """A file that cannot be read as MCAP, with what is wrong; ``unfinished`` if no footer."""

    def __init__(self, text, unfinished=False):
        super().__init__(text)
        self.unfinished = unfinished


class CorruptChunk(NamedTuple):
    """A chunk whose records cannot be trusted.

    Attributes
    ----------
    offset : int
        Byte offset of the Chunk record in the file.
    start_ns, end_ns : int
        Log times of its first and last message, as its index records them.
    topics : tuple of str
        The topics its index says it holds (empty if the index lists none).
    reason : str
        What is wrong (CRC mismatch, undecodable compression, a record that overruns).
    """

    offset: int
    start_ns: int
    end_ns: int
    topics: tuple
    reason: str

    def describe(self, origin_ns=None):
        """Return ``'the chunk at byte N (log time a..b s, topics ...) is corrupt: reason'``."""
        if origin_ns is None:
            when = f'log time {self.start_ns}..{self.end_ns} ns'
        else:
            when = (f'log time {(self.start_ns - origin_ns) * 1e-9:.3f}..'
                    f'{(self.end_ns - origin_ns) * 1e-9:.3f} s after the start')
        topics = ', '.join(self.topics) or 'topics not indexed'
        return f'the chunk at byte {self.offset} ({when}; {topics}) is corrupt: {self.reason}'


def _describe(error):
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def read_summary(stream, size):
    """Return the file's :class:`mcap.summary.Summary` after checking its footer and CRC.

    Parameters
    ----------
    stream : binary file
        Seekable, positioned anywhere.
    size : int
        The file's size in bytes.

    Raises
    ------
    McapFileError
        Not MCAP; no footer (``unfinished``); summary CRC mismatch; unparseable summary.
    """
    from mcap.reader import SeekingReader
    stream.seek(0)
    if stream.read(len(MAGIC)) != MAGIC:
        raise McapFileError('not an MCAP file (no MCAP magic at its start)')
    if size < 2 * len(MAGIC) + _FOOTER_BYTES:
        raise McapFileError('the file is truncated or the recording did not finish (it is '
                            'too short to hold an MCAP footer)', unfinished=True)
    stream.seek(size - len(MAGIC) - _FOOTER_BYTES)
    footer = stream.read(_FOOTER_BYTES + len(MAGIC))
    if footer[-len(MAGIC):] != MAGIC or footer[0] != OP_FOOTER or \
            int.from_bytes(footer[1:9], 'little') != _FOOTER_BYTES - 9:
        raise McapFileError('the file is truncated or the recording did not finish (no MCAP '
                            'footer at its end)', unfinished=True)
    summary_start = int.from_bytes(footer[9:17], 'little')
    summary_crc = int.from_bytes(footer[25:29], 'little')
    footer_start = size - len(MAGIC) - _FOOTER_BYTES
    if summary_start > footer_start:
        raise McapFileError(f'corrupt footer (summary start {summary_start} beyond the '
                            f'footer at byte {footer_start})')
    if summary_crc and summary_start:
        stream.seek(summary_start)
        covered = stream.read(size - len(MAGIC) - 4 - summary_start)
        if zlib.crc32(covered) != summary_crc:
            raise McapFileError(f'corrupt summary (bytes {summary_start}..{footer_start}: its '
                                f'CRC does not match)')
    try:
        stream.seek(0)
        return SeekingReader(stream, validate_crcs=True).get_summary()
    except Exception as error:  # noqa: BLE001 - any failure of the parser is a bad file
        raise McapFileError(f'corrupt summary ({_describe(error)})') from None


def _chunk_records(stream, index, size):
    """Return the records of one chunk (schemas, channels, messages), checked against its CRC."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk
    from mcap.stream_reader import breakup_chunk
    if index.chunk_start_offset + index.chunk_length > size or index.chunk_length < 9 or \
            index.uncompressed_size > MAX_CHUNK_BYTES:
        raise ValueError(f'its index points outside the file or claims '
                         f'{index.uncompressed_size} bytes')
    stream.seek(index.chunk_start_offset)
    raw = stream.read(index.chunk_length)
    if raw[0] != OP_CHUNK or int.from_bytes(raw[1:9], 'little') != index.chunk_length - 9:
        raise ValueError('no chunk record where its index points')
    chunk = Chunk.read(ReadDataStream(io.BytesIO(raw[9:])))
    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise ValueError(f'it claims {chunk.uncompressed_size} uncompressed bytes')
    try:
        return breakup_chunk(chunk, validate_crc=True)
    except Exception as error:  # noqa: BLE001 - re-raised with a plain reason
        text = _describe(error)
        if 'crc' in text.lower():
            text = 'its CRC does not match its records'
        raise ValueError(text) from None


def iter_messages(stream, size, summary, channel_ids, start_ns, stop_ns, on_corrupt,
                  origin_ns=None):
    """Yield ``(channel_id, log_time_ns, data)`` of the chosen channels in log-time order.

    Messages of equal log time come in file order. Chunks that cannot hold a message of the
    channels or the window ``[start_ns, stop_ns)`` (by their index) are not read.

    Parameters
    ----------
    stream : binary file
    size : int
    summary : mcap.summary.Summary
    channel_ids : set of int
    start_ns : int
    stop_ns : int or None
        None: to the end.
    on_corrupt : callable or None
        Called with a :class:`CorruptChunk` for each corrupt chunk, which is then skipped;
        None raises :class:`McapFileError` at the first one instead.
    origin_ns : int, optional
        The time its message gives log times from (default: absolute nanoseconds).
    """
    from mcap.records import Message
    heap = []
    for index in summary.chunk_indexes:
        if index.message_end_time < start_ns or (stop_ns is not None and
                                                 index.message_start_time >= stop_ns):
            continue
        listed = set(index.message_index_offsets)
        if listed and not listed & channel_ids:
            continue
        heapq.heappush(heap, (index.message_start_time, 0, index.chunk_start_offset, 0, index))
    while heap:
        log_time, kind, offset, position, item = heapq.heappop(heap)
        if kind == 1:
            yield item
            continue
        try:
            records = _chunk_records(stream, item, size)
        except Exception as error:  # noqa: BLE001 - every failure of a chunk is corruption
            topics = tuple(sorted({summary.channels[c].topic for c in item.message_index_offsets
                                   if c in summary.channels}))
            bad = CorruptChunk(item.chunk_start_offset, item.message_start_time,
                               item.message_end_time, topics, _describe(error))
            if on_corrupt is None:
                raise McapFileError(bad.describe(origin_ns)) from None
            on_corrupt(bad)
            continue
        for position, record in enumerate(records):
            if isinstance(record, Message) and record.channel_id in channel_ids and \
                    record.log_time >= start_ns and (stop_ns is None or
                                                     record.log_time < stop_ns):
                if record.log_time < log_time:
                    raise McapFileError(f'the chunk at byte {offset} holds a message logged '
                                        f'before the time its index says it starts')
                heapq.heappush(heap, (record.log_time, 1, offset, position,
                                      (record.channel_id, record.log_time, record.data)))


def message_times(stream, size, summary):
    """Return the sorted log times of every message, from the message index records.

    A chunk without message indexes (or with a damaged one) contributes its first and last
    log time only.
    """
    import struct
    times = []
    for index in summary.chunk_indexes:
        found = []
        for offset in index.message_index_offsets.values():
            try:
                stream.seek(offset)
                head = stream.read(1 + 8 + 2 + 4)
                if len(head) < 15 or head[0] != 0x07:
                    raise ValueError
                n_bytes = int.from_bytes(head[11:15], 'little')
                if n_bytes % 16 or offset + 15 + n_bytes > size:
                    raise ValueError
                body = stream.read(n_bytes)
                found.extend(t for t, _ in struct.iter_unpack('<QQ', body))
            except (ValueError, OSError):
                found = []
                break
        times.extend(found or [index.message_start_time, index.message_end_time])
    return sorted(times)


class Salvaged(NamedTuple):
    """What :func:`salvage_records` read from a file.

    Attributes
    ----------
    schemas : dict of int to mcap.records.Schema
    channels : dict of int to mcap.records.Channel
    messages : list of mcap.records.Message
        In file order.
    good_bytes : int
        Bytes from the file's start to the end of its last complete, intact record.
    size : int
        The file's size.
    stopped : str
        Why reading stopped (``'end of file'``, a truncated record, a CRC mismatch, ...).
    """

    schemas: dict
    channels: dict
    messages: list
    good_bytes: int
    size: int
    stopped: str


def salvage_records(stream, size):
    """Read an MCAP file record by record until its first incomplete or corrupt record.

    Chunks are checked against their CRCs; a chunk that fails ends the salvage there (what
    follows a damaged record cannot be located reliably).

    Raises
    ------
    McapFileError
        If the file does not start with the MCAP magic.
    """
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Chunk, Footer, Message, Schema
    from mcap.stream_reader import breakup_chunk
    stream.seek(0)
    if stream.read(len(MAGIC)) != MAGIC:
        raise McapFileError('not an MCAP file (no MCAP magic at its start)')
    schemas, channels, messages = {}, {}, []
    position = len(MAGIC)
    stopped = 'end of file'

    def take(record):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            messages.append(record)

    while position < size:
        stream.seek(position)
        head = stream.read(9)
        if len(head) < 9:
            stopped = f'a truncated record at byte {position}'
            break
        opcode, length = head[0], int.from_bytes(head[1:], 'little')
        if position + 9 + length > size or length > MAX_CHUNK_BYTES:
            stopped = f'a truncated record at byte {position}'
            break
        body = stream.read(length)
        try:
            if opcode == OP_CHUNK:
                for record in breakup_chunk(Chunk.read(ReadDataStream(io.BytesIO(body))),
                                            validate_crc=True):
                    take(record)
            elif opcode == 0x03:
                take(Schema.read(ReadDataStream(io.BytesIO(body))))
            elif opcode == 0x04:
                take(Channel.read(ReadDataStream(io.BytesIO(body))))
            elif opcode == 0x05:
                take(Message.read(ReadDataStream(io.BytesIO(body)), length))
            elif opcode == OP_FOOTER:
                Footer.read(ReadDataStream(io.BytesIO(body)))
        except Exception as error:  # noqa: BLE001 - the first damaged record ends the salvage
            stopped = f'a damaged record at byte {position} ({_describe(error)})'
            break
        position += 9 + length
        if opcode == OP_FOOTER:
            break
    return Salvaged(schemas, channels, messages, position, size, stopped)
