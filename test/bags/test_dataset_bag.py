"""Dataset bags: written by DatasetBagWriter, read back with rosbags and with mcap."""

import cv2
import numpy as np
import pytest
import yaml

from hmmapf_ros.bags.dataset_writer import (
    DATASET_EPOCH_NS, DatasetBagSettings, frame_stamp_ns,
)
from hmmapf_ros.body import DOF_NAMES, MARKER_NAMES
from hmmapf_ros.camera import Camera
from hmmapf_ros.errors import BagError, ConfigError
from hmmapf_ros.render.dataset import render_dataset_bag
from hmmapf_ros.camera.rig import load_rig
from hmmapf_ros.render.sequence import centre_trial, SequenceRenderer
from hmmapf_ros.render.synthetic import synthetic_walk_trial

N_BACKGROUND = 3
N_PERSON = 5
SEED = 11


def _rig():
    return load_rig().subset(['cam0', 'cam2']).scaled(0.25)


def _trial():
    return synthetic_walk_trial(40)


def _write(path, compression):
    return render_dataset_bag(_trial(), _rig(), path, seed=SEED, n_frames=N_PERSON,
                              first_frame=10, n_background_frames=N_BACKGROUND,
                              bag_settings=DatasetBagSettings(compression=compression))


def _rerender():
    """The same sequence again, frame by frame (same seed: the same images)."""
    centred = centre_trial(_trial(), N_PERSON, 10)
    sequence = SequenceRenderer(centred, _rig().cameras, rng=np.random.default_rng(SEED),
                                n_background_frames=N_BACKGROUND)
    return [sequence.render(k) for k in range(sequence.n_frames)]


@pytest.fixture(scope='module')
def reference():
    return _rerender()


def _read_rosbags(path):
    from rosbags.highlevel import AnyReader
    from hmmapf_ros.bags.types import project_typestore
    out = []
    with AnyReader([path], default_typestore=project_typestore()) as reader:
        for connection, timestamp, raw in reader.messages():
            out.append((connection.topic, timestamp,
                        reader.deserialize(raw, connection.msgtype)))
    return out


def _decode(msg):
    if hasattr(msg, 'format'):
        bgr = cv2.imdecode(np.asarray(msg.data, dtype=np.uint8), cv2.IMREAD_COLOR)
        return bgr[..., ::-1]
    assert msg.encoding == 'rgb8' and msg.step == 3 * msg.width
    return np.asarray(msg.data, dtype=np.uint8).reshape(msg.height, msg.width, 3)


def _stamp(msg):
    header = msg.transforms[0].header if hasattr(msg, 'transforms') else msg.header
    return header.stamp.sec * 10**9 + header.stamp.nanosec


