"""The background model of the silhouettes: a Gaussian mixture per pixel (paper section 6.1).

The paper finds the foreground with "a Gaussian mixture model of the background distribution
... learned for each pixel over 1000 background images". The model here is Zivkovic's adaptive
mixture (ICPR 2004; Pattern Recognition Letters 27(7), 2006), which OpenCV implements as
``BackgroundSubtractorMOG2``, and it has two implementations that give the same masks (the
tests compare them frame by frame on rendered sequences):

- ``'native'``: the C port in ``src/hmmapf_background.c`` (loaded by :mod:`hmmapf_ros.native`).
  With the learning rate at 0 (the tracker's default once the background is learned) the model
  stays fixed and a frame costs one short pass per pixel that stops at the first mode
  explaining it: ~0.2 ms for 320x240 colour, against ~0.8 ms for OpenCV's ``apply`` at rate 0
  (``benchmarks/bench_measurement.py``).
- ``'opencv'``: ``cv2.BackgroundSubtractorMOG2``.

``'auto'`` (the default) is the C port when the library is built and not disabled
(``HMMAPF_NATIVE=0``), else OpenCV. Both take the same settings: OpenCV's defaults for the
parameters :class:`~hmmapf_ros.evidence.extractor.EvidenceSettings` does not expose.
"""

import cv2
import numpy as np

from hmmapf_ros import native
from hmmapf_ros.errors import ConfigError

BACKENDS = ('auto', 'native', 'opencv')

#: OpenCV MOG2's values for the parameters the settings leave out.
VAR_THRESHOLD_GEN = 9.0       # Tg: a sample within 3 sigma updates a mode, else makes one
BACKGROUND_RATIO = 0.9        # TB: the modes holding 90 % of the weight are background
VAR_INIT, VAR_MIN, VAR_MAX = 15.0, 4.0, 75.0
COMPLEXITY = 0.05             # cT: modes whose weight decays below alpha * cT are removed
SHADOW_VALUE = 127            # mask values: background 0, shadow 127, foreground 255


def resolve_background_backend(backend):
    """The implementation a ``backend`` choice runs: 'native' or 'opencv'.

    Raises
    ------
    ConfigError
        For an unknown choice, or 'native' when the C library is not available (with why).
    """
    return native.choose(backend, 'opencv', 'background_backend')


def make_background_model(n_mixtures, history, var_threshold, detect_shadows,
                          shadow_threshold, backend='auto'):
    """A new, empty background model (:class:`NativeMixtureBackground` or
    :class:`OpenCvMixtureBackground`), with ``apply(image, learning_rate) -> mask``."""
    kind = resolve_background_backend(backend)
    cls = NativeMixtureBackground if kind == 'native' else OpenCvMixtureBackground
    return cls(n_mixtures, history, var_threshold, detect_shadows, shadow_threshold)


class OpenCvMixtureBackground:
    """OpenCV's MOG2 behind the interface of :class:`NativeMixtureBackground`."""

    backend = 'opencv'

    def __init__(self, n_mixtures, history, var_threshold, detect_shadows, shadow_threshold):
        self._model = cv2.createBackgroundSubtractorMOG2(history, var_threshold, detect_shadows)
        self._model.setNMixtures(n_mixtures)
        self._model.setShadowThreshold(shadow_threshold)

    def apply(self, image, learning_rate):
        """The frame's mask (uint8: 0 background, 127 shadow, 255 foreground); see
        :meth:`NativeMixtureBackground.apply`."""
        return self._model.apply(image, learningRate=learning_rate)

    def background_image(self):
        """The learned background (see :meth:`NativeMixtureBackground.background_image`)."""
        return self._model.getBackgroundImage()


