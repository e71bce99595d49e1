"""Drives the tracker's lifecycle over its services and reports what the graph shows.

    python lifecycle_client.py NODE TRANSITION [TRANSITION ...]

For the start and after each transition (``configure``, ``activate``, ``deactivate``,
``cleanup``, ``shutdown``) prints one JSON line: the transition, whether it succeeded, the
node's state (lifecycle_msgs/GetState), how many subscribers ``/cam0/camera_info`` has, and
whether ``NODE/reset`` is offered.
"""

import json
import sys
import time

import rclpy


def main(node_name, transitions):
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    rclpy.init()
    node = rclpy.create_node('lifecycle_client')
    get_state = node.create_client(GetState, f'{node_name}/get_state')
    change = node.create_client(ChangeState, f'{node_name}/change_state')
    if not (get_state.wait_for_service(timeout_sec=60) and
            change.wait_for_service(timeout_sec=60)):
        print(json.dumps({'error': f'no lifecycle services of {node_name}'}))
        return 1
    ids = {'configure': Transition.TRANSITION_CONFIGURE,
           'activate': Transition.TRANSITION_ACTIVATE,
           'deactivate': Transition.TRANSITION_DEACTIVATE,
           'cleanup': Transition.TRANSITION_CLEANUP,
           'shutdown': Transition.TRANSITION_UNCONFIGURED_SHUTDOWN}

    def call(client, request):
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=60)
        return future.result()

    def report(transition, success):
        # let the graph settle: a subscription made or destroyed is seen within a second or two
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        state = call(get_state, GetState.Request())
        services = {name for name, _ in node.get_service_names_and_types()}
        print(json.dumps({'transition': transition, 'success': success,
                          'state': state.current_state.label,
                          'info_subscribers': node.count_subscribers('/cam0/camera_info'),
                          'reset_service': f'{node_name}/reset' in services}), flush=True)

    report('start', True)
    for name in transitions:
        request = ChangeState.Request()
        request.transition.id = ids[name]
        report(name, bool(call(change, request).success))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1], sys.argv[2:]))
