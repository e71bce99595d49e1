"""Rigid motions of the ground plane and the body's heading frame.

The world is z up with the floor at z = 0. A ground-plane motion turns by ``yaw_rad`` about the
world z axis and then shifts by ``shift_xy_m``: ``p' = Rz(yaw) p + (tx, ty, 0)``. It moves a whole
scene (the person, the cameras, the ground truth) without changing what the cameras see, so
nothing a tracker estimates may depend on it except by the same motion.

The pose's global rotation is ``R_p = Rz(a2) Rx(a0) Ry(a1)`` (ZXY, :mod:`.kinematics`), so a
turn of the world adds ``yaw`` to the heading a2 exactly and leaves the tilts a0, a1 unchanged;
the pelvis translation (a3, a4, a5) moves as a point.

The heading frame of a pose is the world frame turned by its heading a2 about z: its axes are
forward ``(cos a2, sin a2, 0)`` (the pelvis' x axis in the rest pose), left
``(-sin a2, cos a2, 0)`` and up. Quantities learned from walks that touch the global translation
(the diffusion noise) are expressed in it (:func:`world_to_heading_frame`).
"""

import numpy as np

from hmmapf_ros.errors import ConfigError

HEADING_INDEX = 2
TRANSLATION_SLICE = slice(3, 6)


def _rotation_z(yaw_rad):
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _check(yaw_rad, shift_xy_m):
    shift = np.asarray(shift_xy_m, dtype=np.float64).reshape(-1)
    if shift.shape != (2,) or not np.all(np.isfinite(shift)) or not np.isfinite(yaw_rad):
        raise ConfigError(f'a ground-plane motion needs a finite yaw and a 2-vector shift, got '
                          f'{yaw_rad!r} and {shift_xy_m!r}')
    return float(yaw_rad), np.array([shift[0], shift[1], 0.0])


def move_points(points_m, yaw_rad, shift_xy_m=(0.0, 0.0)):
    """Apply the ground-plane motion to points.

    Parameters
    ----------
    points_m : array_like, shape (..., 3)
        World points, metres.
    yaw_rad : float
    shift_xy_m : array_like, shape (2,)

    Returns
    -------
    numpy.ndarray, shape (..., 3), float64
    """
    yaw, shift = _check(yaw_rad, shift_xy_m)
    p = np.asarray(points_m, dtype=np.float64)
    return p @ _rotation_z(yaw).T + shift


def move_poses(poses, yaw_rad, shift_xy_m=(0.0, 0.0)):
    """Apply the ground-plane motion to 31-DOF poses: heading + yaw, translation moved.

    Parameters
    ----------
    poses : array_like, shape (..., 31)
    yaw_rad : float
    shift_xy_m : array_like, shape (2,)

    Returns
    -------
    numpy.ndarray, shape (..., 31), float64
        The heading is wrapped to (-pi, pi].
    """
    yaw, _ = _check(yaw_rad, shift_xy_m)
    out = np.array(poses, dtype=np.float64, copy=True)
    out[..., TRANSLATION_SLICE] = move_points(out[..., TRANSLATION_SLICE], yaw, shift_xy_m)
    out[..., HEADING_INDEX] = wrap_angle(out[..., HEADING_INDEX] + yaw)
    return out


def move_camera(camera, yaw_rad, shift_xy_m=(0.0, 0.0)):
    """Return the camera moved with the scene (same intrinsics, same image).

    Parameters
    ----------
    camera : hmmapf_ros.camera.Camera
    yaw_rad : float
    shift_xy_m : array_like, shape (2,)

    Returns
    -------
    hmmapf_ros.camera.Camera
    """
    from hmmapf_ros.camera import Camera
    yaw, _ = _check(yaw_rad, shift_xy_m)
    rotation = _rotation_z(yaw)
    return Camera(camera.name, camera.K, camera.D, camera.width, camera.height,
                  rotation @ camera.R_world_cam,
                  move_points(camera.t_world_cam, yaw, shift_xy_m), camera.distortion_model)


def wrap_angle(angle_rad):
    """Wrap angles to (-pi, pi]."""
    a = np.asarray(angle_rad, dtype=np.float64)
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def heading_to_world_frame(vectors_heading, heading_rad):
    """Turn heading-frame vectors (forward, left, up) into the world by their heading.

    Parameters
    ----------
    vectors_heading : array_like, shape (..., 3)
        (forward, left, up) components.
    heading_rad : array_like, shape (...)
        a2 of the pose each vector belongs to.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
    """
    v = np.asarray(vectors_heading, dtype=np.float64)
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    out = np.empty(np.broadcast_shapes(v.shape, np.shape(c) + (3,)))
    out[..., 0] = c * v[..., 0] - s * v[..., 1]
    out[..., 1] = s * v[..., 0] + c * v[..., 1]
    out[..., 2] = v[..., 2]
    return out


def world_to_heading_frame(vectors_world, heading_rad):
    """Express world vectors in the heading frame (forward, left, up): the inverse turn.

    Parameters
    ----------
    vectors_world : array_like, shape (..., 3)
    heading_rad : array_like, shape (...)

    Returns
    -------
    numpy.ndarray, shape (..., 3)
    """
    return heading_to_world_frame(vectors_world, -np.asarray(heading_rad, dtype=np.float64))
