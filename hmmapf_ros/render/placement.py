"""Placing a recorded walk in the scene: heading, offset, curvature, pace, body size, rig.

The shipped walks all go one way (along the world's -y) at their own pace. To evaluate a
tracker on walks unlike its training data, :func:`place_trial` turns a recorded trial into
another walk, frame by frame, and moves its ground truth (poses, markers) and the CMU bones the
person is rendered from the same way:

* **pace** (``speed_factor``): the trial is resampled in time, frame k of the new walk showing
  the recording at time ``k * speed_factor`` frames (angles interpolated along the shorter arc,
  positions linearly); ``stop_s`` adds a standstill in the middle of the walk, slowing the
  recording's clock to zero over ``STOP_RAMP_S`` and back (the body stops mid-stride, as it is
  at that instant of the recording);
* **body size** (``body_scale``): every position is scaled about the floor point under the
  walk's midpoint, so the person is taller or shorter with proportionally longer or shorter
  strides (the limb lengths of the ground-truth body shape scale with it, see
  :func:`scaled_body_shape`);
* **curvature** (``curvature_deg_per_m``): the straight walk is bent onto a circular arc
  through its midpoint. A point of frame k, at distance s along the walk's direction from the
  midpoint, is carried by the rigid ground-plane motion that maps the straight line's point at
  s, and its direction, onto the arc's point at arc length s and the arc's tangent there (turned
  by ``kappa * s``). Positive curvature turns left;
* **heading and offset**: the walk is then turned about the vertical through its midpoint so
  that it travels towards ``heading_deg`` (degrees from the world's +x, anticlockwise; None
  keeps the recorded direction), and its midpoint moved to ``offset_m``.

Appearance variants (build, clothing colours) and random rigs laid out around the walk
(:func:`random_rig`) complete the variations; all are reproducible from their seeds.
"""

from dataclasses import dataclass

import numpy as np

from hmmapf_ros.body.ground_plane import move_points, move_poses, wrap_angle
from hmmapf_ros.body.kinematics import TRANSLATION_DOF_INDICES
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.render.sequence import CentredTrial, PELVIS_MARKER

#: Seconds over which a standstill's clock slows to zero and speeds up again.
STOP_RAMP_S = 0.5


@dataclass(frozen=True)
class WalkPlacement:
    """How :func:`place_trial` turns a recorded walk into another (module docstring).

    Attributes
    ----------
    heading_deg : float or None
        Direction of travel of the placed walk (from its first to its last pelvis position),
        degrees anticlockwise from the world's +x; None keeps the recording's.
    offset_m : tuple of float
        Where the walk's midpoint goes, world (x, y) metres.
    curvature_deg_per_m : float
        Turn per metre walked (positive: to the left); 0 keeps the walk straight.
    speed_factor : float
        Pace relative to the recording (> 0): 1.3 walks 30 % faster.
    stop_s : float
        Length of a standstill in the middle of the walk (0: none).
    body_scale : float
        Size of the person relative to the recording's subject (stature and stride).
    """

    heading_deg: float = None
    offset_m: tuple = (0.0, 0.0)
    curvature_deg_per_m: float = 0.0
    speed_factor: float = 1.0
    stop_s: float = 0.0
    body_scale: float = 1.0

    def __post_init__(self):
        if self.heading_deg is not None and not np.isfinite(self.heading_deg):
            raise ConfigError(f'heading_deg must be finite or None, got {self.heading_deg!r}')
        offset = tuple(float(v) for v in np.asarray(self.offset_m, dtype=np.float64).ravel())
        if len(offset) != 2 or not np.all(np.isfinite(offset)):
            raise ConfigError(f'offset_m must be two finite numbers, got {self.offset_m!r}')
        object.__setattr__(self, 'offset_m', offset)
        if not np.isfinite(self.curvature_deg_per_m) or abs(self.curvature_deg_per_m) > 180:
            raise ConfigError(f'curvature_deg_per_m must be in [-180, 180], got '
                              f'{self.curvature_deg_per_m!r}')
        if not np.isfinite(self.speed_factor) or not 0.1 <= self.speed_factor <= 5.0:
            raise ConfigError(f'speed_factor must be in [0.1, 5], got {self.speed_factor!r}')
        if not np.isfinite(self.stop_s) or self.stop_s < 0:
            raise ConfigError(f'stop_s must be >= 0, got {self.stop_s!r}')
        if not np.isfinite(self.body_scale) or not 0.5 <= self.body_scale <= 1.5:
            raise ConfigError(f'body_scale must be in [0.5, 1.5], got {self.body_scale!r}')

    @property
    def is_identity(self):
        """bool: whether the placement keeps the centred recording as it is."""
        return (self.heading_deg is None and self.offset_m == (0.0, 0.0)
                and self.curvature_deg_per_m == 0.0 and self.speed_factor == 1.0
                and self.stop_s == 0.0 and self.body_scale == 1.0)

    def to_dict(self):
        """dict: plain values (the dataset description's ``placement``)."""
        return {'heading_deg': None if self.heading_deg is None else float(self.heading_deg),
                'offset_m': list(self.offset_m),
                'curvature_deg_per_m': float(self.curvature_deg_per_m),
                'speed_factor': float(self.speed_factor), 'stop_s': float(self.stop_s),
                'body_scale': float(self.body_scale)}


