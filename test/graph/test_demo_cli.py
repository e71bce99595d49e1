"""The demo command end to end on a tiny configuration: exit 0, summary, pictures, reuse."""

import re
import subprocess

import cv2
import pytest

from helpers.ros import PYTHON, require_built_package

pytestmark = pytest.mark.ros
TINY = ['--frames', '12', '--background-frames', '16', '--rate', '0.3']


def _demo(*args, timeout=180):
    # -P: the colcon install (with hmmapf_ros.msg) is the package that runs, as in demo.sh.
    return subprocess.run([PYTHON, '-P', '-m', 'hmmapf_ros.cli.demo', *args],
                          capture_output=True, text=True, timeout=timeout)


def test_demo_runs_end_to_end_and_reuses_its_bag(tmp_path):
    require_built_package()
    out = tmp_path / 'demo'
    result = _demo(*TINY, '--out', str(out))
    assert result.returncode == 0, result.stdout + result.stderr
    text = result.stdout
    assert 'rendering the demo bag' in text
    assert '=== hmmapf_ros demo summary ===' in text
    processed = re.search(r'frames processed\s+(\d+) of (\d+) sets played', text)
    assert processed, text
    assert int(processed.group(2)) == 28
    assert 0 < int(processed.group(1)) <= 28
    for label in ('replay rate        0.3', 'processing rate', 'latency            median',
                  'dropped sets', 'error vs truth     mean', 'initialisation ground truth'):
        assert label in text, text
    overlay = out / 'run' / 'overlay.png'
    plot = out / 'run' / 'error_over_time.png'
    assert str(overlay) in text and str(plot) in text
    grid = cv2.imread(str(overlay))
    assert grid is not None and grid.shape[1] == 2 * 320      # 2 cameras, tiles at half size
    assert cv2.imread(str(plot)) is not None
    assert (out / 'run' / 'summary.txt').read_text().strip() in text
    bags = sorted(p for p in out.glob('dataset_07_01_*') if p.is_dir())
    assert len(bags) == 1
    # The finished bag's file carries the bag's name, and nothing of the staging is left.
    assert [p.name for p in bags[0].glob('*.mcap')] == [f'{bags[0].name}.mcap']
    assert sorted(p.name for p in out.iterdir() if p.name.startswith('.')) == []

    # The same configuration again: the bag is reused, not rendered.
    again = _demo(*TINY, '--out', str(out), '--init', 'auto', '--filter', 'apf')
    assert again.returncode == 0, again.stdout + again.stderr
    assert 'reusing' in again.stdout and 'rendering' not in again.stdout
    assert f'replacing {out / "run"} (the outputs of the previous demo run)' in again.stdout
    assert 'filter apf, initialisation automatic' in again.stdout
    assert sorted(p for p in out.glob('dataset_07_01_*') if p.is_dir()) == bags


def test_demo_fails_clearly(tmp_path):
    require_built_package()
    bad = _demo('--rate', '0', '--out', str(tmp_path / 'x'))
    assert bad.returncode == 2 and '--rate must be in' in bad.stderr
    missing = _demo('--trial', '99_99', '--frames', '5', '--out', str(tmp_path / 'y'))
    assert missing.returncode == 1
    assert "unknown trial '99_99'" in missing.stderr
    assert 'rendering the demo bag failed' in missing.stderr
    assert 'Traceback' not in missing.stderr
    assert not list((tmp_path / 'y').glob('dataset_*'))


def _children(pid):
    """Return the pids of the live child processes of ``pid``."""
    from pathlib import Path
    children = []
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != 'Z':
                children.append(int(entry.name))
    return children


def _alive(pid):
    from pathlib import Path
    try:
        return (Path('/proc') / str(pid) / 'stat').read_text().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


def test_sigint_stops_the_demo_and_every_process_it_started(tmp_path):
    import os
    import signal
    import time
    require_built_package()
    out = tmp_path / 'demo_int'
    log = tmp_path / 'demo.log'
    with open(log, 'w') as handle:
        demo = subprocess.Popen([PYTHON, '-P', '-m', 'hmmapf_ros.cli.demo', *TINY,
                                 '--rate', '0.05', '--out', str(out)],
                                stdout=handle, stderr=subprocess.STDOUT)
    nodes = []
    try:
        deadline = time.monotonic() + 90
        while 'playing' not in log.read_text() and time.monotonic() < deadline:
            assert demo.poll() is None, log.read_text()
            time.sleep(0.2)
        time.sleep(1.0)
        nodes = _children(demo.pid)
        assert len(nodes) == 3, log.read_text()     # recorder, tracker, player
        demo.send_signal(signal.SIGINT)
        status = demo.wait(timeout=60)
    finally:
        if demo.poll() is None:
            demo.kill()
            demo.wait()
        leftovers = [pid for pid in nodes if _alive(pid)]
        for pid in leftovers:
            os.kill(pid, signal.SIGKILL)
    text = log.read_text()
    assert status == 1, text
    assert 'interrupted; every process it started has been stopped' in text
    assert leftovers == [], text
