"""Camera rigs: the shipped YAML files, the round trip through rig_to_dict, and bad input."""

import numpy as np
import pytest

from hmmapf_ros.errors import CalibrationError, ConfigError
from hmmapf_ros.camera.rig import config_dir, load_rig, rig_from_dict, rig_to_dict


@pytest.mark.parametrize('name, n', [('rig_4cam.yaml', 4), ('rig_2cam.yaml', 2),
                                     ('rig_1cam.yaml', 1)])
def test_shipped_rigs_look_at_the_capture_area(name, n):
    rig = load_rig(config_dir() / name)
    assert len(rig.cameras) == n and rig.fps == 60.0
    assert rig.names == tuple(f'cam{i}' for i in range(n))
    for cam in rig.cameras:
        assert (cam.width, cam.height) == (640, 480)
        assert 2.0 <= cam.t_world_cam[2] <= 2.5
        # The area's centre at 0.9 m projects onto the principal point (look_at target).
        uv, in_front = cam.project(np.array([0.0, 0.0, 0.9]))
        assert in_front
        np.testing.assert_allclose(uv, [cam.cx, cam.cy], atol=1e-6)
        # A walk through the area's centre (a 1.2 m x 4.8 m strip, floor to head height: the
        # longest shipped trial, 39_01, walks 4.7 m) stays in view of every camera.
        corners = np.array([[x, y, z] for x in (-0.6, 0.6) for y in (-2.4, 2.4)
                            for z in (0.0, 1.8)])
        uv, in_front = cam.project(corners)
        assert np.all(in_front)
        assert np.all((uv[:, 0] >= 0) & (uv[:, 0] < 640) & (uv[:, 1] >= 0) & (uv[:, 1] < 480))


def test_default_rig_is_the_4_camera_rig():
    assert load_rig().names == ('cam0', 'cam1', 'cam2', 'cam3')


def test_rig_round_trip_keeps_the_projection(rng):
    rig = load_rig()
    again = rig_from_dict(rig_to_dict(rig))
    points = rng.uniform([-2, -2, 0], [2, 2, 2], size=(50, 3))
    for a, b in zip(rig.cameras, again.cameras):
        np.testing.assert_allclose(b.project(points)[0], a.project(points)[0], atol=1e-6)
        np.testing.assert_array_equal(a.D, b.D)


def _minimal():
    return {'format': 'hmmapf_ros/camera_rig', 'version': 1,
            'cameras': [{'name': 'c', 'size': [64, 48], 'fx': 50, 'fy': 50, 'cx': 31.5,
                         'cy': 23.5, 'position': [3, 0, 2], 'look_at': [0, 0, 1]}]}


def test_quaternion_pose_equals_look_at():
    data = _minimal()
    cam = rig_from_dict(data).cameras[0]
    entry = data['cameras'][0]
    del entry['look_at']
    entry['orientation_xyzw'] = cam.pose_fields()[1].tolist()
    np.testing.assert_allclose(rig_from_dict(data).cameras[0].R_world_cam, cam.R_world_cam,
                               atol=1e-12)


@pytest.mark.parametrize('mutate, error', [
    (lambda d: d.update(format='other'), ConfigError),
    (lambda d: d.update(version=2), ConfigError),
    (lambda d: d.update(cameras=[]), ConfigError),
    (lambda d: d['cameras'][0].pop('fx'), ConfigError),
    (lambda d: d['cameras'][0].update(orientation_xyzw=[0, 0, 0, 1]), ConfigError),
    (lambda d: d['cameras'][0].pop('look_at'), ConfigError),
    (lambda d: d['cameras'][0].update(colour='red'), ConfigError),
    (lambda d: d['cameras'][0].update(fx=-5), CalibrationError),
    (lambda d: d['cameras'][0].update(D=[0.1, 0.2, 0.3]), CalibrationError),
    (lambda d: d['cameras'].append(dict(d['cameras'][0])), ConfigError),
    (lambda d: d.update(fps=0), ConfigError),
])
def test_bad_rigs_are_refused(mutate, error):
    data = _minimal()
    mutate(data)
    with pytest.raises(error):
        rig_from_dict(data)


