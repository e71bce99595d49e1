"""rosbag2 MCAP reading and writing without rosbag2 (rosbags and mcap), ROS-free."""

from hmmapf_ros.bags.types import message_definitions, msg_dir, project_typestore

__all__ = ['message_definitions', 'msg_dir', 'project_typestore']
