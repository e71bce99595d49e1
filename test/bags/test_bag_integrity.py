"""Integrity of the bags this package writes: chunk and summary CRCs, checked when reading.

A byte flipped anywhere in a bag's MCAP file must either be refused with a BagError or change
nothing that is read (a byte of an index the reader does not use, of padding, of the header's
library name); it must never be read as other data.
"""

import shutil

import pytest

from hmmapf_ros.bags.mcap_storage import StorageSettings
from hmmapf_ros.bags.reader import BagReader
from hmmapf_ros.bags.recording import BagRecorder
from hmmapf_ros.errors import BagError

T0_NS = 1_700_000_000 * 10**9


def _string_cdr(text):
    from hmmapf_ros.bags.types import project_typestore
    store = project_typestore()
    return store.serialize_cdr(store.types['std_msgs/msg/String'](data=text),
                               'std_msgs/msg/String')


def _write(path, rng, n_messages=240, chunk_bytes=4096):
    """Record a bag of two topics whose messages all differ; return what it holds."""
    expected = []
    with BagRecorder(path, storage=StorageSettings(chunk_bytes=chunk_bytes, fsync=False)) as bag:
        bag.add_topic('/words', 'std_msgs/msg/String')
        bag.add_topic('/numbers', 'std_msgs/msg/String')
        for k in range(n_messages):
            topic = '/words' if k % 3 else '/numbers'
            text = ''.join(rng.choice(list('abcdefghij'), size=int(rng.integers(20, 120))))
            data = _string_cdr(f'{k}:{text}')
            stamp = T0_NS + k * 10_000_000
            bag.write(topic, stamp, data)
            expected.append((topic, 'std_msgs/msg/String', stamp, data))
    return expected


def _read(path, on_corrupt=None):
    with BagReader(path) as reader:
        return [tuple(m) for m in reader.messages(on_corrupt=on_corrupt)]


def _chunks(mcap_path):
    from mcap.reader import make_reader
    with open(mcap_path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    return sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    import numpy as np
    path = tmp_path_factory.mktemp('integrity') / 'bag'
    return path, _write(path, np.random.default_rng(7))


def test_bags_written_here_carry_chunk_and_summary_crcs(recorded):
    path, expected = recorded
    mcap = next(path.glob('*.mcap'))
    chunks = _chunks(mcap)
    assert len(chunks) >= 5
    data = mcap.read_bytes()
    for chunk in chunks:
        start = chunk.chunk_start_offset + 9
        crc = int.from_bytes(data[start + 24:start + 28], 'little')
        assert crc != 0
    assert int.from_bytes(data[-12:-8], 'little') != 0      # the footer's summary CRC
    assert _read(path) == expected


def test_a_flipped_byte_anywhere_is_refused_or_changes_nothing(tmp_path, recorded, rng):
    path, expected = recorded
    mcap = next(path.glob('*.mcap'))
    original = mcap.read_bytes()
    chunks = _chunks(mcap)
    payload = [(c.chunk_start_offset + 9 + 40 + len(c.compression), c.compressed_size,
                c.chunk_start_offset) for c in chunks]
    offsets = sorted(set(rng.integers(0, len(original), size=300).tolist()) |
                     {start + size // 2 for start, size, _ in payload})
    refused = harmless = 0
    copy = tmp_path / 'bag'
    shutil.copytree(path, copy)
    target = copy / mcap.name
    for offset in offsets:
        damaged = bytearray(original)
        damaged[offset] ^= 0xFF
        target.write_bytes(bytes(damaged))
        try:
            got = _read(copy)
        except BagError as error:
            refused += 1
            inside = [chunk for start, size, chunk in payload if start <= offset < start + size]
            if inside:
                assert f'the chunk at byte {inside[0]} ' in str(error), (offset, str(error))
                assert 'log time' in str(error) and '/words' in str(error)
            continue
        assert got == expected, f'a flipped byte at {offset} was read as other data'
        harmless += 1
    assert refused > len(payload) and harmless + refused == len(offsets)


def test_a_corrupt_chunk_is_skipped_with_a_warning_when_asked(tmp_path, recorded):
    path, expected = recorded
    copy = tmp_path / 'bag'
    shutil.copytree(path, copy)
    mcap = next(copy.glob('*.mcap'))
    chunks = _chunks(mcap)
    bad = chunks[3]
    data = bytearray(mcap.read_bytes())
    data[bad.chunk_start_offset + bad.chunk_length - 5] ^= 0x55
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError, match=rf'the chunk at byte {bad.chunk_start_offset} '):
        _read(copy)
    warnings = []
    got = _read(copy, on_corrupt=warnings.append)
    lost = [m for m in expected if bad.message_start_time <= m[2] <= bad.message_end_time]
    assert lost and got == [m for m in expected if m not in lost]
    assert len(warnings) == 1 and f'chunk at byte {bad.chunk_start_offset}' in warnings[0]
    assert warnings[0].endswith('skipped') and 's after the start' in warnings[0]
