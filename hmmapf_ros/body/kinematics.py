"""Forward kinematics of the 31-DOF, 10-cone body model.

The model is the one the paper uses (Darby, Li & Costen 2008, Sec. 4: "a kinematic tree
containing 10 truncated cones ... fully described by the 31 parameters in omega_m"), which is
Balan et al.'s model as implemented by PARSEC bodytrack. Conventions:

* Every joint uses ZXY Euler angles, ``E(a_x, a_y, a_z) = Rz(a_z) Rx(a_x) Ry(a_y)``.
* The global pelvis rotation enters directly, ``R_p = E(a0, a1, a2)``; every other joint rotation
  enters inverted, ``R_child = R_parent Offset E(a)^T``, with constant ``Offset`` matrices.
* World frame z up, metres. In the rest pose (all angles 0) the pelvis frame has x forward,
  y left, z up; the legs hang along -z, the torso runs along +z and the upper arms point back
  along -x (a hanging arm is reached with shoulder y of about -84 deg left, +84 deg right).

The 15 virtual markers are the joint centres of HumanEva's ``error.m`` (the absolute error of
the paper's Sec. 7 is the mean distance between these and the motion-capture markers).

Two implementations are provided: :func:`forward_kinematics`, vectorised over any number of
poses, and :func:`forward_kinematics_loop`, a plain per-pose version that builds every matrix
one at a time; the tests require them to agree.
"""

from dataclasses import dataclass

import numpy as np

from hmmapf_ros.errors import ConfigError

DOF_NAMES = (
    'pelvis_rx', 'pelvis_ry', 'pelvis_rz', 'pelvis_tx', 'pelvis_ty', 'pelvis_tz',
    'lhip_rx', 'lhip_ry', 'lhip_rz', 'lknee_ry',
    'rhip_rx', 'rhip_ry', 'rhip_rz', 'rknee_ry',
    'lclavicle_rx', 'lclavicle_ry', 'lshoulder_rx', 'lshoulder_ry', 'lshoulder_rz', 'lelbow_ry',
    'rclavicle_rx', 'rclavicle_ry', 'rshoulder_rx', 'rshoulder_ry', 'rshoulder_rz', 'relbow_ry',
    'thorax_ry', 'thorax_rz', 'head_rx', 'head_ry', 'head_rz',
)
N_DOF = 31

#: Global pose and head: the 9 parameters the paper keeps free (Eq. 3's omega').
FREE_DOF_INDICES = (0, 1, 2, 3, 4, 5, 28, 29, 30)
#: The other 22 parameters, modelled by PCA and the HMM (Eqs. 1-3).
LEARNED_DOF_INDICES = tuple(i for i in range(N_DOF) if i not in FREE_DOF_INDICES)
#: Indices of the translation (metres); all others are angles (radians).
TRANSLATION_DOF_INDICES = (3, 4, 5)
ANGLE_DOF_INDICES = tuple(i for i in range(N_DOF) if i not in TRANSLATION_DOF_INDICES)

MARKER_NAMES = (
    'thorax', 'pelvis',
    'left_shoulder', 'left_elbow', 'left_wrist',
    'right_shoulder', 'right_elbow', 'right_wrist',
    'left_hip', 'left_knee', 'left_ankle',
    'right_hip', 'right_knee', 'right_ankle',
    'head',
)
N_MARKERS = 15

CONE_NAMES = (
    'torso', 'left_thigh', 'left_calf', 'right_thigh', 'right_calf',
    'left_upper_arm', 'left_forearm', 'right_upper_arm', 'right_forearm', 'head',
)
N_CONES = 10

# The constant offset rotations of bodytrack (body-model.md Sec. 1.2).
X_ROT_90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])   # Rx(-90 deg)
X_ROT_270 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # Rx(+90 deg)
Y_ROT_90 = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])   # Ry(-90 deg)
X_ROT_180 = np.diag([1.0, -1.0, -1.0])
Y_ROT_180 = np.diag([-1.0, 1.0, -1.0])
Z_ROT_180 = np.diag([-1.0, -1.0, 1.0])
#: Clavicle -> upper-arm offset, shared by both arms.
SHOULDER_OFFSET = X_ROT_90 @ Z_ROT_180 @ Y_ROT_90


