"""The ``evidence`` node: one camera's background model and evidence maps, published.

One process per camera, on any host of the rig: it subscribes ``<camera>/image_raw`` (or
``/compressed``) and ``<camera>/camera_info``, pairs them by stamp, learns the camera's
background from its first ``background_frames`` frames, and from then on publishes per frame
the silhouette map FG and the edge map E of Sec. 5 at the evidence resolution
(``<camera>/hmmapf/silhouette``, ``<camera>/hmmapf/edges``: ``sensor_msgs/Image``, 32FC1,
values in [0, 1], the image's header) with the calibration scaled to that resolution
(``<camera>/hmmapf/evidence_camera_info``). A tracker with ``input_mode: evidence`` then only
filters. The maps are exactly those the all-in-one tracker computes (the same
:class:`hmmapf_ros.tracking.live.RigEvidence` code), so the estimates are the same; DDS carries
the work of several processes (no shared GIL) or machines.

Usage: ``ros2 run hmmapf_ros evidence --ros-args -p camera:=cam0`` (parameters in
config/evidence.yaml).
"""

from dataclasses import replace
import sys

import cv2
from geometry_msgs.msg import Pose
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import CameraInfo, CompressedImage, Image

from hmmapf_ros.errors import HmmapfError
from hmmapf_ros.nodes._startup import spin_node, StartupError, wants_help
from hmmapf_ros.ros import conversions
from hmmapf_ros.ros.node_parameters import (
    EDGES_TOPIC as EDGES, EVIDENCE_INFO_TOPIC as EVIDENCE_INFO, EVIDENCE_PARAMETERS,
    EvidenceNodeSettings, SILHOUETTE_TOPIC as SILHOUETTE)
from hmmapf_ros.ros.parameters import apply_values, declare
from hmmapf_ros.ros.qos import camera_input_qos, output_qos
from hmmapf_ros.ros.sync import ApproximateTimeSynchronizer, SyncSettings, Throttle
from hmmapf_ros.tracking.live import CameraFrame, LiveSettings, RigEvidence

USAGE = """usage: ros2 run hmmapf_ros evidence --ros-args -p camera:=CAM [-p ...]
  Publishes CAM/hmmapf/silhouette, CAM/hmmapf/edges and CAM/hmmapf/evidence_camera_info for a
  tracker with input_mode:=evidence. Parameters: config/evidence.yaml.
"""


