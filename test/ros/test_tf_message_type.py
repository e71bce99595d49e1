"""tf2_msgs/msg/TFMessage as built here (ros_vendor/tf2_msgs, where no tf2_msgs is installed)
is the type Jazzy's tf2 nodes use on the wire: the RIHS01 hash rosidl generated for it equals
the one rosbags computes from its own copy of Jazzy's definitions."""

import json
from pathlib import Path

import pytest

from helpers.ros import require_built_package

pytestmark = pytest.mark.ros


def test_the_tf_message_type_hash_is_jazzys():
    require_built_package()
    from ament_index_python.packages import get_package_share_directory
    from rosbags.typesys import get_typestore, Stores
    description = Path(get_package_share_directory('tf2_msgs')) / 'msg' / 'TFMessage.json'
    hashes = {h['type_name']: h['hash_string']
              for h in json.loads(description.read_text())['type_hashes']}
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    assert hashes['tf2_msgs/msg/TFMessage'] == jazzy.hash_rihs01('tf2_msgs/msg/TFMessage')
    assert hashes['tf2_msgs/msg/TFMessage'].startswith('RIHS01_')
    from tf2_msgs.msg import TFMessage
    assert TFMessage.get_fields_and_field_types() == {
        'transforms': 'sequence<geometry_msgs/TransformStamped>'}
