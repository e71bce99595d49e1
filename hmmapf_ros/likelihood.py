"""The weighting function of the annealed particle filter (paper section 6.1, Eqs. 8 and 9).

Eq. 8 scores a pose x against image evidence V (a silhouette map and an edge map, both in
[0, 1]) through points {xi} sampled on the projected body model::

    -log p(z | x)  ~  1 / (W |{xi}|) * sum_xi (1 - V(xi))^2                       (Eq. 8)

and, for monocular tracking, the foreground-ratio factor::

    W = (1 - |g_z - g_x| / max(g_z, g_x))^gamma                                    (Eq. 9)

where g_z is the foreground fraction of the silhouette map and g_x that of the pose's
projection; gamma = 0 gives W = 1 (standard APF weighting).

**Projection of a cone (as the reference, PARSEC bodytrack).** Each truncated elliptical cone
is drawn as a quadrilateral: at the cone's mid-point the line of sight from the camera centre is
expressed in the cone frame, the cross-section is mapped to a unit circle (x / s_x, y / s_y) and
the direction perpendicular to the line of sight within it, ``u``, picks the two outline points
``+-r (s_x u_x, s_y u_y)`` of each end section. The four 3D corners (proximal -u, distal -u,
distal +u, proximal +u) are projected with the full camera model (distortion included) and the
quad between them is the cone's image. This was chosen over projecting sampled surface points
because it needs four projections per cone instead of dozens, its samples are evenly spread in
the image, and its two long sides are the cone's silhouette edges, which is what the edge term
samples. It slightly misplaces the outline of a cone seen nearly end-on.

**Samples.** On each quad, with ``a`` the fraction along the axis and ``b`` across it, a point
is the bilinear blend of the corners. The silhouette term uses an ``n_axial x n_across`` grid
of cell centres, ``a = (i + 1/2) / n_axial``, ``b = (j + 1/2) / n_across`` (interior points);
the edge term uses ``n_edge`` points ``a = i / (n_edge - 1)`` on each of the two long sides
(b = 0 and b = 1). Every cone gets the same number of samples (so each cone weighs equally,
unlike the reference's fixed pixel step, which lets the torso dominate). Maps are read by
nearest pixel (the reference's rounding) or bilinearly; a sample outside the image reads
FG = 0 / E = 0, i.e. costs 1 (the reference skips such samples, which rewards leaving the
image). A cone with any corner behind the camera is wholly outside.

**Normalisation.** Per camera c, with all 10 cones' samples pooled,

    e_sil,c  = mean over silhouette samples of (1 - FG)^2
    e_edge,c = mean over edge samples of (1 - E)^2           (0 if ``use_edges`` is False)
    log w    = -(1 / C) * sum_c (e_sil,c + e_edge,c) / W_c

so log w lies in [-2, 0] when W = 1, and it is -inf when W_c = 0. Eq. 8 divides by W, which
has no effect on a pose whose error is exactly 0 (the model wholly inside the silhouette, the
"sitting back" of the paper's section 8); ``ratio_mode='multiply'`` uses instead
``log w = -(1 / C) * sum_c (e_c - log W_c)``, i.e. ``w = W exp(-e)`` per camera.
Annealing raises w to a power beta (Eq. 6), so the overall scale is immaterial.

**g_x.** The foreground fraction of the pose's own silhouette, the union of its cones'
images (``g_x_method='union'``, the default): the sum over cones of the quad's area (half the
cross product of its diagonals) times the fraction of its silhouette samples that fall inside
the image and in no quad of cones 0..k-1, divided by the image area and clipped to 1 (45 quad
tests per sample set, about ten times the cost of a camera's weighting; only computed when
gamma > 0). ``g_x_method='area'`` skips the overlap test and so counts overlapping cones twice,
an overestimate where limbs cross the torso.

**Zero weights.** Non-finite poses (or a pelvis farther than ``MAX_TRANSLATION_M``), poses
outside ``limits`` (when given and ``use_limits``), and self-intersecting poses
(``reject_self_intersection``) get log w = -inf; no NaN is ever returned.

:func:`log_weights` runs one of two implementations that agree to rounding: the C port of
:mod:`hmmapf_ros.native` (one pass per particle; the default when it is built) and a numpy
version vectorised over particles (one Python loop over cameras only). :func:`log_weights_loop`
is a plain per-particle, per-camera, per-sample version for tests. :class:`FrameWeighting`
prepares one frame's evidence once for the several calls of an annealing step.
"""

from dataclasses import dataclass
import math
import numbers

import numpy as np