@dataclass(frozen=True, eq=False)
class BodyGeometry:
    """The posed body: one frame per cone and the 15 virtual markers.

    Attributes
    ----------
    R_world_part : numpy.ndarray, shape (n, 10, 3, 3), float64
        Rotation of each cone frame (columns = the cone frame's axes in world coordinates), in
        :data:`CONE_NAMES` order.
    t_world_part : numpy.ndarray, shape (n, 10, 3), float64
        Origin of each cone frame in the world, metres. A cone's surface point at fraction
        ``s`` along its axis and angle ``theta`` is
        ``t + R @ (r(s) sx cos(theta), r(s) sy sin(theta), s L)`` with
        ``L = shape.cone_axis_lengths_m[i]``.
    markers : numpy.ndarray, shape (n, 15, 3), float64
        The virtual markers in :data:`MARKER_NAMES` order, metres.
    """

    R_world_part: np.ndarray
    t_world_part: np.ndarray
    markers: np.ndarray

    @property
    def n_poses(self):
        """int: Number of poses ``n``."""
        return self.markers.shape[0]


def euler_zxy(ax, ay, az):
    """Build ``E(ax, ay, az) = Rz(az) Rx(ax) Ry(ay)`` for arrays of angles.

    Parameters
    ----------
    ax, ay, az : array_like, broadcastable shapes (...), radians
        Rotation about x, y and z.

    Returns
    -------
    numpy.ndarray, shape (..., 3, 3), float64
        The rotation matrices.
    """
    ax, ay, az = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (ax, ay, az)))
    cx, sx = np.cos(ax), np.sin(ax)
    cy, sy = np.cos(ay), np.sin(ay)
    cz, sz = np.cos(az), np.sin(az)
    out = np.empty(ax.shape + (3, 3))
    # Rz(az) @ Rx(ax) @ Ry(ay), multiplied out.
    out[..., 0, 0] = cz * cy - sz * sx * sy
    out[..., 0, 1] = -sz * cx
    out[..., 0, 2] = cz * sy + sz * sx * cy
    out[..., 1, 0] = sz * cy + cz * sx * sy
    out[..., 1, 1] = cz * cx
    out[..., 1, 2] = sz * sy - cz * sx * cy
    out[..., 2, 0] = -cx * sy
    out[..., 2, 1] = sx
    out[..., 2, 2] = cx * cy
    return out


def _euler_zxy_transposed(ax, ay, az):
    """``E(ax, ay, az)^T`` for 1-D angle arrays, built directly (contiguous, no transpose)."""
    cx, sx = np.cos(ax), np.sin(ax)
    cy, sy = np.cos(ay), np.sin(ay)
    cz, sz = np.cos(az), np.sin(az)
    sxsy = sx * sy
    sxcy = sx * cy
    out = np.empty(ax.shape + (3, 3))
    out[:, 0, 0] = cz * cy - sz * sxsy
    out[:, 1, 0] = -sz * cx
    out[:, 2, 0] = cz * sy + sz * sxcy
    out[:, 0, 1] = sz * cy + cz * sxsy
    out[:, 1, 1] = cz * cx
    out[:, 2, 1] = sz * sy - cz * sxcy
    out[:, 0, 2] = -cx * sy
    out[:, 1, 2] = sx
    out[:, 2, 2] = cx * cy
    return out


def _ry_transposed(ay):
    """``Ry(ay)^T = Ry(-ay)`` for a 1-D angle array (the hinge joints)."""
    c, s = np.cos(ay), np.sin(ay)
    out = np.zeros(ay.shape + (3, 3))
    out[:, 0, 0] = c
    out[:, 0, 2] = -s
    out[:, 1, 1] = 1.0
    out[:, 2, 0] = s
    out[:, 2, 2] = c
    return out


