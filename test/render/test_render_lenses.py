"""render_dataset --lens: a rig of each lens model, rendered through the lens, weighed back.

A short synthetic walk is rendered with every camera given a typical lens of one model; the
bag's camera_info (deserialised with rclpy and converted by ``hmmapf_ros.ros.conversions``)
carries the model, and the evidence of the rendered frames, weighed with that camera, scores
the true pose above perturbed ones and above the same pose seen through the wrong lens.
"""

import numpy as np
import pytest
import yaml

from helpers.ros import require_built_package
from hmmapf_ros.body import default_body_shape
from hmmapf_ros.camera import Camera
from hmmapf_ros.camera.rig import load_rig, TYPICAL_LENSES
from hmmapf_ros.cli import render_dataset
from hmmapf_ros.evidence import CameraEvidence, EvidenceSettings
from hmmapf_ros.likelihood import log_weights

pytestmark = pytest.mark.ros

N_BACKGROUND = 12
N_PERSON = 3


def _ros_cameras(bag_path):
    """{name: Camera} of the bag's first camera_info and camera_pose, through rclpy."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import CameraInfo
    from hmmapf_ros.ros import conversions
    infos, poses = {}, {}
    with open(next(bag_path.glob('*.mcap')), 'rb') as stream:
        for _, channel, message in make_reader(stream).iter_messages():
            name = channel.topic.split('/')[1]
            if channel.topic.endswith('/camera_info') and name not in infos:
                infos[name] = deserialize_message(message.data, CameraInfo)
            if channel.topic.endswith('/camera_pose') and name not in poses:
                poses[name] = deserialize_message(message.data, PoseStamped)
    return infos, {name: conversions.camera_from_messages(name, infos[name], poses[name])
                   for name in infos}


# Lenses of each model strong enough to move the person's outline by several pixels: a wide
# webcam's barrel plumb_bob, the typical rational fit, the typical fisheye.
STRONG_LENSES = {'plumb_bob': [-0.3, 0.1, 0.0, 0.0, -0.01],
                 'rational_polynomial': list(TYPICAL_LENSES['rational_polynomial']),
                 'equidistant': list(TYPICAL_LENSES['equidistant'])}


def _off_centre_rig(path, model):
    """Write a 2-camera rig file of ``model`` lenses aimed to the side of the walk.

    The shipped rig_2cam's positions with wider lenses, aimed 1.5 m to the side, so the person
    is seen 15-35 degrees off the optical axis, where the lenses differ.
    """
    cameras = []
    for name, eye in (('cam0', [3.5, -3.5, 2.3]), ('cam1', [3.5, 3.5, 2.2])):
        forward = -np.array(eye[:2]) / np.linalg.norm(eye[:2])
        right = np.array([forward[1], -forward[0]])          # image x, seen from above
        target = (-1.5 * right).tolist() + [0.9]
        cameras.append({'name': name, 'position': eye, 'look_at': target})
    path.write_text(yaml.safe_dump({
        'format': 'hmmapf_ros/camera_rig', 'version': 1, 'fps': 60.0,
        'defaults': {'size': [640, 480], 'fx': 300.0, 'fy': 300.0, 'cx': 319.5, 'cy': 239.5,
                     'distortion_model': model, 'D': STRONG_LENSES[model]},
        'cameras': cameras}))
    return path


@pytest.fixture(scope='module', params=sorted(TYPICAL_LENSES))
def lens_bag(request, tmp_path_factory):
    """(model, bag path): the synthetic walk seen by an off-centre rig of that lens model."""
    require_built_package()
    model = request.param
    folder = tmp_path_factory.mktemp(f'lens_{model}')
    rig = _off_centre_rig(folder / 'rig.yaml', model)
    status = render_dataset.main([
        '--trial', 'synthetic', '--rig', str(rig), '--frames', str(N_PERSON),
        '--first-frame', '40', '--background-frames', str(N_BACKGROUND), '--compression',
        'png', '--out', str(folder / 'bag'), '--quiet'])
    assert status == 0
    return model, folder / 'bag'


@pytest.mark.parametrize('model', sorted(TYPICAL_LENSES))
def test_render_dataset_lens_option_writes_the_model_into_the_bag(tmp_path, model):
    require_built_package()
    path = tmp_path / 'bag'
    assert render_dataset.main([
        '--trial', 'synthetic', '--rig', 'rig_2cam.yaml', '--lens', model, '--scale', '0.25',
        '--frames', '1', '--background-frames', '1', '--compression', 'png', '--out',
        str(path), '--quiet']) == 0
    infos, cameras = _ros_cameras(path)
    assert sorted(cameras) == ['cam0', 'cam1']
    expected = load_rig('rig_2cam.yaml').with_lens(model).scaled(0.25)
    for cam in expected.cameras:
        assert infos[cam.name].distortion_model == model
        np.testing.assert_allclose(infos[cam.name].d, TYPICAL_LENSES[model], rtol=0, atol=0)
        got = cameras[cam.name]
        assert got.distortion_model == model and (got.width, got.height) == (160, 120)
        np.testing.assert_allclose(got.K, cam.K, rtol=0, atol=1e-12)
    from hmmapf_ros.bags.dataset_reader import open_dataset_bag
    with open_dataset_bag(path) as bag:
        assert {c['distortion_model'] for c in bag.description['rig']['cameras']} == {model}


def _evidence(path, cameras):
    """Per person frame: the evidence of each camera, and the ground-truth pose."""
    from hmmapf_ros.bags.dataset_reader import open_dataset_bag
    from hmmapf_ros.tracking.live import CameraFrame, LiveSettings, RigEvidence
    rig = RigEvidence(LiveSettings(background_frames=N_BACKGROUND,
                                   evidence=EvidenceSettings(scale=1.0, min_blob_area_px=8)))
    frames_evidence = []
    try:
        with open_dataset_bag(path) as bag:
            truth = bag.ground_truth
            for index, frames in bag.frames():
                frames = [CameraFrame(cameras[f.camera.name], f.image, f.encoding, f.stamp_ns)
                          for f in frames]
                got = rig.collect(rig.prepare(frames))
                if index >= N_BACKGROUND:
                    assert len(got.evidence) == 2
                    frames_evidence.append([item for _, item in got.evidence])
    finally:
        rig.close()
    assert len(frames_evidence) == N_PERSON == len(truth.poses)
    return frames_evidence, truth.poses


def test_the_true_pose_weighs_best_through_the_lens(lens_bag):
    model, path = lens_bag
    infos, cameras = _ros_cameras(path)
    frames_evidence, poses = _evidence(path, cameras)
    shape = default_body_shape()
    rng = np.random.default_rng(29)
    for evidence, pose in zip(frames_evidence, poses):
        assert all(0.002 < ev.foreground_fraction < 0.3 for ev in evidence)   # in view
        spread = np.where(np.isin(np.arange(31), [3, 4, 5]), 0.04, 0.12)   # metres, radians
        noise = rng.normal(size=(40, 31)) * spread
        lw = log_weights(np.vstack([pose, pose + noise]), shape, evidence)
        others = lw[1:][np.isfinite(lw[1:])]
        assert others.size > 20
        assert lw[0] > others.max(), (model, lw[0], others.max())
        assert infos[evidence[0].camera.name].distortion_model == model
        # The mechanism: the same images and pose through a pinhole without distortion weigh
        # less, so the images were rendered through the bag's lens and the weighting projects
        # through it.
        pinhole = [CameraEvidence(Camera(
            ev.camera.name, ev.camera.K, [], ev.camera.width, ev.camera.height,
            ev.camera.R_world_cam, ev.camera.t_world_cam), ev.silhouette, ev.edges)
            for ev in evidence]
        assert lw[0] > log_weights(pose[None], shape, pinhole)[0] + 0.1, model
