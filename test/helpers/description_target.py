"""Stands in for robot_state_publisher (no Jazzy wheel of it exists) as far as the tracker
deals with it: a node of that name whose ``robot_description`` parameter the tracker sets.

    python description_target.py NAMESPACE

Waits until the parameter holds a URDF (or 60 s), then a few seconds more, and prints one JSON
line: the link names of every URDF set, in order, and which nodes publish ``/tf`` and
``<NAMESPACE>/robot_description``.
"""

import json
import sys
import time
import xml.etree.ElementTree as ElementTree

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rcl_interfaces.msg import SetParametersResult


def main(namespace):
    rclpy.init()
    node = rclpy.create_node('robot_state_publisher', namespace=namespace)
    received = []

    def on_set(parameters):
        for parameter in parameters:
            if parameter.name == 'robot_description' and parameter.value:
                root = ElementTree.fromstring(parameter.value)
                received.append([link.get('name') for link in root.iter('link')])
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    node.declare_parameter('robot_description', '')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + 60
    while not received and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    settle = time.monotonic() + 3       # the tracker's publishers, if any, are discovered
    while time.monotonic() < settle:
        executor.spin_once(timeout_sec=0.1)
    ns = namespace.rstrip('/')
    publishers = {topic: sorted({i.node_name for i in node.get_publishers_info_by_topic(topic)})
                  for topic in ('/tf', f'{ns}/robot_description')}
    print(json.dumps({'descriptions': received, 'publishers': publishers,
                      'parameter_links': len(received[-1]) if received else 0}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1]))
