"""Rasterise the 10-cone body model into camera images (tests and debug overlays).

Each cone is drawn as the quadrilateral the weighting function samples
(:func:`hmmapf_ros.likelihood.cone_quads`: the cone's outline perpendicular to the line of sight
at its mid-point, corners projected with distortion), filled with OpenCV at 1/16-pixel precision.
Cones with a corner behind the camera are skipped. Filled images are painted far-to-near (mean
corner depth), so nearer limbs cover farther ones.
"""

import cv2
import numpy as np

from hmmapf_ros.body import CONE_NAMES, forward_kinematics, N_CONES
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.likelihood import cone_quads

_SHIFT = 4  # fixed-point fraction bits of cv2 polygon coordinates (1/16 px)

#: A distinct BGR colour per cone (CONE_NAMES order), so that limbs show edges against each other.
DEFAULT_CONE_COLOURS = (
    (90, 120, 200), (60, 160, 60), (40, 110, 40), (160, 80, 60), (110, 50, 40),
    (200, 170, 60), (150, 120, 30), (60, 190, 210), (30, 140, 160), (170, 150, 230),
)


def _quads_and_depths(pose, shape, camera):
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (31,):
        raise ConfigError(f'pose must have shape (31,), got {pose.shape}')
    if not np.all(np.isfinite(pose)):
        raise ConfigError('pose must be finite')
    geometry = forward_kinematics(pose, shape)
    quads, visible = cone_quads(geometry, shape, camera)
    lengths = shape.cone_axis_lengths_m
    mid = geometry.t_world_part[0] + geometry.R_world_part[0, :, :, 2] * (0.5 * lengths)[:, None]
    depth = camera.world_to_camera(mid)[:, 2]
    return quads[0], visible[0], depth


def _fixed_point(quad):
    return np.round(quad * (1 << _SHIFT)).astype(np.int32).reshape(1, 4, 2)


def rasterise_silhouette(pose, shape, camera):
    """The model's silhouette at one pose in one camera.

    Parameters
    ----------
    pose : array_like, (31,)
        Pose vector.
    shape : BodyShape
        Body shape.
    camera : Camera
        Camera (its width x height is the mask size).

    Returns
    -------
    numpy.ndarray, (H, W) uint8
        1 inside any projected cone, 0 elsewhere.
    """
    quads, visible, _ = _quads_and_depths(pose, shape, camera)
    mask = np.zeros((camera.height, camera.width), dtype=np.uint8)
    for k in range(N_CONES):
        if visible[k]:
            cv2.fillPoly(mask, _fixed_point(quads[k]), 1, lineType=cv2.LINE_8, shift=_SHIFT)
    return mask


def render_cone_image(pose, shape, camera, background=None, colours=DEFAULT_CONE_COLOURS):
    """Paint the model's cones, one flat colour each, over a background image.

    Parameters
    ----------
    pose : array_like, (31,)
        Pose vector.
    shape : BodyShape
        Body shape.
    camera : Camera
        Camera.
    background : numpy.ndarray, (H, W, 3) uint8, optional
        Image to paint on (copied); black if None.
    colours : sequence of 10 (B, G, R) tuples
        Colour of each cone, in CONE_NAMES order.

    Returns
    -------
    numpy.ndarray, (H, W, 3) uint8
        The image, channels in the order of ``colours`` (BGR by default).
    """
    if len(colours) != N_CONES:
        raise ConfigError(f'colours must hold {N_CONES} colours ({CONE_NAMES}), '
                          f'got {len(colours)}')
    if background is None:
        image = np.zeros((camera.height, camera.width, 3), dtype=np.uint8)
    else:
        if background.shape != (camera.height, camera.width, 3) or background.dtype != np.uint8:
            raise ConfigError(f'background must be ({camera.height}, {camera.width}, 3) uint8, '
                              f'got {background.shape} {background.dtype}')
        image = background.copy()
    quads, visible, depth = _quads_and_depths(pose, shape, camera)
    for k in np.argsort(-depth, kind='stable'):
        if visible[k]:
            cv2.fillPoly(image, _fixed_point(quads[k]), tuple(int(c) for c in colours[k]),
                         lineType=cv2.LINE_8, shift=_SHIFT)
    return image


def draw_cone_outlines(image, pose, shape, camera, colour=(0, 255, 0), thickness=1):
    """Draw the cones' quads as outlines on an image (in place), for debug overlays.

    Parameters
    ----------
    image : numpy.ndarray, (H, W, 3) uint8
        Image of the camera's size; modified in place.
    pose : array_like, (31,)
        Pose vector.
    shape : BodyShape
        Body shape.
    camera : Camera
        Camera.
    colour : tuple of 3 int
        Line colour.
    thickness : int
        Line thickness, pixels.

    Returns
    -------
    numpy.ndarray
        ``image``.
    """
    quads, visible, _ = _quads_and_depths(pose, shape, camera)
    for k in range(N_CONES):
        if visible[k]:
            cv2.polylines(image, _fixed_point(quads[k]), True, colour, thickness,
                          lineType=cv2.LINE_AA, shift=_SHIFT)
    return image
