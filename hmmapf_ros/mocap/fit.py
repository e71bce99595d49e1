"""Fit the 31-DOF body model to Acclaim (CMU) motion capture, frame by frame.

The paper converts every MoCap frame into "joint angle vectors describing the corresponding
configurations of a 31-DOF body model" (Sec. 4, the set Omega before Eq. 1). The two
parameterisations differ (rest frames, XYZ vs ZXY order, inverted local rotations), so angles
are not copied across: the model is fitted to the CMU joint positions (cmu-mocap.md Sec. 3.2-3.3).

For each frame, ``scipy.optimize.least_squares`` (Levenberg-Marquardt) minimises the sum of
squares of

1. the 15 marker residuals (model virtual markers minus CMU joints), millimetres;
2. the torso-cone top ``t_p + R_p (0, 0, L0)`` minus the CMU thorax (fixes the pelvis pitch and
   its trade-off with the thorax lean a26);
3. hinge-axis cues (unit vectors, scaled to mm): model thigh +y = CMU knee hinge axis, model
   upper-arm +y = -(CMU elbow hinge axis), model head +x = CMU head forward axis; these resolve
   the twist ambiguity (twist + pi with the hinge angle negated gives the same joints);
4. smoothness toward the previous frame's solution (which is also the warm start);
5. a weak prior toward 0 on the clavicles and the thorax (14, 15, 20, 21, 26, 27).

The Jacobian is a forward difference taken in one batched call of the vectorised forward
kinematics (31 perturbed poses at once). The first frame of a trial tries 8 pelvis yaws. After
each fit the ZXY triples are canonicalised, ``(x, y, z) = (pi - x, y + pi, z + pi)`` with
``|x| <= pi/2``, and all angles are wrapped to ``(-pi, pi]``.
"""

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from hmmapf_ros.body import forward_kinematics, MARKER_NAMES, N_DOF
from hmmapf_ros.errors import ConfigError, MocapFormatError

#: The CMU bone whose end point gives each model marker ('pelvis': the hip-joint midpoint).
CMU_MARKER_BONES = {
    'thorax': 'thorax', 'left_shoulder': 'lclavicle', 'left_elbow': 'lhumerus',
    'left_wrist': 'lradius', 'right_shoulder': 'rclavicle', 'right_elbow': 'rhumerus',
    'right_wrist': 'rradius', 'left_hip': 'lhipjoint', 'left_knee': 'lfemur',
    'left_ankle': 'ltibia', 'right_hip': 'rhipjoint', 'right_knee': 'rfemur',
    'right_ankle': 'rtibia', 'head': 'head',
}
#: ZXY triples canonicalised after each fit: pelvis, hips, shoulders, head.
ZXY_TRIPLES = ((0, 1, 2), (6, 7, 8), (10, 11, 12), (16, 17, 18), (22, 23, 24), (28, 29, 30))
PRIOR_DOF_INDICES = (14, 15, 20, 21, 26, 27)
ANGLE_MASK = np.ones(N_DOF, dtype=bool)
ANGLE_MASK[3:6] = False
_MI = {name: i for i, name in enumerate(MARKER_NAMES)}
# The CMU subject faces +z in its y-up rest pose, which is -y in the z-up world.
_CMU_REST_FORWARD = np.array([0.0, -1.0, 0.0])


