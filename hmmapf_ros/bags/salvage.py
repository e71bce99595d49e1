"""Recovering a bag whose recording did not finish (``recover_bag``, the library side).

A recorder killed by SIGKILL, a power cut or a full disk leaves a bag directory without
``metadata.yaml`` and an MCAP file without summary or footer. :func:`recover_bag` reads that file
record by record (:func:`hmmapf_ros.bags.mcap_file.salvage_records`: every complete chunk whose
CRC holds) and writes what it finds as a new, complete bag, in log-time order, with each
topic's type definition and QoS as recorded. The original is left as it is. With the recorder's
default flush period (:class:`hmmapf_ros.bags.mcap_storage.StorageSettings`) every message
received more than about 1 s before the crash is recovered.
"""

from pathlib import Path
from typing import NamedTuple

from hmmapf_ros.errors import BagError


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
    lost_bytes : int
        Bytes of the file after its last intact record (what could not be read).
    stopped : str
        Why reading stopped.
    """

    out: Path
    counts: dict
    first_ns: int
    last_ns: int
    lost_bytes: int
    stopped: str

    def describe(self):
        """Return a short multi-line report."""
        n = sum(self.counts.values())
        lines = [f'recovered {n} messages into {self.out}: ' +
                 (', '.join(f'{t} {c}' for t, c in self.counts.items()) or 'none')]
        if n:
            lines.append(f'log time {self.first_ns} .. {self.last_ns} ns '
                         f'({(self.last_ns - self.first_ns) * 1e-9:.3f} s)')
        lines.append(f'reading stopped at {self.stopped}; {self.lost_bytes} bytes after it '
                     f'were not recovered')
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


def recover_bag(path, out=None):
    """Write the readable part of an unfinished bag as a new bag.

    Parameters
    ----------
    path : str or os.PathLike
        The bag directory (or its ``.mcap`` file).
    out : str or os.PathLike, optional
        The bag directory to create (must not exist); default ``<bag>_recovered`` beside it.

    Returns
    -------
    Recovery

    Raises
    ------
    BagError
        If the path is not an MCAP bag, the output exists or cannot be created, or a recorded
        type's definition is missing and unknown here.
    """
    from rosbags.typesys import get_typestore, Stores
    from hmmapf_ros.bags.mcap_file import McapFileError, salvage_records
    from hmmapf_ros.bags.reader import _dependency_closure, _local_typestore, \
        _types_from_definition
    from hmmapf_ros.bags.recording import check_output_path
    from hmmapf_ros.bags.mcap_storage import rosbag2_writer, StorageSettings
    source = _mcap_file(path)
    bag_dir = Path(path) if Path(path).is_dir() else source.parent
    out = Path(out) if out is not None else bag_dir.with_name(bag_dir.name + '_recovered')
    check_output_path(out)
    try:
        with open(source, 'rb') as stream:
            found = salvage_records(stream, source.stat().st_size)
    except McapFileError as error:
        raise BagError(f'bag {path}: cannot be recovered, {error}') from None
    except OSError as error:
        raise BagError(f'bag {path}: cannot be read ({error.strerror})') from None

    types, names = {}, {}
    for channel_id, channel in found.channels.items():
        schema = found.schemas.get(channel.schema_id)
        if schema is None:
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

    messages = sorted((m for m in found.messages if m.channel_id in names),
                      key=lambda m: m.log_time)
    present = {m.channel_id for m in messages}
    used = [c for c in found.channels if c in present]
    writer = rosbag2_writer(out, StorageSettings(flush_period_s=0.0))
    counts = {}
    try:
        writer.open()
        connections = {}
        for channel_id in used:
            channel = found.channels[channel_id]
            connections[channel_id] = writer.add_connection(
                channel.topic, names[channel_id], typestore=store,
                offered_qos_profiles=_recorded_qos(channel))
            counts.setdefault(channel.topic, 0)
        for message in messages:
            writer.write(connections[message.channel_id], message.log_time, message.data)
            topic = found.channels[message.channel_id].topic
            counts[topic] += 1
        writer.close()
    except BagError:
        raise
    except Exception as error:  # noqa: BLE001 - WriterError, OSError: name the output
        raise BagError(f'cannot write the recovered bag {out}: {error}') from None
    return Recovery(out, counts, messages[0].log_time if messages else 0,
                    messages[-1].log_time if messages else 0, found.size - found.good_bytes,
                    found.stopped)
