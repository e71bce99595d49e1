"""Calibrated pinhole cameras with plumb_bob, rational_polynomial or equidistant distortion.

A :class:`Camera` holds what a ``sensor_msgs/CameraInfo`` message and the pose of the camera's
``<name>_optical`` frame in the world say about one camera: the intrinsic matrix ``K``, the
distortion model and its coefficients ``D`` (``plumb_bob``: k1 k2 p1 p2 k3;
``rational_polynomial``: k1 k2 p1 p2 k3 k4 k5 k6; ``equidistant``, the fisheye model: k1 k2 k3
k4), the image size and the extrinsic pose ``(R_world_cam, t_world_cam)``. The optical frame has
x right, y down and z forward; ``p_world = R_world_cam @ p_cam + t_world_cam``.

Projection follows the OpenCV/ROS distortion models (plumb_bob is the model of Bouguet's
toolbox used by the reference tracker). For a camera-frame point ``(X, Y, Z)`` with ``Z > 0``,
``x = X / Z, y = Y / Z, r2 = x^2 + y^2``; plumb_bob (k4 = k5 = k6 = 0) and
rational_polynomial::

    radial = (1 + k1 r2 + k2 r2^2 + k3 r2^3) / (1 + k4 r2 + k5 r2^2 + k6 r2^3)
    x' = x radial + 2 p1 x y + p2 (r2 + 2 x^2)
    y' = y radial + p1 (r2 + 2 y^2) + 2 p2 x y

equidistant (OpenCV's ``cv2.fisheye``; theta is the angle between the ray and the optical
axis)::

    theta = atan(sqrt(r2)),  theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6
                                                + k4 theta^8)
    x' = x theta_d / sqrt(r2),  y' = y theta_d / sqrt(r2)     (x' = x, y' = y at r2 = 0)

and for all three ``u = fx x' + s y' + cx,  v = fy y' + cy``. Points with ``Z <= MIN_DEPTH_M``
are never reported as visible (also for a fisheye lens seeing more than 180 degrees). The model
does not rectify: the ``R`` and ``P`` fields written out describe an unrectified monocular camera
(``R = I``, ``P = [K | 0]``). A camera delivering a binned or cropped image (``CameraInfo``
``binning_x``/``binning_y`` and ``roi``) is the full-resolution camera passed through
:meth:`Camera.binned_region`.
"""

from dataclasses import dataclass
import math

import numpy as np

from hmmapf_ros.errors import CalibrationError, ConfigError

MIN_DEPTH_M = 1e-6
"""Points closer to the image plane than this (metres, along z of the optical frame) are behind."""

MAX_IMAGE_SIDE_PX = 16384
"""The widest and tallest image a camera may have, pixels (a size beyond it is an error in the
calibration, not a sensor: 16384 x 16384 rgb8 is already 768 MiB an image)."""

DISTORTION_MODELS = ('plumb_bob', 'rational_polynomial', 'equidistant')
"""The ``CameraInfo.distortion_model`` values a :class:`Camera` implements."""

_N_COEFFICIENTS = {'plumb_bob': (0, 4, 5), 'rational_polynomial': (0, 8), 'equidistant': (0, 4)}
_STORED_COEFFICIENTS = {'plumb_bob': 5, 'rational_polynomial': 8, 'equidistant': 4}
# Below this radius (normalised image coordinates) the fisheye factor theta_d / r is its limit 1.
_FISHEYE_MIN_R = 1e-12
_QUATERNION_NORM_TOL = 1e-3
_ROTATION_TOL = 1e-6


def _as_matrix(value, shape, what):
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CalibrationError(
            f'{what} must be numeric with shape {shape}, got {value!r}') from exc
    if array.size != int(np.prod(shape)):
        raise CalibrationError(
            f'{what} must have {int(np.prod(shape))} values (shape {shape}), got shape '
            f'{array.shape}')
    array = array.reshape(shape)
    if not np.all(np.isfinite(array)):
        raise CalibrationError(f'{what} must be finite, got {array.tolist()}')
    return array


def _as_size(value, what):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        else:
            raise CalibrationError(f'{what} must be an integer number of pixels, got {value!r}')
    value = int(value)
    if not 0 < value <= MAX_IMAGE_SIDE_PX:
        raise CalibrationError(f'{what} must be 1 .. {MAX_IMAGE_SIDE_PX} pixels, got {value}')
    return value