@pytest.mark.parametrize('compression', ['png', 'jpeg', 'none'])
def test_bag_reads_back_with_rosbags(tmp_path, reference, compression):
    bag = tmp_path / f'bag_{compression}'
    summary = _write(bag, compression)
    assert summary.n_frames == N_BACKGROUND + N_PERSON and summary.size_bytes > 0
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert metadata['version'] == 9 and metadata['storage_identifier'] == 'mcap'
    assert len(list(bag.glob('*.mcap'))) == 1
    messages = _read_rosbags(bag)
    rig = _rig()
    suffix = '' if compression == 'none' else '/compressed'
    counts = {}
    for topic, _, _ in messages:
        counts[topic] = counts.get(topic, 0) + 1
    expected = {'/dataset/description': 1, '/tf_static': 1, '/ground_truth/markers': N_PERSON,
                '/ground_truth/joint_states': N_PERSON}
    for cam in rig.cameras:
        expected.update({f'/{cam.name}/camera_pose': 1,
                         f'/{cam.name}/image_raw{suffix}': N_BACKGROUND + N_PERSON,
                         f'/{cam.name}/camera_info': N_BACKGROUND + N_PERSON})
    assert counts == expected

    # Static messages first, at the epoch; then frames in time order.
    assert [t for t, _, _ in messages[:4]] == ['/dataset/description', '/cam0/camera_pose',
                                              '/cam2/camera_pose', '/tf_static']
    assert all(ts == DATASET_EPOCH_NS for _, ts, _ in messages[:4])
    times = [ts for _, ts, _ in messages]
    assert times == sorted(times)
    for topic, timestamp, msg in messages[1:]:
        assert _stamp(msg) == timestamp   # log time = header stamp

    description = yaml.safe_load(messages[0][2].data)
    assert description['n_background_frames'] == N_BACKGROUND
    assert description['n_frames'] == N_BACKGROUND + N_PERSON
    assert description['cameras'] == ['cam0', 'cam2'] and description['fps'] == 60.0
    assert description['subject'] == 'synthetic' and description['seed'] == SEED

    by_topic = {}
    for topic, timestamp, msg in messages:
        by_topic.setdefault(topic, []).append((timestamp, msg))
    tf_static = {t.child_frame_id: t for t in by_topic['/tf_static'][0][1].transforms}
    assert sorted(tf_static) == sorted(f'{cam.name}_optical' for cam in rig.cameras)
    for cam_index, cam in enumerate(rig.cameras):
        pose = by_topic[f'/{cam.name}/camera_pose'][0][1]
        assert pose.header.frame_id == 'world'
        # the same pose on /tf_static, as world -> <cam>_optical
        tf = tf_static[f'{cam.name}_optical']
        assert tf.header.frame_id == 'world'
        assert [tf.transform.translation.x, tf.transform.translation.y,
                tf.transform.translation.z] == [pose.pose.position.x, pose.pose.position.y,
                                                pose.pose.position.z]
        assert [tf.transform.rotation.x, tf.transform.rotation.w] == [
            pose.pose.orientation.x, pose.pose.orientation.w]
        images = by_topic[f'/{cam.name}/image_raw{suffix}']
        infos = by_topic[f'/{cam.name}/camera_info']
        for k, ((t_img, image), (t_info, info)) in enumerate(zip(images, infos)):
            assert t_img == t_info == frame_stamp_ns(k, 60.0)
            assert image.header.frame_id == info.header.frame_id == f'{cam.name}_optical'
            decoded = _decode(image)
            assert decoded.shape == (cam.height, cam.width, 3)
            rendered = reference[k].views[cam_index].image
            if compression == 'jpeg':
                assert image.format == 'jpeg'
                assert np.mean(np.abs(decoded.astype(float) - rendered)) < 6.0   # lossy, noisy
            else:
                np.testing.assert_array_equal(decoded, rendered)
        # The calibration in the bag is the rig's camera.
        again = Camera.from_camera_info(
            cam.name, info.width, info.height, info.k, info.d,
            [pose.pose.position.x, pose.pose.position.y, pose.pose.position.z],
            [pose.pose.orientation.x, pose.pose.orientation.y, pose.pose.orientation.z,
             pose.pose.orientation.w])
        points = np.array([[0.0, 0.0, 1.0], [0.5, -1.0, 0.2], [-0.4, 1.5, 1.7]])
        np.testing.assert_allclose(again.project(points)[0], cam.project(points)[0], atol=1e-6)
        assert info.distortion_model == 'plumb_bob'

    for k, (timestamp, joints) in enumerate(by_topic['/ground_truth/joint_states']):
        assert timestamp == frame_stamp_ns(N_BACKGROUND + k, 60.0)
        assert list(joints.name) == list(DOF_NAMES)
        np.testing.assert_allclose(joints.position, reference[N_BACKGROUND + k].pose)
    for k, (timestamp, markers) in enumerate(by_topic['/ground_truth/markers']):
        assert timestamp == frame_stamp_ns(N_BACKGROUND + k, 60.0)
        assert list(markers.names) == list(MARKER_NAMES) and markers.header.frame_id == 'world'
        np.testing.assert_allclose([[p.x, p.y, p.z] for p in markers.positions],
                                   reference[N_BACKGROUND + k].markers)


