"""Set parameters of a running node through its service; print the outcomes as JSON."""

import json
import sys
import time

import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters


def main(node_name):
    rclpy.init()
    node = rclpy.create_node('parameter_setter')
    client = node.create_client(SetParameters, f'{node_name}/set_parameters')
    if not client.wait_for_service(timeout_sec=30):
        print('service not available', file=sys.stderr)
        return 3
    cases = [('sync_slop_s', ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                            double_value=0.02)),
             ('sync_slop_s', ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                            double_value=5.0)),
             ('max_wait_s', ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                           double_value=0.0)),
             ('max_wait_s', ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                           double_value=2.0)),
             ('n_particles', ParameterValue(type=ParameterType.PARAMETER_INTEGER,
                                            integer_value=100))]
    outcome = {}
    for name, value in cases:
        future = client.call_async(SetParameters.Request(
            parameters=[Parameter(name=name, value=value)]))
        deadline = time.monotonic() + 20
        while not future.done() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        result = future.result().results[0]
        shown = value.double_value if value.type == ParameterType.PARAMETER_DOUBLE \
            else value.integer_value
        outcome[f'{name}={shown}'] = {'successful': result.successful, 'reason': result.reason}
    print(json.dumps(outcome))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1]))