def _validate_k(k):
    if abs(k[2, 2]) < 1e-12:
        raise CalibrationError(f'K is singular (K[2,2] = 0): {k.tolist()}')
    if abs(k[2, 0]) > 1e-9 * abs(k[2, 2]) or abs(k[2, 1]) > 1e-9 * abs(k[2, 2]) or \
            abs(k[1, 0]) > 1e-9 * abs(k[2, 2]):
        raise CalibrationError(
            f'K must be upper triangular with last row (0, 0, 1), got {k.tolist()}')
    k = k / k[2, 2]
    if k[0, 0] <= 0.0 or k[1, 1] <= 0.0:
        raise CalibrationError(
            f'K must have positive focal lengths fx, fy, got fx={k[0, 0]}, fy={k[1, 1]}')
    return k


def _validate_d(d, model):
    """(model, D as stored) of the given D and model (None: plumb_bob or rational by size)."""
    d = np.asarray(d, dtype=np.float64).ravel()
    if model is None:
        if d.size not in (0, 4, 5, 8):
            raise CalibrationError(
                'D must hold 0, 4 or 5 plumb_bob coefficients (k1 k2 p1 p2 [k3]) or 8 '
                'rational_polynomial coefficients (k1 k2 p1 p2 k3 k4 k5 k6), got '
                f'{d.size}: {d.tolist()} (an equidistant D of 4 needs '
                "distortion_model='equidistant')")
        model = 'rational_polynomial' if d.size == 8 else 'plumb_bob'
    if model not in _N_COEFFICIENTS:
        raise CalibrationError(
            f'distortion model {model!r} is not supported; supported: plumb_bob (k1 k2 p1 p2 '
            'k3), rational_polynomial (k1 k2 p1 p2 k3 k4 k5 k6), equidistant (k1 k2 k3 k4)')
    if d.size not in _N_COEFFICIENTS[model]:
        counts = ' or '.join(str(n) for n in _N_COEFFICIENTS[model])
        raise CalibrationError(
            f'D of the {model} model must hold {counts} coefficients, got {d.size}: '
            f'{d.tolist()}')
    stored = np.zeros(_STORED_COEFFICIENTS[model])
    stored[:d.size] = d
    return model, stored


def _validate_rotation(r):
    err = np.max(np.abs(r.T @ r - np.eye(3)))
    if err > _ROTATION_TOL:
        raise CalibrationError(
            f'R_world_cam must be orthonormal (max |R^T R - I| = {err:.3g} > {_ROTATION_TOL})')
    if np.linalg.det(r) < 0.0:
        raise CalibrationError('R_world_cam must be a rotation (det = +1), got a reflection')
    return r