@pytest.mark.parametrize('name', ['../../evil', '/cam0', 'cam/0', 'rig//left', 'rig/left/',
                                  '0cam', 'cam 0', 'cam__0', '_cam'])
def test_a_camera_name_that_is_not_a_relative_ros_name_is_refused(name):
    """The name becomes <name>/image_raw, <name>_optical and file names."""
    data = _minimal()
    data['cameras'][0]['name'] = name
    with pytest.raises(ConfigError, match='is not a relative ROS name'):
        rig_from_dict(data)
    data['cameras'][0]['name'] = 'rig/left_2'            # a namespace of its own is fine
    assert rig_from_dict(data).names == ('rig/left_2',)


@pytest.mark.parametrize('size', [[1_000_000, 480], [640, 16385], [640.5, 480], [0, 480]])
def test_an_absurd_image_size_is_refused_before_anything_is_allocated(size):
    data = _minimal()
    data['cameras'][0]['size'] = size
    with pytest.raises(ConfigError, match=r'size must be two whole numbers of pixels in 1 \.\. '
                                          r'16384'):
        rig_from_dict(data)
    data['cameras'][0]['size'] = [16384, 16384]
    assert rig_from_dict(data).cameras[0].width == 16384


def test_scaling_a_rig_beyond_the_largest_image_is_refused():
    rig = rig_from_dict(_minimal())
    with pytest.raises(CalibrationError, match=r'width must be 1 \.\. 16384 pixels'):
        rig.scaled(1000.0)


def test_missing_rig_file_is_refused(tmp_path):
    with pytest.raises(ConfigError, match='does not exist'):
        load_rig(tmp_path / 'none.yaml')
    (tmp_path / 'bad.yaml').write_text('cameras: [')
    with pytest.raises(ConfigError, match='YAML'):
        load_rig(tmp_path / 'bad.yaml')


@pytest.mark.parametrize('model', ['plumb_bob', 'rational_polynomial', 'equidistant'])
def test_rig_files_hold_every_lens_model(rng, model):
    from hmmapf_ros.camera.rig import TYPICAL_LENSES
    rig = load_rig().with_lens(model)
    data = rig_to_dict(rig)
    assert {cam['distortion_model'] for cam in data['cameras']} == {model}
    again = rig_from_dict(data)
    points = rng.uniform([-2, -2, 0], [2, 2, 2], size=(50, 3))
    for a, b in zip(rig.cameras, again.cameras):
        assert b.distortion_model == model
        np.testing.assert_array_equal(b.D, TYPICAL_LENSES[model])
        np.testing.assert_allclose(b.project(points)[0], a.project(points)[0], atol=1e-9)
    # The same four coefficients written without the model are a plumb_bob lens.
    data = _minimal()
    data['cameras'][0]['D'] = list(TYPICAL_LENSES['equidistant'])
    assert rig_from_dict(data).cameras[0].distortion_model == 'plumb_bob'
    data['defaults'] = {'distortion_model': 'equidistant'}
    assert rig_from_dict(data).cameras[0].distortion_model == 'equidistant'


@pytest.mark.parametrize('model, d, match', [
    ('fisheye', [0.0] * 4, "distortion model 'fisheye' is not supported"),
    ('equidistant', [0.0] * 5, 'equidistant model must hold 0 or 4'),
    (3, [0.0] * 4, 'distortion_model must be a string'),
])
def test_bad_lens_models_in_rig_files_are_refused(model, d, match):
    data = _minimal()
    data['cameras'][0].update(distortion_model=model, D=d)
    with pytest.raises((CalibrationError, ConfigError), match=match):
        rig_from_dict(data)
    with pytest.raises(ConfigError, match='lens must be one of'):
        load_rig().with_lens('fisheye')
