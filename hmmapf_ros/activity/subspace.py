"""The PCA subspace of the learned joint angles (Darby, Li & Costen 2008, Sec. 4, Eqs. 1-3).

The 31-DOF pose vector omega is split into the 9 free parameters omega' (global pelvis rotation
and translation, indices 0-5, and the head, 28-30) and the 22 learned joint angles. For each
training subject the learned angles are expressed as a *circular* difference from that subject's
circular mean pose, wrapped to (-pi, pi] (a shoulder twist sits on the +-pi seam, so a plain
difference would tear the data in two)::

    epsilon_m = wrap(omega_m[learned] - mean_subject[learned])            (Sec. 4)

PCA by SVD of the centred 22-D vectors gives the eigenvectors Phi = (phi_1 | ... | phi_eta) with
the eta largest eigenvalues chi_i of the covariance S, and::

    epsilon_m ~= epsilon_bar + Phi f_m                                     (Eq. 1)
    f_m = Phi^T (epsilon_m - epsilon_bar)                                  (Eq. 2)
    x_m = omega'_m || f_m                                                  (Eq. 3)

A pose is rebuilt from (omega', f) with Eq. 1 plus a mean pose: the tracked subject's own mean
pose for a known-subject model, and the circular average of the training subjects' mean poses
for an unknown-subject model (Sec. 7). Rebuilt learned angles are *not* wrapped: they stay
continuous about the mean pose, so they compare directly with the joint-angle limits learned in
:mod:`hmmapf_ros.activity.training` (which are intervals about the same mean).
"""

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from hmmapf_ros.body import DOF_NAMES, FREE_DOF_INDICES, LEARNED_DOF_INDICES, N_DOF, \
    TRANSLATION_DOF_INDICES
from hmmapf_ros.errors import ConfigError

FREE_DOF_INDICES = tuple(int(i) for i in FREE_DOF_INDICES)
LEARNED_DOF_INDICES = tuple(int(i) for i in LEARNED_DOF_INDICES)
TRANSLATION_DOF_INDICES = tuple(int(i) for i in TRANSLATION_DOF_INDICES)
#: The global heading (rotation about world z), unlimited like the translation.
HEADING_DOF_INDEX = DOF_NAMES.index('pelvis_rz')
N_FREE = len(FREE_DOF_INDICES)
N_LEARNED = len(LEARNED_DOF_INDICES)

_FREE = np.array(FREE_DOF_INDICES)
_LEARNED = np.array(LEARNED_DOF_INDICES)
_IS_ANGLE = np.ones(N_DOF, dtype=bool)
_IS_ANGLE[list(TRANSLATION_DOF_INDICES)] = False


def wrap_angle(angle_rad):
    """Wrap angles to the interval (-pi, pi].

    Parameters
    ----------
    angle_rad : array_like
        Angles in radians, any shape.

    Returns
    -------
    numpy.ndarray
        float64, same shape, in (-pi, pi].
    """
    a = np.asarray(angle_rad, dtype=np.float64)
    # -pi maps to +pi so that the interval is half-open at the bottom.
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def circular_mean(angle_rad, axis=0):
    """Circular mean atan2(sum sin, sum cos) of angles along an axis.

    Parameters
    ----------
    angle_rad : array_like
        Angles in radians.
    axis : int
        Axis to average over.

    Returns
    -------
    numpy.ndarray
        float64 mean angles in (-pi, pi], the input shape without `axis`.
    """
    a = np.asarray(angle_rad, dtype=np.float64)
    return wrap_angle(np.arctan2(np.sin(a).sum(axis=axis), np.cos(a).sum(axis=axis)))


def pose_mean(poses):
    """Mean 31-DOF pose: circular for the angles, arithmetic for the translation (3-5).

    Parameters
    ----------
    poses : array_like, shape (n, 31)
        Poses; angles in radians, translation in metres.

    Returns
    -------
    numpy.ndarray, shape (31,)
        float64 mean pose, angles in (-pi, pi].
    """
    p = _as_poses(poses)
    if p.shape[0] == 0:
        raise ConfigError('pose_mean needs at least one pose, got 0')
    mean = circular_mean(p, axis=0)
    mean[~_IS_ANGLE] = p[:, ~_IS_ANGLE].mean(axis=0)
    return mean