from hmmapf_ros import native
from hmmapf_ros.body import (forward_kinematics, forward_kinematics_loop, JointLimits, N_CONES,
                             self_intersecting)
from hmmapf_ros.body.kinematics import as_pose_array
from hmmapf_ros.errors import ConfigError, EvidenceError
from hmmapf_ros.evidence import CameraEvidence

# Where samples of cones that cannot be projected are put: far outside any image.
_FAR_PX = -1.0e7
#: Poses whose pelvis is farther than this from the world origin (metres) are rejected like
#: non-finite ones: no camera sees them, and their arithmetic could overflow.
MAX_TRANSLATION_M = 1.0e4
# Below this |line of sight| within the cross-section (cone seen end-on) u is fixed to x.
_END_ON_TOL = 1e-12
INTERPOLATIONS = ('nearest', 'bilinear')
G_X_METHODS = ('area', 'union')
RATIO_MODES = ('divide', 'multiply')
BACKENDS = ('auto', 'native', 'numpy')


@dataclass(frozen=True)
class WeightingSettings:
    """Settings of the weighting function (Eqs. 8, 9).

    Attributes
    ----------
    n_axial : int
        Silhouette samples per cone along its axis (>= 1).
    n_across : int
        Silhouette samples per cone across it (>= 1).
    n_edge : int
        Edge samples on each of a cone's two outline sides (>= 2).
    use_edges : bool
        Add the edge term (False: silhouette only, the paper's monocular weighting).
    gamma : float
        Exponent of the foreground-ratio factor W of Eq. 9 (>= 0; 0 gives W = 1).
    interpolation : {'nearest', 'bilinear'}
        How maps are read at sample points.
    g_x_method : {'area', 'union'}
        Estimate of the pose's foreground fraction g_x (see the module docstring).
    ratio_mode : {'divide', 'multiply'}
        How W enters: ``'divide'`` is Eq. 8 as printed, ``-log w = e / W`` (no effect when the
        error e is 0, e.g. for a model wholly inside the silhouette); ``'multiply'`` uses
        ``w = W exp(-e)``, i.e. ``-log w = e - log W``, which penalises size mismatch even then.
    use_limits : bool
        Reject poses outside the joint limits passed to :func:`log_weights`.
    reject_self_intersection : bool
        Reject self-intersecting poses.
    """

    n_axial: int = 8
    n_across: int = 4
    n_edge: int = 10
    use_edges: bool = True
    gamma: float = 0.0
    interpolation: str = 'nearest'
    g_x_method: str = 'union'
    ratio_mode: str = 'divide'
    use_limits: bool = True
    reject_self_intersection: bool = True

    def __post_init__(self):
        for name, lo in (('n_axial', 1), ('n_across', 1), ('n_edge', 2)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < lo:
                raise ConfigError(f'{name} must be an integer >= {lo}, got {value!r}')
        if isinstance(self.gamma, bool) or not isinstance(self.gamma, numbers.Real) or \
                not math.isfinite(self.gamma) or self.gamma < 0:
            raise ConfigError(f'gamma must be a finite number >= 0, got {self.gamma!r}')
        if self.interpolation not in INTERPOLATIONS:
            raise ConfigError(
                f'interpolation must be one of {INTERPOLATIONS}, got {self.interpolation!r}')
        if self.g_x_method not in G_X_METHODS:
            raise ConfigError(
                f'g_x_method must be one of {G_X_METHODS}, got {self.g_x_method!r}')
        if self.ratio_mode not in RATIO_MODES:
            raise ConfigError(f'ratio_mode must be one of {RATIO_MODES}, got {self.ratio_mode!r}')
        for name in ('use_edges', 'use_limits', 'reject_self_intersection'):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f'{name} must be a bool, got {getattr(self, name)!r}')

    @property
    def silhouette_fractions(self):
        """(a, b) of the silhouette samples of one cone, each (n_axial * n_across,)."""
        a = (np.arange(self.n_axial) + 0.5) / self.n_axial
        b = (np.arange(self.n_across) + 0.5) / self.n_across
        aa, bb = np.meshgrid(a, b, indexing='ij')
        return aa.ravel(), bb.ravel()

    @property
    def edge_fractions(self):
        """(a, b) of the edge samples of one cone, each (2 * n_edge,): side b = 0, then b = 1."""
        a = np.linspace(0.0, 1.0, self.n_edge)
        return np.concatenate([a, a]), np.repeat([0.0, 1.0], self.n_edge)