def quaternion_to_matrix(orientation_xyzw):
    """Rotation matrix of a quaternion given as (x, y, z, w), as in geometry_msgs/Quaternion.

    Parameters
    ----------
    orientation_xyzw : array_like, shape (4,)
        The quaternion. Normalised if its norm is within 1e-3 of 1.

    Returns
    -------
    numpy.ndarray, shape (3, 3), float64
        The rotation matrix.

    Raises
    ------
    CalibrationError
        If the quaternion is not finite, zero or far from unit norm.
    """
    q = _as_matrix(orientation_xyzw, (4,), 'orientation (x, y, z, w)')
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > _QUATERNION_NORM_TOL:
        raise CalibrationError(
            f'orientation must be a unit quaternion (x, y, z, w), got norm {norm:.6g}: '
            f'{q.tolist()}')
    x, y, z, w = q / norm
    return np.array([
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
        [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
        [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
    ])


def matrix_to_quaternion(rotation):
    """Unit quaternion (x, y, z, w) of a rotation matrix, with w >= 0.

    Parameters
    ----------
    rotation : array_like, shape (3, 3)
        A rotation matrix.

    Returns
    -------
    numpy.ndarray, shape (4,), float64
        The quaternion in geometry_msgs order (x, y, z, w).
    """
    r = np.asarray(rotation, dtype=np.float64)
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    # Shepperd's method: divide by the largest of the four candidate magnitudes.
    if trace > max(r[0, 0], r[1, 1], r[2, 2]):
        s = 2.0 * math.sqrt(1.0 + trace)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4.0]
    elif r[0, 0] >= r[1, 1] and r[0, 0] >= r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = [s / 4.0, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s]
    elif r[1, 1] >= r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = [(r[0, 1] + r[1, 0]) / s, s / 4.0, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = [(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, s / 4.0, (r[1, 0] - r[0, 1]) / s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0.0 else q


def _polynomial_distort(x, y, d):
    """plumb_bob (5 coefficients) or rational_polynomial (8) distortion of normalised x, y.

    Overwrites its inputs' squares in place for speed; returns new arrays (x', y').
    """
    xx = x * x
    yy = y * y
    r2 = xx + yy
    # radial = 1 + k1 r2 + k2 r2^2 + k3 r2^3, evaluated in place (Horner).
    radial = r2 * d[4]
    radial += d[1]
    radial *= r2
    radial += d[0]
    radial *= r2
    radial += 1.0
    if d.size == 8:
        denominator = r2 * d[7]
        denominator += d[6]
        denominator *= r2
        denominator += d[5]
        denominator *= r2
        denominator += 1.0
        radial /= denominator
    xy2 = x * y
    xy2 *= 2.0
    xd = x * radial
    xd += d[2] * xy2
    xx *= 2.0
    xx += r2
    xx *= d[3]
    xd += xx                       # + p2 (r2 + 2 x^2)
    yd = y * radial
    yd += d[3] * xy2
    yy *= 2.0
    yy += r2
    yy *= d[2]
    yd += yy                       # + p1 (r2 + 2 y^2)
    return xd, yd


def _fisheye_distort(x, y, d):
    """Distort normalised x, y by the equidistant (fisheye, k1..k4) model: (x', y')."""
    # sqrt(x^2 + y^2) rather than hypot: the same as the C weighting, and faster there.
    r = np.sqrt(x * x + y * y)
    theta = np.arctan(r)
    theta2 = theta * theta
    # theta_d = theta (1 + theta^2 (k1 + theta^2 (k2 + theta^2 (k3 + theta^2 k4)))) (Horner).
    theta_d = theta2 * d[3]
    theta_d += d[2]
    theta_d *= theta2
    theta_d += d[1]
    theta_d *= theta2
    theta_d += d[0]
    theta_d *= theta2
    theta_d += 1.0
    theta_d *= theta
    small = r <= _FISHEYE_MIN_R
    factor = theta_d / np.where(small, 1.0, r)
    factor = np.where(small, 1.0, factor)
    return x * factor, y * factor


def _fisheye_undistort(xd, yd, d, n_iterations=20):
    """Rays (optical frame, unit) of distorted normalised fisheye coordinates (x', y').

    Solves ``theta_d = theta (1 + k1 theta^2 + ... + k4 theta^8)`` for theta by Newton's
    method from ``theta = theta_d`` (clamped to [0, pi)), then returns ``(sin theta cos phi,
    sin theta sin phi, cos theta)``, so rays beyond 90 degrees come out too.
    """
    theta_d = np.hypot(xd, yd)
    theta = theta_d.copy()
    for _ in range(n_iterations):
        t2 = theta * theta
        poly = 1.0 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3])))
        slope = 1.0 + t2 * (3.0 * d[0] + t2 * (5.0 * d[1] + t2 * (7.0 * d[2] + t2 * 9.0 * d[3])))
        with np.errstate(divide='ignore', invalid='ignore'):
            step = (theta * poly - theta_d) / slope
        theta = np.clip(theta - np.where(np.isfinite(step), step, 0.0), 0.0, math.pi - 1e-9)
    small = theta_d <= _FISHEYE_MIN_R
    scale = np.sin(theta) / np.where(small, 1.0, theta_d)
    scale = np.where(small, 1.0, scale)
    return np.stack([xd * scale, yd * scale, np.cos(theta)], axis=-1)

