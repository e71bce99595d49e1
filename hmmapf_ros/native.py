"""The C port of the weighting function (``src/hmmapf_native.c``), loaded through ctypes.

At the paper's setting (40 particles, 2 cameras) the numpy weighting function of
:mod:`hmmapf_ros.likelihood` spends nearly all of its time in the fixed cost of some two hundred
small array operations per call; the C port evaluates Eqs. 8 and 9 in one pass per particle and
is an order of magnitude faster there. It is a port, not a second model: the same forward
kinematics, self-intersection test, quad projection, samples and normalisation (summed in
another order), and the tests hold the two to 1e-9. ctypes releases the GIL during the
call, so other Python threads (the tracker node's evidence extraction) run meanwhile, and a
call's particles can be split over threads (``WeightingSettings.n_threads``).

The library is built by CMake (colcon) or by ``setup.py`` (pip) and installed next to this
module. Without it everything still works on numpy: :func:`available` says which one runs and
:func:`unavailable_reason` why. ``HMMAPF_NATIVE=0`` in the environment disables the C port;
``HMMAPF_NATIVE_LIBRARY`` names a library file to load instead of the installed one.

The same library holds the filter's annealing layers (``src/hmmapf_filter.c``: resampling,
crossover, propagation, reconstruction and the beta search of each layer, and the estimate's
mean), which :mod:`hmmapf_ros.filters.native_step` calls with random numbers drawn by numpy, the
forward kinematics' markers (:func:`markers`), and the per-pixel Gaussian mixture background model
(``src/hmmapf_background.c``: :func:`background_update`, :func:`background_classify`), which
:mod:`hmmapf_ros.evidence.background` runs in place of OpenCV's MOG2 when it is built.
"""

from concurrent.futures import ThreadPoolExecutor
import copy
import ctypes
import functools
import os
from pathlib import Path
import threading

import numpy as np

from hmmapf_ros.body import N_CONES, N_DOF, N_MARKERS
from hmmapf_ros.errors import ConfigError, NativeError

#: The ABI version this module speaks (``HMMAPF_NATIVE_ABI`` in the C file).
ABI_VERSION = 7
#: Below this many particles per thread, splitting a call costs more than it saves.
MIN_PARTICLES_PER_THREAD = 64
_LIBRARY_GLOBS = ('libhmmapf_native.so', '_hmmapf_native*.so', 'libhmmapf_native.dylib',
                  '_hmmapf_native*.pyd')


class _Body(ctypes.Structure):
    _fields_ = [('lengths_m', ctypes.c_double * 18),
                ('cone_axis_lengths_m', ctypes.c_double * N_CONES),
                ('radii_m', ctypes.c_double * (2 * N_CONES)),
                ('scales', ctypes.c_double * (2 * N_CONES))]


class _Camera(ctypes.Structure):
    _fields_ = [('R_world_cam', ctypes.c_double * 9),
                ('t_world_cam', ctypes.c_double * 3),
                ('K', ctypes.c_double * 9),
                ('D', ctypes.c_double * 8),
                ('n_distortion', ctypes.c_int32),
                ('width', ctypes.c_int32),
                ('height', ctypes.c_int32),
                ('reserved', ctypes.c_int32),
                ('g_z', ctypes.c_double),
                ('silhouette', ctypes.c_void_p),
                ('edges', ctypes.c_void_p)]


class _Settings(ctypes.Structure):
    _fields_ = [(name, ctypes.c_int32) for name in (
        'n_axial', 'n_across', 'n_edge', 'use_edges', 'bilinear', 'union_g_x', 'divide',
        'use_limits', 'reject_self_intersection', 'reserved')] + [
        ('gamma', ctypes.c_double),
        ('axial', ctypes.c_void_p),
        ('across', ctypes.c_void_p),
        ('edge_axial', ctypes.c_void_p),
        ('value_of_level', ctypes.c_void_p),
        ('cost_of_level', ctypes.c_void_p),
        ('lower', ctypes.c_double * N_DOF),
        ('upper', ctypes.c_double * N_DOF)]