@dataclass(frozen=True, eq=False)
class WeightingTerms:
    """The parts of the weighting function for n particles and C cameras.

    Attributes
    ----------
    log_weights : numpy.ndarray, (n,) float64
        log w per particle (-inf for rejected poses).
    silhouette_error : numpy.ndarray, (n, C) float64
        e_sil per particle and camera, in [0, 1].
    edge_error : numpy.ndarray, (n, C) float64
        e_edge per particle and camera, in [0, 1] (computed even if unused).
    g_x : numpy.ndarray, (n, C) float64
        Estimated foreground fraction of each pose's projection (NaN when gamma = 0, where it
        is not needed and not computed).
    g_z : numpy.ndarray, (C,) float64
        Foreground fraction of each camera's silhouette map.
    W : numpy.ndarray, (n, C) float64
        The factor of Eq. 9.
    valid : numpy.ndarray, (n,) bool
        False for poses rejected before weighting (NaN, limits, self-intersection).
    """

    log_weights: np.ndarray
    silhouette_error: np.ndarray
    edge_error: np.ndarray
    g_x: np.ndarray
    g_z: np.ndarray
    W: np.ndarray
    valid: np.ndarray


def _bilinear_weights(a, b):
    # Corner order: 0 proximal -u, 1 distal -u, 2 distal +u, 3 proximal +u.
    return np.stack([(1 - a) * (1 - b), a * (1 - b), a * b, (1 - a) * b], axis=1)   # (S, 4)


def cone_quads(geometry, shape, camera):
    """Project every cone of every pose into a camera as a quadrilateral (vectorised).

    Parameters
    ----------
    geometry : BodyGeometry
        Posed body of n poses.
    shape : BodyShape
        The shape it was posed with.
    camera : Camera
        The camera.

    Returns
    -------
    quads : numpy.ndarray, (n, 10, 4, 2) float64
        Pixel corners: proximal -u, distal -u, distal +u, proximal +u (NaN where a corner is
        behind the camera).
    visible : numpy.ndarray, (n, 10) bool
        True where all four corners are in front of the camera.
    """
    uv, visible = _project_quads(_ConeFrames(geometry, shape), camera)
    return np.ascontiguousarray(np.moveaxis(uv, 0, -1)), visible


def _components(a):
    """(..., 3) -> contiguous (3, ...): coordinate-major, so element-wise maths runs long."""
    return np.ascontiguousarray(np.moveaxis(a, -1, 0))


class _ConeFrames:
    """Camera-independent parts of the cone projection (coordinate-major, (3, n, 10))."""

    def __init__(self, geometry, shape):
        R = geometry.R_world_part
        lengths = shape.cone_axis_lengths_m
        self.sx = shape.scales[:, 0]
        self.sy = shape.scales[:, 1]
        self.t = _components(geometry.t_world_part)
        self.x_axis = _components(R[..., :, 0])
        self.y_axis = _components(R[..., :, 1])
        self.x_scaled = self.x_axis * self.sx
        self.y_scaled = self.y_axis * self.sy
        self.far = self.t + _components(R[..., :, 2]) * lengths
        self.r_prox = shape.radii_m[:, 0]
        self.r_dist = shape.radii_m[:, 1]


def _project_quads(f, camera):
    """Quads of all cones in one camera: uv (2, n, 10, 4) pixels, visible (n, 10) bool."""
    eye = camera.t_world_cam
    d = f.t - eye[:, None, None]
    # The line of sight to the axis mid-point, in the cone frame: its x and y components are
    # those of (origin - eye), since the mid-point differs from the origin along z only.
    dx = (f.x_axis[0] * d[0] + f.x_axis[1] * d[1] + f.x_axis[2] * d[2]) / f.sx
    dy = (f.y_axis[0] * d[0] + f.y_axis[1] * d[1] + f.y_axis[2] * d[2]) / f.sy
    norm = np.hypot(dx, dy)
    end_on = ~(norm > _END_ON_TOL)
    if end_on.any():
        safe = np.where(end_on, 1.0, norm)
        ux = np.where(end_on, 1.0, -dy / safe)
        uy = np.where(end_on, 0.0, dx / safe)
    else:
        ux = -dy / norm
        uy = dx / norm
    side = f.x_scaled * ux + f.y_scaled * uy                         # (3, n, 10)
    prox = side * f.r_prox
    dist = side * f.r_dist
    n = d.shape[1]
    corners = np.empty((3, n, N_CONES, 4))
    np.subtract(f.t, prox, out=corners[..., 0])
    np.subtract(f.far, dist, out=corners[..., 1])
    np.add(f.far, dist, out=corners[..., 2])
    np.add(f.t, prox, out=corners[..., 3])
    # p_cam = R^T (p - eye) for all corners at once.
    r_t = camera.R_world_cam.T
    p_cam = r_t @ corners.reshape(3, -1)
    p_cam -= (r_t @ eye)[:, None]
    with np.errstate(over='ignore', invalid='ignore'):
        u, v, in_front = camera.project_xyz(p_cam[0], p_cam[1], p_cam[2])
    # A corner must also land at a finite pixel (a point nearly in the image plane need not).
    in_front &= np.isfinite(u) & np.isfinite(v)
    uv = np.stack([u, v]).reshape(2, n, N_CONES, 4)
    return uv, in_front.reshape(n, N_CONES, 4).all(axis=-1)


