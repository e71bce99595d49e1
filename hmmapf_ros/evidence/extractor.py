"""Per-camera image evidence for the weighting function (paper section 6.1).

:class:`EvidenceExtractor` holds one background model per camera (a Gaussian mixture per pixel,
:mod:`hmmapf_ros.evidence.background`: the C port or OpenCV's MOG2, learned from
background-only frames as in the paper's "Gaussian mixture model of the background distribution
... learned for each pixel over 1000 background images") and turns each camera frame into a
:class:`CameraEvidence`: a silhouette map and an edge map (:mod:`hmmapf_ros.evidence.maps`) at
full or reduced resolution. With ``EvidenceSettings.scale = s`` the frame is resized by ``s``
(``cv2.INTER_AREA``) before both maps are computed, and the evidence carries the camera model
scaled to match (:meth:`hmmapf_ros.camera.Camera.scaled`), so the weighting function samples
the maps in their own pixel grid. Pixel sizes in the settings (kernels, blob area) are in pixels
of the resized image.

A frame may also come already shrunk by an integer factor ``r`` (``reduction=r``: e.g. a JPEG
decoded at half size, which is cheaper than decoding it whole, see :func:`decode_reduction`);
it is then resized from its own size to the evidence size (not at all when ``1 / r`` is the
scale).
"""

from dataclasses import dataclass, field
import functools
import math
import numbers

import cv2
import numpy as np

from hmmapf_ros.camera import Camera
from hmmapf_ros.errors import ConfigError, EvidenceError
from hmmapf_ros.evidence.background import BACKENDS as BACKGROUND_BACKENDS, \
    make_background_model
from hmmapf_ros.evidence.maps import check_image, clean_foreground, edge_map, to_gray


@dataclass(frozen=True, eq=False)
class CameraEvidence:
    """The image evidence of one camera at one time step.

    Parameters
    ----------
    camera : Camera
        The camera model matching the maps' pixel grid (already scaled).
    silhouette : numpy.ndarray, (H, W) float32 in [0, 1]
        Foreground map FG.
    edges : numpy.ndarray, (H, W) float32 in [0, 1]
        Edge proximity map E.

    Raises
    ------
    EvidenceError
        If a map is not float32, not (camera.height, camera.width) or outside [0, 1].
    """

    camera: Camera
    silhouette: np.ndarray
    edges: np.ndarray

    def __post_init__(self):
        if not isinstance(self.camera, Camera):
            raise EvidenceError(f'camera must be a Camera, got {type(self.camera).__name__}')
        expected = (self.camera.height, self.camera.width)
        for name in ('silhouette', 'edges'):
            value = getattr(self, name)
            if not isinstance(value, np.ndarray) or value.dtype != np.float32:
                raise EvidenceError(
                    f'{name} must be a float32 numpy array, got '
                    f'{getattr(value, "dtype", type(value).__name__)}')
            if value.shape != expected:
                raise EvidenceError(
                    f'{name} must have shape {expected} (camera {self.camera.name!r}), got '
                    f'{value.shape}')
            lo, hi = float(value.min()), float(value.max())
            if not (0.0 <= lo and hi <= 1.0):
                raise EvidenceError(f'{name} values must lie in [0, 1], got [{lo}, {hi}]')
            value = np.ascontiguousarray(value)
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @functools.cached_property
    def foreground_fraction(self):
        """g_z of Eq. 9: the mean of the silhouette map (fraction of foreground pixels)."""
        return float(np.mean(self.silhouette, dtype=np.float64))


def decode_reduction(camera, scale, reductions=(1, 2, 4, 8)):
    """The largest factor a frame can be shrunk by while decoding, for evidence at ``scale``.

    The factor ``r`` must divide the camera's width and height (so the shrunk frame is exactly
    ``width / r x height / r``) and not shrink the frame below the evidence size
    (``r * scale <= 1``).

    Parameters
    ----------
    camera : Camera
        The full-resolution camera.
    scale : float
        The evidence scale (``EvidenceSettings.scale``).
    reductions : sequence of int
        The factors the decoder offers.

    Returns
    -------
    int
        1 when no factor above 1 fits.

    Examples
    --------
    >>> decode_reduction(camera_640x480, 0.5)    # doctest: +SKIP
    2
    """
    best = 1
    for r in reductions:
        if r * scale <= 1.0 + 1e-9 and camera.width % r == 0 and camera.height % r == 0:
            best = max(best, r)
    return best