@dataclass(frozen=True)
class FitSettings:
    """Weights and options of the per-frame fit (residual units: millimetres).

    Attributes
    ----------
    torso_top_weight : float
        Weight of the torso-top-to-CMU-thorax residual (per mm).
    hinge_weight_mm : float
        Millimetres of residual per unit of hinge/forward-axis mismatch.
    smooth_weight_mm_per_rad : float
        Smoothness toward the previous frame, mm of residual per radian of change.
    smooth_weight_translation : float
        Smoothness of the pelvis translation, mm of residual per mm of change.
    prior_weight_mm_per_rad : float
        Pull of the clavicle and thorax angles toward 0, mm per radian.
    n_yaw_restarts : int
        Pelvis yaws tried on the first frame of a trial.
    fd_step : float
        Forward-difference step (radians / metres).
    max_nfev : int
        Cap on residual evaluations per frame.
    """

    torso_top_weight: float = 1.0
    hinge_weight_mm: float = 30.0
    smooth_weight_mm_per_rad: float = 5.0
    smooth_weight_translation: float = 0.02
    prior_weight_mm_per_rad: float = 10.0
    n_yaw_restarts: int = 8
    fd_step: float = 1e-6
    max_nfev: int = 60

    def __post_init__(self):
        for name in ('torso_top_weight', 'hinge_weight_mm', 'smooth_weight_mm_per_rad',
                     'smooth_weight_translation', 'prior_weight_mm_per_rad'):
            if not getattr(self, name) >= 0.0:
                raise ConfigError(f'{name} must be >= 0, got {getattr(self, name)}')
        if self.n_yaw_restarts < 1:
            raise ConfigError(f'n_yaw_restarts must be >= 1, got {self.n_yaw_restarts}')
        if not 0.0 < self.fd_step < 1e-2:
            raise ConfigError(f'fd_step must be in (0, 0.01), got {self.fd_step}')
        if self.max_nfev < 1:
            raise ConfigError(f'max_nfev must be >= 1, got {self.max_nfev}')


@dataclass(frozen=True, eq=False)
class CmuTargets:
    """What the fit aims at, from the CMU skeleton (z-up world, metres).

    Attributes
    ----------
    markers : numpy.ndarray, shape (n, 15, 3)
        Ground-truth joints in :data:`MARKER_NAMES` order.
    knee_axes : numpy.ndarray, shape (n, 2, 3)
        Unit knee hinge axes (left, right): the x axis of the tibia axis frame.
    elbow_axes : numpy.ndarray, shape (n, 2, 3)
        Unit elbow hinge axes (left, right): the x axis of the radius axis frame.
    head_forward : numpy.ndarray, shape (n, 3)
        The head's forward direction.
    """

    markers: np.ndarray
    knee_axes: np.ndarray
    elbow_axes: np.ndarray
    head_forward: np.ndarray

    @property
    def n_frames(self):
        """int: Number of frames."""
        return self.markers.shape[0]


def cmu_targets(pose):
    """Extract the fit targets from CMU forward kinematics.

    Parameters
    ----------
    pose : hmmapf_ros.mocap.acclaim.AcclaimPose

    Returns
    -------
    CmuTargets

    Raises
    ------
    MocapFormatError
        If the skeleton lacks one of the CMU bones used (:data:`CMU_MARKER_BONES`).
    """
    names = pose.bone_names
    needed = set(CMU_MARKER_BONES.values()) | {'ltibia', 'rtibia', 'lradius', 'rradius', 'head'}
    missing = sorted(needed - set(names))
    if missing:
        raise MocapFormatError(f'skeleton lacks the bones {missing} needed for the fit')
    n = pose.bone_ends.shape[0]
    markers = np.empty((n, len(MARKER_NAMES), 3))
    for name, bone in CMU_MARKER_BONES.items():
        markers[:, _MI[name]] = pose.end(bone)
    markers[:, _MI['pelvis']] = 0.5 * (pose.end('lhipjoint') + pose.end('rhipjoint'))

    def frame(bone):
        return pose.axis_frames[:, names.index(bone)]

    knee = np.stack([frame('ltibia')[:, :, 0], frame('rtibia')[:, :, 0]], axis=1)
    elbow = np.stack([frame('lradius')[:, :, 0], frame('rradius')[:, :, 0]], axis=1)
    head_fwd = pose.global_rotations[:, names.index('head')] @ _CMU_REST_FORWARD
    return CmuTargets(markers=markers, knee_axes=knee, elbow_axes=elbow, head_forward=head_fwd)