class _FilterModel(ctypes.Structure):
    _fields_ = [(name, ctypes.c_int32) for name in (
        'hmm', 'dim', 'n_free', 'n_states', 'eta', 'n_learned')] + [
        (name, ctypes.c_void_p) for name in (
            'free_noise_std', 'emission_w', 'emission_mu_w', 'emission_log_norm', 'walk_cdf',
            'means', 'chol', 'components', 'epsilon_mean', 'mean_pose', 'free_index',
            'learned_index')]


class _LayerDraws(ctypes.Structure):
    _fields_ = [(name, ctypes.c_void_p) for name in (
        'u_resample', 'indices', 'order', 'u_swap', 'group', 'u_walk', 'z_features',
        'z_free')]


class _BackgroundParams(ctypes.Structure):
    _fields_ = [(name, ctypes.c_float) for name in (
        'var_threshold', 'var_threshold_gen', 'background_ratio', 'var_init', 'var_min',
        'var_max', 'complexity', 'shadow_threshold')] + [('detect_shadows', ctypes.c_int32),
                                                         ('shadow_value', ctypes.c_int32)]


def _candidates():
    override = os.environ.get('HMMAPF_NATIVE_LIBRARY')
    if override:
        return [Path(override)]
    here = Path(__file__).resolve().parent
    found = []
    for pattern in _LIBRARY_GLOBS:
        found.extend(sorted(here.glob(pattern)))
    return found


_LOAD_LOCK = threading.Lock()


def _load():
    """(library or None, reason it is None), loaded once per process (thread-safe)."""
    with _LOAD_LOCK:
        return _load_once()


@functools.lru_cache(maxsize=1)
def _load_once():
    if os.environ.get('HMMAPF_NATIVE', '1').strip().lower() in ('0', 'false', 'no', 'off'):
        return None, 'disabled by HMMAPF_NATIVE=0'
    candidates = _candidates()
    if not candidates:
        return None, (f'no compiled library next to {Path(__file__).name} '
                      '(build with colcon or pip)')
    errors = []
    for path in candidates:
        try:
            lib = ctypes.CDLL(str(path))
        except OSError as exc:
            errors.append(f'{path}: {exc}')
            continue
        lib.hmmapf_native_abi.restype = ctypes.c_int
        lib.hmmapf_native_abi.argtypes = []
        abi = lib.hmmapf_native_abi()
        if abi != ABI_VERSION:
            errors.append(f'{path}: ABI {abi}, expected {ABI_VERSION} (rebuild)')
            continue
        pointer = ctypes.c_void_p
        lib.hmmapf_weighting_terms.restype = ctypes.c_int
        lib.hmmapf_weighting_terms.argtypes = [
            ctypes.c_int64, pointer, ctypes.POINTER(_Body), ctypes.POINTER(_Settings),
            ctypes.c_int32, ctypes.POINTER(_Camera), pointer, pointer, pointer, pointer,
            pointer, pointer]
        lib.hmmapf_cone_frames.restype = None
        lib.hmmapf_cone_frames.argtypes = [ctypes.c_int64, pointer, ctypes.POINTER(_Body),
                                           pointer, pointer]
        lib.hmmapf_markers.restype = None
        lib.hmmapf_markers.argtypes = [ctypes.c_int64, pointer, ctypes.POINTER(_Body), pointer]
        lib.hmmapf_find_beta.restype = ctypes.c_double
        lib.hmmapf_find_beta.argtypes = [ctypes.c_int64, pointer, ctypes.c_int64,
                                         ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                         ctypes.c_int32, ctypes.c_int32]
        lib.hmmapf_cone_quads.restype = None
        lib.hmmapf_cone_quads.argtypes = [ctypes.c_int64, pointer, ctypes.POINTER(_Body),
                                          ctypes.POINTER(_Camera), pointer, pointer]
        lib.hmmapf_filter_layer.restype = ctypes.c_int
        lib.hmmapf_filter_layer.argtypes = [
            ctypes.c_int64, ctypes.POINTER(_FilterModel), pointer, pointer,
            ctypes.POINTER(_LayerDraws), ctypes.c_int32, pointer, ctypes.c_double,
            ctypes.c_double, pointer, pointer, pointer, pointer, pointer]
        lib.hmmapf_filter_anneal.restype = ctypes.c_double
        lib.hmmapf_filter_anneal.argtypes = [
            ctypes.c_int64, pointer, ctypes.c_double, ctypes.c_double, ctypes.c_double,
            ctypes.c_int32, ctypes.c_int32, pointer, pointer]
        lib.hmmapf_filter_mean.restype = None
        lib.hmmapf_filter_mean.argtypes = [ctypes.c_int64, ctypes.POINTER(_FilterModel),
                                           pointer, pointer, pointer, pointer, pointer,
                                           pointer, pointer]
        model = [pointer] * 4                # weights, variances, means, n_modes
        lib.hmmapf_background_update.restype = ctypes.c_int
        lib.hmmapf_background_update.argtypes = [
            ctypes.c_int64, ctypes.c_int32, ctypes.c_int32, pointer, ctypes.c_float,
            ctypes.POINTER(_BackgroundParams)] + model + [pointer]
        lib.hmmapf_background_classify.restype = ctypes.c_int
        lib.hmmapf_background_classify.argtypes = [
            ctypes.c_int64, ctypes.c_int32, ctypes.c_int32, pointer,
            ctypes.POINTER(_BackgroundParams)] + model + [pointer]
        return lib, ''
    return None, '; '.join(errors)


