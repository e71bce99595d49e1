"""Recovering a bag whose recording did not finish or whose file is damaged (``recover_bag``).

A recorder killed by SIGKILL, a power cut or a full disk leaves a bag directory without
``metadata.yaml`` and an MCAP file without summary or footer; a damaged disk or copy leaves
flipped bytes or bytes appended. :func:`recover_bag` walks that file record by record
(:func:`hmmapf_ros.bags.mcap_file.survey_file`): a chunk whose record is framed correctly but
whose data fails its CRC is skipped and listed, and where the framing itself is broken the walk
scans forward to the next self-consistent chunk (opcode and length that parse, header fields
that agree, a CRC that matches) and goes on from there. It then writes every message of every
intact chunk as a new, complete bag, in log-time order, with each topic's type definition and
QoS as recorded, reading the chunks a second time one at a time (memory: about one chunk, not
the bag). The new bag is written as ``<out>.partial`` and renamed to ``<out>`` once it is
complete, so an interrupted run leaves nothing in the way of the next one (which removes the
stale ``.partial``). The original is left as it is. With the recorder's default flush period
(:class:`hmmapf_ros.bags.mcap_storage.StorageSettings`) every message received more than about
1 s before a crash is recovered.
"""

import os
from pathlib import Path
import shutil
from typing import NamedTuple

from hmmapf_ros.errors import BagError

PARTIAL_SUFFIX = '.partial'


class Recovery(NamedTuple):
    """What :func:`recover_bag` wrote.

    Attributes
    ----------
    out : pathlib.Path
        The new bag directory.
    counts : dict of str to int
        Messages recovered per topic.
    first_ns, last_ns : int
        Log times of the first and last recovered message (0 if none).
    skipped : tuple of str
        One line per thing skipped: a corrupt chunk (byte offset, log-time range, topics,
        reason), a stretch of bytes without an intact record, messages whose channel's
        definition was lost.
    tail : str
        Why the end of the file was not read ('' if it was): a record cut off where a killed
        recording stopped, or bytes appended after the footer.
    lost_bytes : int
        Bytes of the file in skipped chunks and stretches and in the unread end.
    """

    out: Path
    counts: dict
    first_ns: int
    last_ns: int
    skipped: tuple
    tail: str
    lost_bytes: int

    @property
    def complete(self):
        """bool: True if messages were recovered and nothing was skipped (an unread end is
        what a killed recording leaves, not a skip)."""
        return bool(sum(self.counts.values())) and not self.skipped

    def describe(self):
        """Return a short multi-line report."""
        n = sum(self.counts.values())
        lines = [f'recovered {n} messages into {self.out}: ' +
                 (', '.join(f'{t} {c}' for t, c in self.counts.items()) or 'none')]
        if n:
            lines.append(f'log time {self.first_ns} .. {self.last_ns} ns '
                         f'({(self.last_ns - self.first_ns) * 1e-9:.3f} s)')
        lines.extend(f'skipped: {line}' for line in self.skipped)
        if self.tail:
            lines.append(f'not read: {self.tail}')
        if self.lost_bytes:
            lines.append(f'{self.lost_bytes} bytes of the file were not recovered')
        return '\n'.join(lines)


def _mcap_file(path):
    path = Path(path)
    if path.is_dir():
        files = sorted(path.glob('*.mcap'))
        if len(files) != 1:
            raise BagError(f'bag {path}: not a rosbag2 MCAP bag directory ({len(files)} .mcap '
                           f'files instead of one)')
        return files[0]
    if path.suffix != '.mcap' or not path.is_file():
        raise BagError(f'bag {path}: no such bag directory or .mcap file')
    return path


def _recorded_qos(channel):
    from rosbags.rosbag2.metadata import parse_qos
    text = channel.metadata.get('offered_qos_profiles', '')
    try:
        return parse_qos(text) if text else []
    except Exception:  # noqa: BLE001 - unreadable QoS: recorded without it
        return []


def _clear_stale_partial(partial):
    """Remove what an interrupted run left at ``partial`` (only a bag directory of ours)."""
    if not os.path.lexists(partial):
        return
    entries = list(partial.iterdir()) if partial.is_dir() and not partial.is_symlink() else None
    if entries is None or any(not e.is_file() or not (e.name == 'metadata.yaml' or
                                                      e.suffix == '.mcap') for e in entries):
        raise BagError(f'cannot write the recovered bag: {partial} exists and is not a bag '
                       f'left by an interrupted recover_bag')
    shutil.rmtree(partial)


def _survey(source, path):
    from hmmapf_ros.bags.mcap_file import McapFileError, read_summary, survey_file
    try:
        with open(source, 'rb') as stream:
            size = os.fstat(stream.fileno()).st_size
            survey = survey_file(stream, size)
            used = {c for chunk in survey.intact for c in chunk.counts} | {
                item[2] for item in survey.loose}
            missing = used - set(survey.channels)
            if missing:
                # Their definitions were in a skipped chunk: the summary repeats them, where it
                # is intact (its CRC checked).
                try:
                    summary = read_summary(stream, size)
                except McapFileError:
                    summary = None
                if summary is not None:
                    for channel_id in missing & set(summary.channels):
                        channel = summary.channels[channel_id]
                        survey.channels[channel_id] = channel
                        if channel.schema_id in summary.schemas:
                            survey.schemas.setdefault(channel.schema_id,
                                                      summary.schemas[channel.schema_id])
    except McapFileError as error:
        raise BagError(f'bag {path}: cannot be recovered, {error}') from None
    except OSError as error:
        raise BagError(f'bag {path}: cannot be read ({error.strerror})') from None
    return survey


