"""hmmapf_ros.ros.qos: the profiles of docs/interfaces.md by topic."""

import pytest

from helpers.ros import require_built_package

pytestmark = pytest.mark.ros


@pytest.mark.parametrize('topic, transient_local, want', [
    ('/cam0/image_raw', False, ('RELIABLE', 'VOLATILE', 10)),
    ('/cam0/image_raw/compressed', False, ('RELIABLE', 'VOLATILE', 10)),
    ('/cam3/camera_info', False, ('RELIABLE', 'VOLATILE', 10)),
    ('/ground_truth/markers', False, ('RELIABLE', 'VOLATILE', 10)),
    ('/cam3/camera_pose', False, ('RELIABLE', 'TRANSIENT_LOCAL', 1)),
    ('/dataset/description', False, ('RELIABLE', 'TRANSIENT_LOCAL', 1)),
    ('/somewhere/latched', True, ('RELIABLE', 'TRANSIENT_LOCAL', 1)),
    ('/clock', False, ('BEST_EFFORT', 'VOLATILE', 1)),
])
def test_qos_for_topic(topic, transient_local, want):
    require_built_package()
    from rclpy.qos import HistoryPolicy
    from hmmapf_ros.ros.qos import qos_for_topic
    qos = qos_for_topic(topic, transient_local)
    assert (qos.reliability.name, qos.durability.name, qos.depth) == want
    assert qos.history == HistoryPolicy.KEEP_LAST


def test_output_qos():
    require_built_package()
    from hmmapf_ros.ros.qos import output_qos
    qos = output_qos()
    assert (qos.reliability.name, qos.durability.name, qos.depth) == ('RELIABLE', 'VOLATILE', 10)