def available():
    """bool: whether the compiled weighting function can be used."""
    return _load()[0] is not None


def unavailable_reason():
    """str: why :func:`available` is False ('' when it is True)."""
    return _load()[1]


def choose(backend, fallback, name='backend'):
    """The implementation a choice among ('auto', 'native', ``fallback``) runs.

    'auto' is 'native' when the library loads and ``fallback`` otherwise; 'native' insists on
    it. ``name`` is the setting's name in the errors.

    Raises
    ------
    ConfigError
        For an unknown choice, or 'native' when the library is not available (with why).
    """
    choices = ('auto', 'native', fallback)
    if backend not in choices:
        raise ConfigError(f'{name} must be one of {choices}, got {backend!r}')
    if backend == fallback:
        return fallback
    if available():
        return 'native'
    if backend == 'native':
        raise ConfigError(f'{name} native: {unavailable_reason()}')
    return fallback


def library_path():
    """str: the loaded library's file, or '' when none is loaded."""
    lib = _load()[0]
    return '' if lib is None else str(lib._name)


def _library():
    lib, reason = _load()
    if lib is None:
        raise NativeError(f'the native library is not available: {reason}')
    return lib


def background_params(var_threshold, var_threshold_gen, background_ratio, var_init, var_min,
                      var_max, complexity, shadow_threshold, detect_shadows, shadow_value):
    """The settings of the C background model (see ``src/hmmapf_background.c``)."""
    return _BackgroundParams(var_threshold, var_threshold_gen, background_ratio, var_init,
                             var_min, var_max, complexity, shadow_threshold,
                             int(bool(detect_shadows)), int(shadow_value))


def _background_arrays(image, weights, variances, means, n_modes, mask):
    """(n pixels, channels, K) after checking the arrays' types, shapes and layout."""
    n = image.shape[0] * image.shape[1]
    channels = 1 if image.ndim == 2 else image.shape[2]
    k = weights.shape[-1]
    expected = ((image, np.uint8, image.shape), (weights, np.float32, (n, k)),
                (variances, np.float32, (n, k)), (means, np.float32, (n, k, channels)),
                (n_modes, np.uint8, (n,)), (mask, np.uint8, image.shape[:2]))
    for array, dtype, shape in expected:
        if array is not None and (array.dtype != dtype or array.shape != shape or
                                  not array.flags.c_contiguous):
            raise ConfigError(f'background model array {array.dtype}{array.shape} does not '
                             f'match {np.dtype(dtype)}{shape} (C-contiguous)')
    return n, channels, k


