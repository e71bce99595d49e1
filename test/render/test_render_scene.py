"""The ray-cast renderer: intersections against brute force, depth order, the empty room."""

import numpy as np
import pytest

from hmmapf_ros.camera import Camera
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.render.person import PersonAppearance, PersonSolids
from hmmapf_ros.render.scene import (
    intersect_ellipsoid, intersect_round_cone, pixel_rays, SceneRenderer, SceneSettings,
)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _first_inside_brute_force(origin, rays, inside, t_min=1.0, t_max=5.0, step=1e-3):
    """Smallest sampled t at which ``inside(points)`` holds, inf if never (plain march)."""
    ts = np.arange(t_min, t_max, step)
    result = np.full(rays.shape[0], np.inf)
    for i, ray in enumerate(rays):
        hits = np.flatnonzero(inside(origin + ts[:, None] * ray))
        if hits.size:
            result[i] = ts[hits[0]]
    return result


def _inside_round_cone(a, b, ra, rb):
    s = np.linspace(0.0, 1.0, 201)
    centres = a + s[:, None] * (b - a)
    radii = ra + s * (rb - ra)

    def inside(points):
        d = np.linalg.norm(points[:, None, :] - centres[None], axis=-1) - radii[None]
        return np.min(d, axis=1) <= 0.0
    return inside


@pytest.mark.parametrize('ra, rb', [(0.12, 0.05), (0.05, 0.12), (0.08, 0.08)])
def test_round_cone_intersection_matches_a_ray_march(rng, ra, rb):
    origin = np.array([0.1, -0.2, 0.05])
    a = np.array([0.0, 0.0, 2.0])
    b = np.array([0.25, 0.1, 2.35])
    # Rays towards random points around the solid, so hits and misses both occur.
    targets = a + rng.uniform(-0.2, 0.2, size=(40, 3)) + rng.uniform(0, 1, (40, 1)) * (b - a)
    rays = _unit(targets - origin).astype(np.float32)
    t, normal = intersect_round_cone(origin, rays, a, b, ra, rb)
    expected = _first_inside_brute_force(origin, rays.astype(np.float64),
                                         _inside_round_cone(a, b, ra, rb))
    hit = np.isfinite(expected)
    assert 8 < hit.sum() < 40
    np.testing.assert_array_equal(t < 1e29, hit)
    np.testing.assert_allclose(t[hit], expected[hit], atol=2e-3)
    # The normal is a unit vector pointing back against the ray (front faces only).
    np.testing.assert_allclose(np.linalg.norm(normal[hit], axis=1), 1.0, atol=1e-4)
    assert np.all(np.sum(normal[hit] * rays[hit], axis=1) < 1e-4)


def test_round_cone_side_normal_is_perpendicular_to_the_surface():
    # A cylinder (ra = rb) seen from the side: the normal at the hit is radial.
    origin = np.zeros(3)
    rays = np.array([[0.0, 0.0, 1.0]], dtype=np.float32)
    t, normal = intersect_round_cone(origin, rays, [-0.5, 0.0, 3.0], [0.5, 0.0, 3.0], 0.2, 0.2)
    np.testing.assert_allclose(t, [2.8], atol=1e-5)
    np.testing.assert_allclose(normal[0], [0.0, 0.0, -1.0], atol=1e-5)


def test_ellipsoid_intersection_known_answers(rng):
    rotation = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    rotation *= np.linalg.det(rotation)
    centre = np.array([0.3, -0.1, 4.0])
    semi = np.array([0.3, 0.2, 0.1])
    origin = np.zeros(3)
    # Rays aimed at the ends of each axis' outward point hit at |target - origin| exactly.
    targets = centre + (rotation * semi).T
    rays = _unit(np.vstack([centre, targets]) - origin).astype(np.float32)
    t, _ = intersect_ellipsoid(origin, rays, centre, rotation, semi)
    inside = _first_inside_brute_force(
        origin, rays.astype(np.float64),
        lambda p: np.sum((((p - centre) @ rotation) / semi) ** 2, axis=1) <= 1.0, 3.0, 5.0)
    np.testing.assert_allclose(t, inside, atol=2e-3)
    far = centre + np.array([5.0, 0.0, 0.0])
    t_miss, _ = intersect_ellipsoid(origin, _unit(far[None]).astype(np.float32), centre,
                                    rotation, semi)
    assert t_miss[0] >= 1e29


