"""MarkerSet between two processes over real DDS (Fast DDS) on loopback."""

import json
import signal
import subprocess

import numpy as np
import pytest

from helpers.ros import isolated_ros_env, PYTHON, require_built_package
from helpers.paths import HELPERS

pytestmark = pytest.mark.ros
SCRIPT = HELPERS / 'marker_pubsub.py'


def test_marker_set_arrives_intact_between_processes():
    require_built_package()
    import sys
    sys.path.insert(0, str(SCRIPT.parent))
    from marker_pubsub import expected_message_fields

    env = isolated_ros_env()
    seed = 1234
    publisher = subprocess.Popen([PYTHON, str(SCRIPT), 'publish', str(seed)], env=env,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        result = subprocess.run([PYTHON, str(SCRIPT), 'subscribe', '3', '30'], env=env,
                                capture_output=True, text=True, timeout=60)
    finally:
        publisher.send_signal(signal.SIGINT)  # rclpy shuts down cleanly: no stale SHM segments
        try:
            publisher.wait(timeout=10)
        except subprocess.TimeoutExpired:
            publisher.kill()
            publisher.wait()
    assert result.returncode == 0, result.stderr
    messages = [json.loads(line) for line in result.stdout.splitlines()]
    assert len(messages) == 3
    stamps = [m['stamp'][0] for m in messages]
    assert stamps == sorted(stamps) and len(set(stamps)) == 3
    for message in messages:
        index = message['stamp'][0] - 1_700_000_000
        names, positions, stamp = expected_message_fields(seed, index)
        assert message['frame_id'] == 'world'
        assert message['stamp'] == list(stamp)
        assert message['names'] == names
        # float64 over CDR is exact
        np.testing.assert_array_equal(np.array(message['positions']), positions)
