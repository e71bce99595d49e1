"""hmmapf_ros.ros.conversions: round trips between messages and arrays."""

import cv2
import numpy as np
import pytest

from helpers.bags import DOF_NAMES, MARKER_NAMES
from helpers.ros import require_built_package
from hmmapf_ros.errors import CalibrationError, ConfigError, EvidenceError

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def conv():
    require_built_package()
    from hmmapf_ros.ros import conversions
    return conversions


@pytest.mark.parametrize('encoding', ['rgb8', 'bgr8', 'mono8'])
def test_image_round_trip(conv, rng, encoding):
    shape = (7, 11) if encoding == 'mono8' else (7, 11, 3)
    image = rng.integers(0, 256, size=shape, dtype=np.uint8)
    msg = conv.image_to_msg(image, encoding, stamp_ns=5 * 10**9 + 3, frame_id='cam0_optical')
    assert (msg.height, msg.width, msg.encoding) == (7, 11, encoding)
    assert msg.step == 11 * (1 if encoding == 'mono8' else 3)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (5, 3)
    np.testing.assert_array_equal(conv.msg_to_image(msg), image)


def test_image_with_padded_rows(conv, rng):
    from sensor_msgs.msg import Image
    image = rng.integers(0, 256, size=(5, 6, 3), dtype=np.uint8)
    step = 6 * 3 + 14  # e.g. rows aligned to 32 bytes
    rows = np.full((5, step), 77, dtype=np.uint8)
    rows[:, :18] = image.reshape(5, 18)
    msg = Image(height=5, width=6, encoding='rgb8', step=step)
    msg.data = rows.reshape(-1)[:step * 4 + 18].tobytes()  # the last row unpadded
    np.testing.assert_array_equal(conv.msg_to_image(msg), image)
    msg.encoding = 'bgr8'
    np.testing.assert_array_equal(conv.msg_to_image(msg, 'rgb8'), image[:, :, ::-1])


def test_encoding_conversions(conv, rng):
    image = rng.integers(0, 256, size=(4, 5, 3), dtype=np.uint8)
    msg = conv.image_to_msg(image)  # rgb8 by shape
    np.testing.assert_array_equal(conv.msg_to_image(msg, 'bgr8'), image[:, :, ::-1])
    gray = conv.msg_to_image(msg, 'mono8')
    want = np.round(image @ np.array([0.299, 0.587, 0.114]))
    np.testing.assert_allclose(gray, want, atol=1)
    assert conv.image_to_msg(gray).encoding == 'mono8'


def test_bad_images(conv):
    from sensor_msgs.msg import Image
    with pytest.raises(EvidenceError, match='uint8'):
        conv.image_to_msg(np.zeros((2, 2, 3), np.float32))
    with pytest.raises(EvidenceError, match='shape'):
        conv.image_to_msg(np.zeros((2, 2, 4), np.uint8))
    msg = Image(height=4, width=4, encoding='rgb8', step=12)
    msg.data = bytes(40)
    with pytest.raises(EvidenceError, match='needs 48 bytes of data, got 40'):
        conv.msg_to_image(msg)
    msg.step = 10
    with pytest.raises(EvidenceError, match='step 10 is less than'):
        conv.msg_to_image(msg)
    msg.encoding = '16UC1'
    with pytest.raises(EvidenceError, match="got '16UC1'"):
        conv.msg_to_image(msg)


def test_image_cdr_agrees_with_rosbags(conv, rng):
    """rclpy's serialisation of our Image reads back through rosbags as the same pixels."""
    from rclpy.serialization import serialize_message
    from hmmapf_ros.bags.types import project_typestore
    image = rng.integers(0, 256, size=(3, 4, 3), dtype=np.uint8)
    data = serialize_message(conv.image_to_msg(image, 'bgr8', 42, 'cam1_optical'))
    msg = project_typestore().deserialize_cdr(data, 'sensor_msgs/msg/Image')
    assert (msg.encoding, msg.step, msg.header.frame_id) == ('bgr8', 12, 'cam1_optical')
    np.testing.assert_array_equal(msg.data.reshape(3, 4, 3), image)


