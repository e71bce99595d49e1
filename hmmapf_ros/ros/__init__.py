"""The ROS edge of hmmapf_ros: message <-> array conversions, QoS profiles, the synchroniser.

``conversions`` and ``qos`` import rclpy and message packages; ``sync`` is pure Python.
"""