class NativeMixtureBackground:
    """The mixture model in C: up to ``n_mixtures`` Gaussians per pixel.

    Parameters
    ----------
    n_mixtures : int
        Gaussians per pixel (1-255).
    history : int
        Frames over which a negative learning rate averages (the rate is then
        1 / min(2 n, history) for the n-th frame, as in OpenCV).
    var_threshold : float
        Squared Mahalanobis distance under which a background mode explains a pixel (Tb).
    detect_shadows : bool
        Label shadows (mask value 127) rather than foreground.
    shadow_threshold : float
        How much darker than the background a shadow may be (tau, in (0, 1]).

    Examples
    --------
    >>> model = NativeMixtureBackground(3, 1000, 16.0, True, 0.5)       # doctest: +SKIP
    >>> for frame in empty_room:                                          # doctest: +SKIP
    ...     model.apply(frame, -1.0)
    >>> mask = model.apply(frame_with_person, 0.0)   # the model stays as learned  # doctest: +SKIP
    """

    backend = 'native'

    def __init__(self, n_mixtures, history, var_threshold, detect_shadows, shadow_threshold):
        if not 1 <= n_mixtures <= 255:
            raise ConfigError(f'n_mixtures must be in [1, 255], got {n_mixtures}')
        self.n_mixtures = int(n_mixtures)
        self.history = int(history)
        self._params = native.background_params(
            var_threshold, VAR_THRESHOLD_GEN, BACKGROUND_RATIO, VAR_INIT, VAR_MIN, VAR_MAX,
            COMPLEXITY, shadow_threshold, detect_shadows, SHADOW_VALUE)
        self.n_frames = 0
        self._shape = None
        self._arrays = None

    def _reset(self, image):
        n = image.shape[0] * image.shape[1]
        channels = 1 if image.ndim == 2 else image.shape[2]
        k = self.n_mixtures
        self._shape = image.shape
        self._arrays = (np.zeros((n, k), np.float32), np.zeros((n, k), np.float32),
                        np.zeros((n, k, channels), np.float32), np.zeros(n, np.uint8))
        self.n_frames = 0

    def apply(self, image, learning_rate):
        """Learn a frame at ``learning_rate`` and return its mask (uint8, image height x width:
        0 background, 127 shadow, 255 foreground).

        A rate in (0, 1) blends the frame in; 0 leaves the model as it is (only the mask is
        computed); a negative rate averages over the frames so far (1 / min(2 n, history)).
        The model starts again on a rate >= 1 or a frame of another size or channel count, as
        OpenCV's does; the first frame is always learned.
        """
        image = np.ascontiguousarray(image, dtype=np.uint8)
        if self._arrays is None or image.shape != self._shape or learning_rate >= 1:
            self._reset(image)
        self.n_frames += 1
        if learning_rate < 0 or self.n_frames == 1:
            alpha = 1.0 / min(2 * self.n_frames, self.history)
        else:
            alpha = min(float(learning_rate), 1.0)
        mask = np.empty(image.shape[:2], np.uint8)
        if alpha == 0.0:
            native.background_classify(image, self._params, *self._arrays, mask)
        else:
            native.background_update(image, alpha, self._params, *self._arrays, mask)
        return mask

    def background_image(self):
        """The learned background: per pixel the weighted mean of its background modes (those
        holding the first 90 % of the weight), rounded to uint8 (None before any frame).

        OpenCV's ``getBackgroundImage`` computes the same from its model, which lets the tests
        compare the two models' contents and not only their masks.
        """
        if self._arrays is None:
            return None
        weights, _, means, n_modes = self._arrays
        k = np.arange(self.n_mixtures)
        used = k[None, :] < n_modes[:, None]
        before = np.cumsum(np.where(used, weights, 0.0), axis=1) - weights
        counted = used & (before <= BACKGROUND_RATIO)    # up to the mode that passes 90 %
        w = np.where(counted, weights, 0.0)
        total = w.sum(axis=1)
        mean = np.einsum('nk,nkc->nc', w, means) / np.where(total > 0, total, 1.0)[:, None]
        image = np.clip(np.rint(mean), 0, 255).astype(np.uint8)
        return image.reshape(self._shape)