def background_update(image, alpha, params, weights, variances, means, n_modes, mask=None):
    """Learn one frame into the model arrays, in place (learning rate ``alpha`` in (0, 1]).

    ``image`` is (H, W) or (H, W, C) uint8; the model holds K modes per pixel: ``weights`` and
    ``variances`` (H*W, K) float32, ``means`` (H*W, K, C) float32, ``n_modes`` (H*W,) uint8.
    ``mask`` (H, W) uint8, if given, receives the frame's mask (0, shadow value or 255).
    """
    n, channels, k = _background_arrays(image, weights, variances, means, n_modes, mask)
    status = _library().hmmapf_background_update(
        n, channels, k, _address(image), alpha, ctypes.byref(params), _address(weights),
        _address(variances), _address(means), _address(n_modes),
        None if mask is None else _address(mask))
    if status != 0:
        raise ConfigError(f'hmmapf_background_update refused its input (status {status}, '
                         f'alpha {alpha}, {channels} channels, {k} modes)')


def background_classify(image, params, weights, variances, means, n_modes, mask):
    """The mask of a frame under the model, which stays as it is (learning rate 0)."""
    n, channels, k = _background_arrays(image, weights, variances, means, n_modes, mask)
    status = _library().hmmapf_background_classify(
        n, channels, k, _address(image), ctypes.byref(params), _address(weights),
        _address(variances), _address(means), _address(n_modes), _address(mask))
    if status != 0:
        raise ConfigError(f'hmmapf_background_classify refused its input (status {status})')


def _body(shape):
    body = _Body()
    body.lengths_m[:] = [float(x) for x in shape.lengths_m]
    body.cone_axis_lengths_m[:] = [float(x) for x in shape.cone_axis_lengths_m]
    body.radii_m[:] = [float(x) for x in np.ravel(shape.radii_m)]
    body.scales[:] = [float(x) for x in np.ravel(shape.scales)]
    return body


def _address(array):
    return array.ctypes.data


def cone_frames(poses, shape):
    """Cone frames of the forward kinematics, computed in C (for the agreement tests).

    Parameters
    ----------
    poses : numpy.ndarray, (n, 31) float64
    shape : BodyShape

    Returns
    -------
    R_world_part : numpy.ndarray, (n, 10, 3, 3)
    t_world_part : numpy.ndarray, (n, 10, 3)
    """
    q = np.ascontiguousarray(poses, dtype=np.float64)
    n = q.shape[0]
    R = np.empty((n, N_CONES, 3, 3))
    t = np.empty((n, N_CONES, 3))
    body = _body(shape)
    _library().hmmapf_cone_frames(n, _address(q), ctypes.byref(body), _address(R), _address(t))
    return R, t


def markers(poses, shape, body=None):
    """The 15 virtual markers of the forward kinematics, computed in C.

    Parameters
    ----------
    poses : numpy.ndarray, (n, 31) float64
    shape : BodyShape
    body : optional
        ``body_struct(shape)``, made once by a caller that asks often.

    Returns
    -------
    numpy.ndarray, (n, 15, 3)
        As ``forward_kinematics(poses, shape).markers``, metres.
    """
    q = np.ascontiguousarray(poses, dtype=np.float64)
    n = q.shape[0]
    out = np.empty((n, N_MARKERS, 3))
    body = _body(shape) if body is None else body
    _library().hmmapf_markers(n, _address(q), ctypes.byref(body), _address(out))
    return out


def body_struct(shape):
    """The C description of a body shape (for :func:`markers`)."""
    return _body(shape)


