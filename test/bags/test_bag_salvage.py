"""recover_bag past damage: every intact chunk back, what was skipped listed, exit status 3.

A bag of 14 chunks (zstd-compressed or not) is damaged in the ways a disk, a copy or a killed
recorder damages files: one flipped byte inside a chunk's data (a complete but corrupt chunk,
only its CRC tells), a broken record length or opcode (the framing lost: the walk must scan for
the next intact chunk), bytes inserted between chunks, bytes appended after the footer, the
summary cut off (a killed recording). Each time the recovered bag must hold exactly the
messages of the intact chunks, byte for byte, in log-time order, and the same messages as the
player's ``skip_corrupt`` reading where the bag is still readable.
"""

import os
import shutil

import numpy as np
import pytest

from helpers.tmpfs import small_tmpfs
from hmmapf_ros.bags.mcap_storage import StorageSettings
from hmmapf_ros.bags.reader import BagReader
from hmmapf_ros.bags.recording import BagRecorder
from hmmapf_ros.bags.salvage import recover_bag
from hmmapf_ros.cli import recover_bag as recover_cli
from hmmapf_ros.errors import BagError

T0_NS = 1_700_000_000 * 10**9
N_MESSAGES = 480       # 14 chunks of 4 KiB (asserted)
N_CHUNKS = 14


def _string_cdr(store, text):
    return store.serialize_cdr(store.types['std_msgs/msg/String'](data=text),
                               'std_msgs/msg/String')


def _write(path, compress):
    """Record a bag of two topics whose messages all differ; return what it holds."""
    from hmmapf_ros.bags.types import project_typestore
    store = project_typestore()
    rng = np.random.default_rng(7)
    expected = []
    settings = StorageSettings(chunk_bytes=4096, compress=compress, fsync=False)
    with BagRecorder(path, storage=settings) as bag:
        bag.add_topic('/words', 'std_msgs/msg/String')
        bag.add_topic('/numbers', 'std_msgs/msg/String')
        for k in range(N_MESSAGES):
            topic = '/words' if k % 3 else '/numbers'
            text = ''.join(rng.choice(list('abcdefghij'), size=int(rng.integers(20, 120))))
            data = bytes(_string_cdr(store, f'{k}:{text}'))
            stamp = T0_NS + k * 10_000_000
            bag.write(topic, stamp, data)
            expected.append((topic, 'std_msgs/msg/String', stamp, data))
    return expected


def _chunks(mcap_path):
    from mcap.reader import make_reader
    with open(mcap_path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    return sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)


@pytest.fixture(scope='module', params=[True, False], ids=['zstd', 'uncompressed'])
def recorded(request, tmp_path_factory):
    path = tmp_path_factory.mktemp('salvage') / 'bag'
    expected = _write(path, request.param)
    chunks = _chunks(next(path.glob('*.mcap')))
    assert len(chunks) == N_CHUNKS
    return path, expected, chunks, request.param


def _damaged(tmp_path, recorded, change, name='bag'):
    """Copy the recorded bag into tmp_path/name and apply ``change`` to its MCAP bytes."""
    path = recorded[0]
    copy = tmp_path / name
    shutil.copytree(path, copy)
    mcap = next(copy.glob('*.mcap'))
    mcap.write_bytes(bytes(change(bytearray(mcap.read_bytes()))))
    return copy


def _in_chunk(expected, chunk):
    return [m for m in expected if chunk.message_start_time <= m[2] <= chunk.message_end_time]


def _recovered(out):
    with BagReader(out) as reader:
        return [tuple(m) for m in reader.messages()]