def test_compressed_png_is_lossless_and_jpeg_close(conv, rng):
    image = rng.integers(0, 256, size=(16, 24, 3), dtype=np.uint8)
    png = conv.image_to_compressed(image, 'png', stamp_ns=9, frame_id='cam0_optical')
    assert png.format == 'png' and png.header.frame_id == 'cam0_optical'
    np.testing.assert_array_equal(conv.compressed_to_image(png), image)
    np.testing.assert_array_equal(conv.compressed_to_image(png, 'bgr8'), image[:, :, ::-1])
    smooth = np.broadcast_to(np.linspace(0, 255, 24, dtype=np.uint8)[None, :, None],
                             (16, 24, 3)).copy()
    jpeg = conv.image_to_compressed(smooth, 'jpeg', jpeg_quality=95)
    jpeg.format = 'rgb8; jpeg compressed bgr8'  # image_transport's style
    np.testing.assert_allclose(conv.compressed_to_image(jpeg).astype(float), smooth, atol=8)
    gray = conv.image_to_compressed(image[:, :, 0], 'png')
    np.testing.assert_array_equal(conv.compressed_to_image(gray, 'mono8'), image[:, :, 0])


@pytest.mark.parametrize('fmt', ['jpeg', 'png'])
@pytest.mark.parametrize('reduction', [2, 4, 8])
def test_compressed_image_decoded_at_reduced_size(conv, rng, fmt, reduction):
    # A smooth image: the reduced decode (reduced inverse DCT for JPEG) must be close to the
    # area average of the full decode.
    image = cv2.resize(rng.uniform(0, 255, (6, 8, 3)), (64, 48),
                       interpolation=cv2.INTER_CUBIC).clip(0, 255).astype(np.uint8)
    msg = conv.image_to_compressed(image, fmt, jpeg_quality=95)
    full = conv.compressed_to_image(msg, 'rgb8')
    small = conv.compressed_to_image(msg, 'rgb8', reduction=reduction)
    size = (64 // reduction, 48 // reduction)
    assert small.shape == (size[1], size[0], 3)
    area = cv2.resize(full, size, interpolation=cv2.INTER_AREA)
    assert np.abs(small.astype(float) - area).mean() < 3.0
    gray = conv.compressed_to_image(msg, 'mono8', reduction=reduction)
    assert gray.shape == (size[1], size[0])
    with pytest.raises(EvidenceError, match='reduction must be one of'):
        conv.compressed_to_image(msg, 'rgb8', reduction=3)


def test_corrupt_compressed_image(conv, rng):
    image = rng.integers(0, 256, size=(8, 8, 3), dtype=np.uint8)
    msg = conv.image_to_compressed(image, 'png')
    msg.data = msg.data[:20]
    with pytest.raises(EvidenceError, match='does not decode'):
        conv.compressed_to_image(msg)
    msg.data = bytes(100)
    with pytest.raises(EvidenceError, match='does not decode'):
        conv.compressed_to_image(msg)
    msg.format = 'tiff'
    with pytest.raises(EvidenceError, match='png or jpeg'):
        conv.compressed_to_image(msg)


def test_camera_info_fields_round_trip(conv, rng):
    fields = {'width': 640, 'height': 480, 'distortion_model': 'plumb_bob',
              'd': rng.normal(size=5) * 0.01,
              'k': np.array([500.0, 0, 320, 0, 510, 240, 0, 0, 1]),
              'r': np.eye(3).reshape(-1),
              'p': np.array([500.0, 0, 320, 0, 0, 510, 240, 0, 0, 0, 1, 0]),
              'binning_x': 2, 'binning_y': 4,
              'roi': {'x_offset': 8, 'y_offset': 6, 'width': 320, 'height': 240,
                      'do_rectify': True}}
    msg = conv.fields_to_camera_info(fields, stamp_ns=7 * 10**9, frame_id='cam2_optical')
    assert msg.header.frame_id == 'cam2_optical' and msg.header.stamp.sec == 7
    assert (msg.binning_x, msg.binning_y, msg.roi.x_offset, msg.roi.do_rectify) == \
        (2, 4, 8, True)
    back = conv.camera_info_to_fields(msg)
    assert back.keys() == fields.keys()
    for key, value in fields.items():
        if key == 'roi':
            assert back[key] == value
        else:
            np.testing.assert_array_equal(back[key], value)
    plain = conv.camera_info_to_fields(conv.fields_to_camera_info(
        {k: v for k, v in fields.items() if k not in ('binning_x', 'binning_y', 'roi')}))
    assert (plain['binning_x'], plain['binning_y']) == (0, 0)
    assert set(plain['roi'].values()) == {0, False}
    with pytest.raises(CalibrationError, match='k must have 9 values'):
        conv.fields_to_camera_info(dict(fields, k=np.zeros(8)))
    with pytest.raises(CalibrationError, match='lack p'):
        conv.fields_to_camera_info({k: v for k, v in fields.items() if k != 'p'})


def test_pose_round_trip(conv, rng):
    position = rng.normal(size=3)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    msg = conv.fields_to_pose_stamped(position, q, stamp_ns=10**9, frame_id='world')
    assert msg.header.frame_id == 'world'
    back_p, back_q = conv.pose_to_fields(msg)
    np.testing.assert_array_equal(back_p, position)
    np.testing.assert_array_equal(back_q, q)
    np.testing.assert_array_equal(conv.pose_to_fields(msg.pose)[0], position)


LENSES = {'plumb_bob': [-0.21, 0.09, 0.0012, -0.0008, -0.018],
          'rational_polynomial': [0.42, -0.05, 0.0007, -0.0004, -0.002, 0.78, 0.02, -0.01],
          'equidistant': [-0.012, 0.031, -0.024, 0.006]}


def _lens_camera(model):
    from hmmapf_ros.camera import Camera
    return Camera.look_at('cam3', [[610.0, 0.0, 318.5], [0.0, 605.0, 243.0], [0.0, 0.0, 1.0]],
                          LENSES[model], 640, 480, eye=(3.0, -2.0, 2.2), target=(0.0, 0.0, 1.0),
                          distortion_model=model)


@pytest.mark.parametrize('model', sorted(LENSES))
def test_camera_messages_round_trip_every_lens_model(conv, rng, model):
    camera = _lens_camera(model)
    info, pose = conv.camera_to_messages(camera, stamp_ns=3)
    assert info.header.frame_id == 'cam3_optical' and pose.header.frame_id == 'world'
    assert info.distortion_model == model and len(info.d) == len(LENSES[model])
    back = conv.camera_from_messages('cam3', info, pose)
    assert back.distortion_model == model
    np.testing.assert_array_equal(back.D, camera.D)
    np.testing.assert_allclose(back.K, camera.K, rtol=0, atol=0)
    # Known points project to the same pixels and come back along rays through them.
    points = rng.uniform([-1.0, -1.0, 0.0], [1.0, 1.0, 2.0], size=(200, 3))
    uv, in_front = back.project(points)
    assert in_front.all()
    np.testing.assert_allclose(uv, camera.project(points)[0], rtol=0, atol=1e-9)
    origins, directions = back.pixel_rays(uv)
    offsets = points - origins
    miss = offsets - np.einsum('ij,ij->i', offsets, directions)[:, None] * directions
    assert np.linalg.norm(miss, axis=1).max() < 1e-6


def test_camera_messages_of_a_binned_region(conv, rng):
    """roi and binning: the camera of the delivered (cropped, binned) image."""
    full = _lens_camera('equidistant')
    info, pose = conv.camera_to_messages(full)
    info.binning_x, info.binning_y = 2, 2
    info.roi.x_offset, info.roi.y_offset, info.roi.width, info.roi.height = 64, 32, 480, 400
    info.roi.do_rectify = True          # concerns image_rect only: the raw region is read
    camera = conv.camera_from_messages('cam3', info, pose)
    assert (camera.width, camera.height) == (240, 200)
    np.testing.assert_allclose(camera.K, full.binned_region(64, 32, 480, 400, 2, 2).K,
                               rtol=0, atol=0)
    points = rng.uniform([-0.5, -0.5, 0.5], [0.5, 0.5, 1.5], size=(100, 3))
    uv_full, _ = full.project(points)
    uv, _ = camera.project(points)
    np.testing.assert_allclose(uv_full, [64.0, 32.0] + 2.0 * uv + 0.5, rtol=0, atol=1e-9)
    # The evidence node republishes a camera of its maps' grid: no roi, no binning, the
    # adjusted K, the same lens.
    again = conv.camera_from_messages('cam3', conv.fields_to_camera_info(
        camera.camera_info_fields()), pose)
    np.testing.assert_allclose(again.project(points)[0], uv, rtol=0, atol=1e-9)
    assert again.distortion_model == 'equidistant'
    info.roi.x_offset = 200
    with pytest.raises(CalibrationError, match='cam3: roi 480x400 at .200, 32. reaches beyond'):
        conv.camera_from_messages('cam3', info, pose)


@pytest.mark.parametrize('model, d, match', [
    ('fov', [0.9], "cam3: distortion model 'fov' is not supported; supported: plumb_bob, "
                   'rational_polynomial, equidistant'),
    ('equidistant', [0.0] * 5, 'cam3: D of the equidistant model must hold 0 or 4'),
    ('rational_polynomial', [0.0] * 14, 'must hold 0 or 8 coefficients, got 14'),
])
def test_unknown_lens_models_are_refused_by_name(conv, model, d, match):
    info, pose = conv.camera_to_messages(_lens_camera('plumb_bob'))
    info.distortion_model, info.d = model, d
    with pytest.raises(CalibrationError, match=match):
        conv.camera_from_messages('cam3', info, pose)


def test_an_empty_distortion_model_follows_the_coefficients(conv):
    info, pose = conv.camera_to_messages(_lens_camera('rational_polynomial'))
    info.distortion_model = ''
    assert conv.camera_from_messages('cam3', info, pose).distortion_model == \
        'rational_polynomial'
    info.d = []
    assert conv.camera_from_messages('cam3', info, pose).distortion_model == 'plumb_bob'


def test_joint_state_round_trip_and_reordering(conv, rng):
    assert len(DOF_NAMES) == 31
    pose = rng.normal(size=31)
    msg = conv.joint_state_to_msg(pose, stamp_ns=2 * 10**9 + 1, names=DOF_NAMES)
    assert list(msg.name) == list(DOF_NAMES)
    assert len(msg.velocity) == 0 and len(msg.effort) == 0
    assert msg.header.frame_id == ''     # joint states belong to no frame (REP convention)
    np.testing.assert_array_equal(conv.msg_to_joint_positions(msg, DOF_NAMES), pose)
    # Any order, with an extra joint, comes back in DOF order.
    order = rng.permutation(31)
    msg.name = [DOF_NAMES[i] for i in order] + ['wheel']
    msg.position = [float(pose[i]) for i in order] + [9.0]
    np.testing.assert_array_equal(conv.msg_to_joint_positions(msg, DOF_NAMES), pose)
    msg.name = msg.name[1:]
    msg.position = msg.position[1:]
    with pytest.raises(ConfigError, match=f'lacks {DOF_NAMES[order[0]]}'):
        conv.msg_to_joint_positions(msg, DOF_NAMES)
    with pytest.raises(ConfigError, match='31 values, got 30'):
        conv.joint_state_to_msg(pose[:30], names=DOF_NAMES)


def test_markers_round_trip(conv, rng):
    positions = rng.normal(size=(15, 3))
    msg = conv.markers_to_msg(MARKER_NAMES, positions, stamp_ns=11)
    assert msg.header.frame_id == 'world'
    names, back = conv.msg_to_markers(msg)
    assert names == MARKER_NAMES
    np.testing.assert_array_equal(back, positions)
    with pytest.raises(ConfigError, match=r'shape \(15, 3\)'):
        conv.markers_to_msg(MARKER_NAMES, positions[:14])
    assert len(msg.spread_m) == 0                   # unknown: empty
    spread = rng.uniform(0.0, 0.2, size=15)
    with_spread = conv.markers_to_msg(MARKER_NAMES, positions, spread_m=spread)
    np.testing.assert_array_equal(np.asarray(with_spread.spread_m), spread)
    with pytest.raises(ConfigError, match=r'spread must have shape \(15,\)'):
        conv.markers_to_msg(MARKER_NAMES, positions, spread_m=spread[:3])


def test_time_round_trip(conv):
    for stamp_ns in (0, 1, 999_999_999, 1_000_000_000, 1_700_000_000_123_456_789):
        assert conv.time_to_ns(conv.ns_to_time(stamp_ns)) == stamp_ns
    assert conv.ns_to_time(np.int64(3 * 10**9 + 4)).sec == 3
    with pytest.raises(ConfigError, match='in \\[0, 2\\^31\\) s'):
        conv.ns_to_time(-1)
    with pytest.raises(ConfigError, match='integer nanoseconds'):
        conv.ns_to_time(1.5)


def test_calibration_key_changes_with_every_field_a_camera_is_built_from(conv):
    import copy
    from sensor_msgs.msg import CameraInfo
    from geometry_msgs.msg import PoseStamped
    info = CameraInfo(width=640, height=480, distortion_model='plumb_bob')
    info.d = [0.1, 0.0, 0.0, 0.0, 0.0]
    info.k = [500.0, 0, 320, 0, 500.0, 240, 0, 0, 1]
    pose = PoseStamped()
    pose.pose.orientation.w = 1.0
    key = conv.calibration_key(info, pose)
    assert conv.calibration_key(copy.deepcopy(info), copy.deepcopy(pose)) == key
    hash(key)

    def changed(edit):
        other_info, other_pose = copy.deepcopy(info), copy.deepcopy(pose)
        edit(other_info, other_pose)
        return conv.calibration_key(other_info, other_pose) != key

    assert changed(lambda i, p: setattr(i, 'distortion_model', 'equidistant'))
    assert changed(lambda i, p: setattr(i, 'width', 320))
    assert changed(lambda i, p: setattr(i, 'd', [0.1, 0.0, 0.0, 0.0, 0.01]))
    assert changed(lambda i, p: i.k.__setitem__(0, 501.0))
    assert changed(lambda i, p: i.p.__setitem__(0, 1.0))
    assert changed(lambda i, p: i.r.__setitem__(0, 1.0))
    assert changed(lambda i, p: setattr(p.pose.position, 'x', 0.5))
    assert changed(lambda i, p: setattr(p.pose.orientation, 'z', 0.1))
    assert changed(lambda i, p: setattr(i, 'binning_x', 2))
    assert changed(lambda i, p: setattr(i, 'binning_y', 2))
    for key, value in (('x_offset', 4), ('y_offset', 4), ('width', 32), ('height', 32),
                       ('do_rectify', True)):
        assert changed(lambda i, p: setattr(i.roi, key, value))


def test_evidence_maps_travel_as_32fc1_unchanged_and_bad_ones_are_refused(conv, rng):
    values = rng.random((12, 17)).astype(np.float32)
    values[0, 0], values[-1, -1] = 0.0, 1.0
    msg = conv.evidence_map_to_msg(values, stamp_ns=5, frame_id='cam0_optical')
    assert (msg.encoding, msg.width, msg.height, msg.step) == ('32FC1', 17, 12, 68)
    back = conv.msg_to_evidence_map(msg)
    assert back.dtype == np.float32 and back.flags.c_contiguous
    np.testing.assert_array_equal(back, values)
    msg.encoding = 'mono8'
    with pytest.raises(EvidenceError, match='32FC1'):
        conv.msg_to_evidence_map(msg)
    msg.encoding, msg.step = '32FC1', 64
    with pytest.raises(EvidenceError, match='cannot hold'):
        conv.msg_to_evidence_map(msg)
    outside = conv.evidence_map_to_msg(values * 2.0)
    with pytest.raises(EvidenceError, match=r'\[0, 1\]'):
        conv.msg_to_evidence_map(outside)
    with pytest.raises(EvidenceError, match='float32'):
        conv.evidence_map_to_msg(values.astype(np.float64))


def test_images_and_evidence_maps_are_read_in_place_when_their_rows_are_unpadded(conv, rng):
    image = rng.integers(0, 256, size=(6, 5, 3), dtype=np.uint8)
    msg = conv.image_to_msg(image, 'rgb8')
    decoded, encoding = conv.decode_image_msg(msg)
    assert encoding == 'rgb8' and np.shares_memory(decoded, np.frombuffer(msg.data, np.uint8))
    np.testing.assert_array_equal(decoded, image)
    values = rng.random((4, 3)).astype(np.float32)
    msg = conv.evidence_map_to_msg(values)
    back = conv.msg_to_evidence_map(msg)
    assert np.shares_memory(back, np.frombuffer(msg.data, np.uint8))
    np.testing.assert_array_equal(back, values)
    # padded rows and big-endian maps are copied, and read right
    padded = np.zeros((4, 16), np.uint8)
    padded[:, :12] = values.view(np.uint8).reshape(4, 12)
    msg.step, msg.data = 16, padded.tobytes()
    np.testing.assert_array_equal(conv.msg_to_evidence_map(msg), values)
    msg.step, msg.is_bigendian, msg.data = 12, 1, values.astype('>f4').tobytes()
    np.testing.assert_array_equal(conv.msg_to_evidence_map(msg), values)
