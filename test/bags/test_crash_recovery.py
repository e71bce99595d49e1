"""A recording killed at any moment loses at most its flush period: SIGKILL, then recover_bag.

A real process records (test/helpers/crash_writer.py) and is killed with SIGKILL at seeded
random moments. The bag it leaves is refused by BagReader with a pointer to recover_bag; the
recovered bag holds, in order and without a hole, every message written more than the flush
period (plus slack for a loaded machine) before the kill.
"""

import os
import signal
import subprocess
import sys
import time

import pytest

from helpers.paths import REPO
from hmmapf_ros.bags.reader import BagReader
from hmmapf_ros.bags.salvage import recover_bag
from hmmapf_ros.cli import recover_bag as recover_cli
from hmmapf_ros.errors import BagError

FLUSH_PERIOD_S = 0.3
# The writer checks its flush on every write (every ~5 ms); the rest is scheduling on a busy
# 2-core machine.
SLACK_S = 0.4


def _record_and_kill(tmp_path, run_for_s):
    bag, log = tmp_path / 'bag', tmp_path / 'written.txt'
    process = subprocess.Popen(
        [sys.executable, '-P', str(REPO / 'test' / 'helpers' / 'crash_writer.py'), str(bag),
         str(log), str(FLUSH_PERIOD_S)], stdout=subprocess.PIPE, text=True)
    try:
        assert process.stdout.readline().strip() == 'started'
        time.sleep(run_for_s)
        killed_ns = time.monotonic_ns()
        os.kill(process.pid, signal.SIGKILL)
    finally:
        process.kill()
        process.wait(timeout=10)
        process.stdout.close()
    written = [tuple(map(int, line.split())) for line in log.read_text().splitlines()
               if len(line.split()) == 2]
    return bag, written, killed_ns


@pytest.mark.parametrize('attempt', range(4))
def test_a_killed_recording_keeps_everything_older_than_its_flush_period(tmp_path, rng,
                                                                          attempt):
    bag, written, killed_ns = _record_and_kill(tmp_path, float(rng.uniform(0.4, 2.5)))
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(BagError, match=r'did not finish.*recover_bag'):
        BagReader(bag).open()
    recovery = recover_bag(bag)
    assert recovery.out == tmp_path / 'bag_recovered'
    with BagReader(recovery.out) as reader:
        messages = list(reader.messages())
        values = [int(reader.deserialize(m).data.rstrip('x')) for m in messages]
    assert values == list(range(len(values)))          # in order, no hole
    times = [m.log_time_ns for m in messages]
    assert times == sorted(times)
    must_have = [k for k, at_ns in written if at_ns < killed_ns - (FLUSH_PERIOD_S + SLACK_S) * 1e9]
    assert len(values) >= len(must_have), (len(values), len(must_have), len(written))
    assert recovery.counts == {'/count': len(values)}
    assert 'recovered' in recovery.describe()


def test_recover_bag_cli_refuses_what_it_cannot_do(tmp_path, capsys):
    assert recover_cli.main([str(tmp_path / 'nothing')]) == 1
    assert 'no such bag' in capsys.readouterr().err
    (tmp_path / 'not_mcap.mcap').write_bytes(b'hello there, not a bag' * 4)
    assert recover_cli.main([str(tmp_path / 'not_mcap.mcap')]) == 1
    assert 'not an MCAP file' in capsys.readouterr().err


def test_recover_bag_cli_writes_beside_and_never_over(tmp_path, capsys):
    bag, written, _ = _record_and_kill(tmp_path, 0.8)
    assert recover_cli.main([str(bag), '--out', str(tmp_path / 'fixed')]) == 0
    out = capsys.readouterr().out
    assert f'into {tmp_path / "fixed"}: /count' in out and 'skipped' not in out
    assert sorted(p.name for p in (tmp_path / 'fixed').iterdir()) == ['fixed.mcap',
                                                                      'metadata.yaml']
    assert not (tmp_path / 'fixed.partial').exists()
    assert recover_cli.main([str(bag), '--out', str(tmp_path / 'fixed')]) == 1
    assert 'exists already' in capsys.readouterr().err
    from rosbags.rosbag2 import Reader
    with Reader(tmp_path / 'fixed') as reader:      # a complete bag for other tools too
        assert reader.message_count == len(list(reader.messages())) > 0


def test_a_recording_killed_before_its_first_chunk_recovers_as_an_empty_bag(tmp_path):
    import shutil
    from hmmapf_ros.bags.recording import BagRecorder
    with BagRecorder(tmp_path / 'live') as bag:
        bag.add_topic('/count', 'std_msgs/msg/String')
        shutil.copytree(tmp_path / 'live', tmp_path / 'killed')    # what SIGKILL leaves now
    with pytest.raises(BagError, match='did not finish'):
        BagReader(tmp_path / 'killed').open()
    recovery = recover_bag(tmp_path / 'killed')
    assert recovery.counts == {}
    with BagReader(recovery.out) as reader:
        assert reader.message_count == 0
