"""Tests of hmmapf_ros.evidence: MOG2 silhouettes and reference edge maps."""

import cv2
import numpy as np
import pytest

from hmmapf_ros.camera import Camera
from hmmapf_ros.errors import ConfigError, EvidenceError
from hmmapf_ros.evidence import (CameraEvidence, decode_reduction, edge_map,
                                 edge_response_of_step, EvidenceExtractor, EvidenceSettings)

W, H = 160, 120


def _camera(name='cam', width=W, height=H):
    k = [[200.0, 0.0, width / 2], [0.0, 200.0, height / 2], [0.0, 0.0, 1.0]]
    return Camera(name, k, np.zeros(5), width, height, np.eye(3), np.zeros(3))


def _textured_background(rng, width=W, height=H):
    # Smooth random texture plus stripes: structure MOG2 has to learn per pixel.
    base = cv2.resize(rng.uniform(40, 215, (height // 8, width // 8, 3)), (width, height),
                      interpolation=cv2.INTER_CUBIC)
    stripes = 25.0 * np.sin(np.arange(width) / 3.0)[None, :, None]
    return np.clip(base + stripes, 0, 255)


def _noisy(rng, image, sigma=4.0):
    return np.clip(image + rng.normal(scale=sigma, size=image.shape), 0, 255).astype(np.uint8)


def _shape_mask(t, width=W, height=H):
    mask = np.zeros((height, width), dtype=np.uint8)
    cx = int(30 + 12 * t)
    cv2.ellipse(mask, (cx, 60), (14, 35), 0, 0, 360, 1, -1)
    cv2.rectangle(mask, (cx - 25, 40), (cx + 25, 48), 1, -1)
    return mask.astype(bool)


def _iou(a, b):
    return np.logical_and(a, b).sum() / np.logical_or(a, b).sum()


@pytest.mark.parametrize('encoding', ['rgb8', 'bgr8', 'mono8'])
def test_mog2_silhouette_of_moving_shape(rng, encoding):
    background = _textured_background(rng)
    if encoding == 'mono8':
        background = background.mean(axis=2)
    extractor = EvidenceExtractor([_camera()], EvidenceSettings(min_blob_area_px=20))
    n = extractor.learn_background('cam', (_noisy(rng, background) for _ in range(40)), encoding)
    assert n == 40
    colour = np.array([200.0, 60.0, 90.0]) if encoding != 'mono8' else 20.0
    ious = []
    for t in range(6):
        truth = _shape_mask(t)
        frame = background.copy()
        frame[truth] = colour
        evidence = extractor.extract('cam', _noisy(rng, frame), encoding)
        assert evidence.silhouette.dtype == np.float32
        assert set(np.unique(evidence.silhouette)) <= {0.0, 1.0}
        ious.append(_iou(evidence.silhouette > 0.5, truth))
    assert min(ious) > 0.9, ious


def test_shadows_are_background(rng):
    background = _textured_background(rng)
    extractor = EvidenceExtractor([_camera()], EvidenceSettings(min_blob_area_px=20))
    extractor.learn_background('cam', (_noisy(rng, background, 2.0) for _ in range(40)), 'bgr8')
    truth = _shape_mask(2)
    frame = background.copy()
    frame[truth] = (200.0, 60.0, 90.0)
    shadow = np.zeros((H, W), dtype=bool)
    shadow[95:115, 60:150] = True
    frame[shadow] *= 0.7  # darker, same chromaticity: a shadow
    sil = extractor.silhouette('cam', _noisy(rng, frame, 2.0), 'bgr8') > 0.5
    assert sil[shadow & ~truth].mean() < 0.05
    assert _iou(sil, truth) > 0.9
    # Without shadow detection the shadow is foreground.
    plain = EvidenceExtractor([_camera()], EvidenceSettings(detect_shadows=False))
    plain.learn_background('cam', (_noisy(rng, background, 2.0) for _ in range(40)), 'bgr8')
    sil2 = plain.silhouette('cam', _noisy(rng, frame, 2.0), 'bgr8') > 0.5
    assert sil2[shadow & ~truth].mean() > 0.5


def test_small_blobs_are_removed(rng):
    background = _textured_background(rng)
    extractor = EvidenceExtractor([_camera()], EvidenceSettings(min_blob_area_px=50))
    extractor.learn_background('cam', (_noisy(rng, background, 2.0) for _ in range(30)), 'bgr8')
    frame = background.copy()
    frame[10:16, 10:16] = (255.0, 0.0, 255.0)   # 36 px blob: removed
    frame[60:80, 100:120] = (255.0, 0.0, 255.0)  # 400 px blob: kept
    sil = extractor.silhouette('cam', _noisy(rng, frame, 2.0), 'bgr8')
    assert sil[10:16, 10:16].max() == 0.0
    assert sil[62:78, 102:118].min() == 1.0


def test_reduced_resolution_evidence(rng):
    background = _textured_background(rng, 320, 240)
    cam = _camera(width=320, height=240)
    extractor = EvidenceExtractor([cam], EvidenceSettings(scale=0.5, min_blob_area_px=20))
    extractor.learn_background('cam', (_noisy(rng, background) for _ in range(30)), 'rgb8')
    frame = background.copy()
    frame[80:160, 100:140] = (10.0, 250.0, 10.0)
    evidence = extractor.extract('cam', _noisy(rng, frame), 'rgb8')
    assert evidence.silhouette.shape == (120, 160) and evidence.edges.shape == (120, 160)
    assert (evidence.camera.width, evidence.camera.height) == (160, 120)
    assert evidence.camera.fx == pytest.approx(100.0)
    truth = np.zeros((120, 160), dtype=bool)
    truth[40:80, 50:70] = True
    assert _iou(evidence.silhouette > 0.5, truth) > 0.85
    assert evidence.foreground_fraction == pytest.approx(truth.mean(), rel=0.2)


def _learned_pair(rng, scale, frames=20):
    """Two extractors of one 320x240 camera fed the same background, and a frame with a box."""
    background = _textured_background(rng, 320, 240)
    cam = _camera(width=320, height=240)
    settings = EvidenceSettings(scale=scale, min_blob_area_px=10)
    pair = EvidenceExtractor([cam], settings), EvidenceExtractor([cam], settings)
    for _ in range(frames):
        image = _noisy(rng, background)
        pair[0].add_background_frame('cam', image, 'rgb8')
        pair[1].add_background_frame(
            'cam', cv2.resize(image, (160, 120), interpolation=cv2.INTER_AREA), 'rgb8',
            reduction=2)
    frame = background.copy()
    frame[80:160, 100:140] = (10.0, 250.0, 10.0)
    return pair, _noisy(rng, frame)


def test_a_frame_shrunk_to_the_evidence_size_gives_the_same_maps(rng):
    # At scale 0.5 a frame shrunk by 2 beforehand (as INTER_AREA would) is not resized again:
    # the maps must equal those of the full frame, bit for bit.
    (full, shrunk), frame = _learned_pair(rng, 0.5)
    a = full.extract('cam', frame, 'rgb8')
    b = shrunk.extract('cam', cv2.resize(frame, (160, 120), interpolation=cv2.INTER_AREA),
                       'rgb8', reduction=2)
    assert a.silhouette.any()
    np.testing.assert_array_equal(a.silhouette, b.silhouette)
    np.testing.assert_array_equal(a.edges, b.edges)
    assert (b.camera.width, b.camera.height) == (160, 120)


def test_a_shrunk_frame_is_resized_on_to_the_evidence_size(rng):
    (full, shrunk), frame = _learned_pair(rng, 0.25)
    a = full.extract('cam', frame, 'rgb8')
    b = shrunk.extract('cam', cv2.resize(frame, (160, 120), interpolation=cv2.INTER_AREA),
                       'rgb8', reduction=2)
    assert b.silhouette.shape == (60, 80) == a.silhouette.shape
    assert _iou(a.silhouette > 0.5, b.silhouette > 0.5) > 0.95
    assert np.abs(a.edges - b.edges).mean() < 0.02


def test_shrunk_frames_of_the_wrong_size_are_refused(rng):
    extractor = EvidenceExtractor([_camera(width=320, height=240)], EvidenceSettings(scale=0.5))
    with pytest.raises(EvidenceError, match=r'80x60 pixels at 1/2 size \(160x120 in full.*'
                                            r'expects 320x240'):
        extractor.add_background_frame('cam', np.zeros((60, 80, 3), np.uint8), 'rgb8', 2)
    with pytest.raises(EvidenceError, match='does not divide'):
        extractor.add_background_frame('cam', np.zeros((24, 32, 3), np.uint8), 'rgb8', 3)
    with pytest.raises(EvidenceError, match='integer >= 1'):
        extractor.add_background_frame('cam', np.zeros((240, 320, 3), np.uint8), 'rgb8', 0)
    assert extractor.n_background_frames('cam') == 0


@pytest.mark.parametrize('size, scale, expected', [
    ((640, 480), 1.0, 1), ((640, 480), 0.5, 2), ((640, 480), 0.3, 2), ((640, 480), 0.25, 4),
    ((640, 480), 0.05, 8), ((641, 480), 0.5, 1), ((644, 482), 0.25, 2), ((640, 480), 0.51, 1)])
def test_decode_reduction(size, scale, expected):
    assert decode_reduction(_camera(width=size[0], height=size[1]), scale) == expected


def test_edge_map_of_step_edge():
    gray = np.zeros((60, 80), dtype=np.uint8)
    gray[:, 40:] = 200
    e = edge_map(gray)
    assert e.dtype == np.float32 and e.shape == gray.shape
    # The 3x3 gradient marks columns 39 and 40; the blurred, rescaled band peaks at 1 there.
    np.testing.assert_allclose(e[:, 39:41], 1.0, rtol=0, atol=1e-6)
    assert np.all(e[:, :30] == 0.0) and np.all(e[:, 50:] == 0.0)
    # Monotone fall-off away from the step, on both sides.
    row = e[30]
    assert np.all(np.diff(row[33:40]) >= 0) and np.all(np.diff(row[40:47]) <= 0)
    # The unnormalised map is the reference's edge/255: the two central kernel taps.
    raw = edge_map(gray, normalise=False)
    assert raw[30, 39] == pytest.approx(0.16094923 + 0.15599734, abs=1e-6)
    assert edge_response_of_step(7, 4.0) == pytest.approx(0.31694657, abs=1e-6)


def test_edge_threshold_known_answer():
    # A step of height h gives gx = h / 2 at the two pixels beside it (weights 1/8 + 1/4 + 1/8),
    # so the squared magnitude is h^2 / 4: h = 8 gives exactly 16 (an edge), h = 7 gives 12.25.
    for step, expect_edge in ((8, True), (7, False)):
        gray = np.full((30, 30), 100, dtype=np.uint8)
        gray[:, 15:] += step
        e = edge_map(gray)
        assert (e.max() > 0.5) == expect_edge


def test_uniform_and_noise_free_image_has_no_edges(rng):
    assert edge_map(np.full((20, 30), 77, dtype=np.uint8)).max() == 0.0
    gray = rng.integers(100, 103, size=(40, 40)).astype(np.uint8)
    assert edge_map(gray).max() == 0.0


@pytest.mark.parametrize('image, encoding, match', [
    (np.zeros((H, W, 3), np.uint8), 'rgba8', 'encoding'),
    (np.zeros((H, W, 3), np.float32), 'rgb8', 'uint8'),
    (np.zeros((H, W), np.uint8), 'rgb8', r'\(H, W, 3\)'),
    (np.zeros((H, W, 3), np.uint8), 'mono8', r'\(H, W\)'),
    (np.zeros((H + 1, W, 3), np.uint8), 'bgr8', 'expects'),
    ([[0, 1]], 'mono8', 'numpy array'),
])
def test_bad_frames_are_refused(image, encoding, match):
    extractor = EvidenceExtractor([_camera()])
    with pytest.raises(EvidenceError, match=match):
        extractor.add_background_frame('cam', image, encoding)


def test_extractor_errors():
    extractor = EvidenceExtractor([_camera('a'), _camera('b')])
    assert extractor.camera_names == ('a', 'b')
    with pytest.raises(EvidenceError, match='no background'):
        extractor.extract('a', np.zeros((H, W, 3), np.uint8), 'rgb8')
    with pytest.raises(EvidenceError, match='unknown camera'):
        extractor.extract('c', np.zeros((H, W, 3), np.uint8), 'rgb8')
    extractor.add_background_frame('a', np.zeros((H, W), np.uint8), 'mono8')
    with pytest.raises(EvidenceError, match='mono8'):
        extractor.extract('a', np.zeros((H, W, 3), np.uint8), 'rgb8')
    # Edges need no background model.
    assert extractor.edges('b', np.zeros((H, W, 3), np.uint8), 'rgb8').max() == 0.0
    extractor.add_background_frame('b', np.zeros((H, W, 3), np.uint8), 'rgb8')
    with pytest.raises(EvidenceError, match='rgb8'):
        extractor.extract('b', np.zeros((H, W, 3), np.uint8), 'bgr8')
    extractor.reset_background('b')
    assert extractor.n_background_frames('b') == 0
    extractor.add_background_frame('b', np.zeros((H, W, 3), np.uint8), 'bgr8')
    with pytest.raises(ConfigError, match='unique'):
        EvidenceExtractor([_camera('a'), _camera('a')])
    with pytest.raises(ConfigError):
        EvidenceExtractor([])


@pytest.mark.parametrize('change', [dict(scale=0.0), dict(scale=1.5), dict(history=0),
                                    dict(edge_blur_taps=6), dict(learning_rate=-0.1),
                                    dict(shadow_threshold=0.0), dict(detect_shadows=1),
                                    dict(n_mixtures=2.5), dict(edge_threshold=float('nan'))])
def test_settings_validation(change):
    with pytest.raises(ConfigError):
        EvidenceSettings(**change)


def test_camera_evidence_validation():
    cam = _camera()
    ok = np.zeros((H, W), np.float32)
    ev = CameraEvidence(cam, ok, ok)
    assert ev.foreground_fraction == 0.0
    with pytest.raises(EvidenceError, match='shape'):
        CameraEvidence(cam, np.zeros((H, W + 1), np.float32), ok)
    with pytest.raises(EvidenceError, match='float32'):
        CameraEvidence(cam, ok.astype(np.float64), ok)
    with pytest.raises(EvidenceError, match=r'\[0, 1\]'):
        CameraEvidence(cam, ok, ok + 2.0)
