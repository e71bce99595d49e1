"""A MarkerSet publisher or subscriber process for the DDS round-trip test.

    python marker_pubsub.py publish SEED     publishes the seeded MarkerSet at 20 Hz until killed
    python marker_pubsub.py subscribe N T    prints the first N MarkerSets received (JSON lines),
                                             exits 0, or exits 3 after T seconds without them
"""

import json
import sys

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException

TOPIC = '/hmmapf/markers'


def expected_message_fields(seed, index):
    """Return the names, positions (15, 3) and stamp of the seeded message number ``index``."""
    rng = np.random.default_rng(seed + index)
    names = [f'marker_{i}_\u00e9' for i in range(15)]  # non-ASCII survives as UTF-8
    positions = rng.normal(size=(15, 3)) * 1e3
    return names, positions, (1_700_000_000 + index, 123_456_789)


def publish(seed):
    from geometry_msgs.msg import Point
    from hmmapf_ros.msg import MarkerSet
    rclpy.init()
    node = rclpy.create_node('marker_publisher')
    publisher = node.create_publisher(MarkerSet, TOPIC, 10)
    index = [0]

    def tick():
        names, positions, (sec, nanosec) = expected_message_fields(seed, index[0])
        msg = MarkerSet()
        msg.header.frame_id = 'world'
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        msg.names = names
        msg.positions = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in positions]
        publisher.publish(msg)
        index[0] += 1

    node.create_timer(0.05, tick)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def subscribe(count, timeout_s):
    from hmmapf_ros.msg import MarkerSet
    rclpy.init()
    node = rclpy.create_node('marker_subscriber')
    received = []

    def on_message(msg):
        received.append({
            'frame_id': msg.header.frame_id,
            'stamp': [msg.header.stamp.sec, msg.header.stamp.nanosec],
            'names': list(msg.names),
            'positions': [[p.x, p.y, p.z] for p in msg.positions],
        })

    node.create_subscription(MarkerSet, TOPIC, on_message, 10)
    deadline = node.get_clock().now().nanoseconds + int(timeout_s * 1e9)
    while len(received) < count and node.get_clock().now().nanoseconds < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    for item in received[:count]:
        print(json.dumps(item))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0 if len(received) >= count else 3


if __name__ == '__main__':
    if sys.argv[1] == 'publish':
        sys.exit(publish(int(sys.argv[2])))
    sys.exit(subscribe(int(sys.argv[2]), float(sys.argv[3])))