def matrices_to_quaternions(rotations):
    """Unit quaternions (x, y, z, w), w >= 0, of many rotation matrices at once.

    Shepperd's method, as :func:`matrix_to_quaternion`, vectorised: one numpy pass instead of
    a Python call per matrix. With ``P = 4 q q^T`` written from the matrix's entries (its
    diagonal from the trace and the diagonal entries, the rest from sums and differences of
    symmetric entries), each quaternion is the row of ``P`` of its largest component, divided
    by ``4 |q_k|``: the best-conditioned of the four formulas.

    Parameters
    ----------
    rotations : array_like, shape (n, 3, 3)
        Rotation matrices.

    Returns
    -------
    numpy.ndarray, shape (n, 4), float64
        The quaternions in geometry_msgs order (x, y, z, w).
    """
    r = np.asarray(rotations, dtype=np.float64).reshape(-1, 9)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r.T
    xy, xz, yz = r01 + r10, r02 + r20, r12 + r21           # 4xy, 4xz, 4yz
    wx, wy, wz = r21 - r12, r02 - r20, r10 - r01           # 4wx, 4wy, 4wz
    P = np.stack([1.0 + r00 - r11 - r22, xy, xz, wx,
                  xy, 1.0 - r00 + r11 - r22, yz, wy,
                  xz, yz, 1.0 - r00 - r11 + r22, wz,
                  wx, wy, wz, 1.0 + r00 + r11 + r22], axis=1).reshape(-1, 4, 4)
    rows = np.arange(len(r))
    k = np.argmax(P[:, [0, 1, 2, 3], [0, 1, 2, 3]], axis=1)
    q = P[rows, k] / (2.0 * np.sqrt(P[rows, k, k]))[:, None]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0.0] *= -1.0
    return q


