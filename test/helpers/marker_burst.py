"""Publish N seeded MarkerSets on /hmmapf/markers once a subscriber is matched, then exit.

    python marker_burst.py SEED N TIMEOUT_S

Exit status 0 when all N were published and acknowledged, 3 if no subscriber came in time.
"""

import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

TOPIC = '/hmmapf/markers'


def expected_message_fields(seed, index):
    """Return names, positions (15, 3) metres and (sec, nanosec) of message ``index``."""
    import numpy as np
    rng = np.random.default_rng(seed + index)
    names = [f'marker_{i}' for i in range(15)]
    return names, rng.normal(size=(15, 3)), (1_700_000_000 + index, 1_000 * index + 7)


def main(seed, count, timeout_s):
    from geometry_msgs.msg import Point
    from hmmapf_ros.msg import MarkerSet
    rclpy.init()
    node = rclpy.create_node('marker_burst')
    qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST,
                     depth=count)
    publisher = node.create_publisher(MarkerSet, TOPIC, qos)
    deadline = time.monotonic() + timeout_s
    while publisher.get_subscription_count() == 0:
        if time.monotonic() > deadline:
            return 3
        time.sleep(0.02)
    for index in range(count):
        names, positions, (sec, nanosec) = expected_message_fields(seed, index)
        msg = MarkerSet(names=names, positions=[Point(x=float(x), y=float(y), z=float(z))
                                                for x, y, z in positions])
        msg.header.frame_id = 'world'
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        publisher.publish(msg)
        time.sleep(0.01)
    publisher.wait_for_all_acked(Duration(seconds=10))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])))
