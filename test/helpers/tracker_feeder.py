"""Feeds the tracker node a scripted sequence of good and bad camera input, and records its
estimates (one JSON line per /hmmapf/estimate, printed at the end).

    python tracker_feeder.py SCRIPT_NAME [NAMESPACE]

With NAMESPACE (e.g. /left) every topic is published and read under it, as for a tracker run
with ``-r __ns:=/left``.

Scripts are defined in SCRIPTS below: the cameras to publish, whether to publish their
camera_pose, and a list of (what, frames) steps. The last line printed is a JSON summary of the
debug images and visualization messages received.

A script marked ``paced`` publishes a set only once the tracker has answered the one before on
/hmmapf/estimate (an estimate with its stamp, received after it was published), or after
PACE_TIMEOUT_S: every set is then processed whatever the machine's speed, and the tests can
assert what was tracked rather than how many sets a busy machine kept up with. The summary's
``unanswered`` lists the stamps of the sets the tracker did not answer in time. ``paced`` is
True (every step) or the names of the steps to pace; the others keep their timing (a camera
that stops, a burst).
"""

import json
import sys
import time

import numpy as np
import rclpy
from rclpy.qos import qos_profile_sensor_data

sys.path.insert(0, __file__.rsplit('/', 2)[0])
from helpers.cone_scenes import ConeScene, noisy, textured_background  # noqa: E402
from hmmapf_ros.render.cone_raster import render_cone_image  # noqa: E402
from hmmapf_ros.ros import conversions  # noqa: E402
from hmmapf_ros.ros.qos import latched_qos, output_qos, sensor_qos, tf_qos  # noqa: E402

PERIOD_S = 0.06
PACE_TIMEOUT_S = 20.0
#: The sets of the bad-input script's 'cam1_stopped' step come this far apart (s), so that cam1
#: is silent for 25 of them longer than the test's camera_timeout_s of 2 s.
STOPPED_PERIOD_S = 0.15