def pose_difference(poses, reference_pose):
    """Per-DOF difference poses - reference: wrapped to (-pi, pi] for angles, plain for metres.

    Parameters
    ----------
    poses : array_like, shape (n, 31)
    reference_pose : array_like, shape (31,) or (n, 31)

    Returns
    -------
    numpy.ndarray, shape (n, 31)
        float64 differences (radians, metres for indices 3-5).
    """
    p = _as_poses(poses)
    d = p - np.asarray(reference_pose, dtype=np.float64)
    d[:, _IS_ANGLE] = wrap_angle(d[:, _IS_ANGLE])
    return d


def _as_poses(poses):
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim == 1:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != N_DOF:
        raise ConfigError(f'poses must have shape (n, {N_DOF}) or ({N_DOF},), got {p.shape}')
    return p


def _as_2d(a, width, name):
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != width:
        raise ConfigError(f'{name} must have shape (n, {width}) or ({width},), got {a.shape}')
    return a


def _readonly(a):
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class PcaSubspace:
    """A fitted PCA subspace of the 22 learned joint angles (Eqs. 1-2).

    Attributes
    ----------
    subject_ids : tuple of str
        The training subjects, in the order of `subject_mean_poses`.
    subject_mean_poses : numpy.ndarray, shape (n_subjects, 31)
        Each subject's mean pose (circular for angles; radians, metres).
    mean_pose : numpy.ndarray, shape (31,)
        The mean pose added back on reconstruction: the subject's own for a known-subject
        model, the circular average of `subject_mean_poses` for an unknown-subject one.
    epsilon_mean : numpy.ndarray, shape (22,)
        epsilon_bar of Eq. 1, the mean of the centred training vectors (radians; close to 0).
    components : numpy.ndarray, shape (22, eta)
        Phi of Eq. 1: the eta leading unit eigenvectors of S as columns. Each column's largest
        absolute entry is positive (a deterministic sign).
    eigenvalues : numpy.ndarray, shape (22,)
        All eigenvalues chi_i of S in decreasing order (rad^2), for the variance kept.
    """

    subject_ids: tuple
    subject_mean_poses: np.ndarray
    mean_pose: np.ndarray
    epsilon_mean: np.ndarray
    components: np.ndarray
    eigenvalues: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, 'subject_ids', tuple(str(s) for s in self.subject_ids))
        for name in ('subject_mean_poses', 'mean_pose', 'epsilon_mean', 'components',
                     'eigenvalues'):
            object.__setattr__(self, name, _readonly(getattr(self, name)))
        n_subj = len(self.subject_ids)
        if n_subj < 1:
            raise ConfigError('a subspace needs at least one subject, got 0')
        if self.subject_mean_poses.shape != (n_subj, N_DOF):
            raise ConfigError(f'subject_mean_poses must have shape ({n_subj}, {N_DOF}), '
                              f'got {self.subject_mean_poses.shape}')
        if self.mean_pose.shape != (N_DOF,):
            raise ConfigError(f'mean_pose must have shape ({N_DOF},), got {self.mean_pose.shape}')
        if self.epsilon_mean.shape != (N_LEARNED,):
            raise ConfigError(f'epsilon_mean must have shape ({N_LEARNED},), '
                              f'got {self.epsilon_mean.shape}')
        if (self.components.ndim != 2 or self.components.shape[0] != N_LEARNED
                or not 1 <= self.components.shape[1] <= N_LEARNED):
            raise ConfigError(f'components must have shape ({N_LEARNED}, eta) with '
                              f'1 <= eta <= {N_LEARNED}, got {self.components.shape}')
        if self.eigenvalues.shape != (N_LEARNED,):
            raise ConfigError(f'eigenvalues must have shape ({N_LEARNED},), '
                              f'got {self.eigenvalues.shape}')
        for name in ('subject_mean_poses', 'mean_pose', 'epsilon_mean', 'components',
                     'eigenvalues'):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ConfigError(f'{name} must be finite')
        if np.any(self.eigenvalues < 0) or np.any(np.diff(self.eigenvalues) > 0):
            raise ConfigError('eigenvalues must be non-negative and in decreasing order')

    @property
    def eta(self):
        """int: the number of principal components kept."""
        return self.components.shape[1]

    @property
    def variance_kept(self):
        """float: fraction of the training variance the eta components keep, sum/total chi."""
        total = float(self.eigenvalues.sum())
        return float(self.eigenvalues[:self.eta].sum() / total) if total > 0 else 1.0

    def subject_mean_pose(self, subject):
        """Return the mean pose (31,) of one training subject (ConfigError if unknown)."""
        try:
            return self.subject_mean_poses[self.subject_ids.index(str(subject))]
        except ValueError:
            raise ConfigError(f'subject {subject!r} is not one of the training subjects '
                              f'{self.subject_ids}') from None

    def epsilon(self, poses, mean_pose=None):
        """Centred learned angles epsilon = wrap(omega[learned] - mean[learned]) (Sec. 4).

        Parameters
        ----------
        poses : array_like, shape (n, 31) or (31,)
            Poses (radians, metres).
        mean_pose : array_like, shape (31,), optional
            The mean pose to centre on; default `self.mean_pose`.

        Returns
        -------
        numpy.ndarray, shape (n, 22)
            float64, radians in (-pi, pi].
        """
        p = _as_poses(poses)
        mean = self.mean_pose if mean_pose is None else np.asarray(mean_pose, np.float64)
        return wrap_angle(p[:, _LEARNED] - mean[_LEARNED])

    def project(self, poses, mean_pose=None):
        """Map 31-DOF poses to (free parameters omega', features f) (Eqs. 2, 3).

        Parameters
        ----------
        poses : array_like, shape (n, 31) or (31,)
            Poses (radians, metres).
        mean_pose : array_like, shape (31,), optional
            Mean pose to centre on; default `self.mean_pose` (for training data use the
            subject's own mean, `subject_mean_pose(subject)`).

        Returns
        -------
        free : numpy.ndarray, shape (n, 9)
            omega', the pose at FREE_DOF_INDICES, copied unchanged.
        features : numpy.ndarray, shape (n, eta)
            f = Phi^T (epsilon - epsilon_bar).
        """
        p = _as_poses(poses)
        eps = self.epsilon(p, mean_pose)
        return p[:, _FREE].copy(), (eps - self.epsilon_mean) @ self.components

    def reconstruct(self, free, features, mean_pose=None):
        """Map (omega', f) back to 31-DOF poses with Eq. 1 plus the mean pose.

        Parameters
        ----------
        free : array_like, shape (n, 9) or (9,)
            omega' (radians, metres), placed at FREE_DOF_INDICES unchanged.
        features : array_like, shape (n, eta) or (eta,)
            f, the PCA weights.
        mean_pose : array_like, shape (31,), optional
            Mean pose to add back; default `self.mean_pose`.

        Returns
        -------
        numpy.ndarray, shape (n, 31)
            float64 poses. Learned angles are mean + epsilon_bar + Phi f, not wrapped.
        """
        free = _as_2d(free, N_FREE, 'free')
        f = _as_2d(features, self.eta, 'features')
        if free.shape[0] != f.shape[0]:
            raise ConfigError(f'free and features must have the same number of rows, got '
                              f'{free.shape[0]} and {f.shape[0]}')
        mean = self.mean_pose if mean_pose is None else np.asarray(mean_pose, np.float64)
        poses = np.empty((f.shape[0], N_DOF))
        poses[:, _FREE] = free
        poses[:, _LEARNED] = mean[_LEARNED] + self.epsilon_mean + f @ self.components.T
        return poses

    def to_state(self, poses, mean_pose=None):
        """Map poses to the (9 + eta)-D feature vectors x = omega' || f (Eq. 3).

        Returns
        -------
        numpy.ndarray, shape (n, 9 + eta)
        """
        free, f = self.project(poses, mean_pose)
        return join_state(free, f)

    def from_state(self, states, mean_pose=None):
        """Map (9 + eta)-D feature vectors x back to 31-DOF poses (Eqs. 1, 3).

        Returns
        -------
        numpy.ndarray, shape (n, 31)
        """
        free, f = split_state(states)
        return self.reconstruct(free, f, mean_pose)


