"""Tests of hmmapf_ros.camera: agreement with OpenCV, round trips, validation."""

import cv2
import numpy as np
import pytest

from hmmapf_ros.camera import Camera, matrix_to_quaternion, quaternion_to_matrix
from hmmapf_ros.errors import CalibrationError, ConfigError, HmmapfError


def _random_rotation(rng):
    q = rng.normal(size=4)
    return quaternion_to_matrix(q / np.linalg.norm(q))


def _random_camera(rng, n_d=5):
    k = np.array([[rng.uniform(300, 900), 0.0, rng.uniform(280, 360)],
                  [0.0, rng.uniform(300, 900), rng.uniform(200, 280)],
                  [0.0, 0.0, 1.0]])
    d = np.zeros(n_d)
    if n_d:
        d[:5] = [rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1), rng.uniform(-0.01, 0.01),
                 rng.uniform(-0.01, 0.01), rng.uniform(-0.02, 0.02)][:min(n_d, 5)]
    if n_d == 8:
        d[5:] = rng.uniform(-0.05, 0.05, size=3)
    return Camera('cam', k, d, 640, 480, _random_rotation(rng), rng.uniform(-3, 3, size=3))


@pytest.mark.parametrize('n_d', [5, 8])
def test_project_agrees_with_opencv(rng, n_d):
    for _ in range(5):
        cam = _random_camera(rng, n_d)
        # Points in front of the camera within a moderate field of view.
        p_cam = np.column_stack([rng.uniform(-0.6, 0.6, 200), rng.uniform(-0.5, 0.5, 200),
                                 np.ones(200)]) * rng.uniform(0.5, 10.0, (200, 1))
        p_world = p_cam @ cam.R_world_cam.T + cam.t_world_cam
        uv, in_front = cam.project(p_world)
        rvec, _ = cv2.Rodrigues(cam.R_cam_world)
        ref, _ = cv2.projectPoints(p_world.reshape(-1, 1, 3), rvec, cam.t_cam_world, cam.K,
                                   cam.D)
        assert in_front.all()
        np.testing.assert_allclose(uv, ref.reshape(-1, 2), rtol=0, atol=1e-6)


def test_project_any_leading_shape(rng):
    cam = _random_camera(rng)
    p = cam.t_world_cam + cam.R_world_cam @ np.array([0.1, -0.2, 3.0]) + \
        rng.normal(scale=0.3, size=(7, 10, 4, 3))
    uv, in_front = cam.project(p)
    assert uv.shape == (7, 10, 4, 2) and in_front.shape == (7, 10, 4)
    uv_flat, _ = cam.project(p.reshape(-1, 3))
    np.testing.assert_allclose(uv.reshape(-1, 2), uv_flat, rtol=0, atol=0)


def test_points_behind_camera_are_not_visible(rng):
    cam = _random_camera(rng)
    p_cam = np.array([[0.0, 0.0, -1.0], [0.1, 0.1, 0.0], [0.0, 0.0, 1e-9], [0.2, 0.1, 2.0],
                      [np.nan, 0.0, 1.0]])
    uv, in_front = cam.project(p_cam @ cam.R_world_cam.T + cam.t_world_cam)
    np.testing.assert_array_equal(in_front, [False, False, False, True, False])
    assert np.isnan(uv[~in_front]).all()
    assert np.isfinite(uv[3]).all()


def test_principal_point_known_answer():
    k = [[500.0, 0.0, 320.0], [0.0, 510.0, 240.0], [0.0, 0.0, 1.0]]
    cam = Camera.look_at('c', k, [0.1, 0.01, 0.0, 0.0, 0.0], 640, 480, eye=(0, -5, 1),
                         target=(0, 0, 1))
    uv, _ = cam.project([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 0.0, 2.0]])
    np.testing.assert_allclose(uv[0], [320.0, 240.0], rtol=0, atol=1e-9)
    # 1 m right at 5 m depth: x = 0.2, r2 = 0.04, radial = 1 + 0.1 * 0.04 + 0.01 * 0.0016.
    assert uv[1, 0] == pytest.approx(320.0 + 500.0 * 0.2 * (1.0 + 0.004 + 0.000016), abs=1e-9)
    assert uv[2, 1] < 240.0  # world up is image up


def test_camera_info_round_trip(rng):
    for n_d in (5, 8):
        cam = _random_camera(rng, n_d)
        fields = cam.camera_info_fields()
        assert fields['distortion_model'] == ('plumb_bob' if n_d == 5 else 'rational_polynomial')
        assert len(fields['p']) == 12 and fields['r'] == [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
        position, orientation = cam.pose_fields()
        assert np.linalg.norm(orientation) == pytest.approx(1.0, abs=1e-12)
        back = Camera.from_camera_info('cam', fields['width'], fields['height'], fields['k'],
                                       fields['d'], position, orientation)
        np.testing.assert_allclose(back.K, cam.K, rtol=0, atol=1e-12)
        np.testing.assert_allclose(back.D, cam.D, rtol=0, atol=0)
        np.testing.assert_allclose(back.R_world_cam, cam.R_world_cam, rtol=0, atol=1e-12)
        np.testing.assert_allclose(back.t_world_cam, cam.t_world_cam, rtol=0, atol=0)
        assert (back.width, back.height) == (cam.width, cam.height)


def test_quaternion_round_trip_all_branches(rng):
    rotations = [_random_rotation(rng) for _ in range(50)]
    rotations += [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]),
                  np.diag([-1.0, -1.0, 1.0]), np.eye(3)]
    for r in rotations:
        q = matrix_to_quaternion(r)
        assert q[3] >= 0.0
        np.testing.assert_allclose(quaternion_to_matrix(q), r, rtol=0, atol=1e-12)


