"""Tests of the weighting function (Eqs. 8, 9): render-and-recover, loop agreement, rejections."""

import cv2
import numpy as np
import pytest

from hmmapf_ros.body import default_body_shape, DOF_NAMES, forward_kinematics, JointLimits, \
    self_intersecting
from hmmapf_ros.camera import Camera
from hmmapf_ros.errors import ConfigError, EvidenceError
from hmmapf_ros.evidence import CameraEvidence, edge_map, EvidenceExtractor, EvidenceSettings
from hmmapf_ros.likelihood import cone_quads, foreground_ratio_factor, log_weights, \
    log_weights_loop, weighting_terms, WeightingSettings
from hmmapf_ros.render.cone_raster import draw_cone_outlines, rasterise_silhouette, \
    render_cone_image

SHAPE = default_body_shape()
# A mid-stride pose: legs apart, knees and elbows bent, arms away from the torso, turned 0.3 rad.
POSE = np.array([0.0, 0.0, 0.3, 0.1, -0.05, 0.95, 0.0, 0.3, 0.0, -0.5, 0.0, -0.2, 0.0, -0.2,
                 0.0, 0.0, 0.25, -1.4660765716752369, 0.0, -0.4, 0.0, 0.0, 0.25,
                 1.4660765716752369, 0.0, -0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
WIDTH, HEIGHT = 320, 240


def _cameras():
    k = [[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]]
    d = [0.03, -0.01, 0.0005, -0.0005, 0.0]
    return [Camera.look_at('front', k, d, WIDTH, HEIGHT, eye=(3.0, 0.8, 1.3),
                           target=(0.1, -0.05, 0.9)),
            Camera.look_at('side', k, d, WIDTH, HEIGHT, eye=(-0.8, 3.0, 1.2),
                           target=(0.1, -0.05, 0.9))]


def _background(rng):
    # A nearly grey texture: the model's saturated colours never match it, so the silhouettes
    # are the rendered ones up to MOG2 noise and clean-up.
    grey = cv2.resize(rng.uniform(50, 210, (HEIGHT // 16, WIDTH // 16)), (WIDTH, HEIGHT),
                      interpolation=cv2.INTER_CUBIC)
    tint = rng.uniform(-8, 8, size=3)
    return np.clip(grey[:, :, None] + tint, 0, 255)


def _noisy(rng, image, sigma=3.0):
    noise = rng.standard_normal(image.shape, dtype=np.float32) * np.float32(sigma)
    return np.clip(image + noise, 0, 255).astype(np.uint8)


def _scene(rng, pose=POSE):
    """Render the cone model at ``pose`` for two cameras; evidence by MOG2 and edge maps."""
    cameras = _cameras()
    extractor = EvidenceExtractor(cameras, EvidenceSettings(min_blob_area_px=30))
    evidence = []
    for cam in cameras:
        background = _background(rng)
        extractor.learn_background(cam.name, (_noisy(rng, background) for _ in range(15)),
                                   'bgr8')
        frame = render_cone_image(pose, SHAPE, cam, background.astype(np.uint8))
        evidence.append(extractor.extract(cam.name, _noisy(rng, frame.astype(np.float64)),
                                          'bgr8'))
    return evidence


@pytest.fixture
def scene(rng):
    return _scene(rng)


def test_scene_silhouettes_match_the_model(scene):
    for ev in scene:
        truth = rasterise_silhouette(POSE, SHAPE, ev.camera).astype(bool)
        sil = ev.silhouette > 0.5
        iou = np.logical_and(sil, truth).sum() / np.logical_or(sil, truth).sum()
        assert iou > 0.9
        assert truth.sum() > 2000  # the person is a few thousand pixels tall and wide


def test_true_pose_beats_perturbed_poses(scene, rng):
    perturbed = POSE + rng.normal(size=(60, 31)) * np.where(np.isin(np.arange(31), [3, 4, 5]),
                                                             0.04, 0.12)
    lw = log_weights(np.vstack([POSE, perturbed]), SHAPE, scene)
    assert np.isfinite(lw[0]) and lw[0] > -0.25
    others = lw[1:][np.isfinite(lw[1:])]
    assert others.size > 30
    assert lw[0] > others.max()


# (dof, direction, step, points): the ranges stop before the moved limb reaches another part
# of the silhouette (the left thigh swung back meets the right leg after about 0.2 rad).
MONOTONE_SWEEPS = [
    ('lknee_ry', 1.0, 0.05, 5), ('lknee_ry', -1.0, 0.05, 6),
    ('rshoulder_rx', 1.0, 0.05, 6), ('rshoulder_rx', -1.0, 0.05, 5),
    ('lhip_ry', 1.0, 0.05, 5), ('lhip_ry', -1.0, 0.05, 4),
    ('pelvis_tx', 1.0, 0.02, 8), ('pelvis_tx', -1.0, 0.02, 8),
    ('pelvis_ty', 1.0, 0.02, 5), ('pelvis_ty', -1.0, 0.02, 5),
    ('pelvis_tz', 1.0, 0.02, 8), ('pelvis_tz', -1.0, 0.02, 8),
]


@pytest.mark.parametrize('dof, direction, step, n_steps', MONOTONE_SWEEPS)
def test_weight_degrades_monotonically(scene, dof, direction, step, n_steps):
    """Moving one joint away from the truth lowers the weight at every step, over a range in
    which the moved limb still overlaps its image (farther away the error saturates). The edge
    term samples occluded outlines too (as the reference does), so rotations about the vertical
    can have their peak a few hundredths of a radian off; they are not used here."""
    i = DOF_NAMES.index(dof)
    poses = np.repeat(POSE[None], n_steps, axis=0)
    poses[:, i] += direction * step * np.arange(n_steps)
    settings = WeightingSettings(reject_self_intersection=False)
    lw = log_weights(poses, SHAPE, scene, settings)
    assert np.all(np.diff(lw) < 0), lw


def test_silhouette_only_and_bilinear_also_peak_at_truth(scene, rng):
    perturbed = POSE + rng.normal(scale=0.1, size=(30, 31))
    poses = np.vstack([POSE, perturbed])
    for settings in (WeightingSettings(use_edges=False),
                     WeightingSettings(interpolation='bilinear'),
                     WeightingSettings(n_axial=4, n_across=2, n_edge=5)):
        lw = log_weights(poses, SHAPE, scene, settings)
        assert lw[0] >= np.max(lw[1:][np.isfinite(lw[1:])])


def test_eq9_known_answers():
    assert foreground_ratio_factor(0.1, 0.05, 2.0) == pytest.approx(0.25)
    assert foreground_ratio_factor(0.05, 0.1, 1.0) == pytest.approx(0.5)
    assert foreground_ratio_factor(0.1, 0.1, 5.0) == pytest.approx(1.0)
    assert foreground_ratio_factor(0.0, 0.0, 5.0) == pytest.approx(1.0)
    assert foreground_ratio_factor(0.1, 0.0, 5.0) == pytest.approx(0.0)
    np.testing.assert_array_equal(foreground_ratio_factor(0.1, np.array([0.0, 0.3]), 0.0),
                                  [1.0, 1.0])


def test_gamma_penalises_a_shrunken_model(scene):
    """The monocular 'sit back' problem: a thinner model inside the silhouette scores as well as
    the true one without W; Eq. 9's W falls as its projected area falls."""
    mono = [scene[0]]
    factors = (1.0, 0.8, 0.6, 0.4)
    thin = [SHAPE.__class__(SHAPE.lengths_m, SHAPE.radii_m * f, SHAPE.scales) for f in factors]
    results = {}
    for mode in ('divide', 'multiply'):
        for gamma in (0.0, 5.0):
            settings = WeightingSettings(use_edges=False, gamma=gamma, ratio_mode=mode,
                                         follow_camera_count=False)
            results[mode, gamma] = [weighting_terms(POSE, shape, mono, settings)
                                    for shape in thin]
    g_x = [t.g_x[0, 0] for t in results['divide', 5.0]]
    w = [t.W[0, 0] for t in results['divide', 5.0]]
    assert np.all(np.diff(g_x) < 0) and np.all(np.diff(w) < 0), (g_x, w)
    assert g_x[-1] < 0.6 * g_x[0]
    assert all(t.W[0, 0] == 1.0 for t in results['divide', 0.0])
    # Thin models lie inside the silhouette: no silhouette error, so without W (and with Eq. 8's
    # division by W, which cannot scale an error of 0) they weigh as much as the true one.
    lw0 = [t.log_weights[0] for t in results['divide', 0.0]]
    np.testing.assert_allclose(lw0, 0.0, rtol=0, atol=1e-12)
    lw_div = [t.log_weights[0] for t in results['divide', 5.0]]
    np.testing.assert_allclose(lw_div, 0.0, rtol=0, atol=1e-12)
    # w = W exp(-e) penalises them, the more so the thinner.
    lw_mul = [t.log_weights[0] for t in results['multiply', 5.0]]
    assert np.all(np.diff(lw_mul) < 0)
    np.testing.assert_allclose(lw_mul, np.log(w), rtol=0, atol=1e-12)


def test_gamma_penalises_sitting_back(scene):
    """Moving the model away from the camera along the line of sight shrinks its image inside
    the silhouette; with gamma = 5 its weight drops faster than with gamma = 0."""
    ev = scene[0]
    sight = POSE[3:6] - ev.camera.t_world_cam
    sight /= np.linalg.norm(sight)
    poses = np.repeat(POSE[None], 5, axis=0)
    poses[:, 3:6] += np.arange(5)[:, None] * 0.25 * sight
    plain = log_weights(poses, SHAPE, [ev], WeightingSettings(use_edges=False,
                                                              follow_camera_count=False))
    sized = log_weights(poses, SHAPE, [ev], WeightingSettings(use_edges=False, gamma=5.0,
                                                              follow_camera_count=False))
    assert np.all(np.diff(sized) < 0)
    assert np.all(sized[1:] - sized[0] < 2.0 * (plain[1:] - plain[0]))


def test_g_x_estimates_against_the_rasterised_silhouette(scene):
    for ev in scene:
        truth = rasterise_silhouette(POSE, SHAPE, ev.camera).mean()
        area = weighting_terms(POSE, SHAPE, [ev], WeightingSettings(gamma=1.0)).g_x[0, 0]
        union = weighting_terms(POSE, SHAPE, [ev], WeightingSettings(
            gamma=1.0, g_x_method='union', n_axial=16, n_across=8)).g_x[0, 0]
        assert area >= union
        assert union == pytest.approx(truth, rel=0.1)
        assert area == pytest.approx(truth, rel=0.5)


def test_rejected_poses_get_minus_infinity(scene):
    limits = JointLimits(lower=POSE - 0.2, upper=POSE + 0.2)
    outside = POSE.copy()
    outside[9] -= 0.5
    crossing = POSE.copy()
    crossing[16] = -1.0     # the left arm swung into the torso
    assert self_intersecting(forward_kinematics(crossing, SHAPE), SHAPE)[0]
    nan_pose = POSE.copy()
    nan_pose[7] = np.nan
    inf_pose = POSE.copy()
    inf_pose[3] = np.inf
    poses = np.vstack([POSE, outside, crossing, nan_pose, inf_pose])
    lw = log_weights(poses, SHAPE, scene, limits=limits)
    assert np.isfinite(lw[0])
    assert np.all(lw[1:] == -np.inf)
    # Limits are ignored when switched off or not given; self-intersection check likewise.
    lw2 = log_weights(poses, SHAPE, scene, WeightingSettings(use_limits=False), limits=limits)
    assert np.isfinite(lw2[1]) and lw2[2] == -np.inf
    lw3 = log_weights(poses, SHAPE, scene, WeightingSettings(reject_self_intersection=False))
    assert np.all(np.isfinite(lw3[:3])) and np.all(lw3[3:] == -np.inf)


def test_no_nan_for_poses_out_of_view_or_behind(scene):
    poses = np.repeat(POSE[None], 4, axis=0)
    poses[1, 3] = 40.0          # far outside both images
    poses[2, 3:6] = scene[0].camera.t_world_cam + [0.0, 0.0, -0.3]   # straddling camera 0
    poses[3, 3:6] = scene[0].camera.t_world_cam - 2.0 * scene[0].camera.R_world_cam[:, 2]
    for settings in (WeightingSettings(), WeightingSettings(gamma=3.0, use_edges=False),
                     WeightingSettings(gamma=3.0, g_x_method='union'),
                     WeightingSettings(interpolation='bilinear')):
        lw = log_weights(poses, SHAPE, scene, settings)
        assert not np.any(np.isnan(lw))
        assert np.isfinite(lw[0])
        assert np.all(lw[1:] < lw[0])
    # Wholly outside every image: every sample costs 1 in both terms.
    lw = log_weights(poses[1], SHAPE, scene)
    assert lw[0] == pytest.approx(-2.0)


SETTINGS_VARIANTS = [
    WeightingSettings(),
    WeightingSettings(interpolation='bilinear'),
    WeightingSettings(gamma=3.0, use_edges=False),
    WeightingSettings(gamma=2.0, g_x_method='union', n_axial=5, n_across=3, n_edge=4),
    WeightingSettings(gamma=2.0, interpolation='bilinear', reject_self_intersection=False),
    WeightingSettings(gamma=4.0, ratio_mode='multiply', use_limits=False),
]


@pytest.mark.parametrize('backend', ['numpy', 'native'])
@pytest.mark.parametrize('settings', SETTINGS_VARIANTS)
def test_vectorised_equals_loop(scene, rng, settings, backend):
    poses = POSE + rng.normal(scale=0.08, size=(12, 31))
    poses[0] = POSE
    poses[1, 3] = 1.8            # partly out of the front image
    poses[2, 9] = np.nan
    poses[3, 3:6] = scene[0].camera.t_world_cam + [0.0, 0.0, -0.3]
    limits = JointLimits(lower=POSE - 0.3, upper=POSE + 0.3)
    fast = log_weights(poses, SHAPE, scene, settings, limits=limits, backend=backend)
    slow = log_weights_loop(poses, SHAPE, scene, settings, limits=limits)
    np.testing.assert_array_equal(np.isfinite(fast), np.isfinite(slow))
    assert np.isfinite(fast).sum() >= 4
    ok = np.isfinite(fast)
    np.testing.assert_allclose(fast[ok], slow[ok], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(fast[~ok], slow[~ok])


def test_single_pose_and_terms_shapes(scene):
    t = weighting_terms(POSE, SHAPE, scene, WeightingSettings(gamma=1.0))
    assert t.log_weights.shape == (1,)
    assert t.silhouette_error.shape == (1, 2) and t.edge_error.shape == (1, 2)
    assert t.g_x.shape == (1, 2) and t.g_z.shape == (2,) and t.W.shape == (1, 2)
    expected = -np.mean((t.silhouette_error + t.edge_error) / t.W, axis=1)
    np.testing.assert_allclose(t.log_weights, expected, rtol=0, atol=1e-15)


def test_cone_quads_corners_are_the_cone_outline(scene):
    """The quad's corners lie on the cones' end circles: their distance from the projected
    axis end matches the cone radius projected at that depth (circular cones)."""
    cam = scene[0].camera
    geometry = forward_kinematics(POSE, SHAPE)
    quads, visible = cone_quads(geometry, SHAPE, cam)
    assert visible.all() and quads.shape == (1, 10, 4, 2)
    assert np.all((quads[..., 0] > 0) & (quads[..., 0] < WIDTH))
    # Left calf (circular): proximal corners straddle the projected knee.
    knee_uv, _ = cam.project(geometry.t_world_part[0, 2])
    np.testing.assert_allclose(0.5 * (quads[0, 2, 0] + quads[0, 2, 3]), knee_uv, rtol=0,
                               atol=0.5)


def test_input_validation(scene):
    with pytest.raises(ConfigError):
        log_weights(np.zeros((3, 30)), SHAPE, scene)
    with pytest.raises(EvidenceError):
        log_weights(POSE, SHAPE, [])
    with pytest.raises(EvidenceError):
        log_weights(POSE, SHAPE, [np.zeros((HEIGHT, WIDTH), np.float32)])
    with pytest.raises(ConfigError):
        log_weights(POSE, SHAPE, scene, settings={'gamma': 1.0})
    with pytest.raises(ConfigError):
        log_weights(POSE, SHAPE, scene, limits=(0, 1))


@pytest.mark.parametrize('change', [dict(n_axial=0), dict(n_across=1.5), dict(n_edge=1),
                                    dict(gamma=-1.0), dict(gamma=float('inf')),
                                    dict(interpolation='cubic'), dict(g_x_method='raster'),
                                    dict(ratio_mode='add'),
                                    dict(use_edges='yes')])
def test_settings_validation(change):
    with pytest.raises(ConfigError):
        WeightingSettings(**change)


def test_rasteriser_covers_the_markers():
    cam = _cameras()[0]
    mask = rasterise_silhouette(POSE, SHAPE, cam)
    image = render_cone_image(POSE, SHAPE, cam)
    assert mask.dtype == np.uint8 and set(np.unique(mask)) == {0, 1}
    np.testing.assert_array_equal(image.any(axis=2), mask.astype(bool))
    geometry = forward_kinematics(POSE, SHAPE)
    mid = geometry.t_world_part[0] + 0.5 * SHAPE.cone_axis_lengths_m[:, None] * \
        geometry.R_world_part[0, :, :, 2]
    uv, in_front = cam.project(mid)     # the cones' axis mid-points lie inside their quads
    assert in_front.all()
    px = np.round(uv).astype(int)
    assert mask[px[:, 1], px[:, 0]].all()
    # Edge evidence from the rendered image marks the silhouette outline.
    edges = edge_map(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY))
    outline = cv2.morphologyEx(mask, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)).astype(bool)
    assert edges[outline].mean() > 0.8
    ev = CameraEvidence(cam, mask.astype(np.float32), edges)
    assert log_weights(POSE, SHAPE, [ev])[0] > -0.2
    # Outlines are drawn on the silhouette's border.
    overlay = draw_cone_outlines(np.zeros_like(image), POSE, SHAPE, cam)
    drawn = overlay[:, :, 1] > 0
    assert drawn.sum() > 200 and drawn[outline].mean() > 0.5
    with pytest.raises(ConfigError):
        render_cone_image(POSE, SHAPE, cam, colours=[(0, 0, 0)] * 3)
    with pytest.raises(ConfigError):
        rasterise_silhouette(np.full(31, np.nan), SHAPE, cam)


@pytest.mark.parametrize('backend', ['numpy', 'native'])
def test_empty_and_absurd_poses(scene, backend):
    for settings in (WeightingSettings(), WeightingSettings(gamma=2.0, g_x_method='union'),
                     WeightingSettings(interpolation='bilinear', gamma=1.0)):
        assert log_weights(np.zeros((0, 31)), SHAPE, scene, settings,
                           backend=backend).shape == (0,)
        far = np.repeat(POSE[None], 3, axis=0)
        far[1, 3] = 1e300
        far[2, 28] = 1e300          # a huge but finite angle is still a pose
        lw = log_weights(far, SHAPE, scene, settings, backend=backend)
        assert np.isfinite(lw[0]) and lw[1] == -np.inf and not np.isnan(lw[2])
        np.testing.assert_allclose(lw, log_weights_loop(far, SHAPE, scene, settings), rtol=0,
                                   atol=1e-9)


@pytest.mark.parametrize('backend', ['numpy', 'native'])
def test_vectorised_equals_loop_all_in_image(scene, rng, backend):
    """The same agreement when every sample is in the image (the lookup skips clipping)."""
    poses = POSE + rng.normal(scale=0.03, size=(8, 31))
    for settings in (WeightingSettings(reject_self_intersection=False),
                     WeightingSettings(gamma=2.0, reject_self_intersection=False)):
        fast = log_weights(poses, SHAPE, scene, settings, backend=backend)
        slow = log_weights_loop(poses, SHAPE, scene, settings)
        assert np.all(np.isfinite(fast))
        np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-9)


def test_the_prepared_maps_are_padded_known_answers_made_once_per_evidence():
    from hmmapf_ros.likelihood import padded_cost, padded_map, prepare_evidence
    cam = Camera.look_at('c', [[50.0, 0, 8.0], [0, 50.0, 6.0], [0, 0, 1]], np.zeros(5), 16, 12,
                         eye=[3.0, 0.0, 1.0], target=[0.0, 0.0, 1.0])
    silhouette = np.zeros((12, 16), np.float32)
    silhouette[2:5, 3:7] = 0.5
    ev = CameraEvidence(cam, silhouette, np.ones((12, 16), np.float32))
    padded = padded_map(ev, 'silhouette')
    assert padded.shape == (14, 18) and padded.dtype == np.uint8
    # 0.5 is level 127.5, rounded to even: 128, i.e. V = 128 / 255
    assert padded[0].sum() == 0 and padded[3, 4] == 128 and not padded.flags.writeable
    cost = padded_cost(ev, 'silhouette')
    assert cost.dtype == np.float64 and cost[0, 0] == 1.0 and cost[3, 4] == (127 / 255) ** 2
    assert cost[1, 1] == 1.0 and padded_cost(ev, 'edges')[5, 5] == 0.0
    assert padded_map(ev, 'silhouette') is padded             # made once, kept with ev
    assert prepare_evidence(ev, 'numpy') is ev and padded_cost(ev, 'silhouette') is cost
    other = CameraEvidence(cam, silhouette, np.ones((12, 16), np.float32))
    assert padded_map(other, 'silhouette') is not padded


def test_maps_are_read_at_256_levels():
    from hmmapf_ros.likelihood.prepared import COST_OF_LEVEL, levels, VALUE_OF_LEVEL
    v = np.array([-0.5, 0.0, 0.5 / 255, 1.5 / 255, 0.3, 0.999, 1.0, 7.0, np.float32(0.7)])
    np.testing.assert_array_equal(levels(v), [0, 0, 0, 2, 76, 255, 255, 255, 178])
    assert levels(v).dtype == np.uint8
    grid = np.linspace(0.0, 1.0, 10001)
    assert np.abs(VALUE_OF_LEVEL[levels(grid)] - grid).max() <= 0.5 / 255 + 1e-15
    np.testing.assert_array_equal(COST_OF_LEVEL, (1.0 - np.arange(256) / 255.0) ** 2)
    assert VALUE_OF_LEVEL[0] == 0.0 and VALUE_OF_LEVEL[255] == 1.0 and COST_OF_LEVEL[0] == 1.0


def test_one_camera_is_weighed_with_the_monocular_settings_unless_told_otherwise():
    """Sec. 6.1: silhouettes and W (gamma = 5) with one camera, silhouettes and edges with two."""
    settings = WeightingSettings()
    mono = settings.for_cameras(1)
    assert (mono.use_edges, mono.gamma) == (False, 5.0)
    assert settings.for_cameras(2) is settings and settings.for_cameras(3) is settings
    fixed = WeightingSettings(follow_camera_count=False)
    assert fixed.for_cameras(1) is fixed
    tuned = WeightingSettings(monocular_gamma=2.0, monocular_use_edges=True).for_cameras(1)
    assert (tuned.use_edges, tuned.gamma) == (True, 2.0)
    with pytest.raises(ConfigError):
        WeightingSettings(monocular_gamma=-1.0)


def test_the_weighting_function_follows_the_number_of_cameras_it_is_given(scene):
    one = [scene[0]]
    follow = weighting_terms(POSE, SHAPE, one, WeightingSettings())
    explicit = weighting_terms(POSE, SHAPE, one, WeightingSettings(
        use_edges=False, gamma=5.0, follow_camera_count=False))
    np.testing.assert_array_equal(follow.log_weights, explicit.log_weights)
    assert np.isfinite(follow.g_x).all()
    two = weighting_terms(POSE, SHAPE, scene[:2], WeightingSettings())
    assert np.isnan(two.g_x).all()         # gamma = 0: g_x is not computed
