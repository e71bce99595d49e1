"""The dense reference of the weighting function, and how well the sampled one ranks like it."""

import numpy as np
import pytest
from scipy.stats import spearmanr

from hmmapf_ros.body import default_body_shape
from hmmapf_ros.camera import Camera
from hmmapf_ros.evidence import CameraEvidence
from hmmapf_ros.likelihood import FrameWeighting, WeightingSettings
from hmmapf_ros.likelihood.reference import dense_log_weights
from helpers.cone_scenes import ConeScene

SHAPE = default_body_shape()
POSE = np.zeros(31)
POSE[5] = 0.95
# The sampled likelihood at the default settings (8 x 4 silhouette and 2 x 10 edge samples a
# cone) ranks the poses of the test below as the dense reference does with rho 0.9934-0.9935,
# and c4e5521's native build (float32 maps, 4-corner blends) did with 0.9934-0.9936; on the
# 4-camera scene of benchmarks/bench_weighting.py both give 0.992-0.997, 4 x 2 and 2 x 5
# samples 0.96-0.98, and 2 x 1 and 2 x 3 samples 0.86-0.93.
RHO_FLOOR = 0.985


def _camera(width=160, height=120):
    k = [[150.0, 0.0, width / 2], [0.0, 150.0, height / 2], [0.0, 0.0, 1.0]]
    return Camera.look_at('c', k, np.zeros(5), width, height, eye=(3.5, 0.0, 1.0),
                          target=(0.0, 0.0, 0.9))


@pytest.mark.parametrize('value, expected', [(1.0, 0.0), (0.5, -0.5), (0.0, -2.0)])
def test_constant_maps_give_known_answers(value, expected):
    cam = _camera()
    maps = np.full((cam.height, cam.width), value, np.float32)
    ev = CameraEvidence(cam, maps, maps.copy())
    behind = POSE.copy()
    behind[3] = 5.0                                       # behind the camera: every cone costs 2
    out = dense_log_weights(np.stack([POSE, behind, np.full(31, np.nan)]), SHAPE, [ev])
    np.testing.assert_allclose(out[:2], [expected, -2.0], rtol=0, atol=1e-12)
    assert out[2] == -np.inf


def test_a_cone_outside_the_image_costs_one_per_pixel():
    cam = _camera()
    ones = np.ones((cam.height, cam.width), np.float32)
    ev = CameraEvidence(cam, ones, ones.copy())
    pose = POSE.copy()
    pose[4] = 1.9                                         # partly out of view to one side
    inside = dense_log_weights(POSE, SHAPE, [ev])[0]
    partly = dense_log_weights(pose, SHAPE, [ev])[0]
    assert inside == 0.0 and -2.0 < partly < -0.05


def _perturbed(rng, pose, n, low=0.005, high=0.08):
    """Poses from near the truth to a limb's width off (as bench_weighting.py's rank table)."""
    spread = np.exp(rng.uniform(np.log(low), np.log(high), size=(n, 1)))
    q = pose + rng.normal(size=(n, 31)) * spread
    q[:, 3:6] = pose[3:6] + rng.normal(size=(n, 3)) * spread * 0.5
    return q


@pytest.fixture(scope='module')
def scene():
    return ConeScene(n_frames=1, n_cameras=2)


@pytest.mark.parametrize('backend', ['native', 'numpy'])
def test_the_sampled_likelihood_ranks_poses_as_the_dense_reference(rng, scene, backend):
    evidence = scene.evidence[0]
    q = _perturbed(rng, scene.poses[0], 150)
    dense = dense_log_weights(q, scene.shape, evidence)
    rho = {}
    for name, settings in (('default', WeightingSettings(reject_self_intersection=False)),
                           ('sparse', WeightingSettings(n_axial=2, n_across=1, n_edge=3,
                                                        reject_self_intersection=False))):
        sampled = FrameWeighting(scene.shape, evidence, settings, backend=backend)(q)
        assert np.all(np.isfinite(sampled))
        rho[name] = spearmanr(dense, sampled).statistic
    print(f'Spearman rho vs dense ({backend}): {rho}')
    assert rho['default'] >= RHO_FLOOR
    assert rho['sparse'] < RHO_FLOOR                      # the floor tells samplers apart