def source_times(n_frames, fps, speed_factor=1.0, stop_s=0.0):
    """The recording's time (in its frames) shown at each frame of the placed walk.

    Parameters
    ----------
    n_frames : int
        Frames of the placed walk.
    fps : float
    speed_factor : float
    stop_s : float
        A standstill centred on the walk's middle frame.

    Returns
    -------
    numpy.ndarray, shape (n_frames,)
        Non-decreasing, from 0.
    """
    k = np.arange(int(n_frames), dtype=np.float64)
    rate = np.full(k.shape, float(speed_factor))
    if stop_s > 0.0:
        t = (k - 0.5 * (n_frames - 1)) / fps           # seconds from the middle
        edge = np.abs(t) - 0.5 * stop_s                # > 0 outside the standstill
        ramp = np.clip(edge / STOP_RAMP_S, 0.0, 1.0)
        rate *= 0.5 - 0.5 * np.cos(np.pi * ramp)       # smooth 0 -> 1
    return np.concatenate([[0.0], np.cumsum(rate[:-1])])


def _interpolate(values, times, angular=None):
    lo = np.clip(np.floor(times).astype(np.int64), 0, values.shape[0] - 1)
    hi = np.minimum(lo + 1, values.shape[0] - 1)
    frac = (times - lo).reshape((-1,) + (1,) * (values.ndim - 1))
    step = values[hi] - values[lo]
    if angular is not None:
        step[:, angular] = wrap_angle(step[:, angular])
    out = values[lo] + frac * step
    if angular is not None:
        out[:, angular] = wrap_angle(out[:, angular])
    return out


def _bend(points, along, s, kappa):
    """Carry points (n, ..., 3) of each frame by its motion onto the arc (module docstring)."""
    # The walk's frame: x along the walk, y to its left; the midpoint is the origin.
    yaw = np.arctan2(along[1], along[0])
    local = move_points(points, -yaw)
    psi = kappa * s                                        # the arc's tangent turns by psi
    if abs(kappa) > 1e-12:
        arc = np.stack([np.sin(psi) / kappa, (1.0 - np.cos(psi)) / kappa], axis=-1)
    else:
        arc = np.stack([s, np.zeros_like(s)], axis=-1)
    shape = (-1,) + (1,) * (points.ndim - 2)
    c, sn = np.cos(psi).reshape(shape), np.sin(psi).reshape(shape)
    dx = local[..., 0] - s.reshape(shape)
    dy = local[..., 1]
    bent = local.copy()
    bent[..., 0] = arc[:, 0].reshape(shape) + c * dx - sn * dy
    bent[..., 1] = arc[:, 1].reshape(shape) + sn * dx + c * dy
    return move_points(bent, yaw), psi