def as_pose_array(poses):
    """Validate poses and return them as an (n, 31) float64 array.

    Parameters
    ----------
    poses : array_like, shape (n, 31) or (31,)
        Pose vectors in :data:`DOF_NAMES` order (radians; indices 3-5 in metres).

    Returns
    -------
    numpy.ndarray, shape (n, 31), float64

    Raises
    ------
    ConfigError
        If the shape is wrong.
    """
    arr = np.asarray(poses, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != N_DOF:
        raise ConfigError(f'poses must have shape (n, {N_DOF}) or ({N_DOF},), '
                          f'got {np.shape(poses)}')
    return arr


def forward_kinematics(poses, shape):
    """Pose the body model for any number of poses (vectorised).

    Parameters
    ----------
    poses : array_like, shape (n, 31) or (31,)
        Pose vectors in :data:`DOF_NAMES` order; angles in radians, translation in metres.
    shape : BodyShape
        Limb lengths and cone radii.

    Returns
    -------
    BodyGeometry
        Cone frames (n, 10, ...) and markers (n, 15, 3), metres.
    """
    q = as_pose_array(poses)
    n = q.shape[0]
    L = shape.lengths_m
    zero = np.zeros(n)

    def inv_e(i, j, k):
        # E(a)^T for the DOF indices (None = angle fixed at 0).
        if i is None and k is None:
            return _ry_transposed(q[:, j])
        cols = [q[:, c] if c is not None else zero for c in (i, j, k)]
        return _euler_zxy_transposed(*cols)

    R_p = euler_zxy(q[:, 0], q[:, 1], q[:, 2])
    t_p = q[:, 3:6]

    R_lthigh = R_p @ Y_ROT_180 @ inv_e(6, 7, 8)
    t_lhip = t_p + L[1] * R_p[:, :, 1]
    R_lcalf = R_lthigh @ inv_e(None, 9, None)
    t_lknee = t_lhip + L[2] * R_lthigh[:, :, 2]
    t_lankle = t_lknee + L[3] * R_lcalf[:, :, 2]

    R_rthigh = R_p @ Y_ROT_180 @ inv_e(10, 11, 12)
    t_rhip = t_p - L[5] * R_p[:, :, 1]
    R_rcalf = R_rthigh @ inv_e(None, 13, None)
    t_rknee = t_rhip + L[6] * R_rthigh[:, :, 2]
    t_rankle = t_rknee + L[7] * R_rcalf[:, :, 2]

    R_thorax = R_p @ X_ROT_180 @ inv_e(None, 26, 27)
    t_thorax = t_p - L[0] * R_thorax[:, :, 2]
    t_torso_top = t_p + L[0] * R_p[:, :, 2]

    R_lclav = R_thorax @ X_ROT_90 @ inv_e(14, 15, None)
    t_lsho = t_thorax - L[9] * R_lclav[:, :, 2]
    R_lua = R_lclav @ SHOULDER_OFFSET @ inv_e(16, 17, 18)
    t_lelb = t_lsho - L[10] * R_lua[:, :, 2]
    R_lfa = R_lua @ inv_e(None, 19, None)
    t_lwri = t_lelb - L[11] * R_lfa[:, :, 2]

    R_rclav = R_thorax @ X_ROT_270 @ inv_e(20, 21, None)
    t_rsho = t_thorax - L[13] * R_rclav[:, :, 2]
    R_rua = R_rclav @ SHOULDER_OFFSET @ inv_e(22, 23, 24)
    t_relb = t_rsho - L[14] * R_rua[:, :, 2]
    R_rfa = R_rua @ inv_e(None, 25, None)
    t_rwri = t_relb - L[15] * R_rfa[:, :, 2]

    R_head = R_thorax @ X_ROT_180 @ inv_e(28, 29, 30)
    t_head_top = t_thorax + L[17] * R_head[:, :, 2]

    R_parts = np.stack([R_p, R_lthigh, R_lcalf, R_rthigh, R_rcalf,
                        R_lua, R_lfa, R_rua, R_rfa, R_head], axis=1)
    t_parts = np.stack([t_p, t_lhip, t_lknee, t_rhip, t_rknee,
                        t_lsho, t_lelb, t_rsho, t_relb, t_thorax], axis=1)
    markers = np.stack([
        0.5 * (t_torso_top + t_thorax), t_p,
        t_lsho, t_lelb, t_lwri, t_rsho, t_relb, t_rwri,
        t_lhip, t_lknee, t_lankle, t_rhip, t_rknee, t_rankle,
        t_head_top,
    ], axis=1)
    return BodyGeometry(R_world_part=R_parts, t_world_part=t_parts, markers=markers)


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _e(ax, ay, az):
    return _rz(az) @ _rx(ax) @ _ry(ay)


def forward_kinematics_loop(pose, shape):
    """Pose the body model for one pose, building every matrix one by one (reference version).

    This is the plain transcription of the kinematic tree (body-model.md Sec. 1.3), kept beside
    :func:`forward_kinematics` so that tests can check the vectorised code against it.

    Parameters
    ----------
    pose : array_like, shape (31,)
        One pose vector in :data:`DOF_NAMES` order.
    shape : BodyShape
        Limb lengths.

    Returns
    -------
    BodyGeometry
        With n = 1.
    """
    a = np.asarray(pose, dtype=np.float64)
    if a.shape != (N_DOF,):
        raise ConfigError(f'pose must have shape ({N_DOF},), got {a.shape}')
    L = shape.lengths_m
    z = np.array([0.0, 0.0, 1.0])

    R_p = _e(a[0], a[1], a[2])
    t_p = a[3:6].copy()
    torso_top = t_p + R_p @ (L[0] * z)

    R_lthigh = R_p @ Y_ROT_180 @ _e(a[6], a[7], a[8]).T
    lhip = t_p + R_p @ np.array([0.0, L[1], 0.0])
    lknee = lhip + R_lthigh @ (L[2] * z)
    R_lcalf = R_lthigh @ _e(0.0, a[9], 0.0).T
    lankle = lknee + R_lcalf @ (L[3] * z)

    R_rthigh = R_p @ Y_ROT_180 @ _e(a[10], a[11], a[12]).T
    rhip = t_p + R_p @ np.array([0.0, -L[5], 0.0])
    rknee = rhip + R_rthigh @ (L[6] * z)
    R_rcalf = R_rthigh @ _e(0.0, a[13], 0.0).T
    rankle = rknee + R_rcalf @ (L[7] * z)

    R_thorax = R_p @ X_ROT_180 @ _e(0.0, a[26], a[27]).T
    thorax = t_p + R_thorax @ (-L[0] * z)

    R_lclav = R_thorax @ X_ROT_90 @ _e(a[14], a[15], 0.0).T
    lsho = thorax + R_lclav @ (-L[9] * z)
    R_lua = R_lclav @ X_ROT_90 @ Z_ROT_180 @ Y_ROT_90 @ _e(a[16], a[17], a[18]).T
    lelb = lsho + R_lua @ (-L[10] * z)
    R_lfa = R_lua @ _e(0.0, a[19], 0.0).T
    lwri = lelb + R_lfa @ (-L[11] * z)

    R_rclav = R_thorax @ X_ROT_270 @ _e(a[20], a[21], 0.0).T
    rsho = thorax + R_rclav @ (-L[13] * z)
    R_rua = R_rclav @ X_ROT_90 @ Z_ROT_180 @ Y_ROT_90 @ _e(a[22], a[23], a[24]).T
    relb = rsho + R_rua @ (-L[14] * z)
    R_rfa = R_rua @ _e(0.0, a[25], 0.0).T
    rwri = relb + R_rfa @ (-L[15] * z)

    R_head = R_thorax @ X_ROT_180 @ _e(a[28], a[29], a[30]).T
    head_top = thorax + R_head @ (L[17] * z)

    R_parts = [R_p, R_lthigh, R_lcalf, R_rthigh, R_rcalf, R_lua, R_lfa, R_rua, R_rfa, R_head]
    t_parts = [t_p, lhip, lknee, rhip, rknee, lsho, lelb, rsho, relb, thorax]
    markers = [(torso_top + thorax) / 2.0, t_p, lsho, lelb, lwri, rsho, relb, rwri,
               lhip, lknee, lankle, rhip, rknee, rankle, head_top]
    return BodyGeometry(R_world_part=np.array(R_parts)[None], t_world_part=np.array(t_parts)[None],
                        markers=np.array(markers)[None])