def _camera(width=96, height=72):
    k = np.array([[80.0, 0.0, (width - 1) / 2], [0.0, 80.0, (height - 1) / 2], [0, 0, 1]])
    return Camera.look_at('c', k, [-0.05, 0.01, 0.0, 0.0, 0.0], width, height,
                          [3.0, 0.0, 1.2], [0.0, 0.0, 1.0])


def test_pixel_rays_reproject_onto_their_pixels(rng):
    cam = _camera()
    rays = pixel_rays(cam).astype(np.float64)
    v = rng.integers(0, cam.height, 20)
    u = rng.integers(0, cam.width, 20)
    points = cam.t_world_cam + 2.5 * rays[v, u]
    uv, in_front = cam.project(points)
    assert np.all(in_front)
    np.testing.assert_allclose(uv, np.stack([u, v], axis=1), atol=1e-3)


def _spheres(centres, radii):
    """PersonSolids of degenerate round cones (spheres) and no ellipsoids."""
    centres = np.asarray(centres, dtype=np.float64)[None]
    radii = np.asarray(radii, dtype=np.float64)
    return PersonSolids(
        cone_a=centres, cone_b=centres + 1e-6, cone_ra=radii, cone_rb=radii,
        cone_material=np.zeros(len(radii), dtype=int), ellipsoid_centre=np.zeros((1, 0, 3)),
        ellipsoid_R=np.zeros((1, 0, 3, 3)), ellipsoid_semi=np.zeros((0, 3)),
        ellipsoid_material=np.zeros(0, dtype=int), appearance=PersonAppearance())


@pytest.mark.parametrize('near_first', [True, False])
def test_depth_order_shows_the_nearer_solid(rng, near_first):
    cam = _camera()
    renderer = SceneRenderer([cam], SceneSettings(noise_sigma=0.0, flicker_amplitude=0.0),
                             rng=rng)
    near = ([1.5, 0.0, 1.1], 0.25)   # between the camera and the far one, overlapping it
    far = ([-0.5, 0.05, 1.0], 0.4)
    order = [near, far] if near_first else [far, near]
    solids = _spheres([c for c, _ in order], [r for _, r in order])
    view = renderer.render_view(0, solids, 1.0, rng)
    near_index = 0 if near_first else 1
    rays = renderer.backgrounds[0].rays
    # The nearer sphere's whole silhouette shows it, the overlap included.
    t_near, _ = intersect_round_cone(cam.t_world_cam, rays, near[0],
                                     np.asarray(near[0]) + 1e-6, near[1], near[1])
    t_far, _ = intersect_round_cone(cam.t_world_cam, rays, far[0],
                                    np.asarray(far[0]) + 1e-6, far[1], far[1])
    overlap = (t_near < 1e29) & (t_far < 1e29)
    assert overlap.sum() > 50
    assert np.all(view.solid_index[t_near < 1e29] == near_index)
    assert np.all(view.solid_index[(t_far < 1e29) & ~(t_near < 1e29)] == 1 - near_index)
    np.testing.assert_allclose(view.depth[overlap], t_near[overlap], atol=1e-5)


def test_the_floor_hides_what_is_below_it(rng):
    cam = _camera()
    renderer = SceneRenderer([cam], SceneSettings(noise_sigma=0.0, shadow_strength=0.0),
                             rng=rng)
    solids = _spheres([[0.0, 0.0, 0.0]], [0.3])   # half sunk into the floor
    view = renderer.render_view(0, solids, 1.0, rng)
    rays = renderer.backgrounds[0].rays
    t, _ = intersect_round_cone(cam.t_world_cam, rays, [0, 0, 0], [0, 0, 1e-6], 0.3, 0.3)
    hit_z = cam.t_world_cam[2] + t * rays[..., 2]
    above = (t < 1e29) & (hit_z > 0.01)
    below = (t < 1e29) & (hit_z < -0.01)
    assert above.sum() > 50 and below.sum() > 0
    assert np.all(view.person_mask[above]) and not np.any(view.person_mask[below])


