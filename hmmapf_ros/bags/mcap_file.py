"""Low-level reading of one MCAP file: its summary, its chunks checked one by one, and salvage.

:class:`hmmapf_ros.bags.reader.BagReader` reads bags through this module and the ``mcap``
library's record parsers. What it adds to the library's own readers:

* the summary's CRC (Footer record) is checked, so a flipped byte in a schema, channel or index
  is not read as a different type, topic or count;
* chunks are read one at a time, each checked against its CRC (Chunk record), so a corrupt
  chunk is named (byte offset, log-time range, the topics it holds) and can be skipped while the
  rest of the file still plays;
* :func:`survey_file` walks a file record by record, whatever its summary or footer (a
  recording that was killed, a damaged summary, bytes appended): a chunk whose record is framed
  correctly but whose data fails its CRC is skipped, and where the framing itself is broken the
  walk resynchronises on the next self-consistent chunk whose CRC holds;
  :func:`salvaged_messages` then reads the intact chunks again, one at a time, in log-time
  order (:func:`hmmapf_ros.bags.salvage.recover_bag`), and :func:`summary_from_survey`
  rebuilds the index a reader needs.

Every failure raises :class:`McapFileError` (the reader turns it into a ``BagError`` naming the
bag); no exception of the ``mcap`` library or of zstd escapes.
"""

import heapq
import io
import struct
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


def chunks_without_crc(stream, size, summary):
    """Return how many of the summary's chunks store CRC 0 (their data cannot be checked).

    Only each Chunk record's CRC field is read (4 bytes a chunk); a chunk index that points
    outside the file is left to :func:`iter_messages` to report.
    """
    n = 0
    for index in summary.chunk_indexes:
        at = index.chunk_start_offset + 9 + 24      # opcode, length, two times, size
        if index.chunk_start_offset + index.chunk_length > size or at + 4 > size:
            continue
        stream.seek(at)
        n += stream.read(4) == bytes(4)
    return n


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


# -- salvage: a file read record by record, past damage ------------------------------------

OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_MESSAGE_INDEX = 0x07
OP_DATA_END = 0x0F
# Opcodes 0x01 (Header) to 0x0F (DataEnd) are MCAP's; anything else where a record should start
# means the framing is broken.
_KNOWN_OPCODES = frozenset(range(0x01, 0x10))
_COMPRESSIONS = ('', 'zstd', 'lz4')
# Chunk record body: message_start_time, message_end_time, uncompressed_size (uint64 each),
# uncompressed_crc (uint32), the compression's name (uint32 length + bytes), then the records
# (uint64 length + bytes).
_CHUNK_HEAD = struct.Struct('<QQQII')
_CHUNK_HEAD_READ = 9 + _CHUNK_HEAD.size + 8 + 8     # what _chunk_header needs (name <= 8 bytes)
# Message record body: channel_id (uint16), sequence (uint32), log_time, publish_time (uint64).
_MESSAGE_HEAD = struct.Struct('<HIQQ')
# Schema and channel records larger than this are taken as a broken length field.
_MAX_DEFINITION_BYTES = 16 << 20
_SCAN_BLOCK = 1 << 20


class _ChunkHeader(NamedTuple):
    length: int             # of the record's body
    start_ns: int
    end_ns: int
    uncompressed_size: int
    crc: int
    compression: str
    data_offset: int        # file offset of the (compressed) records
    data_length: int


def _chunk_header(head, position, size):
    """Return the :class:`_ChunkHeader` of the Chunk record whose first bytes are ``head``.

    None unless the fields agree with each other: the record fits in the file, its compression
    is one MCAP names, the records' length is exactly what the record's length leaves for them
    and the time range is not reversed (the test a resynchronising scan relies on).
    """
    if len(head) < 9 + _CHUNK_HEAD.size or head[0] != OP_CHUNK:
        return None
    length = int.from_bytes(head[1:9], 'little')
    if position + 9 + length > size:
        return None
    start_ns, end_ns, uncompressed, crc, name_length = _CHUNK_HEAD.unpack_from(head, 9)
    names_end = 9 + _CHUNK_HEAD.size + name_length
    if name_length > 8 or len(head) < names_end + 8:
        return None
    compression = bytes(head[9 + _CHUNK_HEAD.size:names_end]).decode('ascii', 'replace')
    data_length = int.from_bytes(head[names_end:names_end + 8], 'little')
    if compression not in _COMPRESSIONS or start_ns > end_ns or \
            data_length != length - _CHUNK_HEAD.size - name_length - 8 or \
            uncompressed > MAX_CHUNK_BYTES or (not compression and uncompressed != data_length):
        return None
    return _ChunkHeader(length, start_ns, end_ns, uncompressed, crc, compression,
                        position + names_end + 8, data_length)


