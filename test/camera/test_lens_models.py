"""The three lens models (plumb_bob, rational_polynomial, equidistant), binning and ROI.

Each model projects known points as OpenCV does (``cv2.projectPoints``,
``cv2.fisheye.projectPoints``) and its pixels back-project to rays through the points; the
camera of a cropped, binned image sees what cropping and binning the full image shows.
"""

import cv2
import numpy as np
import pytest

from hmmapf_ros.body import default_body_shape
from hmmapf_ros.camera import Camera, DISTORTION_MODELS, quaternion_to_matrix
from hmmapf_ros.errors import CalibrationError
from hmmapf_ros.render.cone_raster import rasterise_silhouette

# Typical coefficients of each model (a mild webcam lens, an RGB-D colour camera's rational
# fit, an OpenCV fisheye calibration).
LENSES = {
    'plumb_bob': [-0.21, 0.09, 0.0012, -0.0008, -0.018],
    'rational_polynomial': [0.42, -0.05, 0.0007, -0.0004, -0.002, 0.78, 0.02, -0.01],
    'equidistant': [-0.012, 0.031, -0.024, 0.006],
}
POSE = np.array([0.0, 0.0, 0.3, 0.1, -0.05, 0.95, 0.0, 0.3, 0.0, -0.5, 0.0, -0.2, 0.0, -0.2,
                 0.0, 0.0, 0.25, -1.466, 0.0, -0.4, 0.0, 0.0, 0.25, 1.466, 0.0, -0.3, 0.0,
                 0.0, 0.0, 0.0, 0.0])


def _rotation(rng):
    q = rng.normal(size=4)
    return quaternion_to_matrix(q / np.linalg.norm(q))


def _camera(rng, model, skew=0.0):
    fx = rng.uniform(300, 600)
    k = [[fx, skew * fx, rng.uniform(300, 340)],
         [0.0, fx * rng.uniform(0.97, 1.03), rng.uniform(220, 260)],
         [0.0, 0.0, 1.0]]
    d = np.array(LENSES[model]) * rng.uniform(0.7, 1.3, size=len(LENSES[model]))
    return Camera('cam', k, d, 640, 480, _rotation(rng), rng.uniform(-3, 3, size=3), model)


def _points(rng, camera, n, max_angle_deg):
    """World points at 0.5-10 m, up to max_angle_deg off the optical axis."""
    angle = np.radians(rng.uniform(0.0, max_angle_deg, n))
    azimuth = rng.uniform(0.0, 2.0 * np.pi, n)
    rays = np.column_stack([np.sin(angle) * np.cos(azimuth), np.sin(angle) * np.sin(azimuth),
                            np.cos(angle)])
    p_cam = rays * rng.uniform(0.5, 10.0, (n, 1))
    return p_cam @ camera.R_world_cam.T + camera.t_world_cam


def _opencv_projection(camera, points):
    rvec, _ = cv2.Rodrigues(camera.R_cam_world)
    tvec = camera.t_cam_world.reshape(3, 1)
    if camera.distortion_model == 'equidistant':
        uv, _ = cv2.fisheye.projectPoints(points.reshape(-1, 1, 3), rvec, tvec, camera.K,
                                          camera.D, alpha=camera.K[0, 1] / camera.fx)
    else:
        uv, _ = cv2.projectPoints(points.reshape(-1, 1, 3), rvec, tvec, camera.K, camera.D)
    return uv.reshape(-1, 2)


# Field of view each model is exercised over (the polynomial fits only hold within the lens's
# own field; a fisheye's holds to the edge of the image circle).
MAX_ANGLE_DEG = {'plumb_bob': 40.0, 'rational_polynomial': 55.0, 'equidistant': 85.0}


# (cv2.projectPoints has no skew; cv2.fisheye.projectPoints has, as alpha.)
@pytest.mark.parametrize('model, skew', [(model, 0.0) for model in DISTORTION_MODELS] +
                         [('equidistant', 0.002)])
def test_projection_agrees_with_opencv(rng, model, skew):
    for _ in range(5):
        camera = _camera(rng, model, skew)
        points = _points(rng, camera, 300, MAX_ANGLE_DEG[model])
        uv, in_front = camera.project(points)
        assert in_front.all()
        np.testing.assert_allclose(uv, _opencv_projection(camera, points), rtol=0, atol=1e-6)


@pytest.mark.parametrize('model', DISTORTION_MODELS)
def test_distortion_is_switched_on(rng, model):
    # The agreement above is not that of two undistorted projections.
    camera = _camera(rng, model)
    plain = Camera('cam', camera.K, [], 640, 480, camera.R_world_cam, camera.t_world_cam)
    points = _points(rng, camera, 100, MAX_ANGLE_DEG[model])
    shift = np.linalg.norm(camera.project(points)[0] - plain.project(points)[0], axis=1)
    assert shift.max() > 5.0                 # pixels


