"""LiveTracker: background learning, per-camera evidence threads, tracking and bad frames."""

import cv2
import numpy as np
import pytest

from helpers.cone_scenes import ConeScene, marker_error_mm, noisy, shipped_model, \
    textured_background
from hmmapf_ros.evidence import EvidenceSettings
from hmmapf_ros.tracking.live import CameraFrame, LiveSettings, LiveTracker
from hmmapf_ros.render.cone_raster import render_cone_image


@pytest.fixture(scope='module')
def scene():
    return ConeScene('07_01', n_frames=20, n_cameras=2)


@pytest.fixture(scope='module')
def model():
    return shipped_model()


def _frames(scene, backgrounds, rng, pose=None, stamp_ns=0):
    out = []
    for camera, background in zip(scene.cameras, backgrounds):
        image = background if pose is None else render_cone_image(pose, scene.shape, camera,
                                                                  background)
        out.append(CameraFrame(camera, noisy(rng, image), 'bgr8', stamp_ns))
    return out


def _live(model, scene, background_frames=10):
    settings = LiveSettings(background_frames=background_frames,
                            evidence=EvidenceSettings(min_blob_area_px=30))
    return LiveTracker(model, scene.shape, settings, np.random.default_rng(0))


def test_background_then_no_person_then_tracking(model, scene, rng):
    backgrounds = [textured_background(rng) for _ in scene.cameras]
    live = _live(model, scene)
    try:
        statuses = [live.process(_frames(scene, backgrounds, rng, stamp_ns=i)).status
                    for i in range(12)]
        assert statuses[:10] == ['waiting_for_background'] * 10
        assert statuses[10:] == ['no_person'] * 2
        errors = []
        for i, pose in enumerate(scene.poses):
            result = live.process(_frames(scene, backgrounds, rng, pose, stamp_ns=100 + i),
                                  initial_pose=pose if i == 0 else None)
            assert result.status == 'tracking' and result.stamp_ns == 100 + i
            assert result.cameras_used == ('cam0', 'cam1') and not result.problems
            assert {'evidence/cam0', 'evidence/cam1', 'tracking', 'tracking_cpu'} <= \
                set(result.timing_s)
            # The filter step runs in this thread, so its CPU time cannot exceed its wall time.
            assert 0.0 < result.timing_s['tracking_cpu'] <= result.timing_s['tracking'] + 1e-3
            errors.append(marker_error_mm(result.frame.estimate.mean_markers,
                                          scene.true_markers[i]))
        assert np.mean(errors) < 80.0       # MOG2 silhouettes of rendered cones
    finally:
        live.close()


def test_a_bad_frame_skips_its_camera_only(model, scene, rng):
    backgrounds = [textured_background(rng) for _ in scene.cameras]
    live = _live(model, scene, background_frames=3)
    try:
        for i in range(3):
            live.process(_frames(scene, backgrounds, rng, stamp_ns=i))
        good = _frames(scene, backgrounds, rng, scene.poses[0], stamp_ns=10)
        cases = {
            'wrong encoding': CameraFrame(good[1].camera, good[1].image, 'yuv422', 10),
            'wrong channels': CameraFrame(good[1].camera, good[1].image[:, :, 0], 'bgr8', 10),
            'size not matching the calibration':
                CameraFrame(good[1].camera, good[1].image[:100], 'bgr8', 10),
        }
        for what, bad in cases.items():
            result = live.process([good[0], bad], initial_pose=scene.poses[0])
            assert result.cameras_used == ('cam0',), what
            assert len(result.problems) == 1 and result.problems[0][0] == 'cam1', what
            assert result.status == 'tracking', what
        result = live.process(good)
        assert result.cameras_used == ('cam0', 'cam1') and not result.problems
    finally:
        live.close()


def test_a_new_image_size_starts_a_new_background(model, scene, rng):
    backgrounds = [textured_background(rng) for _ in scene.cameras]
    live = _live(model, scene, background_frames=2)
    try:
        for i in range(2):
            live.process(_frames(scene, backgrounds, rng, stamp_ns=i))
        assert live.background_progress() == {'cam0': 2, 'cam1': 2}
        small = scene.cameras[1].scaled(0.5)
        frame = CameraFrame(small, noisy(rng, textured_background(rng, 160, 120)), 'bgr8', 5)
        result = live.process([_frames(scene, backgrounds, rng, stamp_ns=5)[0], frame])
        assert result.cameras_used == ('cam0',)
        assert live.background_progress()['cam1'] == 1
    finally:
        live.close()


def _decoded(frame, offered, honour=True, half_size=False):
    """A CameraFrame whose decode callable records the reduction it was offered."""
    def decode(reduction):
        offered.append(reduction)
        image = frame.image
        if half_size or (honour and reduction > 1):
            h, w = image.shape[:2]
            image = cv2.resize(image, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
        return image, frame.encoding, (reduction if honour else 1)
    return CameraFrame(frame.camera, None, None, frame.stamp_ns, decode=decode)


@pytest.mark.parametrize('decode_reduced', [True, False])
def test_decoders_are_offered_the_reduction_the_evidence_allows(model, scene, rng,
                                                                decode_reduced):
    backgrounds = [textured_background(rng) for _ in scene.cameras]
    settings = LiveSettings(background_frames=3, decode_reduced=decode_reduced,
                            evidence=EvidenceSettings(scale=0.5, min_blob_area_px=10))
    live = LiveTracker(model, scene.shape, settings, np.random.default_rng(0))
    offered = []
    try:
        for i in range(3):
            live.process([_decoded(f, offered) for f in _frames(scene, backgrounds, rng,
                                                                stamp_ns=i)])
        errors = []
        for i, pose in enumerate(scene.poses[:8]):
            frames = [_decoded(f, offered) for f in _frames(scene, backgrounds, rng, pose,
                                                            stamp_ns=10 + i)]
            result = live.process(frames, initial_pose=pose if i == 0 else None)
            assert result.status == 'tracking' and not result.problems
            errors.append(marker_error_mm(result.frame.estimate.mean_markers,
                                          scene.true_markers[i]))
        assert set(offered) == {2 if decode_reduced else 1}
        assert np.mean(errors) < 80.0
    finally:
        live.close()


def test_a_decoder_that_did_not_shrink_must_deliver_the_full_frame(model, scene, rng):
    # A raw frame of half the calibrated size must be refused even though the evidence
    # would accept a frame shrunk by 2: its decoder says it applied no reduction.
    backgrounds = [textured_background(rng) for _ in scene.cameras]
    settings = LiveSettings(background_frames=2,
                            evidence=EvidenceSettings(scale=0.5, min_blob_area_px=10))
    live = LiveTracker(model, scene.shape, settings, np.random.default_rng(0))
    offered = []
    try:
        good = _frames(scene, backgrounds, rng, stamp_ns=1)
        result = live.process([good[0], _decoded(good[1], offered, honour=False,
                                                 half_size=True)])
        assert [name for name, _ in result.problems] == ['cam1']
        assert 'the camera expects 320x240' in result.problems[0][1]

        def liar(reduction):
            return good[1].image, 'bgr8', 4
        result = live.process([good[0], CameraFrame(good[1].camera, None, None, 2,
                                                    decode=liar)])
        assert 'says it applied 4' in result.problems[0][1]
    finally:
        live.close()