def _flip_inside_data(data, chunk, expected, compressed):
    """Flip one byte inside a chunk's data: in a message's text where it is stored plainly."""
    if compressed:
        start = chunk.chunk_start_offset + 9 + 40 + len(chunk.compression)
        data[start + chunk.compressed_size // 2] ^= 0x01
        return data
    # The middle of the chunk's 5th message's CDR bytes: parsing cannot notice, only the CRC.
    message = _in_chunk(expected, chunk)[4][3]
    at = data.index(message, chunk.chunk_start_offset)
    assert at < chunk.chunk_start_offset + chunk.chunk_length
    data[at + len(message) // 2] ^= 0x01
    return data


@pytest.mark.parametrize('bad', [0, 3])
def test_a_complete_but_corrupt_chunk_is_skipped_and_every_other_one_recovered(
        tmp_path, recorded, bad, capsys):
    path, expected, chunks, compressed = recorded
    chunk = chunks[bad]
    damaged = _damaged(tmp_path, recorded,
                       lambda d: _flip_inside_data(d, chunk, expected, compressed))
    lost = _in_chunk(expected, chunk)
    kept = [m for m in expected if m not in lost]
    assert lost and len(kept) == N_MESSAGES - len(lost)

    recovery = recover_bag(damaged)
    assert _recovered(recovery.out) == kept
    assert recovery.counts == {'/numbers': sum(m[0] == '/numbers' for m in kept),
                               '/words': sum(m[0] == '/words' for m in kept)}
    assert len(recovery.skipped) == 1 and not recovery.complete
    assert recovery.skipped[0].startswith(f'the chunk at byte {chunk.chunk_start_offset} ')
    assert '/numbers, /words' in recovery.skipped[0]
    assert recovery.lost_bytes == chunk.chunk_length

    # The player's skip_corrupt reading of the damaged bag skips the same chunk.
    warnings = []
    with BagReader(damaged) as reader:
        assert [tuple(m) for m in reader.messages(on_corrupt=warnings.append)] == kept
    assert len(warnings) == 1 and f'chunk at byte {chunk.chunk_start_offset}' in warnings[0]

    status = recover_cli.main([str(damaged), '--out', str(tmp_path / 'again')])
    out, err = capsys.readouterr()
    assert status == recover_cli.EXIT_INCOMPLETE == 3
    assert f'recovered {len(kept)} messages' in out
    assert f'skipped: the chunk at byte {chunk.chunk_start_offset} ' in out
    assert 'some of the file was skipped' in err


def _cut_summary(data):
    """What a recorder killed after its last chunk leaves: the file up to its DataEnd record."""
    from mcap.reader import make_reader
    import io
    reader = make_reader(io.BytesIO(bytes(data)))
    summary = reader.get_summary()
    last = max(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    end = last.chunk_start_offset + last.chunk_length + last.message_index_length
    return data[:end]


@pytest.mark.parametrize('bad', [0, 3])
def test_an_unfinished_bag_with_a_corrupt_chunk_keeps_the_others(tmp_path, recorded, bad):
    """What a killed recorder leaves, one chunk corrupt. The first chunk also holds every
    topic's definition: the recorder writes a copy between chunks, so nothing else is lost."""
    path, expected, chunks, compressed = recorded
    chunk = chunks[bad]
    damaged = _damaged(tmp_path, recorded, lambda d: _cut_summary(
        _flip_inside_data(d, chunk, expected, compressed)))
    with pytest.raises(BagError, match='did not finish.*recover_bag'):
        BagReader(damaged).open()
    recovery = recover_bag(damaged)
    lost = _in_chunk(expected, chunk)
    assert _recovered(recovery.out) == [m for m in expected if m not in lost]
    assert len(recovery.skipped) == 1 and not recovery.tail
    assert recovery.skipped[0].startswith(f'the chunk at byte {chunk.chunk_start_offset} ')


def test_definitions_lost_with_a_corrupt_chunk_are_listed(tmp_path, capsys):
    """A writer that keeps definitions only inside chunks (the mcap library's own), no
    summary, first chunk corrupt: its messages cannot be typed; recover_bag says so, exit 3."""
    from mcap.writer import CompressionType, Writer
    from hmmapf_ros.bags.types import project_typestore
    store = project_typestore()
    path = tmp_path / 'plain.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream, chunk_size=2048, compression=CompressionType.NONE)
        writer.start(profile='ros2')
        schema = writer.register_schema('std_msgs/msg/String', 'ros2msg', b'string data')
        channel = writer.register_channel('/text', 'cdr', schema)
        for k in range(200):
            writer.add_message(channel, log_time=T0_NS + k, publish_time=T0_NS + k,
                               data=bytes(_string_cdr(store, f'message {k:04d}')))
        writer.finish()
    chunks = _chunks(path)
    data = bytearray(path.read_bytes())
    data[data.index(b'message 0003', chunks[0].chunk_start_offset) + 9] ^= 0x01
    path.write_bytes(bytes(_cut_summary(data)))
    assert recover_cli.main([str(path), '--out', str(tmp_path / 'out')]) == 3
    out = capsys.readouterr().out
    assert 'recovered 0 messages' in out
    first = chunks[0]
    n_other = sum(not first.message_start_time <= T0_NS + k <= first.message_end_time
                  for k in range(200))
    assert f'skipped: {n_other} messages of channel {channel}, whose definition was in a ' \
           f'skipped chunk' in out
    assert f'skipped: the chunk at byte {chunks[0].chunk_start_offset} ' in out


@pytest.mark.parametrize('field', ['length', 'opcode'])
def test_a_broken_record_header_is_passed_by_resynchronising_on_the_next_chunk(
        tmp_path, recorded, field):
    path, expected, chunks, _ = recorded
    chunk, following = chunks[3], chunks[4]

    def damage(data):
        if field == 'length':
            data[chunk.chunk_start_offset + 3] ^= 0x40     # + 2**30 bytes: overruns the file
        else:
            data[chunk.chunk_start_offset] = 0xEE
        return data

    recovery = recover_bag(_damaged(tmp_path, recorded, damage))
    lost = _in_chunk(expected, chunk)
    assert _recovered(recovery.out) == [m for m in expected if m not in lost]
    assert recovery.skipped == (
        f'bytes {chunk.chunk_start_offset}..{following.chunk_start_offset} hold no intact '
        f'record ({recovery.skipped[0].split("(", 1)[1].split(")")[0]}); reading went on at '
        f'the chunk at byte {following.chunk_start_offset}',)
    assert f'at byte {chunk.chunk_start_offset}' in recovery.skipped[0]


def test_bytes_inserted_between_chunks_are_skipped_and_nothing_is_lost(tmp_path, recorded):
    path, expected, chunks, _ = recorded
    at = chunks[6].chunk_start_offset
    junk = np.random.default_rng(11).integers(0, 256, size=1000, dtype=np.uint8).tobytes()
    recovery = recover_bag(_damaged(tmp_path, recorded, lambda d: d[:at] + junk + d[at:]))
    assert _recovered(recovery.out) == expected
    assert len(recovery.skipped) == 1
    assert recovery.skipped[0].startswith(f'bytes {at}..{at + 1000} hold no intact record')
    assert not recovery.complete


def test_bytes_appended_after_the_footer_lose_nothing(tmp_path, recorded, capsys):
    damaged = _damaged(tmp_path, recorded, lambda d: d + b'\x06junk after the end' * 50)
    assert recover_cli.main([str(damaged)]) == 0
    out = capsys.readouterr().out
    assert f'recovered {N_MESSAGES} messages' in out and 'skipped' not in out
    assert '950 bytes after the footer' in out
    assert _recovered(tmp_path / 'bag_recovered') == recorded[1]


def test_a_flipped_byte_anywhere_loses_at_most_the_chunk_it_is_in(tmp_path, recorded):
    """The invariant behind the cases above, at 60 seeded offsets of the whole file."""
    path, expected, chunks, _ = recorded
    original = next(path.glob('*.mcap')).read_bytes()
    offsets = np.random.default_rng(5).integers(0, len(original), size=60).tolist()
    copy = tmp_path / 'bag'
    shutil.copytree(path, copy)
    target = next(copy.glob('*.mcap'))
    for k, offset in enumerate(offsets):
        damaged = bytearray(original)
        damaged[offset] ^= 0x20
        target.write_bytes(bytes(damaged))
        try:
            recovery = recover_bag(copy, tmp_path / f'out{k}')
        except BagError as error:      # the magic at the start: not MCAP
            assert offset < 8 and 'not an MCAP file' in str(error), (offset, str(error))
            continue
        got = _recovered(recovery.out)
        inside = [c for c in chunks
                  if c.chunk_start_offset <= offset < c.chunk_start_offset + c.chunk_length]
        allowed = _in_chunk(expected, inside[0]) if inside else []
        assert set(got) <= set(expected), f'a flipped byte at {offset} was read as other data'
        assert got == [m for m in expected if m in got]
        assert set(expected) - set(got) <= set(allowed), offset
        shutil.rmtree(recovery.out)


def test_a_stale_partial_output_is_replaced_and_a_foreign_one_refused(tmp_path, recorded):
    path, expected, _, _ = recorded
    out = tmp_path / 'fixed'
    partial = tmp_path / 'fixed.partial'
    partial.mkdir()
    (partial / 'fixed.mcap').write_bytes(next(path.glob('*.mcap')).read_bytes()[:5000])
    recovery = recover_bag(path, out)            # what a killed run left is in no one's way
    assert recovery.out == out and not partial.exists()
    assert _recovered(out) == expected and recovery.complete
    foreign = tmp_path / 'other.partial'
    foreign.mkdir()
    (foreign / 'notes.txt').write_text('mine')
    with pytest.raises(BagError, match=r'other\.partial exists and is not a bag'):
        recover_bag(path, tmp_path / 'other')
    assert (foreign / 'notes.txt').read_text() == 'mine'
    assert not (tmp_path / 'other').exists()


@pytest.fixture
def small_disk(tmp_path):
    with small_tmpfs(tmp_path / 'small', '256k') as mount:
        yield mount


def test_a_full_disk_while_recovering_leaves_no_output_in_the_way(tmp_path, small_disk):
    import numpy as np
    path = tmp_path / 'big'
    rng = np.random.default_rng(3)
    with BagRecorder(path, storage=StorageSettings(compress=False, fsync=False)) as bag:
        bag.add_topic('/noise', 'std_msgs/msg/String')
        from hmmapf_ros.bags.types import project_typestore
        store = project_typestore()
        for k in range(40):
            text = ''.join(rng.choice(list('abcdefghij'), size=20_000))
            bag.write('/noise', T0_NS + k, _string_cdr(store, text))
    with pytest.raises(BagError, match='cannot write the recovered bag .*No space left'):
        recover_bag(path, small_disk / 'fixed')
    assert os.listdir(small_disk) == []


# -- readers: a bad summary or appended bytes fall back to the chunks ----------------------

def _summary_start(data):
    return int.from_bytes(data[-28:-20], 'little')      # Footer: summary_start, ..., magic


def _flip_in_summary(data):
    data[_summary_start(data) + 20] ^= 0x01
    return data


@pytest.mark.parametrize('damage', ['summary', 'appended'])
def test_a_bad_summary_or_appended_bytes_are_read_from_the_chunks_with_a_warning(
        tmp_path, recorded, damage):
    path, expected, _, _ = recorded
    change = _flip_in_summary if damage == 'summary' else (lambda d: d + b'\x00tail' * 9)
    damaged = _damaged(tmp_path, recorded, change)
    with BagReader(damaged) as reader:
        assert reader.message_count == N_MESSAGES
        assert [tuple(m) for m in reader.messages()] == expected
        assert reader.start_time_ns == expected[0][2] and reader.end_time_ns == expected[-1][2]
        assert reader.gaps(0.015) == []      # per-message times: the chunks' message indexes
        warnings = list(reader.warnings)
    assert len(warnings) == 1, warnings
    assert f'{N_CHUNKS} of {N_CHUNKS} intact' in warnings[0]
    assert f'recover_bag {damaged}` rebuilds its index' in warnings[0]
    assert ('corrupt summary' if damage == 'summary' else 'no MCAP footer') in warnings[0]
    recovery = recover_bag(damaged)
    assert recovery.complete and _recovered(recovery.out) == expected


def test_a_bad_summary_and_a_corrupt_chunk_skip_only_that_chunk(tmp_path, recorded):
    path, expected, chunks, compressed = recorded
    chunk = chunks[3]
    damaged = _damaged(tmp_path, recorded, lambda d: _flip_in_summary(
        _flip_inside_data(d, chunk, expected, compressed)))
    with pytest.raises(BagError, match=rf'the chunk at byte {chunk.chunk_start_offset} .*'
                                       r'/numbers, /words'):
        with BagReader(damaged) as reader:
            list(reader.messages())
    skipped = []
    with BagReader(damaged) as reader:
        got = [tuple(m) for m in reader.messages(on_corrupt=skipped.append)]
        assert f'{N_CHUNKS - 1} of {N_CHUNKS} intact' in reader.warnings[0]
    lost = _in_chunk(expected, chunk)
    assert got == [m for m in expected if m not in lost] and len(skipped) == 1


def test_one_warning_for_a_bag_whose_chunks_carry_no_crc(tmp_path, recorded):
    from helpers.bags import write_test_bag
    foreign = write_test_bag(tmp_path / 'rosbags_bag', n_frames=3)     # rosbags' own writer
    with BagReader(foreign.path) as reader:
        n_chunks = len(reader._summary.chunk_indexes)
        assert [w for w in reader.warnings if 'CRC' in w] == [
            f'bag {foreign.path}: {n_chunks} of {n_chunks} chunks carry no CRC (their writer '
            f'stored none, as rosbags\' own MCAP writer does): altered data in them cannot be '
            f'detected']
        assert len(list(reader.messages())) == len(foreign.messages)
    with BagReader(recorded[0]) as reader:
        assert reader.warnings == []
