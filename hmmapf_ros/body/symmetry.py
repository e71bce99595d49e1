"""The body's left-right mirror: the pose whose limbs are the other side's, reflected.

Seen from the side, or from two cameras on a diagonal, a walking person's silhouettes hardly
change when the left and right limbs trade places, so a tracker can follow the mirrored pose
for stretches. The mirror of a pose swaps each left joint's angles with the right one's and
reflects them in the body's sagittal plane; the global pose and the head stay. With the
kinematic conventions of :mod:`hmmapf_ros.body.kinematics` the reflection keeps some Euler
angles and negates others (:data:`MIRROR_SIGNS`); the signs were found by reflecting the
markers of random poses and are checked the same way in ``test/body/test_body_symmetry.py``.
For a walk the mirrored pose is close to the pose half a gait cycle away.
"""

import numpy as np

from hmmapf_ros.body.kinematics import DOF_NAMES, N_DOF

#: (left DOF, right DOF, sign): mirror[left] = sign * pose[right], mirror[right] = sign *
#: pose[left]; a DOF paired with itself (the thorax) is multiplied by its sign.
MIRROR_SIGNS = (
    ('lhip_rx', 'rhip_rx', -1.0), ('lhip_ry', 'rhip_ry', 1.0), ('lhip_rz', 'rhip_rz', -1.0),
    ('lknee_ry', 'rknee_ry', 1.0),
    ('lclavicle_rx', 'rclavicle_rx', -1.0), ('lclavicle_ry', 'rclavicle_ry', 1.0),
    ('lshoulder_rx', 'rshoulder_rx', 1.0), ('lshoulder_ry', 'rshoulder_ry', -1.0),
    ('lshoulder_rz', 'rshoulder_rz', -1.0), ('lelbow_ry', 'relbow_ry', -1.0),
    ('thorax_ry', 'thorax_ry', 1.0), ('thorax_rz', 'thorax_rz', -1.0),
)


def _mirror_map():
    source = np.arange(N_DOF)
    sign = np.ones(N_DOF)
    for left, right, s in MIRROR_SIGNS:
        i, j = DOF_NAMES.index(left), DOF_NAMES.index(right)
        source[i], source[j] = j, i
        sign[i] = sign[j] = s
    return source, sign


_SOURCE, _SIGN = _mirror_map()


def mirror_pose(poses):
    """The left-right mirror of poses (module docstring).

    Parameters
    ----------
    poses : array_like, shape (n, 31) or (31,)
        Radians, metres.

    Returns
    -------
    numpy.ndarray
        float64, the same shape: limbs swapped and reflected, global pose and head unchanged.
    """
    p = np.asarray(poses, dtype=np.float64)
    return p[..., _SOURCE] * _SIGN