def place_trial(trial, placement, n_frames=None, first_frame=0):
    """Cut a recorded trial and place it as :class:`WalkPlacement` says (module docstring).

    Parameters
    ----------
    trial : hmmapf_ros.mocap.MotionTrial or any object with its attributes
    placement : WalkPlacement
    n_frames : int, optional
        Frames of the placed walk (default: as many as the recording from ``first_frame``
        gives at this pace).
    first_frame : int
        The recording's first frame used.

    Returns
    -------
    hmmapf_ros.render.sequence.CentredTrial
        ``offset_m`` is how far the walk's midpoint moved (z = 0): the placed midpoint
        (``placement.offset_m``) less the recorded one.

    Raises
    ------
    ConfigError
        If the recording is too short for ``n_frames`` frames at this pace.
    """
    total = int(np.shape(trial.poses)[0])
    if not 0 <= first_frame < total - 1:
        raise ConfigError(f'first_frame must be in [0, {total - 1}), got {first_frame}')
    fps = float(trial.fps)
    available = total - first_frame
    if n_frames is None:
        n_frames = 1
        while source_times(n_frames + 1, fps, placement.speed_factor,
                           placement.stop_s)[-1] <= available - 1 + 1e-9:
            n_frames += 1
    n_frames = int(n_frames)
    times = source_times(n_frames, fps, placement.speed_factor, placement.stop_s)
    if n_frames < 2 or times[-1] > available - 1 + 1e-9:
        raise ConfigError(f'trial {trial.name} has {available} frames from frame {first_frame}; '
                          f'{n_frames} frames at speed {placement.speed_factor:g} with a '
                          f'{placement.stop_s:g} s stop need {times[-1] + 1:.0f}')
    times = np.minimum(times, available - 1)
    keep = slice(first_frame, total)
    angular = np.ones(np.shape(trial.poses)[1], dtype=bool)
    angular[list(TRANSLATION_DOF_INDICES)] = False
    poses = _interpolate(np.asarray(trial.poses[keep], dtype=np.float64), times, angular)
    markers = _interpolate(np.asarray(trial.markers[keep], dtype=np.float64), times)
    starts = _interpolate(np.asarray(trial.bone_starts[keep], dtype=np.float64), times)
    ends = _interpolate(np.asarray(trial.bone_ends[keep], dtype=np.float64), times)

    # Centre: the midpoint of the pelvis path to the origin; scale about the floor there.
    pelvis = markers[:, PELVIS_MARKER]
    centre = np.zeros(3)
    centre[:2] = 0.5 * (pelvis[0, :2] + pelvis[-1, :2])
    scale = placement.body_scale
    poses[:, 3:6] = (poses[:, 3:6] - centre) * scale
    markers, starts, ends = [(a - centre) * scale for a in (markers, starts, ends)]

    along = markers[-1, PELVIS_MARKER, :2] - markers[0, PELVIS_MARKER, :2]
    if np.hypot(*along) < 1e-6:
        along = np.array([np.cos(poses[0, 2]), np.sin(poses[0, 2])])
    along = along / np.hypot(*along)
    kappa = np.deg2rad(placement.curvature_deg_per_m)
    if kappa != 0.0:
        s = markers[:, PELVIS_MARKER, :2] @ along
        markers, psi = _bend(markers, along, s, kappa)
        starts, _ = _bend(starts, along, s, kappa)
        ends, _ = _bend(ends, along, s, kappa)
        bent = _bend(poses[:, None, 3:6], along, s, kappa)[0][:, 0]
        poses[:, 3:6] = bent
        poses[:, 2] = wrap_angle(poses[:, 2] + psi)
        # The bent path's ends define its direction of travel from here on.
    yaw = 0.0
    if placement.heading_deg is not None:
        travel = markers[-1, PELVIS_MARKER, :2] - markers[0, PELVIS_MARKER, :2]
        current = (np.arctan2(travel[1], travel[0]) if np.hypot(*travel) > 1e-6
                   else np.arctan2(along[1], along[0]))
        yaw = float(wrap_angle(np.deg2rad(placement.heading_deg) - current))
    shift = np.asarray(placement.offset_m, dtype=np.float64)
    poses = move_poses(poses, yaw, shift)
    markers, starts, ends = [move_points(a, yaw, shift) for a in (markers, starts, ends)]
    return CentredTrial(
        name=str(trial.name), subject=str(trial.subject), fps=fps, poses=poses,
        markers=markers, bone_names=tuple(str(b) for b in trial.bone_names),
        bone_starts=starts, bone_ends=ends,
        offset_m=np.array([shift[0] - centre[0], shift[1] - centre[1], 0.0]),
        first_frame=int(first_frame))


