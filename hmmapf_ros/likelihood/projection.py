"""Projection of the body's cones into a camera as quadrilaterals, and the samples on them.

Shared by the weighting function and the renderer (:mod:`hmmapf_ros.render.cone_raster`);
the module docstring of :mod:`hmmapf_ros.likelihood` describes the construction.
"""

import numpy as np

from hmmapf_ros.body import N_CONES

# Where samples of cones that cannot be projected are put: far outside any image.
_FAR_PX = -1.0e7
# Below this |line of sight| within the cross-section (cone seen end-on) u is fixed to x.
_END_ON_TOL = 1e-12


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