@pytest.mark.parametrize('model', DISTORTION_MODELS)
def test_projected_points_back_project_to_rays_through_them(rng, model):
    camera = _camera(rng, model)
    points = _points(rng, camera, 400, MAX_ANGLE_DEG[model])
    uv, in_front = camera.project(points)
    assert in_front.all()
    origins, directions = camera.pixel_rays(uv)
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0, rtol=0, atol=1e-12)
    offsets = points - origins
    along = np.einsum('ij,ij->i', offsets, directions)
    miss = np.linalg.norm(offsets - along[:, None] * directions, axis=1)
    assert np.all(along > 0)
    assert miss.max() < 1e-6                 # metres, at up to 10 m
    # And the rays project back onto the same pixels (OpenCV's iterative undistortion of the
    # rational model stops a few 1e-6 pixels short at the edge of the field).
    again, _ = camera.project(origins + 3.0 * directions)
    np.testing.assert_allclose(again, uv, rtol=0, atol=1e-5)


def test_fisheye_undistortion_agrees_with_opencv(rng):
    camera = _camera(rng, 'equidistant')
    uv = camera.project(_points(rng, camera, 300, 70.0))[0]
    ours = camera.undistort_pixels(uv)
    ref = cv2.fisheye.undistortPoints(
        uv.reshape(-1, 1, 2), camera.K, camera.D,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)).reshape(-1, 2)
    np.testing.assert_allclose(ours[:, :2] / ours[:, 2:], ref, rtol=0, atol=1e-7)


def test_fisheye_rays_beyond_90_degrees(rng):
    # A 200-degree fisheye: the image circle's rim holds rays from behind the image plane,
    # which the back-projection gives (the projection never reports them visible).
    camera = Camera('fish', [[180.0, 0.0, 320.0], [0.0, 180.0, 240.0], [0.0, 0.0, 1.0]],
                    [0.0, 0.0, 0.0, 0.0], 640, 480, np.eye(3), np.zeros(3), 'equidistant')
    theta = np.radians([0.0, 30.0, 89.0, 95.0, 100.0])
    uv = np.column_stack([320.0 + 180.0 * theta, np.full(5, 240.0)])
    rays = camera.undistort_pixels(uv)
    np.testing.assert_allclose(rays, np.column_stack(
        [np.sin(theta), np.zeros(5), np.cos(theta)]), rtol=0, atol=1e-12)
    assert not camera.project(rays[3:])[1].any()


def test_model_is_inferred_from_the_coefficients_unless_given():
    k = np.diag([400.0, 400.0, 1.0])
    args = (k, [0.1, 0.01, 0.001, 0.002], 64, 48, np.eye(3), np.zeros(3))
    plumb = Camera('a', *args)
    assert plumb.distortion_model == 'plumb_bob'
    np.testing.assert_array_equal(plumb.D, [0.1, 0.01, 0.001, 0.002, 0.0])
    fish = Camera('a', *args, 'equidistant')
    assert fish.distortion_model == 'equidistant' and fish.D.size == 4
    assert Camera('a', k, np.zeros(8), 64, 48, np.eye(3), np.zeros(3)).distortion_model == \
        'rational_polynomial'
    assert Camera('a', k, [], 64, 48, np.eye(3), np.zeros(3), 'equidistant').D.size == 4
    # The same coefficients mean different lenses.
    point = np.array([0.4, 0.3, 1.0])
    assert np.linalg.norm(plumb.project(point)[0] - fish.project(point)[0]) > 1.0


@pytest.mark.parametrize('model, d, match', [
    ('kannala_brandt', [0.0] * 4, "distortion model 'kannala_brandt' is not supported"),
    ('equidistant', [0.0] * 5, 'equidistant model must hold 0 or 4 coefficients, got 5'),
    ('rational_polynomial', [0.0] * 5, 'must hold 0 or 8 coefficients, got 5'),
    ('plumb_bob', [0.0] * 8, 'must hold 0 or 4 or 5 coefficients, got 8'),
    (None, [0.0] * 14, 'needs distortion_model'),
])
def test_unknown_models_and_wrong_counts_are_refused_by_name(model, d, match):
    with pytest.raises(CalibrationError, match=match):
        Camera('a', np.diag([400.0, 400.0, 1.0]), d, 64, 48, np.eye(3), np.zeros(3), model)