def _quad_areas(quads):
    # Half the cross product of the diagonals: the area of a simple quadrilateral.
    d1 = quads[..., 2, :] - quads[..., 0, :]
    d2 = quads[..., 3, :] - quads[..., 1, :]
    return 0.5 * np.abs(d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0])


def _nearest(cost, uv, width, height, want_inside=True, in_image=False):
    """Nearest-pixel lookup of a padded cost map at shifted sample coordinates.

    Parameters
    ----------
    cost : numpy.ndarray, (H + 2, W + 2)
        Cost map, padded with the cost of an out-of-image sample.
    uv : numpy.ndarray, (2, N, S) float64
        Sample coordinates plus 1.5 (so that the padded pixel is their floor); clobbered.
    width, height : int
        Image size.
    want_inside : bool
        Compute ``inside`` (else it is None).
    in_image : bool
        The caller knows every sample is inside the image (no clipping needed).

    Returns
    -------
    values : numpy.ndarray, (N, S)
        Cost at each sample.
    inside : numpy.ndarray, (N, S) bool or None
        Whether the sample's pixel lies in the image.
    """
    u, v = uv[0], uv[1]
    if not in_image:
        # Clipping keeps far samples on the border and makes the truncating cast a floor.
        np.clip(u, 0.0, width + 1.0, out=u)
        np.clip(v, 0.0, height + 1.0, out=v)
    col = u.astype(np.intp)
    row = v.astype(np.intp)
    inside = None
    if want_inside:
        inside = (col >= 1) & (col <= width) & (row >= 1) & (row <= height)
    row *= width + 2
    row += col
    return np.take(cost.ravel(), row), inside


def _bilinear_cost(padded, uv, width, height):
    """Bilinear lookup of a zero-padded map V at (2, N, S) samples -> ((1 - V)^2, inside)."""
    u, v = uv[0], uv[1]
    inside = (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)
    value = _lookup(padded, u, v, width, height)
    return (1.0 - value) ** 2, inside


def _lookup(padded, u, v, width, height):
    """Read a zero-padded map (H + 2, W + 2) bilinearly; outside the image reads 0."""
    flat = padded.ravel()
    stride = width + 2
    uc = np.clip(u, -1.0, width)
    vc = np.clip(v, -1.0, height)
    u0 = np.floor(uc)
    v0 = np.floor(vc)
    fu = uc - u0
    fv = vc - v0
    i00 = ((v0 + 1.0) * stride + (u0 + 1.0)).astype(np.intp)
    # At the far clip (u0 = W or v0 = H) the fraction is 0, so the neighbour is only guarded.
    du = (u0 < width).astype(np.intp)
    dv = (v0 < height).astype(np.intp) * stride
    m00 = flat[i00].astype(np.float64)
    m01 = flat[i00 + du].astype(np.float64)
    m10 = flat[i00 + dv].astype(np.float64)
    m11 = flat[i00 + dv + du].astype(np.float64)
    return (1 - fv) * ((1 - fu) * m00 + fu * m01) + fv * ((1 - fu) * m10 + fu * m11)


def _inside_quads(u, v, quads):
    """Whether points (n, P) lie in each convex quad (n, Q, 4, 2) -> (n, P, Q) bool."""
    x0 = quads[:, None, :, :, 0]
    y0 = quads[:, None, :, :, 1]
    x1 = np.roll(x0, -1, axis=-1)
    y1 = np.roll(y0, -1, axis=-1)
    cross = (x1 - x0) * (v[:, :, None, None] - y0) - (y1 - y0) * (u[:, :, None, None] - x0)
    return np.all(cross >= 0, axis=-1) | np.all(cross <= 0, axis=-1)