@dataclass(frozen=True, eq=False)
class Camera:
    """A calibrated camera: intrinsics, distortion, image size and pose in the world.

    Parameters
    ----------
    name : str
        Camera name; its optical frame is ``<name>_optical``.
    K : array_like, shape (3, 3)
        Intrinsic matrix ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` in pixels (a K with another
        positive K[2,2] is divided by it).
    D : array_like, shape (0,), (4,), (5,) or (8,)
        Distortion coefficients of ``distortion_model``: plumb_bob 0, 4 (k3 = 0) or 5,
        rational_polynomial 0 or 8, equidistant 0 or 4 (none given: all zero). Stored as (5,),
        (8,) and (4,) respectively.
    width, height : int
        Image size in pixels.
    R_world_cam : array_like, shape (3, 3)
        Rotation of the optical frame in the world (columns = the optical axes in world).
    t_world_cam : array_like, shape (3,)
        Position of the optical centre in the world, metres.
    distortion_model : str, optional
        One of :data:`DISTORTION_MODELS`. None (the default) infers it from the size of D:
        8 coefficients are rational_polynomial, 0, 4 or 5 plumb_bob.

    Raises
    ------
    CalibrationError
        On non-finite or singular K, non-positive focal lengths, an unknown distortion model or
        a D of another length, width/height outside 1 .. MAX_IMAGE_SIDE_PX, a non-orthonormal R
        or wrong array sizes.
    """

    name: str
    K: np.ndarray
    D: np.ndarray
    width: int
    height: int
    R_world_cam: np.ndarray
    t_world_cam: np.ndarray
    distortion_model: str = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise CalibrationError(f'camera name must be a non-empty string, got {self.name!r}')
        k = _validate_k(_as_matrix(self.K, (3, 3), 'K'))
        try:
            d_in = np.array(self.D, dtype=np.float64).ravel()
        except (TypeError, ValueError) as exc:
            raise CalibrationError(f'D must be numeric, got {self.D!r}') from exc
        if not np.all(np.isfinite(d_in)):
            raise CalibrationError(f'D must be finite, got {d_in.tolist()}')
        if self.distortion_model is not None and not isinstance(self.distortion_model, str):
            raise CalibrationError(
                f'distortion_model must be a string, got {self.distortion_model!r}')
        model, d = _validate_d(d_in, self.distortion_model)
        width = _as_size(self.width, 'width')
        height = _as_size(self.height, 'height')
        r = _validate_rotation(_as_matrix(self.R_world_cam, (3, 3), 'R_world_cam'))
        t = _as_matrix(self.t_world_cam, (3,), 't_world_cam')
        for field, value in (('K', k), ('D', d), ('width', width), ('height', height),
                             ('R_world_cam', r), ('t_world_cam', t),
                             ('distortion_model', model)):
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            object.__setattr__(self, field, value)

    # ------------------------------------------------------------------ properties

    @property
    def fx(self):
        """Focal length along x, pixels."""
        return float(self.K[0, 0])

    @property
    def fy(self):
        """Focal length along y, pixels."""
        return float(self.K[1, 1])

    @property
    def cx(self):
        """Principal point x, pixels."""
        return float(self.K[0, 2])

    @property
    def cy(self):
        """Principal point y, pixels."""
        return float(self.K[1, 2])

    @property
    def R_cam_world(self):
        """Rotation mapping world vectors into the optical frame, (3, 3)."""
        return self.R_world_cam.T

    @property
    def t_cam_world(self):
        """Translation of the world-to-camera transform, (3,) metres."""
        return -self.R_world_cam.T @ self.t_world_cam

    # ------------------------------------------------------------------ projection

    def world_to_camera(self, points_world):
        """Express world points in the optical frame.

        Parameters
        ----------
        points_world : array_like, shape (..., 3)
            Points in the world, metres.

        Returns
        -------
        numpy.ndarray, shape (..., 3), float64
            The same points in the optical frame (x right, y down, z forward), metres.
        """
        p = np.asarray(points_world, dtype=np.float64)
        if p.ndim == 0 or p.shape[-1] != 3:
            raise ConfigError(f'points must have shape (..., 3), got {p.shape}')
        # Row vectors: (p - t) R equals R^T (p - t) applied to each point.
        return (p - self.t_world_cam) @ self.R_world_cam

    def project_camera_points(self, points_cam):
        """Project optical-frame points into the image with distortion.

        Parameters
        ----------
        points_cam : array_like, shape (..., 3)
            Points in the optical frame, metres.

        Returns
        -------
        uv : numpy.ndarray, shape (..., 2), float64
            Pixel coordinates (u right, v down; pixel centres at integers). NaN where
            ``in_front`` is False.
        in_front : numpy.ndarray, shape (...), bool
            True where z > ``MIN_DEPTH_M``.
        """
        p = np.asarray(points_cam, dtype=np.float64)
        if p.ndim == 0 or p.shape[-1] != 3:
            raise ConfigError(f'points must have shape (..., 3), got {p.shape}')
        u, v, in_front = self.project_xyz(p[..., 0], p[..., 1], p[..., 2])
        uv = np.empty(p.shape[:-1] + (2,))
        uv[..., 0] = u
        uv[..., 1] = v
        return uv, in_front

    def project_xyz(self, x_cam, y_cam, z_cam):
        """Project optical-frame points given as separate coordinate arrays.

        The same model as :meth:`project_camera_points`, for callers that keep coordinates in
        separate contiguous arrays (faster for many points).

        Parameters
        ----------
        x_cam, y_cam, z_cam : numpy.ndarray, float64, same shape (...)
            Optical-frame coordinates, metres.

        Returns
        -------
        u, v : numpy.ndarray, (...) float64
            Pixel coordinates; NaN where ``in_front`` is False.
        in_front : numpy.ndarray, (...) bool
            True where z > ``MIN_DEPTH_M``.
        """
        with np.errstate(invalid='ignore'):
            in_front = z_cam > MIN_DEPTH_M
        all_in_front = bool(in_front.all())
        inv_z = 1.0 / (z_cam if all_in_front else np.where(in_front, z_cam, 1.0))
        x = x_cam * inv_z
        y = y_cam * inv_z
        d = self.D
        if self.distortion_model == 'equidistant':
            xd, yd = _fisheye_distort(x, y, d)
        else:
            xd, yd = _polynomial_distort(x, y, d)
        k = self.K
        u = xd * k[0, 0]
        u += k[0, 2]
        if k[0, 1] != 0.0:
            u += k[0, 1] * yd
        v = yd * k[1, 1]
        v += k[1, 2]
        if not all_in_front:
            u = np.where(in_front, u, np.nan)
            v = np.where(in_front, v, np.nan)
        return u, v, in_front

    def distort(self, xy):
        """Distort normalised image coordinates ``(X / Z, Y / Z)`` (the model of the module doc).

        Parameters
        ----------
        xy : array_like, shape (..., 2)
            Undistorted normalised coordinates.

        Returns
        -------
        numpy.ndarray, shape (..., 2), float64
            The distorted normalised coordinates ``(x', y')``; pixels are ``K @ (x', y', 1)``.
        """
        xy = np.asarray(xy, dtype=np.float64)
        if xy.ndim == 0 or xy.shape[-1] != 2:
            raise ConfigError(f'xy must have shape (..., 2), got {xy.shape}')
        distort = _fisheye_distort if self.distortion_model == 'equidistant' else \
            _polynomial_distort
        return np.stack(distort(xy[..., 0].copy(), xy[..., 1].copy(), self.D), axis=-1)

    def project(self, points_world):
        """Project world points into the image (any leading shape, e.g. poses x cones x points).

        Parameters
        ----------
        points_world : array_like, shape (..., 3)
            Points in the world, metres.

        Returns
        -------
        uv : numpy.ndarray, shape (..., 2), float64
            Pixel coordinates; NaN where ``in_front`` is False.
        in_front : numpy.ndarray, shape (...), bool
            False for points with z_cam <= ``MIN_DEPTH_M`` (or non-finite): never visible.
        """
        return self.project_camera_points(self.world_to_camera(points_world))

    def pixel_rays(self, uv):
        """Back-project pixels to viewing rays in the world (the inverse of :meth:`project`).

        plumb_bob and rational_polynomial distortion is inverted with OpenCV's iterative
        ``undistortPoints``; equidistant by Newton's method on theta (module doc), which also
        gives the rays of a fisheye lens beyond 90 degrees from the optical axis.

        Parameters
        ----------
        uv : array_like, shape (n, 2)
            Pixel coordinates.

        Returns
        -------
        origins : numpy.ndarray, shape (n, 3)
            The camera centre (the same for every ray), metres in the world.
        directions : numpy.ndarray, shape (n, 3)
            Unit directions in the world of the rays through the pixels.
        """
        pixels = np.asarray(uv, dtype=np.float64)
        if pixels.ndim != 2 or pixels.shape[1] != 2:
            raise ConfigError(f'uv must have shape (n, 2), got {pixels.shape}')
        rays_cam = self.undistort_pixels(pixels)
        directions = rays_cam @ self.R_world_cam.T
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        return np.tile(self.t_world_cam, (len(pixels), 1)), directions

    def undistort_pixels(self, uv):
        """Viewing rays in the optical frame of pixels (the inverse of :meth:`project_xyz`).

        Parameters
        ----------
        uv : array_like, shape (n, 2)
            Pixel coordinates.

        Returns
        -------
        numpy.ndarray, shape (n, 3), float64
            Rays ``(x, y, 1)`` with ``(x, y) = (X / Z, Y / Z)`` for plumb_bob and
            rational_polynomial; unit rays for equidistant (whose z may be <= 0 beyond 90
            degrees).
        """
        pixels = np.asarray(uv, dtype=np.float64)
        if pixels.ndim != 2 or pixels.shape[1] != 2:
            raise ConfigError(f'uv must have shape (n, 2), got {pixels.shape}')
        if self.distortion_model == 'equidistant':
            yd = (pixels[:, 1] - self.cy) / self.fy
            xd = (pixels[:, 0] - self.cx - self.K[0, 1] * yd) / self.fx
            return _fisheye_undistort(xd, yd, self.D)
        import cv2
        normalised = cv2.undistortPoints(
            pixels.reshape(-1, 1, 2), self.K, self.D,
            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12))
        return np.concatenate([normalised.reshape(-1, 2), np.ones((len(pixels), 1))], axis=1)

    # ------------------------------------------------------------------ derived cameras

    def scaled(self, factor):
        """The same camera for an image resized by ``factor`` (e.g. 0.5 for half resolution).

        The new size is ``round(width * factor) x round(height * factor)``; K is rescaled per
        axis by the exact size ratio, keeping pixel centres consistent with ``cv2.resize``
        (``u' = (u + 0.5) * s - 0.5``). Distortion and pose are unchanged.

        Parameters
        ----------
        factor : float
            Resize factor, > 0.

        Returns
        -------
        Camera
            The resized camera (``self`` when factor is 1).
        """
        factor = float(factor)
        if not math.isfinite(factor) or factor <= 0.0:
            raise CalibrationError(f'scale factor must be finite and > 0, got {factor}')
        if factor == 1.0:
            return self
        width = int(round(self.width * factor))
        height = int(round(self.height * factor))
        if width < 1 or height < 1:
            raise CalibrationError(
                f'scale factor {factor} shrinks the {self.width}x{self.height} image to nothing')
        sx = width / self.width
        sy = height / self.height
        k = self.K.copy()
        k[0, 0] *= sx
        k[0, 1] *= sx
        k[0, 2] = (k[0, 2] + 0.5) * sx - 0.5
        k[1, 1] *= sy
        k[1, 2] = (k[1, 2] + 0.5) * sy - 0.5
        return Camera(self.name, k, self.D, width, height, self.R_world_cam, self.t_world_cam,
                      self.distortion_model)

    def binned_region(self, x_offset=0, y_offset=0, roi_width=0, roi_height=0, binning_x=1,
                      binning_y=1):
        """The camera of the image a driver delivers from a region of interest, binned.

        ``self`` is the full-resolution calibration (``CameraInfo`` ``width``, ``height``, ``K``
        and ``D`` are always full-resolution, REP 104). The sensor region ``[x_offset,
        x_offset + roi_width) x [y_offset, y_offset + roi_height)`` is cut out, then each
        ``binning_x x binning_y`` block of it becomes one pixel, so the image is
        ``roi_width // binning_x x roi_height // binning_y``. A delivered pixel ``u'`` covers
        the sensor pixels ``x_offset + binning_x u' + [0, binning_x)``, centred on
        ``u = x_offset + binning_x u' + (binning_x - 1) / 2``, hence::

            fx' = fx / bx,  s' = s / bx,  cx' = (cx - x_offset - (bx - 1) / 2) / bx
            fy' = fy / by,                cy' = (cy - y_offset - (by - 1) / 2) / by

        Distortion acts on normalised coordinates before K, so D and the model are unchanged.

        Parameters
        ----------
        x_offset, y_offset : int
            Top-left corner of the region, full-resolution pixels (``roi.x_offset``, ...).
        roi_width, roi_height : int
            Size of the region, full-resolution pixels; both 0 means the whole sensor
            (``roi`` all zeros).
        binning_x, binning_y : int
            Binning factors; 0 means 1 (no binning), as in ``CameraInfo``.

        Returns
        -------
        Camera
            ``self`` when there is neither a region nor binning.

        Raises
        ------
        CalibrationError
            For negative or non-integer values, a region (partly) outside the sensor or
            one of zero width but not zero height (or the reverse), or a binned image of no
            pixels.
        """
        values = {}
        for what, value in (('roi.x_offset', x_offset), ('roi.y_offset', y_offset),
                            ('roi.width', roi_width), ('roi.height', roi_height),
                            ('binning_x', binning_x), ('binning_y', binning_y)):
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) \
                    or value < 0:
                raise CalibrationError(
                    f'camera {self.name}: {what} must be an integer >= 0, got {value!r}')
            values[what] = int(value)
        x0, y0 = values['roi.x_offset'], values['roi.y_offset']
        w, h = values['roi.width'], values['roi.height']
        bx, by = max(values['binning_x'], 1), max(values['binning_y'], 1)
        if w == 0 and h == 0:
            if x0 or y0:
                raise CalibrationError(
                    f'camera {self.name}: a roi of zero size (the whole sensor) must have zero '
                    f'offsets, got x_offset={x0}, y_offset={y0}')
            w, h = self.width, self.height
        elif w == 0 or h == 0:
            raise CalibrationError(
                f'camera {self.name}: roi must have both width and height > 0 (or both 0 for '
                f'the whole sensor), got {w}x{h}')
        if x0 + w > self.width or y0 + h > self.height:
            raise CalibrationError(
                f'camera {self.name}: roi {w}x{h} at ({x0}, {y0}) reaches beyond the '
                f'{self.width}x{self.height} sensor of the calibration')
        if (x0, y0, w, h, bx, by) == (0, 0, self.width, self.height, 1, 1):
            return self
        width, height = w // bx, h // by
        if width < 1 or height < 1:
            raise CalibrationError(
                f'camera {self.name}: binning {bx}x{by} leaves no pixel of the {w}x{h} region')
        k = self.K.copy()
        k[0, 0] /= bx
        k[0, 1] /= bx
        k[0, 2] = (k[0, 2] - x0 - 0.5 * (bx - 1)) / bx
        k[1, 1] /= by
        k[1, 2] = (k[1, 2] - y0 - 0.5 * (by - 1)) / by
        return Camera(self.name, k, self.D, width, height, self.R_world_cam, self.t_world_cam,
                      self.distortion_model)

    # ------------------------------------------------------------------ conversions

    @classmethod
    def from_camera_info(cls, name, width, height, k, d, position, orientation_xyzw,
                         distortion_model=None):
        """Build a camera from CameraInfo fields and a geometry_msgs/Pose of its optical frame.

        Parameters
        ----------
        name : str
            Camera name.
        width, height : int
            ``CameraInfo.width``, ``CameraInfo.height``.
        k : array_like, shape (9,)
            ``CameraInfo.k``, row-major K.
        d : array_like, shape (0,), (4,), (5,) or (8,)
            ``CameraInfo.d``.
        position : array_like, shape (3,)
            Optical centre in the world, metres (``Pose.position``).
        orientation_xyzw : array_like, shape (4,)
            Orientation of the optical frame in the world (``Pose.orientation``), normalised
            if within 1e-3 of unit norm.
        distortion_model : str, optional
            ``CameraInfo.distortion_model``; None or ``''`` infers it from the size of d
            (:class:`Camera`).

        Returns
        -------
        Camera
        """
        k = _as_matrix(k, (3, 3), 'k (9 row-major values)')
        return cls(name, k, np.asarray(d, dtype=np.float64), width, height,
                   quaternion_to_matrix(orientation_xyzw),
                   _as_matrix(position, (3,), 'position'), distortion_model or None)

    def camera_info_fields(self):
        """The CameraInfo fields of this camera.

        Returns
        -------
        dict
            ``width``, ``height`` (int), ``distortion_model`` (str), ``d`` (list of 5, 8 or 4
            floats), ``k`` (9 floats, row-major), ``r`` (9 floats, identity), ``p`` (12 floats,
            ``[K | 0]`` row-major).
        """
        p = np.zeros((3, 4))
        p[:, :3] = self.K
        return {
            'width': self.width,
            'height': self.height,
            'distortion_model': self.distortion_model,
            'd': [float(v) for v in self.D],
            'k': [float(v) for v in self.K.ravel()],
            'r': [float(v) for v in np.eye(3).ravel()],
            'p': [float(v) for v in p.ravel()],
        }

    def pose_fields(self):
        """The geometry_msgs/Pose of the optical frame in the world.

        Returns
        -------
        position : numpy.ndarray, shape (3,), float64
            Metres.
        orientation_xyzw : numpy.ndarray, shape (4,), float64
            Unit quaternion with w >= 0.
        """
        return self.t_world_cam.copy(), matrix_to_quaternion(self.R_world_cam)

    @classmethod
    def look_at(cls, name, K, D, width, height, eye, target, up=(0.0, 0.0, 1.0),
                distortion_model=None):
        """A camera at ``eye`` whose optical axis points at ``target``, image-up along ``up``.

        Parameters
        ----------
        name : str
            Camera name.
        K, D, width, height
            As for :class:`Camera`.
        eye, target : array_like, shape (3,)
            Optical centre and a point on the optical axis, metres (world).
        up : array_like, shape (3,)
            World direction that appears upward in the image (default world z).
        distortion_model : str, optional
            As for :class:`Camera`.

        Returns
        -------
        Camera
        """
        eye = _as_matrix(eye, (3,), 'eye')
        target = _as_matrix(target, (3,), 'target')
        up = _as_matrix(up, (3,), 'up')
        z = target - eye
        if np.linalg.norm(z) < 1e-9:
            raise CalibrationError('look_at needs target != eye')
        z /= np.linalg.norm(z)
        x = np.cross(z, up)
        if np.linalg.norm(x) < 1e-9:
            raise CalibrationError('look_at needs an up direction not parallel to the view axis')
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        return cls(name, K, D, width, height, np.column_stack([x, y, z]), eye, distortion_model)

    def __repr__(self):
        return (f'Camera(name={self.name!r}, {self.width}x{self.height}, fx={self.fx:.6g}, '
                f'fy={self.fy:.6g}, cx={self.cx:.6g}, cy={self.cy:.6g}, '
                f'{self.distortion_model} D={np.round(self.D, 6).tolist()}, '
                f't_world_cam={np.round(self.t_world_cam, 4).tolist()})')
