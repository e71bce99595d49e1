"""Image evidence maps of one camera frame: silhouettes and edge maps (paper section 6.1).

Both maps are float32 images in [0, 1] sampled by the weighting function (Eq. 8):

* the **silhouette** (foreground) map comes from a per-pixel Gaussian-mixture background model
  learned from background-only frames (the paper's "foreground classifier trained on background
  only image sequences", after Balan et al.), here MOG2's model in the project's C port or in
  OpenCV (:mod:`hmmapf_ros.evidence.background`, same masks). Shadow pixels count as
  background; small blobs are removed by a morphological opening, a closing and a minimum
  connected-component area;
* the **edge** map is the reference tracker's (PARSEC bodytrack): a 3x3 gradient with weights
  +-1/8 and +-1/4 (a Sobel mask divided by 8), the squared magnitude thresholded at 16 to a binary
  image, blurred with a separable 7-tap Gaussian (sigma 4 px, the reference kernel) and rescaled
  to [0, 1] (see :func:`edge_map`).
"""

import functools

import cv2
import numpy as np

from hmmapf_ros.errors import EvidenceError

ENCODINGS = ('rgb8', 'bgr8', 'mono8')
"""The sensor_msgs/Image encodings accepted by the evidence extractor."""

# MOG2's output labels.
_MOG2_FOREGROUND = 255


def check_image(image, encoding, width=None, height=None):
    """Validate a camera frame and return it as a contiguous uint8 array.

    Parameters
    ----------
    image : numpy.ndarray
        (H, W, 3) uint8 for ``rgb8``/``bgr8``; (H, W) or (H, W, 1) uint8 for ``mono8``.
    encoding : str
        One of :data:`ENCODINGS`.
    width, height : int, optional
        The expected size in pixels.

    Returns
    -------
    numpy.ndarray
        (H, W, 3) or (H, W) uint8, C-contiguous.

    Raises
    ------
    EvidenceError
        On an unknown encoding, a wrong dtype, channel count or size.
    """
    if encoding not in ENCODINGS:
        raise EvidenceError(f'image encoding must be one of {ENCODINGS}, got {encoding!r}')
    if not isinstance(image, np.ndarray):
        raise EvidenceError(f'image must be a numpy array, got {type(image).__name__}')
    if image.dtype != np.uint8:
        raise EvidenceError(f'{encoding} image must be uint8, got {image.dtype}')
    if encoding == 'mono8':
        if image.ndim == 3 and image.shape[2] == 1:
            image = image[:, :, 0]
        if image.ndim != 2:
            raise EvidenceError(f'mono8 image must have shape (H, W), got {image.shape}')
    elif image.ndim != 3 or image.shape[2] != 3:
        raise EvidenceError(f'{encoding} image must have shape (H, W, 3), got {image.shape}')
    if width is not None and (image.shape[1], image.shape[0]) != (width, height):
        raise EvidenceError(
            f'image is {image.shape[1]}x{image.shape[0]} pixels, the camera expects '
            f'{width}x{height}')
    return np.ascontiguousarray(image)


def to_gray(image, encoding):
    """Grey-level version of a checked frame (ITU-R 601 luma for colour frames).

    Parameters
    ----------
    image : numpy.ndarray
        A frame accepted by :func:`check_image`.
    encoding : str
        Its encoding.

    Returns
    -------
    numpy.ndarray, (H, W) uint8
    """
    if encoding == 'mono8':
        return image
    code = cv2.COLOR_RGB2GRAY if encoding == 'rgb8' else cv2.COLOR_BGR2GRAY
    return cv2.cvtColor(image, code)


@functools.lru_cache(maxsize=16)
def _gaussian_kernel(taps, sigma_px):
    kernel = cv2.getGaussianKernel(taps, sigma_px, cv2.CV_32F)
    kernel.setflags(write=False)
    return kernel


def edge_response_of_step(taps, sigma_px):
    """The blurred value at an isolated straight step edge before rescaling.

    A step edge thresholds to a band two pixels wide; after the separable blur its centre holds
    the sum of the two central kernel taps. :func:`edge_map` divides by this so that a step gives
    1 at the step.

    Parameters
    ----------
    taps : int
        Kernel length (odd).
    sigma_px : float
        Kernel standard deviation, pixels.

    Returns
    -------
    float
    """
    k = _gaussian_kernel(taps, sigma_px).ravel()
    c = taps // 2
    return float(k[c] + k[c + 1])


