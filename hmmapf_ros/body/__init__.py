"""The 31-DOF, 10-cone body model: names, shapes, forward kinematics, markers and limits.

See :mod:`hmmapf_ros.body.kinematics` for the conventions (ZXY Euler angles, joint rotations
applied inverted, world z up, metres).
"""

from hmmapf_ros.body.kinematics import (
    ANGLE_DOF_INDICES, BodyGeometry, CONE_NAMES, DOF_NAMES, euler_zxy, forward_kinematics,
    forward_kinematics_loop, FREE_DOF_INDICES, LEARNED_DOF_INDICES, MARKER_NAMES, N_CONES,
    N_DOF, N_MARKERS, TRANSLATION_DOF_INDICES,
)
from hmmapf_ros.body.limits import JointLimits, self_intersecting
from hmmapf_ros.body.shape import BodyShape, default_body_shape, LENGTH_KEYS

__all__ = [
    'ANGLE_DOF_INDICES', 'BodyGeometry', 'BodyShape', 'CONE_NAMES', 'DOF_NAMES',
    'default_body_shape', 'euler_zxy', 'forward_kinematics', 'forward_kinematics_loop',
    'FREE_DOF_INDICES', 'JointLimits', 'LEARNED_DOF_INDICES', 'LENGTH_KEYS', 'MARKER_NAMES',
    'N_CONES', 'N_DOF', 'N_MARKERS', 'self_intersecting', 'TRANSLATION_DOF_INDICES',
]