def _check_int(name, value, lo):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < lo:
        raise ConfigError(f'{name} must be an integer >= {lo}, got {value!r}')


def _check_float(name, value, lo=None, hi=None, lo_open=False):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or \
            not math.isfinite(value):
        raise ConfigError(f'{name} must be a finite number, got {value!r}')
    if lo is not None and (value < lo or (lo_open and value == lo)):
        raise ConfigError(f'{name} must be {">" if lo_open else ">="} {lo}, got {value!r}')
    if hi is not None and value > hi:
        raise ConfigError(f'{name} must be <= {hi}, got {value!r}')


@dataclass(frozen=True)
class EvidenceSettings:
    """Settings of the evidence extractor (silhouettes and edge maps).

    Attributes
    ----------
    scale : float
        Resize factor applied to every frame before the maps are computed (0 < scale <= 1);
        the evidence's camera is ``camera.scaled(scale)``.
    history : int
        Background model history length (frames). The paper learns over 1000 background frames.
    var_threshold : float
        Background model: squared Mahalanobis distance above which a pixel is foreground.
    n_mixtures : int
        Gaussians per pixel.
    detect_shadows : bool
        Let the background model label shadows (which are then counted as background).
    shadow_threshold : float
        Shadow threshold in (0, 1): how much darker than the background a shadow may be.
    learning_rate : float
        Background adaptation rate while tracking, in [0, 1] (0 = frozen model).
    use_colour : bool
        Model colour frames in colour (False: model the grey image, faster).
    open_px, close_px : int
        Side of the square morphological opening / closing kernels (pixels; <= 1 disables).
    min_blob_area_px : int
        Foreground components smaller than this (pixels) are removed (<= 1 disables).
    edge_threshold : float
        Threshold on the squared gradient magnitude (reference: 16).
    edge_blur_taps : int
        Odd length of the separable Gaussian blur (reference: 7).
    edge_blur_sigma_px : float
        Its sigma in pixels (reference: 4).
    edge_normalise : bool
        Rescale the edge map so a step edge gives 1 (see :func:`~.maps.edge_map`).
    background_backend : {'auto', 'native', 'opencv'}
        Which implementation of the background model runs (both give the same masks; see
        :func:`~.background.resolve_background_backend`).
    """

    scale: float = 1.0
    history: int = 1000
    var_threshold: float = 16.0
    n_mixtures: int = 3
    detect_shadows: bool = True
    shadow_threshold: float = 0.5
    learning_rate: float = 0.0
    use_colour: bool = True
    open_px: int = 3
    close_px: int = 5
    min_blob_area_px: int = 64
    edge_threshold: float = 16.0
    edge_blur_taps: int = 7
    edge_blur_sigma_px: float = 4.0
    edge_normalise: bool = True
    background_backend: str = 'auto'

    def __post_init__(self):
        _check_float('scale', self.scale, lo=0.0, hi=1.0, lo_open=True)
        _check_int('history', self.history, 1)
        _check_float('var_threshold', self.var_threshold, lo=0.0, lo_open=True)
        _check_int('n_mixtures', self.n_mixtures, 1)
        _check_float('shadow_threshold', self.shadow_threshold, lo=0.0, hi=1.0, lo_open=True)
        _check_float('learning_rate', self.learning_rate, lo=0.0, hi=1.0)
        _check_int('open_px', self.open_px, 0)
        _check_int('close_px', self.close_px, 0)
        _check_int('min_blob_area_px', self.min_blob_area_px, 0)
        _check_float('edge_threshold', self.edge_threshold, lo=0.0, lo_open=True)
        _check_int('edge_blur_taps', self.edge_blur_taps, 1)
        if self.edge_blur_taps % 2 == 0:
            raise ConfigError(f'edge_blur_taps must be odd, got {self.edge_blur_taps}')
        _check_float('edge_blur_sigma_px', self.edge_blur_sigma_px, lo=0.0, lo_open=True)
        if self.background_backend not in BACKGROUND_BACKENDS:
            raise ConfigError(f'background_backend must be one of {BACKGROUND_BACKENDS}, got '
                              f'{self.background_backend!r}')
        for name in ('detect_shadows', 'use_colour', 'edge_normalise'):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f'{name} must be a bool, got {getattr(self, name)!r}')