def edge_map(gray, threshold=16.0, blur_taps=7, blur_sigma_px=4.0, normalise=True):
    """Edge proximity map of a grey image (the reference tracker's edge map).

    Parameters
    ----------
    gray : numpy.ndarray, (H, W) uint8
        Grey image.
    threshold : float
        Threshold on the squared gradient magnitude ``gx^2 + gy^2`` where ``gx``, ``gy`` are the
        3x3 gradients with weights +-1/8, +-1/4 (grey levels per pixel). Pixels with a squared
        magnitude >= threshold are edges.
    blur_taps : int
        Length of the separable Gaussian blur (odd).
    blur_sigma_px : float
        Its standard deviation, pixels (the reference kernel is 7 taps of sigma 4).
    normalise : bool
        If True, divide by :func:`edge_response_of_step` and clip to [0, 1], so that a step edge
        gives 1 at the step; if False, keep the blurred binary map (the reference's
        ``edge / 255``), whose step response is about 0.32.

    Returns
    -------
    numpy.ndarray, (H, W) float32 in [0, 1]
        Edge proximity: ~1 on edges, falling to 0 a few pixels away.
    """
    # A Sobel mask divided by 8 is exactly the reference's +-1/8, +-1/4 gradient.
    gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3, scale=0.125, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.Sobel(gray, cv2.CV_32F, 0, 1, ksize=3, scale=0.125, borderType=cv2.BORDER_REPLICATE)
    mag2 = cv2.add(cv2.multiply(gx, gx), cv2.multiply(gy, gy))
    # gx, gy are multiples of 1/8, so mag2 is a multiple of 1/64: 'mag2 >= threshold' is the
    # same as 'mag2 > threshold - 1/128' for the default (and any 1/64-multiple) threshold.
    _, binary = cv2.threshold(mag2, threshold - 1.0 / 128.0, 1.0, cv2.THRESH_BINARY)
    kernel = _gaussian_kernel(blur_taps, blur_sigma_px)
    row_kernel = kernel
    if normalise:
        row_kernel = kernel * np.float32(1.0 / edge_response_of_step(blur_taps, blur_sigma_px))
    blurred = cv2.sepFilter2D(binary, cv2.CV_32F, row_kernel, kernel,
                              borderType=cv2.BORDER_REFLECT_101)
    # The kernel is positive, so only the top needs clipping (rounding can overshoot 1 too).
    np.minimum(blurred, np.float32(1.0), out=blurred)
    return blurred


def clean_foreground(mask, open_px=3, close_px=5, min_blob_area_px=64):
    """Turn a raw MOG2 mask into a clean binary silhouette.

    Parameters
    ----------
    mask : numpy.ndarray, (H, W) uint8
        MOG2 output: 255 foreground, 127 shadow, 0 background. Shadows become background.
    open_px : int
        Side of the square opening kernel that removes speckle (0 or 1 = none).
    close_px : int
        Side of the square closing kernel that fills pinholes (0 or 1 = none).
    min_blob_area_px : int
        Foreground blobs whose outer contour encloses less than this area (pixels) are removed
        with everything inside them.

    Returns
    -------
    numpy.ndarray, (H, W) float32 with values 0 or 1
    """
    _, fg = cv2.threshold(mask, _MOG2_FOREGROUND - 1, 1, cv2.THRESH_BINARY)
    if open_px > 1:
        fg = cv2.morphologyEx(fg, cv2.MORPH_OPEN, _square(open_px))
    if close_px > 1:
        fg = cv2.morphologyEx(fg, cv2.MORPH_CLOSE, _square(close_px))
    if min_blob_area_px > 1:
        # Outer contours are much cheaper than labelling every pixel; a blob's area is that of
        # its outer contour polygon (about its pixel count minus half its perimeter).
        contours, _ = cv2.findContours(fg, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        small = [c for c in contours if cv2.contourArea(c) < min_blob_area_px]
        if small:
            cv2.drawContours(fg, small, -1, 0, thickness=cv2.FILLED)
    out = np.empty(fg.shape, dtype=np.float32)
    out[...] = fg
    return out


@functools.lru_cache(maxsize=16)
def _square(side):
    kernel = np.ones((side, side), dtype=np.uint8)
    kernel.setflags(write=False)
    return kernel
