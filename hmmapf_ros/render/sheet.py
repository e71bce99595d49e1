"""Contact sheets: one frame from every camera tiled into a single labelled image."""

import math

import cv2
import numpy as np

from hmmapf_ros.errors import ConfigError


def contact_sheet(images, labels=None, columns=None, scale=1.0):
    """Tile camera images into one RGB image, each labelled with its camera name.

    Parameters
    ----------
    images : sequence of numpy.ndarray, each (h, w, 3) uint8
        RGB images of equal size.
    labels : sequence of str, optional
        One label per image (drawn top left).
    columns : int, optional
        Tiles per row (default ceil(sqrt(n))).
    scale : float
        Resize factor of each tile.

    Returns
    -------
    numpy.ndarray, shape (rows * h', columns * w', 3), uint8
    """
    images = [np.asarray(im) for im in images]
    if not images:
        raise ConfigError('contact_sheet needs at least one image')
    shape = images[0].shape
    if any(im.shape != shape or im.dtype != np.uint8 for im in images) or len(shape) != 3:
        raise ConfigError('contact_sheet needs RGB uint8 images of one size')
    if labels is not None and len(labels) != len(images):
        raise ConfigError(f'got {len(labels)} labels for {len(images)} images')
    n = len(images)
    columns = int(columns or math.ceil(math.sqrt(n)))
    rows = math.ceil(n / columns)
    tiles = []
    for i in range(rows * columns):
        tile = images[i] if i < n else np.zeros(shape, dtype=np.uint8)
        if scale != 1.0:
            tile = cv2.resize(tile, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        else:
            tile = tile.copy()
        if labels is not None and i < n:
            # Once, in white on a black box: a halo (the text drawn thick, then thin) reads
            # as a doubled label once the sheet is viewed scaled.
            text = str(labels[i])
            (width, height), baseline = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.6, 1)
            cv2.rectangle(tile, (4, 22 - height - 4), (12 + width, 22 + baseline + 2),
                          (0, 0, 0), -1)
            cv2.putText(tile, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1,
                        cv2.LINE_AA)
        tiles.append(tile)
    return np.concatenate([np.concatenate(tiles[r * columns:(r + 1) * columns], axis=1)
                           for r in range(rows)], axis=0)


def write_png(path, image_rgb):
    """Write an RGB uint8 image as PNG (OpenCV wants BGR)."""
    if not cv2.imwrite(str(path), np.ascontiguousarray(image_rgb[..., ::-1]),
                       [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise ConfigError(f'could not write {path}')