def join_state(free, features):
    """Concatenate x = omega' || f (Eq. 3).

    Parameters
    ----------
    free : array_like, shape (n, 9)
    features : array_like, shape (n, eta)

    Returns
    -------
    numpy.ndarray, shape (n, 9 + eta)
    """
    free = _as_2d(free, N_FREE, 'free')
    f = np.asarray(features, dtype=np.float64)
    f = f[None, :] if f.ndim == 1 else f
    if f.ndim != 2 or f.shape[0] != free.shape[0]:
        raise ConfigError(f'features must have shape ({free.shape[0]}, eta), got {f.shape}')
    return np.concatenate([free, f], axis=1)


def split_state(states):
    """Split x = omega' || f (Eq. 3) into (free (n, 9), features (n, eta))."""
    x = np.asarray(states, dtype=np.float64)
    x = x[None, :] if x.ndim == 1 else x
    if x.ndim != 2 or x.shape[1] <= N_FREE:
        raise ConfigError(f'states must have shape (n, 9 + eta) with eta >= 1, got {x.shape}')
    return x[:, :N_FREE].copy(), x[:, N_FREE:].copy()


def fit_subspace(poses_by_subject, eta=4):
    """Fit the PCA subspace of Sec. 4 to one (known) or several (unknown) subjects.

    Parameters
    ----------
    poses_by_subject : Mapping[str, array_like or Sequence[array_like]]
        For each subject id, its training poses, either one (n, 31) array or a sequence of
        (n_i, 31) arrays (one per trial); radians, metres. With one subject the model is a
        known-subject model (reconstruction with that subject's mean pose); with several it is
        an unknown-subject model (reconstruction with the circular average of their means).
    eta : int
        Number of principal components to keep, 1 <= eta <= 22.

    Returns
    -------
    PcaSubspace
    """
    if not isinstance(poses_by_subject, Mapping) or len(poses_by_subject) == 0:
        raise ConfigError('poses_by_subject must be a non-empty mapping subject -> poses')
    if not isinstance(eta, (int, np.integer)) or not 1 <= eta <= N_LEARNED:
        raise ConfigError(f'eta must be an integer in [1, {N_LEARNED}], got {eta!r}')
    subjects = tuple(sorted(str(s) for s in poses_by_subject))
    by_str = {str(k): v for k, v in poses_by_subject.items()}
    means, eps = [], []
    for s in subjects:
        v = by_str[s]
        if isinstance(v, np.ndarray) or not isinstance(v, Sequence):
            v = [v]
        poses = np.concatenate([_as_poses(p) for p in v], axis=0)
        if not np.all(np.isfinite(poses)):
            raise ConfigError(f'poses of subject {s!r} must be finite')
        mean = pose_mean(poses)
        means.append(mean)
        eps.append(wrap_angle(poses[:, _LEARNED] - mean[_LEARNED]))
    eps = np.concatenate(eps, axis=0)
    n = eps.shape[0]
    if n < 2:
        raise ConfigError(f'PCA needs at least 2 training poses, got {n}')
    eps_bar = eps.mean(axis=0)
    # S = (E - eps_bar)^T (E - eps_bar) / (M - 1); its eigenvectors are the right singular
    # vectors of the centred data and its eigenvalues the squared singular values / (M - 1).
    _, sing, vt = np.linalg.svd(eps - eps_bar, full_matrices=False)
    eig = np.zeros(N_LEARNED)
    eig[:sing.size] = sing ** 2 / (n - 1)
    comps = vt[:eta].T.copy()
    if comps.shape[1] < eta:
        raise ConfigError(f'eta = {eta} exceeds the rank available from {n} poses')
    sign = np.sign(comps[np.argmax(np.abs(comps), axis=0), np.arange(eta)])
    comps *= np.where(sign == 0, 1.0, sign)
    means = np.array(means)
    mean_pose = means[0] if len(subjects) == 1 else pose_mean(means)
    return PcaSubspace(subject_ids=subjects, subject_mean_poses=means, mean_pose=mean_pose,
                       epsilon_mean=eps_bar, components=comps, eigenvalues=eig)
