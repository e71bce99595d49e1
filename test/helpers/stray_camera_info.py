"""A second, static camera_info publisher: CameraInfo stamped 0 at a fixed rate, until killed.

    python stray_camera_info.py TOPIC RATE_HZ [CALIBRATION_RIG CAMERA]

The misconfiguration of issue 30: a static calibration publisher left running beside the
camera driver on the same topic, whose messages carry no stamp. With a rig file and a camera
name the messages carry that camera's calibration (frame ``<camera>_optical``), else an empty
CameraInfo. Exits 0 on SIGINT or SIGTERM.
"""

import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile


def main(topic, rate_hz, rig_path=None, camera=None):
    from sensor_msgs.msg import CameraInfo
    if rig_path:
        from hmmapf_ros.camera.rig import load_rig
        from hmmapf_ros.ros import conversions
        cameras = {c.name: c for c in load_rig(rig_path).cameras}
        info, _ = conversions.camera_to_messages(cameras[camera], 0)
    else:
        info = CameraInfo()
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    rclpy.init()
    node = rclpy.create_node('stray_camera_info')
    publisher = node.create_publisher(CameraInfo, topic, QoSProfile(depth=10))
    node.create_timer(1.0 / float(rate_hz), lambda: publisher.publish(info))
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(*sys.argv[1:5]))
