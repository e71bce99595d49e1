"""The background model: the C port against OpenCV's MOG2, known answers, and the extractor."""

import numpy as np
import pytest

from helpers.cone_scenes import ConeScene, textured_background
from hmmapf_ros import native
from hmmapf_ros.errors import ConfigError, HmmapfError
from hmmapf_ros.evidence import EvidenceExtractor, EvidenceSettings
from hmmapf_ros.evidence.background import NativeMixtureBackground, OpenCvMixtureBackground, \
    make_background_model, resolve_background_backend
from hmmapf_ros.render.cone_raster import render_cone_image

needs_native = pytest.mark.skipif(not native.available(),
                                  reason=f'no C library: {native.unavailable_reason()}')
SETTINGS = dict(n_mixtures=3, history=1000, var_threshold=16.0, detect_shadows=True,
                shadow_threshold=0.5)


@pytest.fixture(scope='module')
def scene():
    return ConeScene('07_01', n_frames=30, n_cameras=1)


def _lit(background, i, shadow=None):
    """The background at frame i: a light that flickers between three levels, and a shadow
    (a patch darkened by ``shadow``) that moves."""
    lit = background.astype(np.float32)
    lit[10:40, 250:300] *= 1.0 + 0.15 * (i % 3)
    if shadow is not None:
        lit[150:200, 40 + 4 * i:140 + 4 * i] *= shadow
    return lit


def _noisy_frame(rng, lit):
    """Sensor noise (sigma 2), and much more of it in one corner (sigma 9: its modes' variances
    reach their ceiling)."""
    image = lit + rng.standard_normal(lit.shape).astype(np.float32) * 2.0
    image[200:, 260:] += rng.standard_normal(image[200:, 260:].shape).astype(np.float32) * 9.0
    return np.clip(image, 0, 255).astype(np.uint8)


def _sequence(scene, rng, n_background=30, grey=False):
    """Empty-room frames, then frames of the walking cones, with the light, shadow and noise
    above."""
    camera = scene.cameras[0]
    background = textured_background(rng)
    frames = [_noisy_frame(rng, _lit(background, i)) for i in range(n_background)]
    for i, pose in enumerate(scene.poses):
        lit = np.clip(_lit(background, i, shadow=0.7), 0, 255).astype(np.uint8)
        frames.append(_noisy_frame(rng, render_cone_image(pose, scene.shape, camera, lit)
                                   .astype(np.float32)))
    if grey:
        frames = [np.ascontiguousarray(f.mean(axis=2).astype(np.uint8)) for f in frames]
    return frames, n_background


@needs_native
@pytest.mark.parametrize('grey, n_mixtures, tracking_rate', [
    (False, 3, 0.0),         # the tracker's setting: learned, then fixed
    (False, 3, 0.005),       # adapting while tracking
    (True, 3, 0.0),
    (False, 5, 0.0)])
def test_the_c_model_gives_opencvs_masks_frame_by_frame(scene, rng, grey, n_mixtures,
                                                        tracking_rate):
    frames, n_background = _sequence(scene, rng, grey=grey)
    settings = dict(SETTINGS, n_mixtures=n_mixtures)
    ours, theirs = NativeMixtureBackground(**settings), OpenCvMixtureBackground(**settings)
    seen = {0: 0, 127: 0, 255: 0}
    for i, frame in enumerate(frames):
        rate = -1.0 if i < n_background else tracking_rate
        a, b = ours.apply(frame, rate), theirs.apply(frame, rate)
        # Measured: identical in every frame; a different OpenCV build may round differently.
        assert np.mean(a != b) <= 1e-4, f'frame {i}'
        for value in seen:
            seen[value] += int(np.sum(a == value))
        if i in (0, n_background - 1, len(frames) - 1):
            # The models' contents too, through their background images. Learned, they differ
            # by OpenCV's rounding in float32 (measured: 1 pixel by 1 level). At rate 0 OpenCV
            # still changes its model a little (measured: 11 pixels, one by 2 levels, after
            # the first frame with the person); the C port leaves it as learned.
            difference = np.abs(ours.background_image().astype(int)
                                - theirs.background_image().astype(int)).reshape(-1)
            assert np.mean(difference > 0) <= 1e-3, f'frame {i}'
            assert difference.max() <= (1 if i < n_background else 3), f'frame {i}'
    # The sequence exercises every label: background, shadow and foreground.
    assert min(seen.values()) > 100


