"""The activity model: PCA subspace (Eqs. 1-3), Gaussian HMM (Sec. 5), model file, training."""

from hmmapf_ros.activity.hmm import GaussianHMM, kmeans
from hmmapf_ros.activity.model_file import ActivityModel, FORMAT_VERSION, Provenance
from hmmapf_ros.activity.subspace import (circular_mean, fit_subspace, FREE_DOF_INDICES,
                                          join_state, LEARNED_DOF_INDICES, PcaSubspace,
                                          pose_difference, pose_mean, split_state, wrap_angle)
from hmmapf_ros.activity.training import (learn_joint_limits, learn_noise_std,
                                          train_activity_model, TrainingSettings,
                                          within_limits)

__all__ = [
    'ActivityModel', 'circular_mean', 'fit_subspace', 'FORMAT_VERSION', 'FREE_DOF_INDICES',
    'GaussianHMM', 'join_state', 'kmeans', 'LEARNED_DOF_INDICES', 'learn_joint_limits',
    'learn_noise_std', 'PcaSubspace', 'pose_difference', 'pose_mean', 'Provenance',
    'split_state', 'train_activity_model', 'TrainingSettings', 'within_limits', 'wrap_angle',
]
