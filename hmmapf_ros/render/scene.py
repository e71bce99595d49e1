"""Ray-cast rendering of the synthetic capture room and the person, per camera.

Every pixel's viewing ray is computed once per camera (undistorting the pixel grid through the
camera's plumb_bob model, so rendered images carry the calibration's distortion exactly). The
static background (a tiled floor with noise texture, four textured walls, a ceiling) is
ray-cast once per camera and keeps its per-pixel ray depth. Each frame then:

1. darkens the floor with a soft overhead shadow of the person (the convex floor footprint of
   every solid, projected into the image and blurred);
2. intersects the rays inside each solid's image bounding box with that solid analytically
   (round cones and ellipsoids, :mod:`hmmapf_ros.render.person`), keeping the nearest hit per
   pixel in a z-buffer that starts at the background depth (so depth order is exact, also
   against the floor);
3. shades the person's pixels (Lambert with ambient, clothing stripes, hair);
4. applies a global lighting flicker and Gaussian sensor noise.

All steps are vectorised over pixels (numpy / OpenCV), with Python loops over the ~20 solids
only.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from hmmapf_ros.errors import ConfigError
from hmmapf_ros.render.person import HAIR, SHIRT

_BIG = np.float32(1e30)


@dataclass(frozen=True)
class SceneSettings:
    """Settings of the synthetic room, lighting and sensor.

    Attributes
    ----------
    room_half_x_m, room_half_y_m : float
        The walls stand at x = +-room_half_x_m and y = +-room_half_y_m (metres).
    room_height_m : float
        Ceiling height (metres).
    tile_m : float
        Floor tile size (metres).
    light_direction : tuple of float
        Direction towards the key light (world, need not be unit).
    ambient : float
        Ambient share of the person's shading, in [0, 1].
    flicker_amplitude : float
        Relative amplitude of the global lighting flicker (a 2.3 Hz sine plus jitter), >= 0.
    noise_sigma : float
        Standard deviation of the additive Gaussian sensor noise, grey levels, >= 0.
    shadow_strength : float
        Darkening of the floor under the person, in [0, 1) (0: no shadow).
    shadow_blur_px : int
        Gaussian blur of the shadow at 640 px image width (odd, scaled with the image).
    """

    room_half_x_m: float = 4.5
    room_half_y_m: float = 4.5
    room_height_m: float = 3.2
    tile_m: float = 0.5
    light_direction: tuple = (0.35, 0.25, 1.0)
    ambient: float = 0.4
    flicker_amplitude: float = 0.015
    noise_sigma: float = 2.0
    shadow_strength: float = 0.35
    shadow_blur_px: int = 21

    def __post_init__(self):
        for name in ('room_half_x_m', 'room_half_y_m', 'room_height_m', 'tile_m'):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ConfigError(f'{name} must be finite and > 0, got {value}')
        light = np.asarray(self.light_direction, dtype=np.float64)
        if light.shape != (3,) or not np.all(np.isfinite(light)) or np.linalg.norm(light) == 0:
            raise ConfigError(f'light_direction must be a non-zero 3-vector, '
                              f'got {self.light_direction!r}')
        if not 0.0 <= self.ambient <= 1.0:
            raise ConfigError(f'ambient must be in [0, 1], got {self.ambient}')
        if not (np.isfinite(self.flicker_amplitude) and 0.0 <= self.flicker_amplitude < 0.5):
            raise ConfigError(f'flicker_amplitude must be in [0, 0.5), got '
                              f'{self.flicker_amplitude}')
        if not (np.isfinite(self.noise_sigma) and self.noise_sigma >= 0.0):
            raise ConfigError(f'noise_sigma must be >= 0, got {self.noise_sigma}')
        if not 0.0 <= self.shadow_strength < 1.0:
            raise ConfigError(f'shadow_strength must be in [0, 1), got {self.shadow_strength}')
        if int(self.shadow_blur_px) < 1 or int(self.shadow_blur_px) % 2 == 0:
            raise ConfigError(f'shadow_blur_px must be an odd integer >= 1, got '
                              f'{self.shadow_blur_px}')


def pixel_rays(camera):
    """Unit viewing rays of every pixel centre, in the world.

    Parameters
    ----------
    camera : hmmapf_ros.camera.Camera

    Returns
    -------
    numpy.ndarray, shape (height, width, 3), float32
        Ray direction of pixel (v, u) (pixel centres at integer coordinates), undistorted
        through the camera's lens model, rotated into the world.
    """
    u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64),
                       np.arange(camera.height, dtype=np.float64))
    _, rays_world = camera.pixel_rays(np.stack([u.ravel(), v.ravel()], axis=1))
    return rays_world.reshape(camera.height, camera.width, 3).astype(np.float32)


def _value_noise(rng, size, cells):
    """Smooth random texture in [0, 1], (size, size) float32, from a (cells, cells) lattice."""
    lattice = rng.random((cells, cells)).astype(np.float32)
    return cv2.resize(lattice, (size, size), interpolation=cv2.INTER_CUBIC)


def _sample_texture(texture, s, t):
    """Sample a periodic texture at continuous coordinates (in texels), bilinear."""
    size = texture.shape[0]
    return cv2.remap(texture, np.mod(s, size).astype(np.float32),
                     np.mod(t, size).astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_WRAP)


@dataclass(frozen=True, eq=False)
class CameraBackground:
    """The static background of one camera.

    Attributes
    ----------
    image : numpy.ndarray, shape (h, w, 3), float32
        RGB in [0, 255] before flicker and noise.
    depth : numpy.ndarray, shape (h, w), float32
        Distance along each pixel's ray to the background surface, metres.
    floor : numpy.ndarray, shape (h, w), bool
        Pixels that see the floor.
    rays : numpy.ndarray, shape (h, w, 3), float32
        The pixel rays (:func:`pixel_rays`).
    """

    image: np.ndarray
    depth: np.ndarray
    floor: np.ndarray
    rays: np.ndarray


def render_background(camera, settings, textures):
    """Ray-cast the empty room for one camera.

    Parameters
    ----------
    camera : hmmapf_ros.camera.Camera
    settings : SceneSettings
    textures : dict
        ``'floor'`` and ``'wall'`` (s, s) float32 noise textures (:class:`SceneRenderer` makes
        them from its generator, so that all cameras see the same room).

    Returns
    -------
    CameraBackground
    """
    origin = np.asarray(camera.t_world_cam, dtype=np.float32)
    if not (abs(origin[0]) < settings.room_half_x_m and abs(origin[1]) < settings.room_half_y_m
            and 0.0 < origin[2] < settings.room_height_m):
        raise ConfigError(f'camera {camera.name} at {camera.t_world_cam.tolist()} is outside '
                          f'the room (|x| < {settings.room_half_x_m}, |y| < '
                          f'{settings.room_half_y_m}, 0 < z < {settings.room_height_m} m)')
    rays = pixel_rays(camera)
    h, w = rays.shape[:2]
    depth = np.full((h, w), _BIG, dtype=np.float32)
    surface = np.full((h, w), -1, dtype=np.int8)
    # Planes: floor z=0, ceiling, walls at +-x, +-y; the nearest positive hit wins.
    planes = [(2, 0.0), (2, settings.room_height_m), (0, settings.room_half_x_m),
              (0, -settings.room_half_x_m), (1, settings.room_half_y_m),
              (1, -settings.room_half_y_m)]
    with np.errstate(divide='ignore', invalid='ignore'):
        for k, (axis, offset) in enumerate(planes):
            t = (np.float32(offset) - origin[axis]) / rays[..., axis]
            better = (t > 1e-4) & (t < depth)
            depth[better] = t[better]
            surface[better] = k
    points = origin + rays * depth[..., None]
    image = np.empty((h, w, 3), dtype=np.float32)
    size = textures['floor'].shape[0]
    # Floor: tiles with grout lines and a per-tile tint, over a fine noise texture.
    fx, fy = points[..., 0] / settings.tile_m, points[..., 1] / settings.tile_m
    grain = _sample_texture(textures['floor'], fx * 37.0, fy * 37.0)
    tile_tint = _sample_texture(textures['tiles'], np.floor(fx) + 0.5, np.floor(fy) + 0.5)
    fracx, fracy = fx - np.floor(fx), fy - np.floor(fy)
    grout = (np.minimum(np.minimum(fracx, 1 - fracx), np.minimum(fracy, 1 - fracy))
             < 0.02).astype(np.float32)
    floor_grey = (0.55 + 0.25 * tile_tint + 0.2 * grain) * (1.0 - 0.45 * grout)
    # Cool, desaturated room colours: warm skin and clothing then differ from the background
    # in chromaticity, not only in brightness (background models call a darker pixel of the
    # background's own chromaticity a shadow).
    floor_rgb = floor_grey[..., None] * np.array([165, 172, 185], dtype=np.float32)
    # Walls: a different base colour per wall, large-scale blotches and a skirting board.
    wall_colours = np.array([[170, 182, 195], [178, 180, 190], [160, 178, 172],
                             [180, 184, 186]], dtype=np.float32)
    along = np.where((surface == 2) | (surface == 3), points[..., 1], points[..., 0])
    blotch = _sample_texture(textures['wall'], along * size / 9.0,
                             points[..., 2] * size / 9.0)
    fine = _sample_texture(textures['floor'], along * 80.0, points[..., 2] * 80.0)
    wall_grey = 0.75 + 0.2 * blotch + 0.1 * fine
    wall_grey = np.where(points[..., 2] < 0.12, 0.45 + 0.05 * fine, wall_grey)
    # Dark vertical stripes (door frames / posters) give the walls some edges.
    stripes = (np.mod(along + 0.3 * (surface.astype(np.float32)), 1.7) < 0.12)
    wall_grey = np.where(stripes & (points[..., 2] < 2.1), wall_grey * 0.55, wall_grey)
    wall_index = np.clip(surface.astype(np.int32) - 2, 0, 3)
    wall_rgb = wall_grey[..., None] * wall_colours[wall_index]
    ceiling_rgb = np.full((h, w, 3), 215.0, dtype=np.float32)
    image[:] = np.where((surface == 0)[..., None], floor_rgb,
                        np.where((surface == 1)[..., None], ceiling_rgb, wall_rgb))
    # Distance falloff, so far walls are a little darker than near ones.
    image *= (1.0 - 0.04 * np.clip(depth - 3.0, 0.0, 6.0))[..., None]
    np.clip(image, 0.0, 255.0, out=image)
    return CameraBackground(image=image, depth=depth, floor=surface == 0, rays=rays)


def intersect_round_cone(origin, rays, a, b, ra, rb):
    """Ray distance to a round cone (the convex hull of two spheres), per ray.

    The side surface of the hull touches sphere A (centre ``a``, radius ``ra``) and sphere B
    along circles; with axis unit ``u``, length ``L`` and ``s = (ra - rb) / L`` it is the set
    of points at axial coordinate ``y`` and axis distance ``rho`` with
    ``rho * sqrt(1 - s^2) + y * s = ra``, for ``ra * s <= y <= L + rb * s``. The first entry
    into the hull is the nearest of the valid side roots and the two sphere entries.

    Parameters
    ----------
    origin : array_like, shape (3,)
        Common ray origin (the camera centre), metres.
    rays : numpy.ndarray, shape (..., 3), float32
        Unit ray directions.
    a, b : array_like, shape (3,)
        Sphere centres, metres.
    ra, rb : float
        Sphere radii, metres (> 0).

    Returns
    -------
    t : numpy.ndarray, shape (...), float32
        Distance along each ray to the entry point; ``1e30`` where the ray misses (or the
        entry lies behind the origin).
    normal : numpy.ndarray, shape (..., 3), float32
        Unit outward surface normal at the entry point (undefined where missed).
    """
    origin = np.asarray(origin, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    axis = b - a
    length = float(np.linalg.norm(axis))
    best = np.full(rays.shape[:-1], _BIG, dtype=np.float32)
    which = np.zeros(rays.shape[:-1], dtype=np.int8)   # 0: sphere A, 1: sphere B, 2: side
    for k, (centre, radius) in enumerate(((a, ra), (b, rb))):
        w = (origin - centre).astype(np.float32)
        half_b = rays @ w
        disc = half_b * half_b - np.float32(w @ w - radius * radius)
        with np.errstate(invalid='ignore'):
            t = -half_b - np.sqrt(disc)
        hit = (disc >= 0.0) & (t > 0.0) & (t < best)
        best = np.where(hit, t, best)
        which[hit] = k
    s = (ra - rb) / length if length > 1e-9 else 2.0
    if abs(s) < 1.0:
        u = axis / length
        c2 = 1.0 - s * s
        w = origin - a
        y0 = float(w @ u)
        k0 = ra - s * y0
        yd = rays @ u.astype(np.float32)
        wd = rays @ w.astype(np.float32)
        quad_a = np.float32(c2) - yd * yd
        half_b = np.float32(c2) * (wd - np.float32(y0) * yd) + np.float32(k0 * s) * yd
        quad_c = np.float32(c2 * (w @ w - y0 * y0) - k0 * k0)
        disc = half_b * half_b - quad_a * quad_c
        ok = (disc >= 0.0) & (np.abs(quad_a) > 1e-7)
        root = np.sqrt(np.where(ok, disc, 0.0))
        safe_a = np.where(ok, quad_a, 1.0)
        for sign in (-1.0, 1.0):
            t = (-half_b + np.float32(sign) * root) / safe_a
            y = np.float32(y0) + t * yd
            hit = ok & (t > 0.0) & (t < best) & (y >= ra * s) & (y <= length + rb * s)
            best = np.where(hit, t, best)
            which[hit] = 2
    missed = best >= _BIG
    point = origin.astype(np.float32) + rays * np.where(missed, 0.0, best)[..., None]
    normal = np.where((which == 0)[..., None], (point - a.astype(np.float32)) / np.float32(ra),
                      (point - b.astype(np.float32)) / np.float32(rb))
    if abs(s) < 1.0:
        q = point - a.astype(np.float32)
        yq = q @ u.astype(np.float32)
        radial = q - yq[..., None] * u.astype(np.float32)
        radial /= np.maximum(np.linalg.norm(radial, axis=-1, keepdims=True), 1e-9)
        side_normal = radial * np.float32(np.sqrt(c2)) + np.float32(s) * u.astype(np.float32)
        normal = np.where((which == 2)[..., None], side_normal, normal)
    return best, normal.astype(np.float32)


def intersect_ellipsoid(origin, rays, centre, rotation, semi):
    """Ray distance to an ellipsoid, per ray.

    Parameters
    ----------
    origin : array_like, shape (3,)
        Common ray origin, metres.
    rays : numpy.ndarray, shape (..., 3), float32
        Unit ray directions.
    centre : array_like, shape (3,)
        Centre, metres.
    rotation : array_like, shape (3, 3)
        Axes of the ellipsoid in the world (columns).
    semi : array_like, shape (3,)
        Semi-axis lengths along those columns, metres.

    Returns
    -------
    t : numpy.ndarray, shape (...), float32
        Distance to the entry point, ``1e30`` where missed.
    normal : numpy.ndarray, shape (..., 3), float32
        Unit outward normal at the entry point.
    """
    rotation = np.asarray(rotation, dtype=np.float64)
    semi = np.asarray(semi, dtype=np.float64)
    o_local = (rotation.T @ (np.asarray(origin, np.float64) - centre)) / semi
    to_local = (rotation / semi[None, :]).astype(np.float32)   # world dir -> scaled local
    d_local = rays @ to_local
    qa = np.sum(d_local * d_local, axis=-1)
    half_b = d_local @ o_local.astype(np.float32)
    qc = np.float32(o_local @ o_local - 1.0)
    disc = half_b * half_b - qa * qc
    with np.errstate(invalid='ignore'):
        t = (-half_b - np.sqrt(disc)) / qa
    hit = (disc >= 0.0) & (t > 0.0)
    t = np.where(hit, t, _BIG).astype(np.float32)
    p_local = o_local.astype(np.float32) + d_local * np.where(hit, t, 0.0)[..., None]
    normal = (p_local / semi.astype(np.float32)) @ rotation.T.astype(np.float32)
    normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-9)
    return t, normal


@dataclass(frozen=True, eq=False)
class RenderedView:
    """One camera's rendering of one frame.

    Attributes
    ----------
    image : numpy.ndarray, shape (h, w, 3), uint8
        RGB image with flicker and noise.
    person_mask : numpy.ndarray, shape (h, w), bool
        Pixels showing the person (before noise).
    depth : numpy.ndarray, shape (h, w), float32
        z-buffer: distance along each pixel's ray to the visible surface, metres.
    solid_index : numpy.ndarray, shape (h, w), int16
        Index of the visible solid (round cones first, then ellipsoids), -1 for background.
    """

    image: np.ndarray
    person_mask: np.ndarray
    depth: np.ndarray
    solid_index: np.ndarray


class SceneRenderer:
    """Renders the room and (optionally) a person for a set of cameras.

    Parameters
    ----------
    cameras : sequence of hmmapf_ros.camera.Camera
    settings : SceneSettings, optional
    rng : numpy.random.Generator
        Draws the room's textures (so a seed fixes the room).
    """

    def __init__(self, cameras, settings=None, *, rng):
        self.cameras = tuple(cameras)
        if not self.cameras:
            raise ConfigError('SceneRenderer needs at least one camera')
        self.settings = SceneSettings() if settings is None else settings
        textures = {'floor': _value_noise(rng, 256, 64), 'wall': _value_noise(rng, 256, 12),
                    'tiles': rng.random((256, 256)).astype(np.float32)}
        self.backgrounds = tuple(render_background(cam, self.settings, textures)
                                 for cam in self.cameras)
        light = np.asarray(self.settings.light_direction, dtype=np.float64)
        self._light = (light / np.linalg.norm(light)).astype(np.float32)

    def lighting_gain(self, frame_index, fps, rng):
        """Global brightness factor of a frame: a slow sine plus a little jitter.

        Parameters
        ----------
        frame_index : int
        fps : float
        rng : numpy.random.Generator

        Returns
        -------
        float
            Around 1, within ``1 +- 1.5 * flicker_amplitude``.
        """
        amp = self.settings.flicker_amplitude
        jitter = float(np.clip(rng.normal(0.0, 0.5), -1.0, 1.0))
        return 1.0 + amp * (np.sin(2.0 * np.pi * 2.3 * frame_index / fps) + 0.5 * jitter)

    # ------------------------------------------------------------------ the person

    def _solid_boxes(self, camera, solids):
        """Image bounding boxes (u0, v0, u1, v1) of every solid, None if invisible.

        A round cone's image is the convex hull of its two end spheres' images, so the box
        of those two discs bounds it; an ellipsoid is bounded by its largest semi-axis' sphere.
        """
        ell_r = np.max(solids.ellipsoid_semi, axis=1)
        centres = np.concatenate([
            np.stack([solids.cone_a[0], solids.cone_b[0]], axis=1),
            np.repeat(solids.ellipsoid_centre[0][:, None], 2, axis=1)], axis=0)
        radii = np.concatenate([np.stack([solids.cone_ra, solids.cone_rb], axis=1),
                                np.stack([ell_r, ell_r], axis=1)], axis=0)
        z = camera.world_to_camera(centres)[..., 2]
        uv, _ = camera.project(centres)
        focal = max(camera.fx, camera.fy)
        # A sphere's image radius, enlarged for off-axis stretching and lens distortion.
        with np.errstate(invalid='ignore', divide='ignore'):
            r_px = focal * radii / np.sqrt(np.maximum(z * z - radii * radii, 1e-12)) * 1.4 + 3
        boxes = []
        for i in range(centres.shape[0]):
            if np.any(z[i] <= radii[i] + 1e-3):
                # The camera is inside or beside an end sphere: test the whole image, unless
                # the solid lies wholly behind the camera.
                behind = np.all(z[i] < -radii[i])
                boxes.append(None if behind else (0, 0, camera.width, camera.height))
                continue
            u0 = int(max(np.floor(np.min(uv[i, :, 0] - r_px[i])), 0))
            v0 = int(max(np.floor(np.min(uv[i, :, 1] - r_px[i])), 0))
            u1 = int(min(np.ceil(np.max(uv[i, :, 0] + r_px[i])) + 1, camera.width))
            v1 = int(min(np.ceil(np.max(uv[i, :, 1] + r_px[i])) + 1, camera.height))
            boxes.append((u0, v0, u1, v1) if u1 > u0 and v1 > v0 else None)
        return boxes

    def _shadow(self, view, camera, background, solids):
        samples = solids.surface_samples(0)
        floor_points = samples.copy()
        floor_points[..., 2] = 0.0
        uv, in_front = camera.project(floor_points)
        mask = np.zeros((camera.height, camera.width), dtype=np.uint8)
        drawn = np.zeros(samples.shape[0], dtype=bool)
        for k in range(samples.shape[0]):
            if not np.all(in_front[k]):
                continue
            hull = cv2.convexHull(np.round(uv[k] * 16).astype(np.int32))
            cv2.fillConvexPoly(mask, hull, 255, lineType=cv2.LINE_8, shift=4)
            drawn[k] = True
        if not np.any(drawn):
            return
        blur = int(self.settings.shadow_blur_px * camera.width / 640) | 1
        pts = uv[drawn].reshape(-1, 2)
        v0 = int(np.clip(np.floor(pts[:, 1].min()) - blur, 0, camera.height))
        v1 = int(np.clip(np.ceil(pts[:, 1].max()) + blur + 1, 0, camera.height))
        u0 = int(np.clip(np.floor(pts[:, 0].min()) - blur, 0, camera.width))
        u1 = int(np.clip(np.ceil(pts[:, 0].max()) + blur + 1, 0, camera.width))
        if v1 <= v0 or u1 <= u0:
            return
        region = cv2.GaussianBlur(mask[v0:v1, u0:u1], (blur, blur), 0).astype(np.float32)
        shade = 1.0 - self.settings.shadow_strength / 255.0 * region
        shade = np.where(background.floor[v0:v1, u0:u1], shade, 1.0)
        view[v0:v1, u0:u1] *= shade[..., None]

    def _draw_person(self, colour, depth, index, camera, background, solids):
        origin = np.asarray(camera.t_world_cam, dtype=np.float64)
        n_cones = solids.cone_ra.shape[0]
        boxes = self._solid_boxes(camera, solids)
        used = [b for b in boxes if b is not None]
        if not used:
            return np.zeros(depth.shape, dtype=bool)
        # Everything below works inside the union of the solids' boxes.
        bu0, bv0 = min(b[0] for b in used), min(b[1] for b in used)
        bu1, bv1 = max(b[2] for b in used), max(b[3] for b in used)
        normals = np.zeros((bv1 - bv0, bu1 - bu0, 3), dtype=np.float32)
        for i, box in enumerate(boxes):
            if box is None:
                continue
            u0, v0, u1, v1 = box
            rays = background.rays[v0:v1, u0:u1]
            if i < n_cones:
                t, normal = intersect_round_cone(origin, rays, solids.cone_a[0, i],
                                                 solids.cone_b[0, i], solids.cone_ra[i],
                                                 solids.cone_rb[i])
            else:
                j = i - n_cones
                t, normal = intersect_ellipsoid(origin, rays, solids.ellipsoid_centre[0, j],
                                                solids.ellipsoid_R[0, j],
                                                solids.ellipsoid_semi[j])
            zone = depth[v0:v1, u0:u1]
            nearer = t < zone
            zone[nearer] = t[nearer]
            index[v0:v1, u0:u1][nearer] = i
            normals[v0 - bv0:v1 - bv0, u0 - bu0:u1 - bu0][nearer] = normal[nearer]
        person = index >= 0
        ys, xs = np.nonzero(person[bv0:bv1, bu0:bu1])
        if ys.size == 0:
            return person
        n = normals[ys, xs]
        ys += bv0
        xs += bu0
        ids = index[ys, xs]
        materials = np.concatenate([solids.cone_material, solids.ellipsoid_material])[ids]
        rgb = solids.appearance.colours[materials]
        points = origin.astype(np.float32) + background.rays[ys, xs] * depth[ys, xs, None]
        # Hair: the head's upper and back part (in the head ellipsoid's own frame).
        head = n_cones + 3
        on_head = ids == head
        if np.any(on_head):
            local = (points[on_head] - solids.ellipsoid_centre[0, 3].astype(np.float32)) \
                @ solids.ellipsoid_R[0, 3].astype(np.float32)
            local /= solids.ellipsoid_semi[3].astype(np.float32)
            hair = (local[:, 2] > 0.25) | ((local[:, 0] < -0.2) & (local[:, 2] > -0.45))
            rgb[np.flatnonzero(on_head)[hair]] = solids.appearance.colours[HAIR]
        stripes = materials == SHIRT
        if solids.appearance.stripe_contrast > 0 and np.any(stripes):
            wave = np.sin(points[stripes, 2] * np.float32(2 * np.pi / 0.06))
            rgb[stripes] *= (1.0 - solids.appearance.stripe_contrast * (wave > 0.3))[:, None]
        lambert = np.clip(n @ self._light, 0.0, 1.0)
        ambient = self.settings.ambient
        # A little light from below (floor bounce) keeps the undersides from going black.
        bounce = 0.15 * np.clip(-n[:, 2], 0.0, 1.0)
        colour[ys, xs] = rgb * (ambient + (1.0 - ambient) * lambert + bounce)[:, None]
        return person

    # ------------------------------------------------------------------ frames

    def render_view(self, camera_index, solids, gain, rng):
        """Render one camera's image of one frame.

        Parameters
        ----------
        camera_index : int
        solids : PersonSolids or None
            One frame of the person (``PersonSolids.frame``), None for the empty room.
        gain : float
            Lighting gain (:meth:`lighting_gain`).
        rng : numpy.random.Generator
            Seeds the sensor noise.

        Returns
        -------
        RenderedView
        """
        camera = self.cameras[camera_index]
        background = self.backgrounds[camera_index]
        colour = background.image.copy()
        depth = background.depth.copy()
        index = np.full(depth.shape, -1, dtype=np.int16)
        if solids is not None:
            if self.settings.shadow_strength > 0.0:
                self._shadow(colour, camera, background, solids)
            person = self._draw_person(colour, depth, index, camera, background, solids)
        else:
            person = np.zeros(depth.shape, dtype=bool)
        colour *= np.float32(gain)
        if self.settings.noise_sigma > 0.0:
            # OpenCV's generator is ~4x faster than numpy's for a full frame; it is seeded
            # from the caller's Generator, so a run stays reproducible from its seed. The
            # buffer is single-channel: a scalar sigma on a 3-channel Mat would only reach
            # the first channel.
            noise = np.empty((colour.shape[0], colour.shape[1] * 3), dtype=np.float32)
            cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
            cv2.randn(noise, 0.0, float(self.settings.noise_sigma))
            colour += noise.reshape(colour.shape)
        image = np.clip(colour + 0.5, 0.0, 255.0).astype(np.uint8)
        return RenderedView(image=image, person_mask=person, depth=depth, solid_index=index)

    def render_frame(self, solids, gain, rng):
        """Render every camera's image of one frame (see :meth:`render_view`).

        Returns
        -------
        list of RenderedView
            One per camera, in camera order.
        """
        return [self.render_view(i, solids, gain, rng) for i in range(len(self.cameras))]