def _check_inputs(poses, evidence, settings, limits):
    q = as_pose_array(poses)
    if settings is None:
        settings = WeightingSettings()
    if not isinstance(settings, WeightingSettings):
        raise ConfigError(f'settings must be WeightingSettings, got {type(settings).__name__}')
    evidence = list(evidence)
    if not evidence:
        raise EvidenceError('the weighting function needs evidence from at least one camera')
    for ev in evidence:
        if not isinstance(ev, CameraEvidence):
            raise EvidenceError(f'evidence must be CameraEvidence, got {type(ev).__name__}')
    if limits is not None and not isinstance(limits, JointLimits):
        raise ConfigError(f'limits must be JointLimits or None, got {type(limits).__name__}')
    return q, evidence, settings


def foreground_ratio_factor(g_z, g_x, gamma):
    """W of Eq. 9: ``(1 - |g_z - g_x| / max(g_z, g_x))^gamma``.

    Parameters
    ----------
    g_z : float or numpy.ndarray
        Foreground fraction of the image evidence, in [0, 1].
    g_x : float or numpy.ndarray
        Foreground fraction of the pose's projection, in [0, 1] (broadcast with g_z).
    gamma : float
        Exponent >= 0; gamma = 0 gives W = 1 everywhere.

    Returns
    -------
    numpy.ndarray, float64
        W in [0, 1]; 1 where both fractions are 0.
    """
    g_z = np.asarray(g_z, dtype=np.float64)
    g_x = np.asarray(g_x, dtype=np.float64)
    if gamma == 0.0:
        return np.ones(np.broadcast_shapes(g_z.shape, g_x.shape))
    top = np.maximum(g_z, g_x)
    safe = np.where(top > 0.0, top, 1.0)
    ratio = np.where(top > 0.0, np.abs(g_z - g_x) / safe, 0.0)
    return np.clip(1.0 - ratio, 0.0, 1.0) ** gamma


def _combine(e_sil, e_edge, W, use_edges, ratio_mode):
    """log w = -(1 / C) sum_c e_c / W_c (or e_c - log W_c); -inf where any W_c is 0."""
    err = e_sil + e_edge if use_edges else e_sil
    zero = W <= 0.0
    safe_w = np.where(zero, 1.0, W)
    if ratio_mode == 'divide':
        per_camera = err / safe_w
    else:
        per_camera = err - np.log(safe_w)
    out = -np.mean(per_camera, axis=1)
    out[np.any(zero, axis=1)] = -np.inf
    return out


def weighting_terms(poses, shape, evidence, settings=None, limits=None, backend='auto'):
    """Evaluate Eqs. 8 and 9 for many particles and cameras, returning every term.

    Parameters
    ----------
    poses : array_like, (n, 31) or (31,)
        Particle poses (radians; indices 3-5 metres).
    shape : BodyShape
        The body shape.
    evidence : sequence of CameraEvidence
        One per camera (C >= 1).
    settings : WeightingSettings, optional
        Defaults to ``WeightingSettings()``.
    limits : JointLimits, optional
        Joint limits; applied when given and ``settings.use_limits``.
    backend : {'auto', 'native', 'numpy'}
        Which implementation runs (see :func:`resolve_backend`); both give the same result.

    Returns
    -------
    WeightingTerms
    """
    return FrameWeighting(shape, evidence, settings, limits, backend).terms(poses)


def resolve_backend(backend):
    """The implementation a ``backend`` choice runs: 'native' (the C port) or 'numpy'.

    Parameters
    ----------
    backend : {'auto', 'native', 'numpy'}
        'auto' is 'native' when the compiled library loads (:func:`hmmapf_ros.native.available`)
        and 'numpy' otherwise; 'native' insists on the C port.

    Returns
    -------
    str
        'native' or 'numpy'.

    Raises
    ------
    ConfigError
        For an unknown choice, or 'native' when the library is not available.
    """
    return native.choose(backend, 'numpy')


def prepare_evidence(evidence, backend='auto'):
    """Make the per-frame maps a backend reads, ahead of the weighting (e.g. in a worker thread).

    The native backend reads the zero-padded float32 maps (:meth:`CameraEvidence.padded`);
    the numpy one, for nearest-pixel lookups, the padded float64 cost maps
    (:meth:`CameraEvidence.padded_cost`). Both are cached on the evidence.

    Parameters
    ----------
    evidence : CameraEvidence
    backend : {'auto', 'native', 'numpy'}
        See :func:`resolve_backend`.

    Returns
    -------
    CameraEvidence
        The same object.
    """
    make = evidence.padded if resolve_backend(backend) == 'native' else evidence.padded_cost
    for name in ('silhouette', 'edges'):
        make(name)
    return evidence