def subject_limb_lengths(markers):
    """Per-subject limb lengths: mean CMU joint distances over frames (cmu-mocap.md Sec. 3.2).

    Parameters
    ----------
    markers : numpy.ndarray, shape (n, 15, 3)
        Ground-truth joints of all frames of one subject, metres.

    Returns
    -------
    numpy.ndarray, shape (18,)
        L0..L17 in metres; the unused slots 4, 8, 12, 16 are 0.
    """
    m = np.asarray(markers, dtype=np.float64)

    def dist(a, b):
        return float(np.mean(np.linalg.norm(m[:, _MI[a]] - m[:, _MI[b]], axis=-1)))

    lengths = np.zeros(18)
    lengths[0] = dist('pelvis', 'thorax')
    lengths[1] = dist('pelvis', 'left_hip')
    lengths[2] = dist('left_hip', 'left_knee')
    lengths[3] = dist('left_knee', 'left_ankle')
    lengths[5] = dist('pelvis', 'right_hip')
    lengths[6] = dist('right_hip', 'right_knee')
    lengths[7] = dist('right_knee', 'right_ankle')
    lengths[9] = dist('thorax', 'left_shoulder')
    lengths[10] = dist('left_shoulder', 'left_elbow')
    lengths[11] = dist('left_elbow', 'left_wrist')
    lengths[13] = dist('thorax', 'right_shoulder')
    lengths[14] = dist('right_shoulder', 'right_elbow')
    lengths[15] = dist('right_elbow', 'right_wrist')
    lengths[17] = dist('thorax', 'head')
    return lengths


def wrap_angles(poses):
    """Wrap the angle entries of poses (..., 31) to (-pi, pi]; translations untouched."""
    q = np.array(poses, dtype=np.float64)
    a = q[..., ANGLE_MASK]
    q[..., ANGLE_MASK] = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    return q


def canonicalise_zxy(poses):
    """Map each ZXY triple to the equivalent one with |x| <= pi/2 and wrap all angles.

    Uses ``E(x, y, z) = E(pi - x, y + pi, z + pi)``.

    Parameters
    ----------
    poses : array_like, shape (..., 31)

    Returns
    -------
    numpy.ndarray, shape (..., 31)
        The same rotations, canonical angles.
    """
    q = wrap_angles(poses)
    for ix, iy, iz in ZXY_TRIPLES:
        flip = np.abs(q[..., ix]) > np.pi / 2
        q[..., ix] = np.where(flip, np.pi - q[..., ix], q[..., ix])
        q[..., iy] = np.where(flip, q[..., iy] + np.pi, q[..., iy])
        q[..., iz] = np.where(flip, q[..., iz] + np.pi, q[..., iz])
    return wrap_angles(q)


def initial_pose(pelvis_m, yaw_rad):
    """A standing pose (arms hanging, knees slightly bent) at a pelvis position and yaw.

    Parameters
    ----------
    pelvis_m : array_like, shape (3,)
    yaw_rad : float

    Returns
    -------
    numpy.ndarray, shape (31,)
    """
    q = np.zeros(N_DOF)
    q[2] = yaw_rad
    q[3:6] = pelvis_m
    q[9] = q[13] = np.radians(-10.0)
    q[17], q[18], q[19] = np.radians(-84.0), np.pi, np.radians(20.0)
    q[23], q[25] = np.radians(84.0), np.radians(20.0)
    return q