def scaled_body_shape(shape, body_scale, build=1.0):
    """The ground-truth body shape of a person scaled by ``body_scale`` and ``build``.

    Parameters
    ----------
    shape : hmmapf_ros.body.BodyShape
    body_scale : float
        Multiplies the lengths and the radii.
    build : float
        Multiplies the radii again (slimmer < 1 < broader).

    Returns
    -------
    hmmapf_ros.body.BodyShape
    """
    return shape.scaled(body_scale, body_scale * build)


def varied_appearance(trial, build=1.0, colour_seed=None):
    """The rendered person's looks: the subject's own, or other clothes and another build.

    Parameters
    ----------
    trial : hmmapf_ros.render.sequence.CentredTrial
        The placed walk (its bones give the stature).
    build : float
        Multiplies every radius of the rendered solids (slimmer < 1 < broader), in [0.6, 1.6].
    colour_seed : int, optional
        Draws other clothing and skin colours (default: the subject's own, which
        :func:`hmmapf_ros.render.sequence.subject_rng` fixes).

    Returns
    -------
    hmmapf_ros.render.person.PersonAppearance
    """
    from hmmapf_ros.render.person import PersonAppearance, skeleton_stature_m, \
        subject_appearance
    from hmmapf_ros.render.sequence import subject_rng
    if not np.isfinite(build) or not 0.6 <= build <= 1.6:
        raise ConfigError(f'build must be in [0.6, 1.6], got {build!r}')
    rng = subject_rng(trial.subject) if colour_seed is None else \
        np.random.default_rng(int(colour_seed))
    stature = skeleton_stature_m(trial.bone_names, trial.bone_starts, trial.bone_ends)
    own = subject_appearance(trial.subject, stature, rng)
    return PersonAppearance(size_scale=own.size_scale * build, colours=own.colours,
                            stripe_contrast=own.stripe_contrast)


@dataclass(frozen=True)
class RigLayout:
    """Ranges of :func:`random_rig` (uniform draws).

    Attributes
    ----------
    size : tuple of int
        Image width and height, pixels.
    distance_m, height_m, focal_px, principal_offset_px, look_at_height_m : tuple of float
        (low, high) of the camera's horizontal distance from the walk's midpoint, its height,
        its focal length, the principal point's offset from the image centre (each axis,
        either sign), and the height of the point it looks at.
    min_separation_deg : float
        Smallest azimuth between two cameras, seen from the walk's midpoint.
    k1 : tuple of float
        (low, high) of the radial distortion k1 (k2 = -k1 / 4).
    room_half_size_m : float
        Cameras stay inside the rendered room, |x| and |y| below this
        (:class:`hmmapf_ros.render.scene.SceneSettings` builds a room of +-4.5 m).
    visibility_margin_px : float
        Every marker of the walk projects at least this far inside the image.
    """

    size: tuple = (640, 480)
    distance_m: tuple = (3.0, 4.4)
    height_m: tuple = (1.2, 2.8)
    focal_px: tuple = (400.0, 650.0)
    principal_offset_px: tuple = (0.0, 20.0)
    look_at_height_m: tuple = (0.7, 1.1)
    min_separation_deg: float = 50.0
    k1: tuple = (-0.15, 0.0)
    room_half_size_m: float = 4.4
    visibility_margin_px: float = 5.0


