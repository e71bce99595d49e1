"""Cameras: the lens models (:mod:`.model`) and rig calibration files (:mod:`.rig`).

``Camera`` is a pinhole camera with plumb_bob, rational_polynomial or equidistant (fisheye)
distortion.

``Camera`` is what every camera-facing part of the library takes; a rig file (YAML,
``hmmapf_ros/camera_rig``) lists calibrated cameras, as the tracker node's
``calibration_file`` and the renderer read them.
"""

from hmmapf_ros.camera.model import (
    Camera, DISTORTION_MODELS, matrices_to_quaternions, matrix_to_quaternion, MIN_DEPTH_M,
    quaternion_to_matrix)

__all__ = ['Camera', 'DISTORTION_MODELS', 'matrices_to_quaternions', 'matrix_to_quaternion',
           'MIN_DEPTH_M',
           'quaternion_to_matrix']
