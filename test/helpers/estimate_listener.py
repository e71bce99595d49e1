"""Records the tracker's estimates for the fault tests, one JSON line each, until killed.

    python estimate_listener.py OUT_FILE [NAMESPACE]

Subscribes ``<NAMESPACE>/hmmapf/estimate`` (reliable, depth 100) and appends
``{"stamp": ns, "status": code, "wall": monotonic s, "joints": [31 values or none],
"n_cameras": n}`` to OUT_FILE per estimate, flushed at once,
so a test can read it while the run goes on. Creates ``OUT_FILE.ready`` once a publisher of
the topic (the tracker) is discovered, so a test can start the input only when no estimate
will be missed. Exits 0 on SIGINT or SIGTERM.
"""

import json
from pathlib import Path
import signal
import sys
import time

import rclpy
from rclpy.qos import QoSProfile


def main(out_path, namespace=''):
    from hmmapf_ros.msg import PoseEstimate
    rclpy.init()
    node = rclpy.create_node('estimate_listener')
    out = open(out_path, 'a', buffering=1)

    def on_estimate(msg):
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        out.write(json.dumps({'stamp': stamp, 'status': int(msg.status),
                              'wall': time.monotonic(),
                              'joints': list(msg.joint_positions),
                              'n_cameras': int(msg.n_cameras)}) + '\n')

    topic = f'{namespace}/hmmapf/estimate'
    node.create_subscription(PoseEstimate, topic, on_estimate, QoSProfile(depth=100))
    ready = Path(f'{out_path}.ready')

    def check_matched():
        if not ready.exists() and node.count_publishers(topic) > 0:
            ready.touch()

    node.create_timer(0.1, check_matched)
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt))
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, Exception):  # noqa: BLE001 - the context shut down by a signal
        pass
    out.close()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(*sys.argv[1:3]))