class EvidenceNode(Node):
    """Background learning and evidence of one camera, published (module doc)."""

    def __init__(self):
        super().__init__('hmmapf_evidence')
        try:
            p = declare(self, EVIDENCE_PARAMETERS)
            roots = (EvidenceNodeSettings, LiveSettings, SyncSettings)
            settings = {root: apply_values(root(), EVIDENCE_PARAMETERS, p) for root in roots}
        except (ParameterException, ValueError, TypeError, HmmapfError) as error:
            raise StartupError(f'bad parameter: {error}') from None
        node = settings[EvidenceNodeSettings]
        self.camera = node.camera
        # One camera, one frame at a time: the evidence runs in the subscription callback.
        self.rig = RigEvidence(replace(settings[LiveSettings], evidence_threads=1),
                               prepare_weighting=False)
        self.sync = ApproximateTimeSynchronizer([self.camera], ('image', 'camera_info'),
                                                settings[SyncSettings])
        self.throttle = Throttle(5.0)
        self.cache = None              # (calibration key, Camera)
        self.published = 0
        self.identity = Pose()
        self.identity.orientation.w = 1.0
        qos, overrides = camera_input_qos(), QoSOverridingOptions.with_default_policies()
        cam = self.camera
        self.create_subscription(CameraInfo, f'{cam}/camera_info',
                                 lambda msg: self._add('camera_info', msg), qos,
                                 qos_overriding_options=overrides)
        self.subscribed = None
        if node.image_transport != 'auto':
            self._subscribe(node.image_transport)
        else:
            self._auto = self.create_timer(0.25, self._choose_transport)
        out = output_qos()
        self.pub_silhouette = self.create_publisher(Image, f'{cam}/{SILHOUETTE}', out)
        self.pub_edges = self.create_publisher(Image, f'{cam}/{EDGES}', out)
        self.pub_info = self.create_publisher(CameraInfo, f'{cam}/{EVIDENCE_INFO}', out)
        self.background_frames = settings[LiveSettings].background_frames
        self.get_logger().info(
            f'evidence of {cam} at scale {settings[LiveSettings].evidence.scale:g}; learning '
            f'the background from {self.background_frames} frames')

    def _subscribe(self, transport):
        kind, topic = (Image, f'{self.camera}/image_raw') if transport == 'raw' else \
            (CompressedImage, f'{self.camera}/image_raw/compressed')
        self.create_subscription(kind, topic, lambda msg: self._add('image', msg),
                                 camera_input_qos(),
                                 qos_overriding_options=QoSOverridingOptions
                                 .with_default_policies())
        self.subscribed = transport
        self.get_logger().info(f'{self.camera}: receiving {transport} images '
                               f'({self.resolve_topic_name(topic)})')

    def _choose_transport(self):
        if self.subscribed is not None:
            return
        for transport, topic in (('raw', f'{self.camera}/image_raw'),
                                 ('compressed', f'{self.camera}/image_raw/compressed')):
            if self.count_publishers(self.resolve_topic_name(topic)) > 0:
                self._subscribe(transport)
                self._auto.cancel()
                return

    def _warn(self, key, text):
        if self.throttle.ready(self.get_clock().now().nanoseconds * 1e-9, key):
            self.get_logger().warning(text)

    def _add(self, topic, msg):
        try:
            synced = self.sync.add(self.camera, topic, conversions.time_to_ns(msg.header.stamp),
                                   msg)
        except HmmapfError as error:
            self._warn('input', f'{self.camera}/{topic} refused: {error}')
            return
        verdict = self.sync.last_verdict
        if verdict.action == 'refuse':
            self._warn(('stamp0', topic), f'{self.camera}/{topic}: a message stamped 0 refused '
                       f'(never stamped: a second, static publisher on the topic?)')
        for outlier in verdict.dropped:
            self._warn(('stray', outlier.topic), f'{self.camera}/{outlier.topic}: a message '
                       f'stamped {outlier.stamp_ns * 1e-9:.3f} s dropped, far from the '
                       f'stream\'s time base: a stray stamp, not a jump in time')
        if synced is not None:
            self._process(synced)

    def _camera_of(self, info):
        key = conversions.calibration_key(info, self.identity)
        if self.cache is None or self.cache[0] != key:
            # The pose does not enter the maps: the tracker places the camera (TF, topic, file).
            self.cache = (key, conversions.camera_from_messages(self.camera, info,
                                                                self.identity))
        return self.cache[1]

    def _process(self, synced):
        items = synced.items[self.camera]
        info, image = items['camera_info'], items['image']
        try:
            camera = self._camera_of(info)
            got = self.rig.collect(self.rig.prepare([CameraFrame(
                camera, None, None, synced.stamp_ns, decode=conversions.frame_decoder(image))]))
        except HmmapfError as error:
            self._warn('input', f'{self.camera}: frame at {synced.stamp_ns} ns skipped: {error}')
            return
        for _, problem in got.problems:
            self._warn('input', f'{self.camera}: frame at {synced.stamp_ns} ns skipped: '
                       f'{problem}')
        if not got.evidence:
            return
        evidence = got.evidence[0][1]
        frame_id = info.header.frame_id
        self.pub_silhouette.publish(conversions.evidence_map_to_msg(
            evidence.silhouette, synced.stamp_ns, frame_id))
        self.pub_edges.publish(conversions.evidence_map_to_msg(
            evidence.edges, synced.stamp_ns, frame_id))
        self.pub_info.publish(conversions.fields_to_camera_info(
            evidence.camera.camera_info_fields(), synced.stamp_ns, frame_id))
        if self.published == 0:
            self.get_logger().info(f'{self.camera}: background learned; publishing evidence')
        self.published += 1

    def stop(self):
        """Stop the evidence thread."""
        self.rig.close()


def main(argv=None):
    """Run the evidence node; ``-h``/``--help`` prints the usage."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if wants_help(argv):
        print(USAGE, end='')
        return 0
    cv2.setNumThreads(1)
    return spin_node('evidence', argv, EvidenceNode)


if __name__ == '__main__':
    sys.exit(main())
