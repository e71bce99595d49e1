"""Camera encodings beyond rgb8 / bgr8 / mono8: known answers for each conversion.

The messages are plain objects with Image's fields (the readers are duck-typed), so these run
without ROS.
"""

from types import SimpleNamespace

import numpy as np
import pytest

from hmmapf_ros.errors import EvidenceError
from hmmapf_ros.message_fields import decode_image_msg, msg_to_image, READABLE_ENCODINGS

H, W = 6, 8


def _msg(encoding, pixels, step=None):
    pixels = np.ascontiguousarray(pixels, dtype=np.uint8)
    row = pixels.reshape(H, -1)
    step = row.shape[1] if step is None else step
    data = np.zeros((H, step), np.uint8)
    data[:, :row.shape[1]] = row
    return SimpleNamespace(encoding=encoding, height=H, width=W, step=step,
                           data=data.tobytes())


def _rgb(rng):
    return rng.integers(0, 256, size=(H, W, 3), dtype=np.uint8)


def test_alpha_is_dropped_and_the_channel_order_kept(rng):
    rgb = _rgb(rng)
    alpha = rng.integers(0, 256, size=(H, W, 1), dtype=np.uint8)
    image, encoding = decode_image_msg(_msg('rgba8', np.concatenate([rgb, alpha], axis=2)))
    assert encoding == 'rgb8'
    np.testing.assert_array_equal(image, rgb)
    bgra = np.concatenate([rgb[:, :, ::-1], alpha], axis=2)
    image, encoding = decode_image_msg(_msg('bgra8', bgra, step=W * 4 + 3))   # padded rows
    assert encoding == 'bgr8'
    np.testing.assert_array_equal(image, rgb[:, :, ::-1])
    np.testing.assert_array_equal(msg_to_image(_msg('bgra8', bgra), 'rgb8'), rgb)


def _bt601(y, u, v):
    """The reference YUV -> RGB (ITU-R BT.601, studio swing as OpenCV's YUV422 conversions)."""
    c, d, e = 1.164 * (y - 16.0), u - 128.0, v - 128.0
    return np.clip(np.stack([c + 1.596 * e, c - 0.391 * d - 0.813 * e, c + 2.018 * d], -1),
                   0, 255)


@pytest.mark.parametrize('encoding, order', [('yuv422', 'UYVY'), ('uyvy', 'UYVY'),
                                             ('yuv422_yuy2', 'YUYV'), ('yuyv', 'YUYV')])
def test_yuv422_agrees_with_the_bt601_formula(rng, encoding, order):
    y = rng.integers(16, 236, size=(H, W)).astype(np.uint8)
    u = rng.integers(16, 241, size=(H, W // 2)).astype(np.uint8)
    v = rng.integers(16, 241, size=(H, W // 2)).astype(np.uint8)
    packed = np.empty((H, W // 2, 4), np.uint8)
    if order == 'UYVY':
        packed[..., 0], packed[..., 1], packed[..., 2], packed[..., 3] = u, y[:, 0::2], v, y[:, 1::2]
    else:
        packed[..., 0], packed[..., 1], packed[..., 2], packed[..., 3] = y[:, 0::2], u, y[:, 1::2], v
    image, got = decode_image_msg(_msg(encoding, packed))
    assert got == 'bgr8' and image.shape == (H, W, 3)
    expected = _bt601(y.astype(float), np.repeat(u, 2, axis=1).astype(float),
                      np.repeat(v, 2, axis=1).astype(float))
    assert np.abs(image[:, :, ::-1].astype(float) - expected).max() <= 3.0


@pytest.mark.parametrize('pattern', ['rggb', 'bggr', 'gbrg', 'grbg'])
def test_bayer_of_one_colour_demosaics_to_that_colour(pattern):
    colour = {'r': 200, 'g': 120, 'b': 40}
    mosaic = np.empty((H, W), np.uint8)
    for (dy, dx), name in zip(((0, 0), (0, 1), (1, 0), (1, 1)), pattern):
        mosaic[dy::2, dx::2] = colour[name]
    image, encoding = decode_image_msg(_msg(f'bayer_{pattern}8', mosaic))
    assert encoding == 'bgr8'
    # away from the border every pixel is the colour, so the pattern's name is read right
    np.testing.assert_array_equal(image[2:-2, 2:-2], np.broadcast_to([40, 120, 200],
                                                                      (H - 4, W - 4, 3)))


def test_unreadable_encodings_and_sizes_are_refused_with_the_reason():
    with pytest.raises(EvidenceError, match="got '16UC1'"):
        decode_image_msg(_msg('16UC1', np.zeros((H, W, 2))))
    assert {'bgra8', 'rgba8', 'yuv422', 'yuyv', 'bayer_rggb8', 'mono8'} <= set(READABLE_ENCODINGS)
    short = _msg('yuyv', np.zeros((H, W, 2)))
    short.data = short.data[:-1]
    with pytest.raises(EvidenceError, match='needs'):
        decode_image_msg(short)
    odd = SimpleNamespace(encoding='yuyv', height=2, width=3, step=6, data=bytes(12))
    with pytest.raises(EvidenceError, match='even width'):
        decode_image_msg(odd)
