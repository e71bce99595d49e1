"""The spaces the filters search: the full 31-DOF pose, or x = omega' || f (Eq. 3).

A state space converts between filter states and 31-DOF poses, says which state dimensions
are angles (for circular means), and names the parameter groups the crossover operator may
swap between particles.
"""

import numpy as np

from hmmapf_ros.body import FREE_DOF_INDICES, N_DOF, TRANSLATION_DOF_INDICES

#: Parameter groups of the 31-DOF pose that crossover swaps: body parts of the kinematic tree.
POSE_CROSSOVER_GROUPS = (
    (0, 1, 2),                    # global rotation
    (3, 4, 5),                    # global translation
    (6, 7, 8, 9),                 # left leg
    (10, 11, 12, 13),             # right leg
    (14, 15, 16, 17, 18, 19),     # left arm
    (20, 21, 22, 23, 24, 25),     # right arm
    (26, 27),                     # thorax
    (28, 29, 30),                 # head
)


def circular_weighted_mean(states, weights, angle_mask):
    """Weighted mean of states, circular (atan2 of weighted sines and cosines) for angles.

    Parameters
    ----------
    states : numpy.ndarray, shape (n, d)
    weights : numpy.ndarray, shape (n,)
        Normalised weights.
    angle_mask : numpy.ndarray, shape (d,), bool

    Returns
    -------
    numpy.ndarray, shape (d,)
    """
    mean = weights @ states
    angles = states[:, angle_mask]
    mean[angle_mask] = np.arctan2(weights @ np.sin(angles), weights @ np.cos(angles))
    return mean


class PoseStateSpace:
    """The standard APF's state: the 31-DOF pose itself."""

    name = 'apf'

    def __init__(self):
        self.dim = N_DOF
        self.angle_mask = np.ones(N_DOF, dtype=bool)
        self.angle_mask[list(TRANSLATION_DOF_INDICES)] = False
        self.crossover_groups = POSE_CROSSOVER_GROUPS

    def from_poses(self, poses):
        """Return the states (n, 31) of poses (n, 31): a copy."""
        return np.array(poses, dtype=np.float64, ndmin=2, copy=True)

    def to_poses(self, states):
        """Return the poses (n, 31) of states (n, 31)."""
        return np.asarray(states, dtype=np.float64)


class FeatureStateSpace:
    """HMM-APF's state x = omega' || f (Eq. 3): 9 free parameters and eta PCA weights.

    Parameters
    ----------
    subspace : hmmapf_ros.activity.subspace.PcaSubspace
        The PCA of Eqs. 1-2.
    mean_pose : numpy.ndarray, shape (31,), optional
        The mean pose added back on reconstruction: the subject's own (known subject) or the
        training subjects' average (unknown subject). Default: the subspace's.
    """

    name = 'hmm_apf'

    def __init__(self, subspace, mean_pose=None):
        self.subspace = subspace
        self.mean_pose = (np.asarray(subspace.mean_pose, dtype=np.float64) if mean_pose is None
                          else np.asarray(mean_pose, dtype=np.float64))
        self.dim = len(FREE_DOF_INDICES) + subspace.eta
        self.angle_mask = np.zeros(self.dim, dtype=bool)
        self.angle_mask[[0, 1, 2, 6, 7, 8]] = True   # global rotation and head of omega'
        self.crossover_groups = ((0, 1, 2), (3, 4, 5), (6, 7, 8),
                                 tuple(range(9, self.dim)))

    def from_poses(self, poses):
        """Return x = omega' || f (n, 9 + eta) of poses (n, 31) (Eqs. 2-3)."""
        return self.subspace.to_state(poses, self.mean_pose)

    def to_poses(self, states):
        """Return the poses (n, 31) of states x (Eqs. 1, 3 plus the mean pose)."""
        return self.subspace.from_state(states, self.mean_pose)