class FrameWeighting:
    """The weighting function of one frame's evidence, set up once and called once per layer.

    Parameters
    ----------
    shape : BodyShape
    evidence : sequence of CameraEvidence
        One per camera (C >= 1).
    settings : WeightingSettings, optional
    limits : JointLimits, optional
        Applied when given and ``settings.use_limits``.
    backend : {'auto', 'native', 'numpy'}
        See :func:`resolve_backend`.

    Attributes
    ----------
    backend : str
        'native' or 'numpy', the implementation that runs.
    """

    def __init__(self, shape, evidence, settings=None, limits=None, backend='auto'):
        _, self.evidence, self.settings = _check_inputs(np.zeros((0, 31)), evidence, settings,
                                                        limits)
        self.shape, self.limits = shape, limits
        self.backend = resolve_backend(backend)
        self._native = None
        if self.backend == 'native':
            s = self.settings
            self._native = native.NativeWeighting(
                shape, self.evidence, s, limits, _bilinear_weights(*s.silhouette_fractions),
                _bilinear_weights(*s.edge_fractions))

    def terms(self, poses):
        """Every term of the weighting function for ``poses`` ((n, 31) or (31,)).

        Returns
        -------
        WeightingTerms
        """
        q = as_pose_array(poses)
        if self._native is None:
            return _weighting_terms_numpy(q, self.shape, self.evidence, self.settings,
                                          self.limits)
        log_w, valid, e_sil, e_edge, g_x, W = self._native(q)
        g_z = np.array([ev.foreground_fraction for ev in self.evidence])
        return WeightingTerms(log_w, e_sil, e_edge, g_x, g_z, W, valid)

    def __call__(self, poses):
        """log w per pose (n,) float64, -inf for rejected poses."""
        return self.terms(poses).log_weights


def _weighting_terms_numpy(q, shape, evidence, s, limits):
    """The vectorised numpy implementation of :func:`weighting_terms` (inputs checked)."""
    n = q.shape[0]
    valid = np.all(np.isfinite(q), axis=1)
    valid &= np.all(np.abs(np.where(valid[:, None], q[:, 3:6], 0.0)) <= MAX_TRANSLATION_M, axis=1)
    q = np.where(valid[:, None], q, 0.0)
    geometry = forward_kinematics(q, shape)
    if limits is not None and s.use_limits:
        valid &= limits.contains(q)
    if s.reject_self_intersection:
        valid &= ~self_intersecting(geometry, shape)

    w_sil = _bilinear_weights(*s.silhouette_fractions)
    w_edge = _bilinear_weights(*s.edge_fractions)
    n_cam = len(evidence)
    e_sil = np.empty((n, n_cam))
    e_edge = np.empty((n, n_cam))
    g_x = np.empty((n, n_cam))
    g_z = np.empty(n_cam)
    n_sil = w_sil.shape[0]
    w_sil_t = np.ascontiguousarray(w_sil.T)                       # (4, S_sil)
    w_edge_t = np.ascontiguousarray(w_edge.T)                     # (4, S_edge)
    nearest = s.interpolation == 'nearest'
    union = s.gamma > 0.0 and s.g_x_method == 'union'
    frames = _ConeFrames(geometry, shape)
    for c, ev in enumerate(evidence):
        cam = ev.camera
        uvq, visible = _project_quads(frames, cam)                    # (2, n, 10, 4)
        if not visible.all():
            uvq = np.where(visible[None, :, :, None], uvq, _FAR_PX)
        quads = np.moveaxis(uvq, 0, -1)                               # (n, 10, 4, 2) view
        # Corners as (2, n * 10, 4): u and v blocks, so samples come out contiguous per axis.
        # For nearest lookup the padded pixel is floor(u + 1/2) + 1; as the sample weights sum
        # to 1, the shift is added to the corners.
        corners = (uvq + 1.5 if nearest else uvq).reshape(2, n * N_CONES, 4)
        # Samples are convex blends of the corners: if every corner lies well inside the image,
        # so does every sample, and the lookup needs no clipping (the common case).
        in_image = nearest and corners.size > 0 and \
            1.0 <= corners[0].min() and corners[0].max() < cam.width + 0.5 and \
            1.0 <= corners[1].min() and corners[1].max() < cam.height + 0.5
        uv_sil = corners @ w_sil_t                                   # (2, n * 10, S_sil)
        if union:
            shift = 1.5 if nearest else 0.0
            u_sil = uv_sil[0].reshape(n, N_CONES, n_sil) - shift
            v_sil = uv_sil[1].reshape(n, N_CONES, n_sil) - shift
        if nearest:
            cost, inside = _nearest(ev.padded_cost('silhouette'), uv_sil, cam.width, cam.height,
                                    s.gamma > 0.0, in_image)
        else:
            cost, inside = _bilinear_cost(ev.padded('silhouette'), uv_sil, cam.width,
                                          cam.height)
        e_sil[:, c] = cost.reshape(n, N_CONES * cost.shape[-1]).mean(axis=1)
        if s.use_edges:
            uv_edge = corners @ w_edge_t
            if nearest:
                cost, _ = _nearest(ev.padded_cost('edges'), uv_edge, cam.width, cam.height,
                                   False, in_image)
            else:
                cost, _ = _bilinear_cost(ev.padded('edges'), uv_edge, cam.width, cam.height)
            e_edge[:, c] = cost.reshape(n, N_CONES * cost.shape[-1]).mean(axis=1)
        else:
            e_edge[:, c] = 0.0
        g_z[c] = ev.foreground_fraction
        if s.gamma > 0.0:
            inside = inside.reshape(n, N_CONES, n_sil)
            if union:
                # Drop samples already covered by an earlier cone: count the union once.
                for k in range(1, N_CONES):
                    cover = _inside_quads(u_sil[:, k], v_sil[:, k], quads[:, :k])
                    inside[:, k] &= ~np.any(cover & visible[:, None, :k], axis=-1)
            fraction = np.mean(inside, axis=2)
            with np.errstate(over='ignore', invalid='ignore'):
                area = np.where(fraction > 0.0, _quad_areas(quads) * fraction, 0.0)
            g_x[:, c] = np.minimum(np.sum(area, axis=1) / (cam.width * cam.height), 1.0)
        else:
            g_x[:, c] = np.nan
    W = foreground_ratio_factor(g_z[None, :], np.nan_to_num(g_x), s.gamma)
    out = _combine(e_sil, e_edge, W, s.use_edges, s.ratio_mode)
    out[~valid] = -np.inf
    return WeightingTerms(out, e_sil, e_edge, g_x, g_z, W, valid)