def find_beta(shifted, n, target, beta_max, tolerance, max_rounds, grid_points):
    """The annealing exponent of :func:`hmmapf_ros.filters.annealing.find_beta`, in C.

    Parameters
    ----------
    shifted : numpy.ndarray, (m,) float64
        The finite log-weights minus their maximum, m >= 1.
    n : int
        Number of particles (rejected ones included).
    target, beta_max, tolerance, max_rounds, grid_points
        As for the numpy function.

    Returns
    -------
    float
    """
    shifted = np.ascontiguousarray(shifted, dtype=np.float64)
    return _library().hmmapf_find_beta(shifted.size, _address(shifted), int(n), float(target),
                                       float(beta_max), float(tolerance), int(max_rounds),
                                       int(grid_points))


def _camera(camera):
    item = _Camera()
    item.R_world_cam[:] = [float(x) for x in np.ravel(camera.R_world_cam)]
    item.t_world_cam[:] = [float(x) for x in camera.t_world_cam]
    item.K[:] = [float(x) for x in np.ravel(camera.K)]
    d = np.zeros(8)
    d[:camera.D.size] = camera.D
    item.D[:] = [float(x) for x in d]
    item.n_distortion = int(camera.D.size)
    item.width = int(camera.width)
    item.height = int(camera.height)
    return item


def cone_quads(poses, shape, camera):
    """Forward kinematics and the projected quad of every cone, computed in C.

    The counterpart of :func:`hmmapf_ros.likelihood.cone_quads` (for the agreement tests and
    the benchmark's kinematics/projection figure).

    Parameters
    ----------
    poses : numpy.ndarray, (n, 31) float64
    shape : BodyShape
    camera : Camera

    Returns
    -------
    quads : numpy.ndarray, (n, 10, 4, 2) float64
        Pixel corners; every corner of a cone that is not wholly in front of the camera is
        -1e7 (the numpy version has NaN at the corners behind the camera).
    visible : numpy.ndarray, (n, 10) bool
    """
    q = np.ascontiguousarray(poses, dtype=np.float64)
    n = q.shape[0]
    quads = np.empty((n, N_CONES, 4, 2))
    visible = np.empty((n, N_CONES), dtype=np.uint8)
    body, cam = _body(shape), _camera(camera)
    _library().hmmapf_cone_quads(n, _address(q), ctypes.byref(body), ctypes.byref(cam),
                                 _address(quads), _address(visible))
    return quads, visible.view(bool)


_POOLS = {}
_POOLS_LOCK = threading.Lock()


def _pool(n_workers):
    """A process-wide pool of ``n_workers`` threads (made on first use, kept)."""
    with _POOLS_LOCK:
        if n_workers not in _POOLS:
            _POOLS[n_workers] = ThreadPoolExecutor(n_workers, thread_name_prefix='weighting')
        return _POOLS[n_workers]