def _decode_chunk(stream, header):
    """Return a chunk's uncompressed records, checked against its CRC (ValueError if not)."""
    stream.seek(header.data_offset)
    raw = stream.read(header.data_length)
    if len(raw) != header.data_length:
        raise ValueError('the file ends inside it')
    if header.compression:
        from mcap.records import Chunk
        from mcap.stream_reader import get_chunk_data_stream
        chunk = Chunk(compression=header.compression, data=raw,
                      message_start_time=header.start_ns, message_end_time=header.end_ns,
                      uncompressed_crc=header.crc, uncompressed_size=header.uncompressed_size)
        try:
            # Decompression only: the CRC is compared below, here, not left to the library.
            records, length = get_chunk_data_stream(chunk, validate_crc=False)
            data = records.read(length)
        except Exception as error:  # noqa: BLE001 - zstd/lz4 errors, a missing lz4
            raise ValueError(f'its {header.compression} data does not decompress '
                             f'({_describe(error)})') from None
        del chunk, records
    else:
        data = raw
    if len(data) != header.uncompressed_size:
        raise ValueError(f'it decompresses to {len(data)} bytes, not the '
                         f'{header.uncompressed_size} it states')
    # The check that makes a flipped byte inside a chunk's data a skipped chunk rather than
    # other data (MCAP specification, Chunk record: uncompressed_crc, 0 = not computed).
    if header.crc and zlib.crc32(data) != header.crc:
        raise ValueError('its CRC does not match its records')
    return data


def _chunk_contents(data, header):
    """Yield ``(opcode, body)`` of the records inside a chunk's uncompressed data.

    Raises ValueError for a record that overruns the chunk or a message logged outside the
    chunk's time range.
    """
    view = memoryview(data)
    position, end = 0, len(data)
    while position < end:
        if position + 9 > end:
            raise ValueError('a record inside it is cut off')
        opcode = data[position]
        length = int.from_bytes(data[position + 1:position + 9], 'little')
        if position + 9 + length > end:
            raise ValueError('a record inside it overruns it')
        body = view[position + 9:position + 9 + length]
        if opcode == OP_MESSAGE:
            if length < _MESSAGE_HEAD.size:
                raise ValueError('a message record inside it is too short')
            log_time = _MESSAGE_HEAD.unpack_from(body)[2]
            if not header.start_ns <= log_time <= header.end_ns:
                raise ValueError('it holds a message logged outside its time range')
        yield opcode, body
        position += 9 + length


class SalvagedChunk(NamedTuple):
    """A Chunk record found by :func:`survey_file`.

    Attributes
    ----------
    offset : int
        Byte offset of the record in the file.
    length : int
        Bytes of the whole record (opcode and length included).
    start_ns, end_ns : int
        Log times of its first and last message, as the record states them.
    counts : dict of int to int
        Messages per channel id (empty for a corrupt chunk).
    index_offsets : dict of int to int
        Channel id to the byte offset of the Message Index record that follows the chunk.
    has_crc : bool
        False if the record stores CRC 0 (not computed): its data could not be checked.
    compression : str
    compressed_size, uncompressed_size : int
    reason : str
        Why the chunk cannot be read ('' for an intact one).
    """

    offset: int
    length: int
    start_ns: int
    end_ns: int
    counts: dict
    index_offsets: dict
    has_crc: bool
    compression: str
    compressed_size: int
    uncompressed_size: int
    reason: str

    def corrupt(self, topics):
        """Return the chunk as a :class:`CorruptChunk` (``topics``: channel id to topic)."""
        named = tuple(sorted({topics[c] for c in self.index_offsets if c in topics}))
        return CorruptChunk(self.offset, self.start_ns, self.end_ns, named, self.reason)