def log_weights(poses, shape, evidence, settings=None, limits=None, backend='auto'):
    """The log-weight of each particle (Eq. 8, with Eq. 9's W), vectorised.

    Parameters
    ----------
    poses : array_like, (n, 31) or (31,)
        Particle poses (radians; indices 3-5 metres).
    shape : BodyShape
        The body shape.
    evidence : sequence of CameraEvidence
        One per camera.
    settings : WeightingSettings, optional
        Defaults to ``WeightingSettings()``.
    limits : JointLimits, optional
        Joint limits; applied when given and ``settings.use_limits``.
    backend : {'auto', 'native', 'numpy'}
        See :func:`resolve_backend`.

    Returns
    -------
    numpy.ndarray, (n,) float64
        log w in [-2 / min W, 0], or -inf for rejected poses. Never NaN.
    """
    return weighting_terms(poses, shape, evidence, settings, limits, backend).log_weights


# ---------------------------------------------------------------------------- loop version


def _loop_quad(R, t, length, r_prox, r_dist, sx, sy, camera):
    mid = t + R[:, 2] * (0.5 * length)
    sight = R.T @ (mid - camera.t_world_cam)
    dx, dy = sight[0] / sx, sight[1] / sy
    norm = math.hypot(dx, dy)
    if norm > _END_ON_TOL:
        ux, uy = -dy / norm, dx / norm
    else:
        ux, uy = 1.0, 0.0
    side = R[:, 0] * (sx * ux) + R[:, 1] * (sy * uy)
    far = t + R[:, 2] * length
    corners = [t - r_prox * side, far - r_dist * side, far + r_dist * side, t + r_prox * side]
    quad = []
    for p in corners:
        with np.errstate(over='ignore', invalid='ignore'):
            uv, in_front = camera.project(p)
        if not in_front or not (math.isfinite(uv[0]) and math.isfinite(uv[1])):
            return None
        quad.append((float(uv[0]), float(uv[1])))
    return quad


def _loop_point(quad, a, b):
    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = quad
    u = (1 - a) * (1 - b) * x0 + a * (1 - b) * x1 + a * b * x2 + (1 - a) * b * x3
    v = (1 - a) * (1 - b) * y0 + a * (1 - b) * y1 + a * b * y2 + (1 - a) * b * y3
    return u, v