def split_rows(n, n_threads, min_rows=MIN_PARTICLES_PER_THREAD):
    """Contiguous row ranges [(start, stop), ...] for up to ``n_threads`` threads.

    At most one range per ``min_rows`` rows (one range for fewer), sizes differing by <= 1.
    """
    k = max(1, min(int(n_threads), n // max(int(min_rows), 1)))
    bounds = [n * j // k for j in range(k + 1)]
    return list(zip(bounds[:-1], bounds[1:]))


class NativeWeighting:
    """The weighting function of one frame, prepared once for the C port and called per layer.

    Parameters
    ----------
    shape : BodyShape
    evidence : list of CameraEvidence
    maps : list of (numpy.ndarray, numpy.ndarray)
        Per camera, the levels of the silhouette and edge maps padded by one pixel of level 0,
        uint8 (:func:`hmmapf_ros.likelihood.prepared.padded_map`).
    settings : WeightingSettings
    limits : JointLimits or None
        Applied when given and ``settings.use_limits``.
    value_of_level, cost_of_level : numpy.ndarray, (256,) float64
        V and (1 - V)^2 of each level (:mod:`hmmapf_ros.likelihood.prepared`).

    The maps are referenced, not copied: they must stay alive and unchanged while this object
    is used (the prepared maps are read-only).
    """

    def __init__(self, shape, evidence, maps, settings, limits, value_of_level, cost_of_level):
        self._lib = _library()
        self._body = _body(shape)
        self._keep = []
        s = _Settings()
        axial, across, edge_axial = (self._kept(a, np.float64) for a in settings.sample_grid)
        s.n_axial, s.n_across, s.n_edge = axial.size, across.size, edge_axial.size
        s.use_edges = int(settings.use_edges)
        s.bilinear = int(settings.interpolation == 'bilinear')
        s.union_g_x = int(settings.g_x_method == 'union')
        s.divide = int(settings.ratio_mode == 'divide')
        s.use_limits = int(limits is not None and settings.use_limits)
        s.reject_self_intersection = int(settings.reject_self_intersection)
        s.gamma = float(settings.gamma)
        s.axial, s.across, s.edge_axial = (_address(a) for a in (axial, across, edge_axial))
        s.value_of_level = _address(self._kept(value_of_level, np.float64))
        s.cost_of_level = _address(self._kept(cost_of_level, np.float64))
        if s.use_limits:
            s.lower[:] = [float(x) for x in limits.lower]
            s.upper[:] = [float(x) for x in limits.upper]
        self._settings = s
        self.n_threads = settings.threads
        self.n_cameras = len(evidence)
        self._cameras = (_Camera * self.n_cameras)()
        for c, (ev, (silhouette, edges)) in enumerate(zip(evidence, maps)):
            self._cameras[c] = _camera(ev.camera)
            item = self._cameras[c]         # the array's own element (assignment copied it)
            item.g_z = float(ev.foreground_fraction)
            item.silhouette = _address(self._kept(silhouette, np.uint8))
            item.edges = _address(self._kept(edges, np.uint8))

    def _kept(self, array, dtype):
        array = np.ascontiguousarray(array, dtype=dtype)
        self._keep.append(array)
        return array

    def with_shape(self, shape, gamma=None):
        """The same frame's weighting function for another body shape (the maps shared).

        Parameters
        ----------
        shape : BodyShape
        gamma : float, optional
            Eq. 9's exponent instead of the frame's.

        Returns
        -------
        NativeWeighting
        """
        other = copy.copy(self)
        other._body = _body(shape)
        if gamma is not None:
            other._settings = type(self._settings).from_buffer_copy(self._settings)
            other._settings.gamma = float(gamma)
        return other

    def __call__(self, q):
        """Evaluate the weighting function.

        Parameters
        ----------
        q : numpy.ndarray, (n, 31) float64
            Poses (validated by the caller).

        Returns
        -------
        log_w, valid, e_sil, e_edge, g_x, W
            (n,) float64, (n,) bool and four (n, C) float64 arrays, as
            :class:`hmmapf_ros.likelihood.WeightingTerms`.
        """
        q = np.ascontiguousarray(q, dtype=np.float64)
        n = q.shape[0]
        log_w = np.empty(n)
        valid = np.empty(n, dtype=np.uint8)
        terms = np.empty((4, n, self.n_cameras))
        ranges = split_rows(n, self.n_threads)
        # Each particle is weighed on its own, so the rows can be split over threads (ctypes
        # releases the GIL for each call) without changing any result.
        jobs = [_pool(len(ranges) - 1).submit(self._rows, q, log_w, valid, terms, *r)
                for r in ranges[1:]]
        statuses = [self._rows(q, log_w, valid, terms, *ranges[0])] + [j.result() for j in jobs]
        if any(statuses):
            raise NativeError(f'hmmapf_weighting_terms refused its input (status {statuses})')
        return log_w, valid.view(bool), terms[0], terms[1], terms[2], terms[3]

    def _rows(self, q, log_w, valid, terms, start, stop):
        """Weigh rows start:stop of q into the same rows of the outputs; the C status."""
        c = self.n_cameras
        row, cell = q.itemsize * N_DOF, terms.itemsize * c
        return self._lib.hmmapf_weighting_terms(
            stop - start, _address(q) + start * row, ctypes.byref(self._body),
            ctypes.byref(self._settings), c, self._cameras,
            _address(log_w) + start * log_w.itemsize, _address(valid) + start,
            *(_address(terms[k]) + start * cell for k in range(4)))
