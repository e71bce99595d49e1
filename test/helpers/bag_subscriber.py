"""A subscriber process for the player tests: records what arrives, as raw CDR.

    python bag_subscriber.py SPEC_JSON

SPEC_JSON: {"topics": {topic: [type, count]}, "late": {topic: [type, count, after]},
"clock": bool, "timeout_s": float}. ``late`` topics are subscribed (transient local) only
after ``after`` messages of the other topics arrived. Prints one JSON line per message
(topic, arrival monotonic time, header stamp in ns or null, crc32s of the bytes
without up to 3 bytes of DDS padding, size) and
exits 0 once every count is reached, 3 on timeout (printing what did arrive).
"""

import importlib
import json
import struct
import sys
import time
import zlib

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

NO_HEADER = ('std_msgs/msg/String', 'rosgraph_msgs/msg/Clock')


def message_class(type_name):
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def main(spec):
    rclpy.init()
    node = rclpy.create_node('bag_subscriber')
    records = []
    counts = {}
    reliable = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE,
                          history=HistoryPolicy.KEEP_LAST, depth=100)
    latched = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         history=HistoryPolicy.KEEP_LAST, depth=1)
    best_effort = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE,
                             history=HistoryPolicy.KEEP_LAST, depth=100)

    def callback(topic, type_name):
        def on_message(data):
            stamp = None
            if type_name == 'rosgraph_msgs/msg/Clock' or type_name not in NO_HEADER:
                sec, nanosec = struct.unpack_from('<iI', data, 4)
                stamp = sec * 10**9 + nanosec
            # DDS pads serialized payloads to a multiple of 4 bytes: keep the CRC of each
            # length the unpadded message may have had.
            crcs = {len(data) - k: zlib.crc32(data[:len(data) - k]) for k in range(4)}
            records.append({'topic': topic, 't': time.monotonic(), 'stamp': stamp,
                            'crcs': crcs, 'size': len(data)})
            counts[topic] = counts.get(topic, 0) + 1
        return on_message

    subscriptions = []
    for topic, (type_name, _) in spec['topics'].items():
        qos = latched if topic.endswith(('/camera_pose', '/description')) else reliable
        subscriptions.append(node.create_subscription(
            message_class(type_name), topic, callback(topic, type_name), qos, raw=True))
    if spec.get('clock'):
        subscriptions.append(node.create_subscription(
            message_class('rosgraph_msgs/msg/Clock'), '/clock',
            callback('/clock', 'rosgraph_msgs/msg/Clock'), best_effort, raw=True))
    late = dict(spec.get('late', {}))
    deadline = time.monotonic() + spec['timeout_s']

    def done():
        wanted = {**spec['topics'], **spec.get('late', {})}
        return not late and all(counts.get(t, 0) >= v[1] for t, v in wanted.items())

    while not done() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        n_seen = sum(counts.get(t, 0) for t in spec['topics'])
        for topic, (type_name, _, after) in list(late.items()):
            if n_seen >= after:
                subscriptions.append(node.create_subscription(
                    message_class(type_name), topic, callback(topic, type_name), latched,
                    raw=True))
                del late[topic]
    # Let stragglers (such as /clock) in for a moment.
    end = time.monotonic() + 0.2
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    ok = done()
    for record in records:
        print(json.dumps(record))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0 if ok else 3


if __name__ == '__main__':
    sys.exit(main(json.loads(sys.argv[1])))
