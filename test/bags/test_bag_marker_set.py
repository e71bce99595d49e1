"""A rosbag2 MCAP round trip of MarkerSet: written with rosbags, read with mcap and rclpy."""

import json

import numpy as np
import pytest
import yaml

from hmmapf_ros.bags import msg_dir, project_typestore
from helpers.ros import require_built_package

pytestmark = pytest.mark.ros
TYPE = 'hmmapf_ros/msg/MarkerSet'


def _marker_set(store, rng, index):
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    Point = store.types['geometry_msgs/msg/Point']
    MarkerSet = store.types[TYPE]
    positions = rng.normal(size=(15, 3))
    msg = MarkerSet(header=Header(stamp=Time(sec=100 + index, nanosec=5 * index),
                                  frame_id='world'),
                    names=[f'm{i}' for i in range(15)],
                    positions=[Point(x=x, y=y, z=z) for x, y, z in positions],
                    spread_m=np.abs(positions[:, 0]))
    return msg, positions


def _write_bag(path, rng, n_messages):
    from rosbags.rosbag2 import StoragePlugin, Writer
    store = project_typestore()
    expected = []
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/ground_truth/markers', TYPE, typestore=store)
        for index in range(n_messages):
            msg, positions = _marker_set(store, rng, index)
            timestamp_ns = (100 + index) * 10**9 + 5 * index
            writer.write(connection, timestamp_ns, store.serialize_cdr(msg, TYPE))
            expected.append((timestamp_ns, positions))
    return expected


def test_rosbags_writes_what_mcap_and_rclpy_read(tmp_path, rng):
    require_built_package()
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.serialization import deserialize_message
    from hmmapf_ros.msg import MarkerSet

    bag = tmp_path / 'markers_bag'
    expected = _write_bag(bag, rng, 5)
    mcap_files = list(bag.glob('*.mcap'))
    assert len(mcap_files) == 1

    with open(mcap_files[0], 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        decoded = list(reader.iter_decoded_messages())
        stream.seek(0)
        raw = [message.data for _, _, message in make_reader(stream).iter_messages()]
    assert len(decoded) == len(raw) == 5

    for (schema, channel, message, ros_msg), data, (stamp_ns, positions) in zip(
            decoded, raw, expected):
        assert schema.name == TYPE and channel.topic == '/ground_truth/markers'
        assert message.log_time == stamp_ns
        np.testing.assert_array_equal(
            [[p.x, p.y, p.z] for p in ros_msg.positions], positions)
        real = deserialize_message(data, MarkerSet)
        assert real.header.frame_id == 'world'
        assert real.header.stamp.sec * 10**9 + real.header.stamp.nanosec == stamp_ns
        assert list(real.names) == [f'm{i}' for i in range(15)]
        np.testing.assert_array_equal([[p.x, p.y, p.z] for p in real.positions], positions)


def test_bag_type_hash_equals_rosidl(tmp_path, rng):
    require_built_package()
    bag = tmp_path / 'hash_bag'
    _write_bag(bag, rng, 1)
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    topic = metadata['topics_with_message_count'][0]['topic_metadata']
    rosidl = json.loads((msg_dir() / 'MarkerSet.json').read_text())
    rosidl_hash = {h['type_name']: h['hash_string'] for h in rosidl['type_hashes']}[TYPE]
    assert topic['type_description_hash'] == rosidl_hash
    assert rosidl_hash.startswith('RIHS01_')