def test_bag_reads_back_with_mcap(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    bag = tmp_path / 'bag'
    _write(bag, 'png')
    with open(next(bag.glob('*.mcap')), 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.chunk_indexes and all(c.compression == 'zstd'
                                             for c in summary.chunk_indexes)
        decoded = list(reader.iter_decoded_messages())
    topics = {}
    for schema, channel, message, ros_msg in decoded:
        topics[channel.topic] = topics.get(channel.topic, 0) + 1
        if channel.topic != '/dataset/description':
            assert message.log_time == _stamp(ros_msg)
        if channel.topic == '/cam2/image_raw/compressed':
            image = cv2.imdecode(np.frombuffer(ros_msg.data, np.uint8), cv2.IMREAD_COLOR)
            assert image.shape == (120, 160, 3) and ros_msg.format == 'png'
        if channel.topic == '/ground_truth/markers':
            assert schema.name == 'hmmapf_ros/msg/MarkerSet' and len(ros_msg.positions) == 15
    assert topics['/cam2/image_raw/compressed'] == N_BACKGROUND + N_PERSON
    assert topics['/ground_truth/joint_states'] == N_PERSON


def test_background_frames_show_no_person_and_person_frames_do(reference):
    for frame in reference[:N_BACKGROUND]:
        assert not frame.has_person
        assert not any(view.person_mask.any() for view in frame.views)
    for frame in reference[N_BACKGROUND:]:
        assert frame.has_person
        assert all(view.person_mask.sum() > 30 for view in frame.views)


def test_markers_through_the_bag_calibration_land_on_the_person(tmp_path, reference):
    """Ground truth read from the bag, projected with the bag's camera_info and pose."""
    bag = tmp_path / 'bag'
    _write(bag, 'jpeg')
    messages = _read_rosbags(bag)
    poses = {t.split('/')[1]: m for t, _, m in messages if t.endswith('camera_pose')}
    infos = {}
    for topic, _, msg in messages:
        if topic.endswith('camera_info'):
            infos.setdefault(topic.split('/')[1], msg)
    cameras = []
    for name in ('cam0', 'cam2'):
        info, pose = infos[name], poses[name].pose
        cameras.append(Camera.from_camera_info(
            name, info.width, info.height, info.k, info.d,
            [pose.position.x, pose.position.y, pose.position.z],
            [pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w]))
    markers = [m for t, _, m in messages if t == '/ground_truth/markers']
    inside = total = 0
    for k, msg in enumerate(markers):
        points = np.array([[p.x, p.y, p.z] for p in msg.positions])
        for cam, view in zip(cameras, reference[N_BACKGROUND + k].views):
            uv, in_front = cam.project(points)
            px = np.round(uv).astype(int)
            ok = in_front & (px[:, 0] >= 0) & (px[:, 0] < cam.width) & (px[:, 1] >= 0) & \
                (px[:, 1] < cam.height)
            total += ok.sum()
            # At quarter resolution a limb is ~3 px wide: allow one pixel of slack.
            mask = cv2.dilate(view.person_mask.astype(np.uint8), np.ones((3, 3), np.uint8))
            inside += mask[px[ok, 1], px[ok, 0]].sum()
    assert total == 15 * N_PERSON * len(cameras)
    assert inside >= 0.9 * total


def test_existing_bag_is_not_overwritten(tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    with pytest.raises(BagError, match='exists'):
        _write(bag, 'png')
    with pytest.raises(BagError, match='too long'):
        _write(tmp_path / ('b' * 252), 'png')


def test_bad_bag_settings_are_refused():
    with pytest.raises(ConfigError, match='compression'):
        DatasetBagSettings(compression='gif')
    with pytest.raises(ConfigError, match='jpeg_quality'):
        DatasetBagSettings(jpeg_quality=0)


def test_cli_writes_a_bag_and_a_contact_sheet(tmp_path, capsys):
    from hmmapf_ros.cli.render_dataset import main
    bag = tmp_path / 'cli_bag'
    sheet = tmp_path / 'sheet.png'
    assert main(['--trial', 'synthetic', '--out', str(bag), '--frames', '2',
                 '--background-frames', '1', '--scale', '0.25', '--seed', '3',
                 '--compression', 'png', '--contact-sheet', str(sheet)]) == 0
    out = capsys.readouterr()
    assert 'MiB' in out.out and 'frame 3/3' in out.err
    image = cv2.imread(str(sheet))
    assert image.shape == (240, 320, 3)   # 2 x 2 tiles of 160 x 120
    assert len(_read_rosbags(bag)) == 1 + 1 + 4 * (1 + 2 * 3) + 2 * 2      # + /tf_static
    # Bad input: an unknown trial, an existing output directory.
    assert main(['--trial', 'nope', '--out', str(tmp_path / 'x'), '--quiet']) == 2
    assert main(['--trial', 'synthetic', '--out', str(bag), '--quiet', '--frames', '1',
                 '--scale', '0.25']) == 2
