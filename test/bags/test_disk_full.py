"""A full disk while recording: one clear error, complete chunks kept, a warning before.

The bag is recorded into a real 512 KiB tmpfs (root only, as in the CI container; skipped
elsewhere) until the disk is full. The error must be one line (no chained OSError) that names
the bag and the exact number of messages in its complete chunks and points to recover_bag,
which must then give back exactly that many messages, the first ones written; the low-space
warning must come before the failure.
"""

import re

import numpy as np
import pytest

from helpers.tmpfs import small_tmpfs
from hmmapf_ros.bags.mcap_storage import StorageSettings
from hmmapf_ros.bags.reader import BagReader
from hmmapf_ros.bags.recording import BagRecorder
from hmmapf_ros.bags.salvage import recover_bag
from hmmapf_ros.errors import BagError

T0_NS = 1_700_000_000 * 10**9


def _texts(rng, n, size):
    from hmmapf_ros.bags.types import project_typestore
    store = project_typestore()
    for _ in range(n):
        text = ''.join(rng.choice(list('abcdefghijklmnop'), size=size))
        yield bytes(store.serialize_cdr(store.types['std_msgs/msg/String'](data=text),
                                        'std_msgs/msg/String'))


@pytest.mark.parametrize('compress', [False, True], ids=['uncompressed', 'zstd'])
def test_a_full_disk_ends_the_recording_with_one_line_and_keeps_its_complete_chunks(
        tmp_path, rng, compress):
    events = []
    with small_tmpfs(tmp_path / 'disk', '512k') as disk:
        bag = BagRecorder(disk / 'bag', storage=StorageSettings(
            chunk_bytes=16 << 10, compress=compress, fsync=False, low_space_bytes=200 << 10),
            on_warning=lambda line: events.append(('warning', line)))
        bag.open()
        bag.add_topic('/text', 'std_msgs/msg/String')
        written = []
        with pytest.raises(BagError) as caught:
            for data in _texts(rng, 2000, 1500):    # 3 MB: more than the disk holds
                bag.write('/text', T0_NS + len(written) * 1000, data)
                written.append(data)
        events.append(('error', str(caught.value)))
        assert caught.value.__cause__ is None and caught.value.__suppress_context__
        assert not bag.is_open and bag.failure == str(caught.value)
        bag.close()                                 # harmless now: nothing written again
        path = re.escape(str(disk / 'bag'))
        found = re.fullmatch(rf'disk full at {path}; (\d+) messages in complete chunks; run '
                             rf'recover_bag {path} \(python -m hmmapf_ros.cli.recover_bag\) '
                             rf'to complete the bag', str(caught.value))
        assert found, str(caught.value)
        n = int(found.group(1))
        assert 0 < n < len(written)
        with pytest.raises(BagError, match='not being recorded .disk full at'):
            bag.write('/text', T0_NS, written[0])
        recovery = recover_bag(disk / 'bag', tmp_path / 'recovered')
    with BagReader(recovery.out) as reader:
        assert [m.data for m in reader.messages()] == written[:n]
    kinds = [kind for kind, _ in events]
    assert kinds[0] == 'warning' and kinds[-1] == 'error' and kinds.count('error') == 1
    first = events[0][1]
    assert first.startswith(f'bag {disk / "bag"}: only ') and 'KiB left on its file' in first
    assert int(first.split('only ')[1].split(' KiB')[0]) < 200
    assert kinds.count('warning') >= 2          # again when the free space halved


def test_low_space_warning_settings():
    from hmmapf_ros.errors import ConfigError
    assert StorageSettings().low_space_bytes == 1 << 30
    with pytest.raises(ConfigError, match='low_space_bytes must be an integer >= 0'):
        StorageSettings(low_space_bytes=-1)