class Gap(NamedTuple):
    """Bytes that hold no intact record, between two that do (the framing was broken).

    Attributes
    ----------
    offset, end : int
        The damaged bytes ``[offset, end)``; ``end`` is the offset of the next intact chunk.
    reason : str
        What was found at ``offset`` instead of a record.
    """

    offset: int
    end: int
    reason: str

    def describe(self):
        """Return ``'bytes a..b hold no intact record (...); reading went on at byte b'``."""
        return (f'bytes {self.offset}..{self.end} hold no intact record ({self.reason}); '
                f'reading went on at the chunk at byte {self.end}')


class Survey(NamedTuple):
    """What :func:`survey_file` found in an MCAP file (no message data is kept).

    Attributes
    ----------
    schemas : dict of int to mcap.records.Schema
        The data section's schemas (from intact records only).
    channels : dict of int to mcap.records.Channel
        The data section's channels (from intact records only).
    chunks : list of SalvagedChunk
        Every Chunk record found, intact or corrupt, in file order.
    loose : list of tuple
        ``(offset, length, channel_id, log_time_ns)`` of Message records outside chunks.
    gaps : list of Gap
        Stretches skipped to resynchronise on the next intact chunk.
    tail : str
        Why the end of the file was not read (a record cut off, bytes after the footer), or ''.
    tail_offset : int
        Where that end starts (the file's size if ``tail`` is '').
    footer : bool
        True if a Footer record followed by the closing magic was found.
    size : int
        The file's size.
    """

    schemas: dict
    channels: dict
    chunks: list
    loose: list
    gaps: list
    tail: str
    tail_offset: int
    footer: bool
    size: int

    @property
    def intact(self):
        """list of SalvagedChunk: the chunks that can be read."""
        return [c for c in self.chunks if not c.reason]