def test_empty_room_frames_are_the_background_up_to_flicker_and_noise(rng):
    cam = _camera(160, 120)
    settings = SceneSettings(noise_sigma=2.0, flicker_amplitude=0.015)
    renderer = SceneRenderer([cam], settings, rng=rng)
    background = renderer.backgrounds[0].image
    for index in range(3):
        gain = renderer.lighting_gain(index, 60.0, rng)
        assert abs(gain - 1.0) <= 1.5 * settings.flicker_amplitude + 1e-12
        view = renderer.render_view(0, None, gain, rng)
        assert not view.person_mask.any() and np.all(view.solid_index == -1)
        residual = view.image.astype(np.float64) - np.clip(background * gain, 0, 255)
        unclipped = (background * gain > 8) & (background * gain < 247)
        assert abs(residual[unclipped].mean()) < 0.2
        assert residual[unclipped].std() == pytest.approx(2.0, rel=0.1)
        assert np.max(np.abs(residual[unclipped])) < 12


def test_same_seed_same_images():
    cam = _camera()
    solids = _spheres([[0.0, 0.0, 1.0]], [0.3])
    images = []
    for _ in range(2):
        gen = np.random.default_rng(5)
        renderer = SceneRenderer([cam], rng=gen)
        images.append(renderer.render_view(0, solids, 1.0, gen).image)
    np.testing.assert_array_equal(images[0], images[1])


@pytest.mark.parametrize('field, value', [('noise_sigma', -1.0), ('ambient', 1.5),
                                          ('shadow_blur_px', 4), ('room_height_m', 0.0),
                                          ('light_direction', (0, 0, 0))])
def test_bad_scene_settings_are_refused(field, value):
    with pytest.raises(ConfigError, match=field):
        SceneSettings(**{field: value})


def test_camera_outside_the_room_is_refused(rng):
    k = np.array([[80.0, 0.0, 47.5], [0.0, 80.0, 35.5], [0, 0, 1]])
    cam = Camera.look_at('c', k, [], 96, 72, [9.0, 0.0, 1.2], [0.0, 0.0, 1.0])
    with pytest.raises(ConfigError, match='outside the room'):
        SceneRenderer([cam], rng=rng)


def test_contact_sheet_tiles_every_camera(rng):
    from hmmapf_ros.render.sheet import contact_sheet
    images = [rng.integers(0, 256, (12, 16, 3), dtype=np.uint8) for _ in range(3)]
    sheet = contact_sheet(images, columns=2)
    assert sheet.shape == (24, 32, 3)
    np.testing.assert_array_equal(sheet[:12, 16:], images[1])
    np.testing.assert_array_equal(sheet[12:, :16], images[2])
    assert not sheet[12:, 16:].any()
    with pytest.raises(ConfigError):
        contact_sheet(images, labels=['only one'])


def test_a_tile_label_is_drawn_once_white_on_a_black_box():
    import cv2
    from hmmapf_ros.render.sheet import contact_sheet
    grey = np.full((60, 200, 3), 128, np.uint8)
    sheet = contact_sheet([grey, grey], labels=['cam0 frame 12', 'cam1'], columns=2)
    (width, _), _ = cv2.getTextSize('cam0 frame 12', cv2.FONT_HERSHEY_SIMPLEX, 0.6, 1)
    tile = sheet[:, :200]
    white = np.argwhere(tile.min(axis=2) > 200)
    # One label: its white strokes span the text's own width, not a second copy beside it.
    assert white.size and white[:, 1].max() - white[:, 1].min() <= width + 1
    assert white[:, 1].min() >= 6
    changed = np.argwhere(np.any(tile != 128, axis=2))
    box = tile[changed[:, 0].min():changed[:, 0].max() + 1,
               changed[:, 1].min():changed[:, 1].max() + 1]
    assert (box.max(axis=2) < 30).mean() > 0.5          # a dark box behind it
    assert np.all(tile[40:] == 128)                     # and nothing below it