def test_near_unit_quaternion_is_normalised():
    cam = Camera.from_camera_info('c', 640, 480, [500, 0, 320, 0, 500, 240, 0, 0, 1], [],
                                  [0, 0, 0], [0.0, 0.0, 0.0, 1.0005])
    np.testing.assert_allclose(cam.R_world_cam, np.eye(3), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(cam.D, np.zeros(5))


def test_d_of_four_is_padded():
    cam = Camera('c', np.diag([500.0, 500.0, 1.0]), [0.1, 0.2, 0.3, 0.4], 10, 10, np.eye(3),
                 np.zeros(3))
    np.testing.assert_array_equal(cam.D, [0.1, 0.2, 0.3, 0.4, 0.0])


def test_scaled_matches_resized_geometry(rng):
    cam = _random_camera(rng)
    half = cam.scaled(0.5)
    assert (half.width, half.height) == (320, 240)
    p = cam.t_world_cam + cam.R_world_cam @ np.array([0.1, -0.2, 3.0]) + \
        rng.normal(scale=0.3, size=(20, 3))
    uv, _ = cam.project(p)
    uv_half, _ = half.project(p)
    np.testing.assert_allclose(uv_half, (uv + 0.5) * 0.5 - 0.5, rtol=0, atol=1e-9)
    assert cam.scaled(1.0) is cam
    with pytest.raises(CalibrationError):
        cam.scaled(0.0)
    with pytest.raises(CalibrationError):
        cam.scaled(1e-4)


GOOD = dict(name='c', K=np.diag([500.0, 500.0, 1.0]), D=np.zeros(5), width=640, height=480,
            R_world_cam=np.eye(3), t_world_cam=np.zeros(3))


@pytest.mark.parametrize('change, match', [
    (dict(K=np.diag([np.nan, 500.0, 1.0])), 'finite'),
    (dict(K=np.zeros((3, 3))), 'singular'),
    (dict(K=np.diag([0.0, 500.0, 1.0])), 'focal'),
    (dict(K=np.diag([500.0, -5.0, 1.0])), 'focal'),
    (dict(K=np.eye(2)), 'K must have 9'),
    (dict(K=[[500, 0, 1], [0, 500, 1], [0.5, 0, 1]]), 'upper triangular'),
    (dict(D=np.zeros(6)), 'D must hold'),
    (dict(D=np.zeros(3)), 'D must hold'),
    (dict(D=[0.0, np.inf, 0, 0, 0]), 'finite'),
    (dict(width=0), 'width'),
    (dict(height=-3), 'height'),
    (dict(width=2.5), 'width'),
    (dict(R_world_cam=2.0 * np.eye(3)), 'orthonormal'),
    (dict(R_world_cam=np.diag([1.0, 1.0, -1.0])), 'reflection'),
    (dict(R_world_cam=np.eye(4)), 'R_world_cam'),
    (dict(t_world_cam=np.zeros(4)), 't_world_cam'),
    (dict(name=''), 'name'),
])
def test_validation_errors(change, match):
    with pytest.raises(CalibrationError, match=match):
        Camera(**{**GOOD, **change})


@pytest.mark.parametrize('orientation', [[0, 0, 0, 0], [0, 0, 0, 2.0], [np.nan, 0, 0, 1],
                                         [0, 0, 1]])
def test_bad_quaternions_are_refused(orientation):
    with pytest.raises(CalibrationError):
        Camera.from_camera_info('c', 640, 480, [500, 0, 320, 0, 500, 240, 0, 0, 1], [],
                                [0, 0, 0], orientation)


def test_errors_share_the_base_class():
    with pytest.raises(HmmapfError):
        Camera(**{**GOOD, 'width': 0})
    cam = Camera(**GOOD)
    with pytest.raises(ConfigError):
        cam.project(np.zeros((4, 2)))
    with pytest.raises(AttributeError):
        cam.width = 3
    with pytest.raises(ValueError):
        cam.K[0, 0] = 1.0


def test_project_xyz_matches_project(rng):
    cam = _random_camera(rng, 8)
    p_cam = rng.normal(size=(50, 3)) + [0.0, 0.0, 2.0]
    p_cam[:5, 2] = -1.0
    uv, in_front = cam.project_camera_points(p_cam)
    u, v, front2 = cam.project_xyz(*np.ascontiguousarray(p_cam.T))
    np.testing.assert_array_equal(in_front, front2)
    np.testing.assert_array_equal(uv[:, 0], u)
    np.testing.assert_array_equal(uv[:, 1], v)
    uv1, f1 = cam.project_camera_points(p_cam[7])
    assert uv1.shape == (2,) and f1.shape == ()
    np.testing.assert_array_equal(uv1, uv[7])