def recover_bag(path, out=None):
    """Write every intact message of an unfinished or damaged bag as a new bag.

    Parameters
    ----------
    path : str or os.PathLike
        The bag directory (or its ``.mcap`` file).
    out : str or os.PathLike, optional
        The bag directory to create (must not exist); default ``<bag>_recovered`` beside it.
        It is written as ``<out>.partial`` and renamed when complete.

    Returns
    -------
    Recovery
        What was recovered and what was skipped (:attr:`Recovery.complete` is False if a
        chunk or a stretch of bytes was skipped or nothing was found).

    Raises
    ------
    BagError
        If the path is not an MCAP bag, the output exists or cannot be created, or a recorded
        type's definition is missing and unknown here.
    """
    from rosbags.typesys import get_typestore, Stores
    from hmmapf_ros.bags.mcap_file import McapFileError, salvaged_messages
    from hmmapf_ros.bags.reader import _dependency_closure, _local_typestore, \
        _types_from_definition
    from hmmapf_ros.bags.recording import check_output_path
    from hmmapf_ros.bags.mcap_storage import rosbag2_writer, StorageSettings
    source = _mcap_file(path)
    bag_dir = Path(path) if Path(path).is_dir() else source.parent
    out = Path(out) if out is not None else bag_dir.with_name(bag_dir.name + '_recovered')
    check_output_path(out)
    partial = out.with_name(out.name + PARTIAL_SUFFIX)
    _clear_stale_partial(partial)
    check_output_path(partial)
    survey = _survey(source, path)

    types, names = {}, {}
    for channel_id, channel in survey.channels.items():
        schema = survey.schemas.get(channel.schema_id)
        if schema is None or not schema.name:
            continue
        names[channel_id] = schema.name
        if schema.encoding in ('ros2msg', 'ros2idl') and schema.data and \
                schema.name not in types:
            try:
                types.update(_types_from_definition(schema.encoding, schema.data.decode(),
                                                    schema.name))
            except Exception:  # noqa: BLE001 - fall back to the installed definition
                pass
    local = _local_typestore()
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    missing = sorted(set(names.values()) - set(store.fielddefs))
    unknown = [n for n in missing if n not in local.fielddefs]
    if unknown:
        raise BagError(f'bag {path}: cannot be recovered, no definition of {", ".join(unknown)}')
    store.register({n: local.fielddefs[n] for n in _dependency_closure(local.fielddefs, missing)
                    if n not in store.fielddefs})

    found = {}
    for chunk in survey.intact:
        for channel_id, n in chunk.counts.items():
            found[channel_id] = found.get(channel_id, 0) + n
    for item in survey.loose:
        found[item[2]] = found.get(item[2], 0) + 1
    topics = {c: survey.channels[c].topic for c in survey.channels}
    origin = min((c.start_ns for c in survey.chunks), default=None)
    skipped = []
    for chunk in survey.chunks:
        if chunk.reason:
            skipped.append(chunk.corrupt(topics).describe(origin))
    skipped.extend(gap.describe() for gap in survey.gaps)
    orphans = {c: n for c, n in found.items() if c not in names}
    skipped.extend(f'{n} messages of channel {c}, whose definition was in a skipped chunk'
                   for c, n in sorted(orphans.items()))
    lost_bytes = sum(c.length for c in survey.chunks if c.reason) + sum(
        g.end - g.offset for g in survey.gaps) + (survey.size - survey.tail_offset)

    # One fsync of the whole file before the rename instead of one a chunk.
    writer = rosbag2_writer(partial, StorageSettings(flush_period_s=0.0, fsync=False),
                            file_stem=out.name)
    counts = {}
    first_ns = last_ns = 0
    try:
        writer.open()
        connections = {}
        for channel_id in sorted(c for c in found if c in names):
            channel = survey.channels[channel_id]
            connections[channel_id] = writer.add_connection(
                channel.topic, names[channel_id], typestore=store,
                offered_qos_profiles=_recorded_qos(channel))
            counts.setdefault(channel.topic, 0)
        with open(source, 'rb') as stream:
            for channel_id, log_time, data in salvaged_messages(stream, survey):
                connection = connections.get(channel_id)
                if connection is None:
                    continue
                writer.write(connection, log_time, data)
                counts[connection.topic] += 1
                first_ns = first_ns or log_time
                last_ns = log_time
        writer.close()
        for path in (partial / f'{out.name}.mcap', partial / 'metadata.yaml'):
            with open(path, 'rb') as written:
                os.fsync(written.fileno())
        os.rename(partial, out)
    except BaseException as error:
        if getattr(writer, 'storage', None) is not None:
            writer.storage.discard()
        shutil.rmtree(partial, ignore_errors=True)
        if isinstance(error, BagError) or not isinstance(error, Exception):
            raise
        if isinstance(error, McapFileError):
            raise BagError(f'bag {path}: cannot be recovered, {error}') from None
        text = error.strerror if isinstance(error, OSError) and error.strerror else error
        raise BagError(f'cannot write the recovered bag {out}: {text}') from None
    return Recovery(out, counts, first_ns, last_ns, tuple(skipped), survey.tail, lost_bytes)
