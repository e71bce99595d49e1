"""Fitting the 31-DOF model to motion capture: canonical angles, render-and-recover, real data."""

import numpy as np
import pytest

from hmmapf_ros.body import default_body_shape, DOF_NAMES, forward_kinematics, N_DOF
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.mocap.acclaim import acclaim_forward_kinematics, read_amc, read_asf
from hmmapf_ros.mocap.fit import (
    canonicalise_zxy, cmu_targets, CmuTargets, fit_trial, FitSettings, subject_limb_lengths,
    wrap_angles, ZXY_TRIPLES,
)

from helpers.mocap_data import cmu_dir
from test_body_kinematics import walking_pose

D = {name: i for i, name in enumerate(DOF_NAMES)}


def test_canonicalise_keeps_the_geometry(rng):
    shape = default_body_shape()
    q = rng.uniform(-3 * np.pi, 3 * np.pi, size=(50, N_DOF))
    c = canonicalise_zxy(q)
    a = forward_kinematics(q, shape)
    b = forward_kinematics(c, shape)
    np.testing.assert_allclose(b.markers, a.markers, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.R_world_part, a.R_world_part, rtol=0, atol=1e-12)
    for ix, _, _ in ZXY_TRIPLES:
        assert np.all(np.abs(c[:, ix]) <= np.pi / 2 + 1e-12)
    ang = np.delete(c, [3, 4, 5], axis=1)
    assert np.all((ang > -np.pi) & (ang <= np.pi))
    np.testing.assert_array_equal(c[:, 3:6], q[:, 3:6])


def test_wrap_angles():
    q = np.zeros(N_DOF)
    q[0], q[3], q[9] = 3 * np.pi / 2, 10.0, -np.pi
    w = wrap_angles(q)
    np.testing.assert_allclose([w[0], w[3], w[9]], [-np.pi / 2, 10.0, np.pi], atol=1e-15)


def _model_targets(poses, shape):
    """Targets rendered from the model itself, with the hinge cues it should reproduce."""
    g = forward_kinematics(poses, shape)
    R = g.R_world_part
    return CmuTargets(markers=g.markers,
                      knee_axes=np.stack([R[:, 1, :, 1], R[:, 3, :, 1]], axis=1),
                      elbow_axes=-np.stack([R[:, 5, :, 1], R[:, 7, :, 1]], axis=1),
                      head_forward=R[:, 9, :, 0])


def test_fit_recovers_a_rendered_walk(rng):
    """Render-and-recover: with exact targets and no smoothing the fit returns the poses."""
    shape = default_body_shape()
    n = 8
    truth = np.tile(walking_pose(), (n, 1))
    phase = np.linspace(0.0, 1.0, n)
    truth[:, D['pelvis_rz']] = 2.0                    # a heading the restarts must find
    truth[:, 3] = 0.1 + 0.2 * phase
    truth[:, D['lhip_ry']] += np.radians(15.0) * np.sin(2 * np.pi * phase)
    truth[:, D['rknee_ry']] -= np.radians(20.0) * phase
    truth[:, D['relbow_ry']] += np.radians(10.0) * phase
    truth[:, [14, 15, 20, 21, 26, 27]] = 0.0         # where the weak prior pulls
    truth[:, [16, 22, 28, 29, 30]] += rng.normal(0.0, 0.05, size=(n, 5))
    settings = FitSettings(smooth_weight_mm_per_rad=0.0, smooth_weight_translation=0.0)
    poses, residual = fit_trial(_model_targets(truth, shape), shape, settings)
    assert residual.max() < 1e-3                       # mm
    diff = np.angle(np.exp(1j * (poses - canonicalise_zxy(truth))))
    diff[:, 3:6] = poses[:, 3:6] - truth[:, 3:6]
    np.testing.assert_allclose(diff, 0.0, atol=1e-5)


def test_settings_validation():
    with pytest.raises(ConfigError, match='hinge_weight_mm must be >= 0'):
        FitSettings(hinge_weight_mm=-1.0)
    with pytest.raises(ConfigError, match='n_yaw_restarts'):
        FitSettings(n_yaw_restarts=0)


@pytest.fixture(scope='module')
def real_fits():
    root = cmu_dir()
    out = {}
    for subject, trial in (('07', '07_01'), ('35', '35_01')):
        skeleton = read_asf(root / subject / f'{subject}.asf')
        motion = read_amc(root / subject / f'{trial}.amc', skeleton)
        pose = acclaim_forward_kinematics(skeleton, motion, frames=np.arange(0, 80, 2))
        targets = cmu_targets(pose)
        shape = default_body_shape().with_lengths(subject_limb_lengths(targets.markers))
        out[trial] = (targets, shape) + fit_trial(targets, shape)
    return out


def test_real_fit_residual_and_signs(real_fits):
    """40 frames at 60 Hz of 07_01 and 35_01: mean residual under 8 mm (measured: ~2 mm)."""
    for trial, (targets, shape, poses, residual) in real_fits.items():
        assert residual.shape == (40, 15)
        assert residual.mean() < 8.0, trial
        assert residual.max() < 30.0, trial
        # elbows flex positively, knees never hyperextend by more than a few degrees
        assert np.all(poses[:, [19, 25]] > 0.0), trial
        assert np.all(poses[:, [9, 13]] < np.radians(5.0)), trial
        assert np.all(np.isfinite(poses))


def test_real_limb_lengths_match_the_notes(real_fits):
    """cmu-mocap.md Sec. 3.2 table (mm), subject 07: L0 480, L1 100, L2 391, L3 418, L9 191,
    L10 280, L11 190, L17 249."""
    targets, _, _, _ = real_fits['07_01']
    lengths_mm = 1000.0 * subject_limb_lengths(targets.markers)
    np.testing.assert_allclose(lengths_mm[[0, 1, 2, 3, 9, 10, 11, 17]],
                               [480, 100, 391, 418, 191, 280, 190, 249], atol=3.0)
    np.testing.assert_array_equal(lengths_mm[[4, 8, 12, 16]], 0.0)
