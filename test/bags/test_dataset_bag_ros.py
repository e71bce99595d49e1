"""Dataset bag messages deserialise into the real ROS 2 types (rclpy, colcon-built package)."""

import numpy as np
import pytest

from hmmapf_ros.bags.dataset_writer import DatasetBagSettings
from hmmapf_ros.render.dataset import render_dataset_bag
from hmmapf_ros.camera.rig import load_rig
from hmmapf_ros.render.synthetic import synthetic_walk_trial
from helpers.ros import require_built_package

pytestmark = pytest.mark.ros


def test_every_message_deserialises_with_rclpy(tmp_path):
    require_built_package()
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    from geometry_msgs.msg import PoseStamped
    from hmmapf_ros.msg import MarkerSet
    from sensor_msgs.msg import CameraInfo, Image, JointState
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage
    types = {'std_msgs/msg/String': String, 'geometry_msgs/msg/PoseStamped': PoseStamped,
             'sensor_msgs/msg/Image': Image, 'sensor_msgs/msg/CameraInfo': CameraInfo,
             'hmmapf_ros/msg/MarkerSet': MarkerSet, 'sensor_msgs/msg/JointState': JointState,
             'tf2_msgs/msg/TFMessage': TFMessage}

    bag = tmp_path / 'bag'
    render_dataset_bag(synthetic_walk_trial(10), load_rig('rig_1cam.yaml').scaled(0.25), bag,
                       seed=1, n_frames=2, n_background_frames=1,
                       bag_settings=DatasetBagSettings(compression='none'))
    seen = set()
    with open(next(bag.glob('*.mcap')), 'rb') as stream:
        for schema, _, message in make_reader(stream).iter_messages():
            msg = deserialize_message(message.data, types[schema.name])
            seen.add(schema.name)
            if schema.name == 'sensor_msgs/msg/Image':
                assert msg.encoding == 'rgb8' and (msg.height, msg.width) == (120, 160)
                assert np.frombuffer(bytes(msg.data), np.uint8).size == 120 * 160 * 3
            if schema.name == 'sensor_msgs/msg/CameraInfo':
                assert msg.distortion_model == 'plumb_bob' and len(msg.d) == 5
            if schema.name == 'hmmapf_ros/msg/MarkerSet':
                assert len(msg.names) == len(msg.positions) == 15
            if schema.name == 'sensor_msgs/msg/JointState':
                assert len(msg.name) == len(msg.position) == 31
            if schema.name == 'tf2_msgs/msg/TFMessage':
                assert [t.child_frame_id for t in msg.transforms] == ['cam0_optical']
    assert seen == set(types)