def _loop_read(image, u, v, interpolation):
    height, width = image.shape

    def pixel(x, y):
        if 0 <= x < width and 0 <= y < height:
            return float(image[y, x])
        return 0.0

    if interpolation == 'nearest':
        return pixel(math.floor(u + 0.5), math.floor(v + 0.5))
    u = min(max(u, -1.0), float(width))
    v = min(max(v, -1.0), float(height))
    x, y = math.floor(u), math.floor(v)
    fu, fv = u - x, v - y
    return ((1 - fv) * ((1 - fu) * pixel(x, y) + fu * pixel(x + 1, y))
            + fv * ((1 - fu) * pixel(x, y + 1) + fu * pixel(x + 1, y + 1)))


def _loop_inside(u, v, quad):
    signs = []
    for k in range(4):
        x0, y0 = quad[k]
        x1, y1 = quad[(k + 1) % 4]
        signs.append((x1 - x0) * (v - y0) - (y1 - y0) * (u - x0))
    return all(s >= 0 for s in signs) or all(s <= 0 for s in signs)


def log_weights_loop(poses, shape, evidence, settings=None, limits=None):
    """Plain-loop reference version of :func:`log_weights` (slow; for tests).

    Loops over particles, cameras, cones and samples one at a time, using the per-pose
    forward kinematics of :func:`hmmapf_ros.body.forward_kinematics_loop`.

    Parameters
    ----------
    poses, shape, evidence, settings, limits
        As for :func:`log_weights`.

    Returns
    -------
    numpy.ndarray, (n,) float64
    """
    q, evidence, s = _check_inputs(poses, evidence, settings, limits)
    sil_a, sil_b = s.silhouette_fractions
    edge_a, edge_b = s.edge_fractions
    lengths = shape.cone_axis_lengths_m
    out = np.empty(q.shape[0])
    for i, pose in enumerate(q):
        if not all(math.isfinite(x) for x in pose) or \
                any(abs(x) > MAX_TRANSLATION_M for x in pose[3:6]):
            out[i] = -math.inf
            continue
        if limits is not None and s.use_limits and not limits.contains(pose)[0]:
            out[i] = -math.inf
            continue
        geometry = forward_kinematics_loop(pose, shape)
        if s.reject_self_intersection and self_intersecting(geometry, shape)[0]:
            out[i] = -math.inf
            continue
        total = 0.0
        rejected = False
        for ev in evidence:
            cam = ev.camera
            sil_sum, sil_count, edge_sum, edge_count = 0.0, 0, 0.0, 0
            area_sum = 0.0
            quads = []
            for k in range(N_CONES):
                quads.append(_loop_quad(
                    geometry.R_world_part[0, k], geometry.t_world_part[0, k], lengths[k],
                    shape.radii_m[k, 0], shape.radii_m[k, 1], shape.scales[k, 0],
                    shape.scales[k, 1], cam))
            for k, quad in enumerate(quads):
                n_inside = 0
                for a, b in zip(sil_a, sil_b):
                    sil_count += 1
                    if quad is None:
                        sil_sum += 1.0
                        continue
                    u, v = _loop_point(quad, a, b)
                    fg = _loop_read(ev.silhouette, u, v, s.interpolation)
                    sil_sum += (1.0 - fg) ** 2
                    if -0.5 <= u < cam.width - 0.5 and -0.5 <= v < cam.height - 0.5:
                        if s.g_x_method == 'union' and any(
                                quads[j] is not None and _loop_inside(u, v, quads[j])
                                for j in range(k)):
                            continue
                        n_inside += 1
                for a, b in zip(edge_a, edge_b):
                    edge_count += 1
                    if quad is None:
                        edge_sum += 1.0
                        continue
                    u, v = _loop_point(quad, a, b)
                    e = _loop_read(ev.edges, u, v, s.interpolation)
                    edge_sum += (1.0 - e) ** 2
                if quad is not None:
                    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = quad
                    area = 0.5 * abs((x2 - x0) * (y3 - y1) - (y2 - y0) * (x3 - x1))
                    area_sum += area * n_inside / len(sil_a)
            err = sil_sum / sil_count
            if s.use_edges:
                err += edge_sum / edge_count
            w = 1.0
            if s.gamma > 0.0:
                g_x = min(area_sum / (cam.width * cam.height), 1.0)
                g_z = ev.foreground_fraction
                top = max(g_z, g_x)
                ratio = abs(g_z - g_x) / top if top > 0.0 else 0.0
                w = min(max(1.0 - ratio, 0.0), 1.0) ** s.gamma
            if w <= 0.0:
                rejected = True
            elif s.ratio_mode == 'divide':
                total += err / w
            else:
                total += err - math.log(w)
        out[i] = -math.inf if rejected else -total / len(evidence)
    return out