def _survey_chunk(stream, position, header):
    """Return ``(SalvagedChunk, schemas, channels)`` of the chunk record at ``position``."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Schema
    counts, schemas, channels = {}, {}, {}
    reason = ''
    try:
        data = _decode_chunk(stream, header)
        for opcode, body in _chunk_contents(data, header):
            if opcode == OP_MESSAGE:
                channel_id = _MESSAGE_HEAD.unpack_from(body)[0]
                counts[channel_id] = counts.get(channel_id, 0) + 1
            elif opcode == OP_SCHEMA:
                schema = Schema.read(ReadDataStream(io.BytesIO(body)))
                schemas[schema.id] = schema
            elif opcode == OP_CHANNEL:
                channel = Channel.read(ReadDataStream(io.BytesIO(body)))
                channels[channel.id] = channel
    except Exception as error:  # noqa: BLE001 - every failure of a chunk is corruption
        reason = _describe(error)
        counts, schemas, channels = {}, {}, {}
    chunk = SalvagedChunk(position, 9 + header.length, header.start_ns, header.end_ns, counts,
                          {}, bool(header.crc), header.compression, header.data_length,
                          header.uncompressed_size, reason)
    return chunk, schemas, channels


def _next_chunk(stream, start, size):
    """Return the offset of the first intact Chunk record at or after ``start``, or None.

    A candidate is any 0x06 byte whose following bytes parse as a self-consistent chunk
    header (:func:`_chunk_header`); it is taken if its data decompresses and matches its CRC.
    The file is read in blocks of ``_SCAN_BLOCK`` bytes.
    """
    block_start = start
    while block_start < size:
        stream.seek(block_start)
        block = stream.read(_SCAN_BLOCK + _CHUNK_HEAD_READ)
        if not block:
            return None
        limit = min(len(block), _SCAN_BLOCK)
        at = block.find(bytes([OP_CHUNK]), 0, limit)
        while at >= 0:
            header = _chunk_header(block[at:at + _CHUNK_HEAD_READ], block_start + at, size)
            if header is not None:
                try:
                    _decode_chunk(stream, header)
                    return block_start + at
                except ValueError:
                    pass
            at = block.find(bytes([OP_CHUNK]), at + 1, limit)
        block_start += limit
    return None


def survey_file(stream, size, start=None):
    """Walk an MCAP file record by record, resynchronising past damage.

    Every chunk is decompressed and checked against its CRC, one at a time (memory: about one
    chunk). A chunk whose record is framed correctly but whose data is corrupt is listed and
    skipped; where the framing itself is broken (an unknown opcode, a length that overruns the
    file, a chunk header whose fields disagree, a schema or channel that does not parse) the
    bytes are scanned for the next intact chunk (:func:`_next_chunk`) and the stretch is
    listed as a :class:`Gap`. Schemas and channels are taken from the data section only (the
    summary repeats them; it is checked by :func:`read_summary`).

    Parameters
    ----------
    stream : binary file
        Seekable.
    size : int
        The file's size in bytes.
    start : int, optional
        Where a record starts to walk from (default: after the magic, which is checked).

    Returns
    -------
    Survey

    Raises
    ------
    McapFileError
        If the file does not start with the MCAP magic.
    """
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Schema
    if start is None:
        stream.seek(0)
        if stream.read(len(MAGIC)) != MAGIC:
            raise McapFileError('not an MCAP file (no MCAP magic at its start)')
    schemas, channels, chunks, loose, gaps = {}, {}, [], [], []
    position = len(MAGIC) if start is None else start
    in_data, footer = True, False
    tail, tail_offset = '', size
    while position < size:
        stream.seek(position)
        head = stream.read(_CHUNK_HEAD_READ)
        problem = None
        opcode = head[0] if head else 0
        length = int.from_bytes(head[1:9], 'little') if len(head) >= 9 else 0
        if len(head) < 9:
            problem = 'a record cut off by the end of the file'
        elif opcode not in _KNOWN_OPCODES:
            problem = f'an unknown record type 0x{opcode:02x}'
        elif position + 9 + length > size:
            problem = f'a record of {length} bytes, more than the file holds after it'
        elif opcode == OP_CHUNK:
            header = _chunk_header(head, position, size)
            if header is None:
                problem = 'a chunk record whose fields disagree'
            else:
                chunk, found_schemas, found_channels = _survey_chunk(stream, position, header)
                chunks.append(chunk)
                if in_data:
                    schemas.update(found_schemas)
                    channels.update(found_channels)
        elif opcode in (OP_SCHEMA, OP_CHANNEL):
            if length > _MAX_DEFINITION_BYTES:
                problem = f'a schema or channel record of {length} bytes'
            else:
                stream.seek(position + 9)
                body = stream.read(length)
                try:
                    record = (Schema if opcode == OP_SCHEMA else Channel).read(
                        ReadDataStream(io.BytesIO(body)))
                except Exception as error:  # noqa: BLE001 - a broken record
                    problem = (f'a schema or channel record that does not parse '
                               f'({_describe(error)})')
                else:
                    if in_data:
                        (schemas if opcode == OP_SCHEMA else channels)[record.id] = record
        elif opcode == OP_MESSAGE:
            if length < _MESSAGE_HEAD.size or len(head) < 9 + _MESSAGE_HEAD.size:
                problem = 'a message record too short to be one'
            elif in_data:
                channel_id, _, log_time, _ = _MESSAGE_HEAD.unpack_from(head, 9)
                loose.append((position, 9 + length, channel_id, log_time))
        elif opcode == OP_MESSAGE_INDEX:
            if chunks and length >= 2 and len(head) >= 11:
                chunks[-1].index_offsets.setdefault(int.from_bytes(head[9:11], 'little'),
                                                    position)
        elif opcode == OP_DATA_END:
            in_data = False
        elif opcode == OP_FOOTER:
            stream.seek(position + 9 + length)
            if length == _FOOTER_BYTES - 9 and stream.read(len(MAGIC)) == MAGIC:
                footer = True
                position += 9 + length + len(MAGIC)
                if position < size:
                    tail, tail_offset = (f'{size - position} bytes after the footer, appended '
                                         f'to the file'), position
                break
            problem = 'a footer record without the closing magic'
        if problem is not None:
            found = _next_chunk(stream, position + 1, size)
            where = 'in the summary section' if not in_data else f'at byte {position}'
            if found is None:
                tail, tail_offset = f'{problem} {where}', position
                break
            gaps.append(Gap(position, found, f'{problem} {where}'))
            position = found
            continue
        position += 9 + length
    return Survey(schemas, channels, chunks, loose, gaps, tail, tail_offset, footer, size)


def summary_from_survey(survey):
    """Return an :class:`mcap.summary.Summary` rebuilt from a :class:`Survey`.

    What :func:`iter_messages` and :func:`message_times` need when a file's own summary is
    lost: a chunk index per chunk found (corrupt ones too, so reading names and skips them),
    the data section's schemas and channels, and statistics counted from the intact chunks.
    """
    from mcap.records import ChunkIndex, Statistics
    from mcap.summary import Summary
    summary = Summary()
    summary.schemas = dict(survey.schemas)
    summary.channels = dict(survey.channels)
    counts = {}
    for chunk in survey.chunks:
        offsets = dict(chunk.index_offsets)
        if not chunk.reason and set(offsets) != set(chunk.counts):
            offsets = {}      # an index not to be trusted: the chunk is read for any channel
        summary.chunk_indexes.append(ChunkIndex(
            message_start_time=chunk.start_ns, message_end_time=chunk.end_ns,
            chunk_start_offset=chunk.offset, chunk_length=chunk.length,
            message_index_offsets=offsets, message_index_length=0,
            compression=chunk.compression, compressed_size=chunk.compressed_size,
            uncompressed_size=chunk.uncompressed_size))
        for channel_id, n in chunk.counts.items():
            counts[channel_id] = counts.get(channel_id, 0) + n
    intact = [c for c in survey.intact if c.counts]
    summary.statistics = Statistics(
        message_count=sum(counts.values()), schema_count=len(summary.schemas),
        channel_count=len(summary.channels), attachment_count=0, metadata_count=0,
        chunk_count=len(survey.chunks), channel_message_counts=counts,
        message_start_time=min((c.start_ns for c in intact), default=0),
        message_end_time=max((c.end_ns for c in intact), default=0))
    return summary


def salvaged_messages(stream, survey):
    """Yield ``(channel_id, log_time_ns, data)`` of every intact message, in log-time order.

    Messages of equal log time come in file order. Chunks are read again one at a time as the
    merge reaches their start time, so memory holds about one chunk (more only where chunks'
    time ranges overlap).

    Raises
    ------
    McapFileError
        If a chunk that :func:`survey_file` found intact no longer is (the file changed).
    """
    heap = []
    for chunk in survey.intact:
        heapq.heappush(heap, (chunk.start_ns, 0, chunk.offset, 0, chunk))
    for offset, length, channel_id, log_time in survey.loose:
        heapq.heappush(heap, (log_time, 1, offset, 0, (offset, length, channel_id)))
    while heap:
        log_time, kind, offset, position, item = heapq.heappop(heap)
        if kind == 2:
            yield item
        elif kind == 1:
            stream.seek(item[0] + 9 + _MESSAGE_HEAD.size)
            yield item[2], log_time, stream.read(item[1] - 9 - _MESSAGE_HEAD.size)
        else:
            stream.seek(offset)
            header = _chunk_header(stream.read(_CHUNK_HEAD_READ), offset, survey.size)
            try:
                if header is None:
                    raise ValueError('its header changed')
                data = _decode_chunk(stream, header)
                records = [(_MESSAGE_HEAD.unpack_from(body), bytes(body[_MESSAGE_HEAD.size:]))
                           for opcode, body in _chunk_contents(data, header)
                           if opcode == OP_MESSAGE]
            except ValueError as error:
                raise McapFileError(f'the chunk at byte {offset} changed while it was read '
                                    f'({error})') from None
            del data
            for position, ((channel_id, _, time_ns, _), body) in enumerate(records):
                heapq.heappush(heap, (time_ns, 2, offset, position, (channel_id, time_ns, body)))