@needs_native
def test_known_answers_on_a_flat_grey_background():
    model = NativeMixtureBackground(**SETTINGS)
    flat = np.full((4, 6, 3), 100, np.uint8)
    # The first frame makes each pixel's first mode, which then explains the frame as a
    # shadow of itself (OpenCV's MOG2 says 127 there too); from the second frame on: background.
    assert (model.apply(flat, -1.0) == 127).all()
    for _ in range(19):
        assert not model.apply(flat, -1.0).any()
    weights, variances, means, n_modes = model._arrays
    assert (n_modes == 1).all() and np.allclose(weights[:, 0], 1.0)
    assert np.allclose(means[:, 0], 100.0)
    # The variance starts at 15 and shrinks towards the zero spread, down to its floor of 4.
    assert (variances[:, 0] >= 4.0).all() and (variances[:, 0] < 15.0).all()
    frame = flat.copy()
    frame[0, 0] = 100 + 9          # 3 * 81 = 243 > 16 * var: foreground
    frame[0, 1] = 100 + 2          # 12 < 16 * 4: background
    frame[0, 2] = 70               # 0.7 x the background, same colour: a shadow
    frame[0, 3] = 30               # 0.3 x: darker than a shadow may be (0.5): foreground
    frame[0, 4] = (100, 60, 100)   # a colour change: foreground
    before = [array.copy() for array in model._arrays]
    mask = model.apply(frame, 0.0)
    assert mask[0].tolist() == [255, 0, 127, 255, 255, 0]
    assert not mask[1:].any()
    # At learning rate 0 the model stays exactly as learned.
    for a, b in zip(before, model._arrays):
        assert np.array_equal(a, b)


@needs_native
def test_a_new_size_or_a_rate_of_one_starts_the_model_again():
    model = NativeMixtureBackground(**SETTINGS)
    for _ in range(5):
        model.apply(np.full((4, 4), 50, np.uint8), -1.0)
    assert model.n_frames == 5
    mask = model.apply(np.full((2, 8), 200, np.uint8), 0.0)   # another size: learned afresh
    assert model.n_frames == 1 and (mask == 127).all()      # a first frame, as above
    assert np.allclose(model._arrays[2][:, 0], 200.0)
    model.apply(np.full((2, 8), 10, np.uint8), 1.0)
    assert model.n_frames == 1 and np.allclose(model._arrays[2][:, 0], 10.0)


@needs_native
def test_bad_model_arrays_are_refused():
    model = NativeMixtureBackground(**SETTINGS)
    model.apply(np.zeros((4, 4, 3), np.uint8), -1.0)
    weights, variances, means, n_modes = model._arrays
    image = np.zeros((4, 4, 3), np.uint8)
    # The library's errors are the project's (a node catches HmmapfError at its boundary).
    with pytest.raises(HmmapfError, match='does not match'):
        native.background_classify(image, model._params, weights[:, :2].copy(), variances,
                                   means, n_modes, np.empty((4, 4), np.uint8))
    with pytest.raises(ValueError, match='does not match'):
        native.background_update(image, 0.5, model._params, weights, variances,
                                 means.astype(np.float64), n_modes)
    with pytest.raises(HmmapfError, match='refused'):
        native.background_update(image, 0.0, model._params, weights, variances, means,
                                 n_modes)
    with pytest.raises(ConfigError, match='n_mixtures'):
        NativeMixtureBackground(**dict(SETTINGS, n_mixtures=0))


def test_backend_choice(monkeypatch):
    assert resolve_background_backend('opencv') == 'opencv'
    with pytest.raises(ConfigError, match='background_backend'):
        resolve_background_backend('mog2')
    with pytest.raises(ConfigError, match='background_backend'):
        EvidenceSettings(background_backend='mog2')
    monkeypatch.setattr(native, 'available', lambda: False)
    monkeypatch.setattr(native, 'unavailable_reason', lambda: 'disabled by HMMAPF_NATIVE=0')
    assert resolve_background_backend('auto') == 'opencv'
    assert make_background_model(**SETTINGS).backend == 'opencv'
    with pytest.raises(ConfigError, match='HMMAPF_NATIVE=0'):
        resolve_background_backend('native')


@needs_native
def test_the_extractor_gives_the_same_silhouettes_with_either_model(scene, rng):
    frames, n_background = _sequence(scene, rng)
    camera = scene.cameras[0]
    extractors = {backend: EvidenceExtractor(
        [camera], EvidenceSettings(scale=0.5, background_backend=backend))
        for backend in ('native', 'opencv')}
    assert {k: e.background_backend for k, e in extractors.items()} == \
        {'native': 'native', 'opencv': 'opencv'}
    assert EvidenceExtractor([camera]).background_backend == 'native'    # 'auto'
    for extractor in extractors.values():
        extractor.learn_background(camera.name, frames[:n_background], 'bgr8')
    for frame in frames[n_background:]:
        a, b = (extractors[k].extract(camera.name, frame, 'bgr8') for k in ('native', 'opencv'))
        assert np.array_equal(a.silhouette, b.silhouette)
        assert a.silhouette.any()