class _FrameProblem:
    """Residuals of one frame, evaluated for a batch of candidate poses at once."""

    def __init__(self, shape, targets, frame, previous, settings):
        self.shape = shape
        self.s = settings
        self.markers = targets.markers[frame]
        self.knee = targets.knee_axes[frame]
        self.elbow = targets.elbow_axes[frame]
        self.head = targets.head_forward[frame]
        self.previous = previous
        self.L0 = shape.lengths_m[0]
        smooth = np.full(N_DOF, settings.smooth_weight_mm_per_rad)
        smooth[3:6] = settings.smooth_weight_translation * 1000.0
        self.smooth = smooth

    def batch(self, Q):
        s = self.s
        g = forward_kinematics(Q, self.shape)
        R = g.R_world_part
        parts = [1000.0 * (g.markers - self.markers).reshape(len(Q), -1)]
        top = Q[:, 3:6] + self.L0 * R[:, 0, :, 2]
        parts.append(1000.0 * s.torso_top_weight * (top - self.markers[_MI['thorax']]))
        w = s.hinge_weight_mm
        parts.append(w * (R[:, 1, :, 1] - self.knee[0]))
        parts.append(w * (R[:, 3, :, 1] - self.knee[1]))
        parts.append(w * (R[:, 5, :, 1] + self.elbow[0]))
        parts.append(w * (R[:, 7, :, 1] + self.elbow[1]))
        parts.append(w * (R[:, 9, :, 0] - self.head))
        if self.previous is not None:
            parts.append(self.smooth * (Q - self.previous))
        parts.append(s.prior_weight_mm_per_rad * Q[:, list(PRIOR_DOF_INDICES)])
        return np.concatenate(parts, axis=1)

    def fun(self, q):
        return self.batch(q[None])[0]

    def jac(self, q):
        h = self.s.fd_step
        Q = np.vstack([q, q + h * np.eye(N_DOF)])
        r = self.batch(Q)
        return ((r[1:] - r[0]) / h).T

    def solve(self, q0):
        res = least_squares(self.fun, q0, jac=self.jac, method='lm', max_nfev=self.s.max_nfev,
                            x_scale=1.0)
        return res.x, res.cost


def marker_residuals_mm(poses, shape, markers):
    """Per-marker distance between the model and the ground truth, millimetres.

    Parameters
    ----------
    poses : numpy.ndarray, shape (n, 31)
    shape : BodyShape
    markers : numpy.ndarray, shape (n, 15, 3)

    Returns
    -------
    numpy.ndarray, shape (n, 15)
    """
    model = forward_kinematics(poses, shape).markers
    return 1000.0 * np.linalg.norm(model - markers, axis=-1)


def fit_trial(targets, shape, settings=None, initial=None):
    """Fit the body model to every frame of one trial, warm-starting from the previous frame.

    Parameters
    ----------
    targets : CmuTargets
        The frames to fit (already subsampled, e.g. to 60 Hz).
    shape : BodyShape
        The subject's shape (lengths from :func:`subject_limb_lengths`).
    settings : FitSettings, optional
    initial : numpy.ndarray, shape (31,), optional
        Starting pose of the first frame; by default the best of
        ``settings.n_yaw_restarts`` standing poses at the CMU pelvis.

    Returns
    -------
    poses : numpy.ndarray, shape (n, 31)
        Canonical fitted poses.
    residual_mm : numpy.ndarray, shape (n, 15)
        Marker distances of the fit.
    """
    s = settings or FitSettings()
    n = targets.n_frames
    poses = np.empty((n, N_DOF))
    previous = None
    for k in range(n):
        problem = _FrameProblem(shape, targets, k, previous, s)
        if k == 0:
            if initial is not None:
                starts = [np.asarray(initial, dtype=np.float64)]
            else:
                pelvis = targets.markers[0, _MI['pelvis']]
                yaws = np.linspace(-np.pi, np.pi, s.n_yaw_restarts, endpoint=False)
                starts = [initial_pose(pelvis, yaw) for yaw in yaws]
            best = min((problem.solve(q0) for q0 in starts), key=lambda xc: xc[1])
            q = best[0]
        else:
            q = problem.solve(previous)[0]
        q = canonicalise_zxy(q)
        poses[k] = q
        previous = q
    return poses, marker_residuals_mm(poses, shape, targets.markers)