@pytest.mark.parametrize('model', DISTORTION_MODELS)
def test_derived_cameras_keep_the_model(rng, model):
    camera = _camera(rng, model)
    for derived in (camera.scaled(0.5), camera.binned_region(8, 4, 600, 400, 2, 2)):
        assert derived.distortion_model == model
        np.testing.assert_array_equal(derived.D, camera.D)
    fields = camera.camera_info_fields()
    assert fields['distortion_model'] == model and len(fields['d']) == len(LENSES[model])


@pytest.mark.parametrize('model', DISTORTION_MODELS)
@pytest.mark.parametrize('region', [(0, 0, 0, 0, 2, 2), (64, 32, 480, 400, 1, 1),
                                    (100, 40, 400, 360, 2, 4), (0, 0, 0, 0, 3, 1)])
def test_binned_region_maps_each_sensor_pixel_into_the_delivered_image(rng, model, region):
    full = _camera(rng, model)
    x0, y0, w, h, bx, by = region
    part = full.binned_region(x0, y0, w, h, bx, by)
    w, h = (w or full.width), (h or full.height)
    assert (part.width, part.height) == (w // bx, h // by)
    points = _points(rng, full, 300, MAX_ANGLE_DEG[model])
    uv_full, _ = full.project(points)
    uv_part, _ = part.project(points)
    # The delivered pixel u' covers sensor pixels x0 + bx u' + [0, bx): centre at
    # x0 + bx u' + (bx - 1) / 2.
    np.testing.assert_allclose(uv_full[:, 0], x0 + bx * uv_part[:, 0] + 0.5 * (bx - 1),
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(uv_full[:, 1], y0 + by * uv_part[:, 1] + 0.5 * (by - 1),
                               rtol=0, atol=1e-9)
    # Back-projection through the delivered image gives the sensor's rays.
    np.testing.assert_allclose(part.pixel_rays(uv_part)[1], full.pixel_rays(uv_full)[1],
                               rtol=0, atol=1e-9)


@pytest.mark.parametrize('model', DISTORTION_MODELS)
def test_rendered_image_cropped_and_binned_is_what_the_region_camera_renders(model):
    # Render and recover: the silhouette rendered at full resolution, cropped to the roi and
    # binned 2 x 2 (block mean), matches the one rendered through the region's camera.
    shape = default_body_shape()
    full = Camera.look_at('cam', [[420.0, 0.0, 330.0], [0.0, 425.0, 236.0], [0.0, 0.0, 1.0]],
                          LENSES[model], 640, 480, eye=(3.2, -1.0, 1.4), target=(0.2, 0.0, 0.9),
                          distortion_model=model)
    x0, y0, w, h, b = 150, 20, 360, 440, 2
    sensor = rasterise_silhouette(POSE, shape, full).astype(np.float64)
    crop = sensor[y0:y0 + h, x0:x0 + w]
    binned = crop.reshape(h // b, b, w // b, b).mean(axis=(1, 3))
    assert 0.02 < binned.mean() < 0.5        # the person is in view, not the whole view

    def difference(dx, dy):
        """Binned pixels by which the region camera moved (dx, dy) sees another silhouette."""
        moved = full.binned_region(x0 + dx, y0 + dy, w, h, b, b)
        direct = rasterise_silhouette(POSE, shape, moved).astype(np.float64)
        assert direct.shape == binned.shape == (h // b, w // b)
        return np.abs(direct - binned).sum()

    best = difference(0, 0)
    # Up to the rasteriser's edge pixels (thin limbs at half resolution) ...
    assert best < 0.12 * binned.sum()
    # ... and better than the region shifted by a sensor pixel or two either way.
    for dx, dy in [(-2, 0), (-1, 0), (1, 0), (2, 0), (0, -2), (0, -1), (0, 1), (0, 2)]:
        assert difference(dx, dy) > best


@pytest.mark.parametrize('region, match', [
    ((600, 0, 100, 100, 1, 1), 'reaches beyond the 640x480 sensor'),
    ((0, 0, 100, 0, 1, 1), 'both width and height > 0'),
    ((4, 0, 0, 0, 1, 1), 'must have zero offsets'),
    ((0, 0, 4, 4, 8, 1), 'leaves no pixel'),
    ((-1, 0, 4, 4, 1, 1), r'roi.x_offset must be an integer >= 0'),
    ((0, 0, 4, 4, 1.5, 1), 'binning_x must be an integer'),
])
def test_impossible_regions_are_refused_by_name(rng, region, match):
    with pytest.raises(CalibrationError, match=match):
        _camera(rng, 'plumb_bob').binned_region(*region)


def test_no_region_and_no_binning_is_the_same_camera(rng):
    camera = _camera(rng, 'equidistant')
    assert camera.binned_region() is camera
    assert camera.binned_region(0, 0, 640, 480, 0, 0) is camera