def main(script, namespace=''):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from hmmapf_ros.msg import PoseEstimate
    from sensor_msgs.msg import CameraInfo, CompressedImage, Image, JointState
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import MarkerArray

    spec = SCRIPTS[script]

    scene = ConeScene('07_01', n_frames=30, n_cameras=2)
    rng = np.random.default_rng(5)
    names = spec['cameras']
    cameras = {'cam0': scene.cameras[0], 'cam1': scene.cameras[1],
               'cam2': scene.cameras[0].__class__.look_at(
                   'cam2', scene.cameras[0].K, scene.cameras[0].D, scene.cameras[0].width,
                   scene.cameras[0].height, eye=scene.cameras[0].t_world_cam + [0, 0, 0.5],
                   target=scene.poses[0, 3:6])}
    # other names (e.g. rig/left) take the scene's cameras in order
    cameras.update({n: scene.cameras[i] for i, n in enumerate(names) if n not in cameras})
    # 'lenses': a camera with another lens, whose driver may bin and crop. The image is
    # rendered through the full-resolution sensor, cut to the roi and binned (block mean); the
    # camera_info is the full-resolution calibration with the roi and binning. Rendering uses
    # `sensors`, the tracker is expected to find `cameras` (the delivered image's camera).
    sensors = {}
    for n, lens in spec.get('lenses', {}).items():
        scene_camera, binning = cameras[n], lens.get('binning', 1)
        full = scene_camera.scaled(binning)
        sensors[n] = (full.__class__(n, full.K, lens['d'], full.width, full.height,
                                     full.R_world_cam, full.t_world_cam, lens['model']),
                      binning, lens.get('roi', (0, 0, 0, 0)))
        cameras[n] = sensors[n][0].binned_region(*sensors[n][2], binning, binning)
    backgrounds = {n: textured_background(rng) for n in names}
    truth = {}

    rclpy.init()
    node = rclpy.create_node('tracker_feeder')
    # A camera driver's sensor-data QoS (best effort, keep last 5), or the player's (reliable).
    camera_qos = qos_profile_sensor_data if spec.get('best_effort') else sensor_qos()
    ns = namespace.rstrip('/')
    # compressed_only: a camera that offers no raw images at all
    images = {} if spec.get('compressed_only') else {
        n: node.create_publisher(Image, f'{ns}/{n}/image_raw', camera_qos) for n in names}
    compressed = {n: node.create_publisher(CompressedImage, f'{ns}/{n}/image_raw/compressed',
                                           camera_qos) for n in names}
    infos = {n: node.create_publisher(CameraInfo, f'{ns}/{n}/camera_info', camera_qos)
             for n in names}
    poses = {n: node.create_publisher(PoseStamped, f'{ns}/{n}/camera_pose', latched_qos())
             for n in names}
    received = []

    def on_estimate(m):
        stamp = conversions.time_to_ns(m.header.stamp)
        item = {'stamp': stamp, 'status': int(m.status), 'n_cameras': int(m.n_cameras),
                'has_pose': len(m.joint_positions) == 31}
        if item['has_pose']:
            item['marker_spread_m'] = list(m.markers.spread_m)
        if item['has_pose'] and stamp in truth:     # the pelvis position's error, metres
            item['pelvis_error_m'] = float(np.linalg.norm(
                np.asarray(m.joint_positions)[3:6] - truth[stamp][3:6]))
        received.append(item)

    node.create_subscription(PoseEstimate, f'{ns}/hmmapf/estimate', on_estimate, output_qos())

    if spec.get('stray_info_hz'):
        # A second, static camera_info publisher on cam0/camera_info (a common
        # misconfiguration): cam0's calibration stamped 0, at its own rate throughout.
        stray = node.create_publisher(CameraInfo, f'{ns}/cam0/camera_info', camera_qos)
        stray_info, _ = conversions.camera_to_messages(cameras['cam0'], 0)
        summary_stray = {'sent': 0}

        def publish_stray():
            stray.publish(stray_info)
            summary_stray['sent'] += 1

        node.create_timer(1.0 / spec['stray_info_hz'], publish_stray)
    for n in spec['posed']:           # e.g. cam2 never gets a camera_pose
        _, pose = conversions.camera_to_messages(cameras[n])
        poses[n].publish(pose)
    moving = None                     # the rig's frame in tf_parent, sent on /tf with each set
    if spec.get('tf_parent'):         # the cameras' optical frames on /tf_static instead
        from geometry_msgs.msg import TransformStamped
        from hmmapf_ros.ros.qos import tf_static_qos
        tf_static = node.create_publisher(TFMessage, '/tf_static', tf_static_qos())
        # tf_rig: the optical frames hang from a 'rig' frame (at tf_parent's origin) whose
        # transform comes on /tf only, as from a robot's odometry
        rig = spec.get('tf_rig')
        message = TFMessage()
        for n in names:
            position, orientation = cameras[n].pose_fields()
            item = TransformStamped(child_frame_id=f'{n}_optical')
            item.header.frame_id = rig or spec['tf_parent']
            (item.transform.translation.x, item.transform.translation.y,
             item.transform.translation.z) = map(float, position)
            (item.transform.rotation.x, item.transform.rotation.y, item.transform.rotation.z,
             item.transform.rotation.w) = map(float, orientation)
            message.transforms.append(item)
        tf_static.publish(message)
        if rig:
            moving = TransformStamped(child_frame_id=rig)
            moving.header.frame_id = spec['tf_parent']
            moving.transform.rotation.w = 1.0
    summary = {'debug_images': 0, 'debug_size': None, 'visualizations': 0, 'vis_markers': 0,
               'vis_cleared': 0, 'diagnostics': [], 'joint_frame_ids': [],
               'descriptions': 0, 'description_joints': 0, 'description_root': None,
               'description_links': [],
               'tf_frames': [], 'tf_parents': [], 'debug_stamps': [], 'vis_stamps': [],
               'tracker_diagnostics': {}, 'unanswered': []}

    def on_debug(msg):
        summary['debug_images'] += 1
        summary['debug_size'] = [msg.width, msg.height, msg.encoding]
        summary['debug_stamps'].append(conversions.time_to_ns(msg.header.stamp))

    def on_visualization(msg):
        if any(m.action == m.DELETEALL for m in msg.markers):
            summary['vis_cleared'] += 1
            return
        summary['visualizations'] += 1
        summary['vis_markers'] = len(msg.markers)
        summary['vis_stamps'].append(conversions.time_to_ns(msg.markers[0].header.stamp))

    def on_description(msg):
        import xml.etree.ElementTree as ElementTree
        root = ElementTree.fromstring(msg.data)
        summary['descriptions'] += 1
        summary['description_joints'] = sum(j.get('type') != 'fixed' for j in root.iter('joint'))
        summary['description_root'] = next(root.iter('link')).get('name')
        summary['description_links'] = [link.get('name') for link in root.iter('link')]

    def on_tf(msg):
        for item in msg.transforms:
            if item.child_frame_id not in summary['tf_frames']:
                summary['tf_frames'].append(item.child_frame_id)
            if item.header.frame_id not in summary['tf_parents']:
                summary['tf_parents'].append(item.header.frame_id)

    def on_joints(msg):
        if msg.header.frame_id not in summary['joint_frame_ids']:
            summary['joint_frame_ids'].append(msg.header.frame_id)

    def on_diagnostics(msg):
        for status in msg.status:
            if status.name not in summary['diagnostics']:
                summary['diagnostics'].append(status.name)
            if status.name.endswith('hmmapf_tracker: tracking'):
                summary['tracker_diagnostics'] = {kv.key: kv.value for kv in status.values}

    # What evidence nodes (if any run) republish as their maps' calibration, and what the
    # cameras of the delivered images are (for the lens scripts).
    summary['evidence_infos'] = {}
    summary['delivered_cameras'] = {n: cameras[n].camera_info_fields() for n in sensors}

    def on_evidence_info(name, msg):
        summary['evidence_infos'][name] = {
            'distortion_model': msg.distortion_model, 'd': list(msg.d), 'k': list(msg.k),
            'width': msg.width, 'height': msg.height,
            'binning': [msg.binning_x, msg.binning_y],
            'roi': [msg.roi.x_offset, msg.roi.y_offset, msg.roi.width, msg.roi.height]}

    for n in names:
        node.create_subscription(CameraInfo, f'{ns}/{n}/hmmapf/evidence_camera_info',
                                 lambda msg, n=n: on_evidence_info(n, msg), output_qos())
    node.create_subscription(Image, f'{ns}/hmmapf/debug/cam0/image', on_debug, output_qos())
    node.create_subscription(MarkerArray, f'{ns}/hmmapf/visualization', on_visualization,
                             output_qos())
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, output_qos())
    node.create_subscription(JointState, f'{ns}/hmmapf/joint_states', on_joints, output_qos())
    node.create_subscription(String, f'{ns}/robot_description', on_description, latched_qos())
    node.create_subscription(TFMessage, '/tf', on_tf, tf_qos())
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and (any(
            p.get_subscription_count() == 0 for p in (images or compressed).values()) or (
            spec.get('paced') and node.count_publishers(f'{ns}/hmmapf/estimate') == 0)):
        rclpy.spin_once(node, timeout_sec=0.1)
    time.sleep(1.0)
    # How the tracker subscribes to the images, as the graph reports it.
    summary['image_subscriptions'] = [
        {'node': info.node_name, 'reliability': info.qos_profile.reliability.name.lower()}
        for info in node.get_subscriptions_info_by_topic(f'{ns}/{names[0]}/image_raw')]

    # Render every step's sets before publishing any: a burst then goes out back to back, and
    # no pause for rendering falls between steps. Rendering the 25 sets of 'cam1_stopped'
    # takes 0.27 s on a quiet host with nothing else running, against the bad-input test's
    # camera_timeout_s of 0.5 s; on a busy host such a pause is the likely cause of the one
    # failure seen, where every camera looked stopped.
    stamp = 1_000_000_000_000
    frame = 0
    steps = []
    for what, n_frames in spec['steps']:
        sets = []
        if what == 'rewind':              # the input starts again from its first stamp
            stamp, frame = 1_000_000_000_000, 0
            continue
        if what == 'pause':               # n_frames seconds without input
            steps.append((what, n_frames))
            continue
        for _ in range(n_frames):
            stamp += 50_000_000
            person = what not in ('background', 'empty')
            pose = scene.poses[min(frame, len(scene.poses) - 1)]
            frame += person
            if person:
                truth[stamp] = pose
            messages = []
            for n in names:
                if what == 'cam1_stopped' and n == 'cam1':
                    continue
                camera = cameras[n]
                if n in sensors:
                    picture, info = _through_sensor(sensors[n], backgrounds[n], person, pose,
                                                    scene.shape, rng, stamp)
                else:
                    picture = backgrounds[n] if not person else render_cone_image(
                        pose, scene.shape, camera, backgrounds[n])
                    picture = noisy(rng, picture)
                    info, _ = conversions.camera_to_messages(camera, stamp)
                if n == 'cam1' and spec.get('info_offset_ns'):   # a driver stamping it apart
                    info.header.stamp = conversions.ns_to_time(stamp + spec['info_offset_ns'])
                if spec.get('compressed_only'):
                    img = conversions.image_to_compressed(picture, 'png', 'bgr8', stamp,
                                                          f'{n}_optical')
                    publisher = compressed[n]
                else:
                    img = conversions.image_to_msg(picture, 'bgr8', stamp, f'{n}_optical')
                    publisher = images[n]
                if n == 'cam1':
                    if what == 'wrong_encoding':
                        img.encoding = '16UC1'
                    elif what == 'size_mismatch':
                        img = conversions.image_to_msg(picture[:60, :80].copy(), 'bgr8',
                                                       stamp, f'{n}_optical')
                    elif what == 'zero_k':
                        info.k = [0.0] * 9
                    elif what == 'nan_k':
                        info.k = [float('nan')] + list(info.k)[1:]
                    elif what == 'unknown_lens':
                        info.distortion_model = 'fov'
                    elif what == 'frame_moved':     # a frame that is nowhere on TF
                        info.header.frame_id = 'cam1_elsewhere'
                    elif what == 'corrupt_compressed':
                        img = CompressedImage(format='jpeg', data=bytes(range(256)) * 20)
                        img.header = info.header
                        publisher = compressed[n]
                messages += [(publisher, img), (infos[n], info)]
            sets.append((stamp, messages))
        steps.append((what, sets))
    tf = node.create_publisher(TFMessage, '/tf', tf_qos()) if moving else None
    for what, sets in steps:
        if what == 'pause':
            end = time.monotonic() + sets
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
            continue
        burst = what == 'burst'        # published back to back, no pause between sets
        paced = spec.get('paced') is True or what in spec.get('paced', ())
        for i, (set_stamp, messages) in enumerate(sets):
            n_before = len(received)
            if moving:
                moving.header.stamp = messages[0][1].header.stamp
                tf.publish(TFMessage(transforms=[moving]))
            for publisher, msg in messages:
                publisher.publish(msg)
            if paced:
                # A replayed input repeats its stamps: only an answer received since counts.
                end = time.monotonic() + PACE_TIMEOUT_S
                while not any(r['stamp'] == set_stamp for r in received[n_before:]):
                    if time.monotonic() > end:
                        summary['unanswered'].append(set_stamp)
                        break
                    rclpy.spin_once(node, timeout_sec=0.005)
                continue
            pause = STOPPED_PERIOD_S if what == 'cam1_stopped' else PERIOD_S
            if burst:
                # Back to back; after the last one a quiet second, as when input resumes after
                # a stall, so that no later set overtakes the burst's newest before the node
                # gets to it (on a busy host that took longer than rendering the next sets).
                pause = 1.0 if i == len(sets) - 1 else 0.0
            end = time.monotonic() + pause
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.005)
    end = time.monotonic() + 3.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    # Which of the first camera's image topics the tracker subscribed to.
    for key, topic in (('raw_subscribers', f'{ns}/{names[0]}/image_raw'),
                       ('compressed_subscribers', f'{ns}/{names[0]}/image_raw/compressed')):
        summary[key] = sorted(i.node_name for i in node.get_subscriptions_info_by_topic(topic))
    if spec.get('stray_info_hz'):
        summary['stray_infos_sent'] = summary_stray['sent']
    for item in received:
        print(json.dumps(item))
    print(json.dumps({'summary': summary}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _through_sensor(sensor, background, person, pose, shape, rng, stamp):
    """(image, camera_info) of a camera whose driver crops to a roi and bins the sensor."""
    import cv2
    full, binning, (x0, y0, width, height) = sensor
    backdrop = cv2.resize(background, (full.width, full.height),
                          interpolation=cv2.INTER_LINEAR)
    picture = backdrop if not person else render_cone_image(pose, shape, full, backdrop)
    width, height = (width or full.width), (height or full.height)
    crop = picture[y0:y0 + height, x0:x0 + width].astype(np.float32)
    h, w = height // binning, width // binning
    binned = crop[:h * binning, :w * binning].reshape(h, binning, w, binning, 3).mean(
        axis=(1, 3))
    info, _ = conversions.camera_to_messages(full, stamp)
    info.binning_x = info.binning_y = binning
    info.roi.x_offset, info.roi.y_offset, info.roi.width, info.roi.height = x0, y0, width, height
    return noisy(rng, np.round(binned).astype(np.uint8)), info


SCRIPTS = {
    # A bad frame is only decoded, and named, if its set is filtered: the first person sets
    # (automatic initialisation, the slowest step) come well before the first bad one, each
    # bad case has 3 sets, and every step is paced but cam1_stopped, whose silence the tracker
    # notices by its clock, and cam1_back (person sets, cam1 again): the set during which a
    # camera returns can be lost (the tracker starts its synchroniser again), and a paced
    # feeder would then wait so long that every camera looked stopped.
    'bad_input': {
        'cameras': ['cam0', 'cam1', 'cam2'], 'posed': ['cam0', 'cam1'],
        'paced': ('background', 'person', 'wrong_encoding', 'size_mismatch', 'zero_k', 'nan_k',
                  'empty'),
        'steps': [
            ('background', 6), ('person', 8),
            ('wrong_encoding', 3), ('person', 2), ('size_mismatch', 3), ('person', 2),
            ('zero_k', 3), ('person', 2), ('nan_k', 3), ('person', 2),
            ('empty', 3), ('person', 4),
            ('cam1_stopped', 25), ('cam1_back', 6),
        ]},
    # after tracking starts, bursts of 5 sets published back to back (as after a stall)
    'bursts': {
        'cameras': ['cam0', 'cam1'], 'posed': ['cam0', 'cam1'],
        'steps': [('background', 6), ('person', 6), ('burst', 5), ('person', 3),
                  ('burst', 5), ('person', 3)]},
    # cameras that offer compressed images only (PNG), two of cam1's corrupt
    'compressed_only': {
        'cameras': ['cam0', 'cam1'], 'posed': ['cam0', 'cam1'], 'compressed_only': True,
        'paced': True,
        'steps': [('background', 6), ('person', 4), ('corrupt_compressed', 2), ('person', 4)]},
    # a camera driver that publishes with the sensor-data QoS (best effort), 16 person sets
    'best_effort': {
        'cameras': ['cam0', 'cam1'], 'posed': ['cam0', 'cam1'], 'best_effort': True,
        'paced': True,
        'steps': [('background', 6), ('person', 16)]},
    # 16 person sets, and the same with a second, static camera_info publisher on cam0 (stamp
    # 0, 5 Hz) beside the driver's
    'walk': {
        'cameras': ['cam0', 'cam1'], 'posed': ['cam0', 'cam1'], 'paced': True,
        'steps': [('background', 6), ('person', 16)]},
    'walk_stray_info': {
        'cameras': ['cam0', 'cam1'], 'posed': ['cam0', 'cam1'], 'paced': True,
        'stray_info_hz': 5.0, 'steps': [('background', 6), ('person', 16)]},
    # cameras named with a namespace of their own: rig/left/image_raw, ...
    'rig_names': {
        'cameras': ['rig/left', 'rig/right'], 'posed': ['rig/left', 'rig/right'], 'paced': True,
        'steps': [('background', 6), ('person', 10)]},
    # extrinsics from TF only: the optical frames in 'map' on /tf_static, no camera_pose
    'tf_extrinsics': {
        'cameras': ['cam0', 'cam1'], 'posed': [], 'tf_parent': 'map', 'paced': True,
        'steps': [('background', 6), ('person', 10)]},
    # a bag played twice with its recorded stamps: the stamps jump back to the start
    'replayed': {
        'cameras': ['cam0', 'cam1'], 'posed': ['cam0', 'cam1'], 'paced': True,
        'steps': [('background', 6), ('person', 8), ('rewind', 0), ('background', 6),
                  ('person', 8)]},
    # a tracker started while the person is in view learns them into its background; the
    # input then starts again (stamps jump back 0.65 s, beyond jump_back_s) with the empty room
    'person_first': {
        'cameras': ['cam0', 'cam1'], 'posed': ['cam0', 'cam1'], 'paced': True,
        'steps': [('person', 14), ('rewind', 0), ('background', 6), ('person', 8)]},
    # nobody walks: background, then the empty room (a second tracker's input)
    'empty_room': {
        'cameras': ['cam0', 'cam1'], 'posed': ['cam0', 'cam1'], 'paced': True,
        'steps': [('background', 6), ('empty', 10)]},
    # cam1's driver stamps camera_info 8 ms after its image (the default slop is 5 ms): 12
    # sets unpaced (no set completes until the tracker has judged 10 camera_info messages and
    # pairs cam1's by arrival), a pause, then the empty room and the person paced
    'info_offset': {
        'cameras': ['cam0', 'cam1'], 'posed': ['cam0', 'cam1'], 'info_offset_ns': 8_000_000,
        'paced': ('empty', 'person'),
        'steps': [('background', 12), ('pause', 2), ('empty', 8), ('person', 16)]},
    # extrinsics from TF; for 4 sets cam1's camera_info names a frame nowhere on TF, then its
    # own again
    'frame_change': {
        'cameras': ['cam0', 'cam1'], 'posed': [], 'tf_parent': 'map', 'paced': True,
        'steps': [('background', 6), ('person', 6), ('frame_moved', 4), ('person', 6)]},
    # the same, paced: for a tracker that pairs camera_info by arrival and so answers every set
    'info_offset_paced': {
        'cameras': ['cam0', 'cam1'], 'posed': ['cam0', 'cam1'], 'info_offset_ns': 8_000_000,
        'paced': True, 'steps': [('background', 6), ('person', 30)]},
    # every lens model: cam0 a rational_polynomial lens, cam1 a fisheye (equidistant) whose
    # driver crops a roi of the 640x480 sensor and bins it 2x2; then 3 sets in which cam1's
    # camera_info names a model the tracker does not know
    'lenses': {
        'cameras': ['cam0', 'cam1'], 'posed': ['cam0', 'cam1'],
        'lenses': {
            'cam0': {'model': 'rational_polynomial',
                     'd': [0.42, -0.05, 0.0007, -0.0004, -0.002, 0.78, 0.02, -0.01]},
            'cam1': {'model': 'equidistant', 'd': [-0.012, 0.031, -0.024, 0.006],
                     'binning': 2, 'roi': (16, 8, 608, 464)}},
        'steps': [('background', 6), ('person', 14), ('unknown_lens', 3), ('person', 6)]},
    # the optical frames on /tf_static in a 'rig' frame, the rig in 'map' on /tf only (with
    # every set, as a robot's odometry): no camera_pose; 16 person sets, as the tracker then
    # also takes in /tf (its own frames among it) on a host that may be busy
    'tf_moving': {
        'cameras': ['cam0', 'cam1'], 'posed': [], 'tf_parent': 'map', 'tf_rig': 'rig',
        'steps': [('background', 6), ('person', 16)]},
    # calibration from a rig file: no camera_pose topic at all; 20 person sets, 50 ms apart
    # in stamp, so that outputs at 5 Hz come several times
    'calibration_file': {
        'cameras': ['cam0', 'cam1'], 'posed': [], 'paced': True,
        'steps': [('background', 6), ('person', 20)]},
}

if __name__ == '__main__':
    sys.exit(main(*sys.argv[1:3]))
