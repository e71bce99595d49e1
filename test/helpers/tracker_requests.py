"""Asks things of a running tracker, as a user would.

    python tracker_requests.py reset NODE
        Calls NODE/reset (std_srvs/Trigger); prints {"success": ..., "message": ...}.
    python tracker_requests.py initial_pose NODE POSE_JSON
        Publishes the 31-value pose (a JSON list) once on NODE/initial_pose (transient local,
        so a subscriber that comes later still gets it), prints {"published": true} and keeps
        it offered until SIGINT.
"""

import json
import sys

import rclpy
from rclpy.executors import ExternalShutdownException


def main(what, node_name, *rest):
    from hmmapf_ros.ros import conversions
    from hmmapf_ros.ros.qos import latched_qos
    rclpy.init()
    node = rclpy.create_node('tracker_requests')
    try:
        if what == 'reset':
            from std_srvs.srv import Trigger
            client = node.create_client(Trigger, f'{node_name}/reset')
            if not client.wait_for_service(timeout_sec=60):
                print(json.dumps({'success': False, 'message': 'no reset service'}))
                return 1
            future = client.call_async(Trigger.Request())
            rclpy.spin_until_future_complete(node, future, timeout_sec=60)
            print(json.dumps({'success': future.result().success,
                              'message': future.result().message}), flush=True)
            return 0
        from sensor_msgs.msg import JointState
        publisher = node.create_publisher(JointState, f'{node_name}/initial_pose',
                                          latched_qos())
        publisher.publish(conversions.joint_state_to_msg(json.loads(rest[0]), 0))
        print(json.dumps({'published': True}), flush=True)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(*sys.argv[1:]))