@dataclass
class _CameraState:
    camera: Camera
    scaled: Camera
    model: object
    n_background_frames: int = 0
    encoding: str = field(default='')


class EvidenceExtractor:
    """Silhouettes and edge maps for a set of cameras, one background model per camera.

    Parameters
    ----------
    cameras : sequence of Camera
        The full-resolution cameras (unique names). Frames must have their size.
    settings : EvidenceSettings, optional
        Defaults to ``EvidenceSettings()``.

    Examples
    --------
    >>> extractor = EvidenceExtractor([cam1, cam2])                      # doctest: +SKIP
    >>> extractor.learn_background('cam1', background_frames, 'rgb8')    # doctest: +SKIP
    >>> evidence = extractor.extract('cam1', frame, 'rgb8')              # doctest: +SKIP
    """

    def __init__(self, cameras, settings=None):
        self.settings = EvidenceSettings() if settings is None else settings
        if not isinstance(self.settings, EvidenceSettings):
            raise ConfigError(
                f'settings must be EvidenceSettings, got {type(self.settings).__name__}')
        self._states = {}
        for camera in cameras:
            if not isinstance(camera, Camera):
                raise ConfigError(f'cameras must be Camera objects, got {type(camera).__name__}')
            if camera.name in self._states:
                raise ConfigError(f'camera names must be unique, {camera.name!r} repeats')
            self._states[camera.name] = _CameraState(
                camera, camera.scaled(self.settings.scale), self._new_model())
        if not self._states:
            raise ConfigError('EvidenceExtractor needs at least one camera')

    def _new_model(self):
        s = self.settings
        return make_background_model(s.n_mixtures, s.history, s.var_threshold, s.detect_shadows,
                                     s.shadow_threshold, s.background_backend)

    @property
    def background_backend(self):
        """str: the background model's implementation in use ('native' or 'opencv')."""
        return next(iter(self._states.values())).model.backend

    @property
    def camera_names(self):
        """Names of the cameras, in construction order (tuple of str)."""
        return tuple(self._states)

    def scaled_camera(self, name):
        """The camera model at the evidence resolution (Camera)."""
        return self._state(name).scaled

    def n_background_frames(self, name):
        """How many background frames the camera's model has learned (int)."""
        return self._state(name).n_background_frames

    def reset_background(self, name):
        """Forget the camera's background model."""
        state = self._state(name)
        state.model = self._new_model()
        state.n_background_frames = 0
        state.encoding = ''

    def _state(self, name):
        try:
            return self._states[name]
        except KeyError:
            raise EvidenceError(
                f'unknown camera {name!r}; known cameras: {list(self._states)}') from None

    def _prepare(self, state, image, encoding, reduction=1):
        if isinstance(reduction, bool) or not isinstance(reduction, numbers.Integral) or \
                reduction < 1:
            raise EvidenceError(f'reduction must be an integer >= 1, got {reduction!r}')
        width, height = state.camera.width, state.camera.height
        if width % reduction or height % reduction:
            raise EvidenceError(
                f'reduction {reduction} does not divide the {width}x{height} image of camera '
                f'{state.camera.name!r}')
        image = check_image(image, encoding)
        if (image.shape[1] * reduction, image.shape[0] * reduction) != (width, height):
            shrunk = (f' at 1/{reduction} size ({image.shape[1] * reduction}x'
                      f'{image.shape[0] * reduction} in full, about)' if reduction > 1 else '')
            raise EvidenceError(f'image is {image.shape[1]}x{image.shape[0]} pixels{shrunk}, '
                                f'the camera expects {width}x{height}')
        if state.encoding and encoding != state.encoding:
            raise EvidenceError(
                f'camera {state.camera.name!r} learned its background from {state.encoding} '
                f'frames, got a {encoding} frame')
        if (image.shape[1], image.shape[0]) != (state.scaled.width, state.scaled.height):
            image = cv2.resize(image, (state.scaled.width, state.scaled.height),
                               interpolation=cv2.INTER_AREA)
        gray = to_gray(image, encoding)
        # The model treats the channels alike, so colour frames go in as they come (the encoding of
        # a camera's frames is fixed when it learns its first background frame).
        model_input = gray if not self.settings.use_colour else image
        return model_input, gray

    def add_background_frame(self, name, image, encoding, reduction=1):
        """Learn one background-only frame.

        Parameters
        ----------
        name : str
            Camera name.
        image : numpy.ndarray
            The frame (full resolution, or shrunk by ``reduction``), see
            :func:`~.maps.check_image`.
        encoding : {'rgb8', 'bgr8', 'mono8'}
        reduction : int, optional
            The frame is ``width / reduction x height / reduction`` (default 1: full size).
        """
        state = self._state(name)
        model_input, _ = self._prepare(state, image, encoding, reduction)
        # A negative rate averages the first frames (the n-th at 1 / min(2 n, history)).
        state.model.apply(model_input, -1.0)
        state.n_background_frames += 1
        state.encoding = state.encoding or encoding

    def learn_background(self, name, frames, encoding):
        """Learn a sequence of background-only frames.

        Parameters
        ----------
        name : str
            Camera name.
        frames : iterable of numpy.ndarray
            Background frames (full resolution).
        encoding : {'rgb8', 'bgr8', 'mono8'}

        Returns
        -------
        int
            Total number of background frames learned by this camera's model.
        """
        for image in frames:
            self.add_background_frame(name, image, encoding)
        return self.n_background_frames(name)

    def silhouette(self, name, image, encoding):
        """The foreground map of a frame (evidence resolution).

        Returns
        -------
        numpy.ndarray, (H, W) float32 with values 0 or 1
        """
        state = self._state(name)
        model_input, _ = self._prepare(state, image, encoding)
        return self._silhouette(state, model_input)

    def _silhouette(self, state, model_input):
        if state.n_background_frames == 0:
            raise EvidenceError(
                f'camera {state.camera.name!r} has no background model yet: call '
                'learn_background() with background-only frames first')
        s = self.settings
        mask = state.model.apply(model_input, s.learning_rate)
        return clean_foreground(mask, s.open_px, s.close_px, s.min_blob_area_px)

    def edges(self, name, image, encoding):
        """The edge map of a frame (evidence resolution), needing no background model.

        Returns
        -------
        numpy.ndarray, (H, W) float32 in [0, 1]
        """
        state = self._state(name)
        _, gray = self._prepare(state, image, encoding)
        return self._edges(gray)

    def _edges(self, gray):
        s = self.settings
        return edge_map(gray, s.edge_threshold, s.edge_blur_taps, s.edge_blur_sigma_px,
                        s.edge_normalise)

    def extract(self, name, image, encoding, reduction=1):
        """Silhouette and edge maps of one frame.

        Parameters
        ----------
        name : str
            Camera name.
        image : numpy.ndarray
            The frame at the camera's full resolution, or shrunk by ``reduction``.
        encoding : {'rgb8', 'bgr8', 'mono8'}
        reduction : int, optional
            The frame is ``width / reduction x height / reduction`` (default 1: full size).

        Returns
        -------
        CameraEvidence
            With the scaled camera.

        Raises
        ------
        EvidenceError
            On an unknown camera, a bad frame (or one not of the size ``reduction`` says), or
            no learned background.
        """
        state = self._state(name)
        model_input, gray = self._prepare(state, image, encoding, reduction)
        return CameraEvidence(state.scaled, self._silhouette(state, model_input),
                              self._edges(gray))