def random_rig(rng, n_cameras, markers=None, layout=None, centre_xy=(0.0, 0.0), fps=60.0,
               max_tries=200):
    """Lay out ``n_cameras`` cameras at random around a walk, each seeing all of it.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_cameras : int
    markers : numpy.ndarray, shape (n, 15, 3), optional
        The walk's ground-truth markers: a camera is drawn again until every marker of every
        frame projects inside its image (with a margin).
    layout : RigLayout, optional
    centre_xy : array_like, shape (2,)
        The walk's midpoint.
    fps : float
    max_tries : int

    Returns
    -------
    hmmapf_ros.camera.rig.CameraRig
        Cameras ``cam0``, ``cam1``, ... in order of azimuth.
    """
    from hmmapf_ros.camera import Camera
    from hmmapf_ros.camera.rig import CameraRig
    layout = RigLayout() if layout is None else layout
    n_cameras = int(n_cameras)
    if not 1 <= n_cameras <= 8:
        raise ConfigError(f'n_cameras must be in [1, 8], got {n_cameras}')
    if n_cameras * layout.min_separation_deg > 360.0:
        raise ConfigError(f'{n_cameras} cameras cannot be {layout.min_separation_deg} degrees '
                          'apart')
    centre = np.asarray(centre_xy, dtype=np.float64)
    width, height = (int(v) for v in layout.size)
    for _ in range(max_tries):
        azimuths = np.sort(rng.uniform(0.0, 2.0 * np.pi, n_cameras))
        gaps = np.diff(np.concatenate([azimuths, azimuths[:1] + 2.0 * np.pi]))
        if n_cameras > 1 and gaps.min() < np.deg2rad(layout.min_separation_deg):
            continue
        cameras = []
        for i, azimuth in enumerate(azimuths):
            distance = rng.uniform(*layout.distance_m)
            eye = np.array([centre[0] + distance * np.cos(azimuth),
                            centre[1] + distance * np.sin(azimuth),
                            rng.uniform(*layout.height_m)])
            eye[:2] = np.clip(eye[:2], -layout.room_half_size_m, layout.room_half_size_m)
            target = np.array([centre[0], centre[1], rng.uniform(*layout.look_at_height_m)])
            fx = rng.uniform(*layout.focal_px)
            offset = rng.uniform(*layout.principal_offset_px, size=2) * rng.choice([-1, 1], 2)
            k = np.array([[fx, 0.0, (width - 1) / 2 + offset[0]],
                          [0.0, fx * rng.uniform(0.99, 1.01), (height - 1) / 2 + offset[1]],
                          [0.0, 0.0, 1.0]])
            k1 = rng.uniform(*layout.k1)
            d = np.array([k1, -k1 / 4.0, 0.0, 0.0, 0.0])
            cameras.append(Camera.look_at(f'cam{i}', k, d, width, height, eye, target))
        if markers is None or all(_sees_all(cam, markers, layout.visibility_margin_px)
                                  for cam in cameras):
            return CameraRig(cameras=tuple(cameras), fps=float(fps))
    raise ConfigError(f'no rig of {n_cameras} cameras seeing the whole walk in {max_tries} '
                      'tries: widen the layout ranges')


def _sees_all(camera, markers, margin_px):
    points = np.asarray(markers, dtype=np.float64).reshape(-1, 3)
    uv, in_front = camera.project(points)
    return bool(np.all(in_front) and np.all(uv[:, 0] >= margin_px)
                and np.all(uv[:, 0] <= camera.width - 1 - margin_px)
                and np.all(uv[:, 1] >= margin_px)
                and np.all(uv[:, 1] <= camera.height - 1 - margin_px))
