"""The rendered person: smooth solids built around the CMU skeleton's own bones.

The synthetic datasets must not show the tracker's 10-cone model (every test would then be
circular), so the person is built from the motion capture's bones (``MotionTrial.bone_starts``,
``bone_ends``), including feet, hands and neck, out of two kinds of smooth solid:

* round cones: the convex hull of two spheres (a tapered capsule), for the limbs, hands, feet,
  neck and shoulder girdle;
* ellipsoids: the pelvis, abdomen and chest (three blended torso segments) and the head.

Sizes scale with the subject's stature and a per-subject build factor; each solid carries a
material (shirt, trousers, skin, shoes, hair) whose colours are drawn per subject.
"""

from dataclasses import dataclass

import numpy as np

from hmmapf_ros.errors import ConfigError

#: Materials, indexing :attr:`PersonAppearance.colours`.
MATERIALS = ('shirt', 'trousers', 'skin', 'shoes', 'hair')
SHIRT, TROUSERS, SKIN, SHOES, HAIR = range(len(MATERIALS))

#: The CMU bones the person needs.
REQUIRED_BONES = (
    'lhipjoint', 'rhipjoint', 'lowerback', 'upperback', 'thorax', 'lowerneck', 'upperneck',
    'head', 'lclavicle', 'rclavicle', 'lfemur', 'rfemur', 'ltibia', 'rtibia', 'lfoot', 'rfoot',
    'ltoes', 'rtoes', 'lhumerus', 'rhumerus', 'lradius', 'rradius', 'lwrist', 'rwrist',
    'lhand', 'rhand',
)

# Round cones: (name, start point, end point, radius at start, radius at end, material) with
# points given as (bone, 'start' | 'end') and radii in metres for a 1.75 m person of build 1.
_ROUND_CONES = (
    ('left_thigh', ('lfemur', 'start'), ('lfemur', 'end'), 0.078, 0.052, TROUSERS),
    ('right_thigh', ('rfemur', 'start'), ('rfemur', 'end'), 0.078, 0.052, TROUSERS),
    ('left_calf', ('ltibia', 'start'), ('ltibia', 'end'), 0.052, 0.038, TROUSERS),
    ('right_calf', ('rtibia', 'start'), ('rtibia', 'end'), 0.052, 0.038, TROUSERS),
    ('left_foot', ('lfoot', 'start'), ('ltoes', 'end'), 0.042, 0.03, SHOES),
    ('right_foot', ('rfoot', 'start'), ('rtoes', 'end'), 0.042, 0.03, SHOES),
    ('left_upper_arm', ('lhumerus', 'start'), ('lhumerus', 'end'), 0.047, 0.037, SHIRT),
    ('right_upper_arm', ('rhumerus', 'start'), ('rhumerus', 'end'), 0.047, 0.037, SHIRT),
    ('left_forearm', ('lradius', 'start'), ('lradius', 'end'), 0.036, 0.026, SKIN),
    ('right_forearm', ('rradius', 'start'), ('rradius', 'end'), 0.036, 0.026, SKIN),
    ('left_hand', ('lwrist', 'start'), ('lhand', 'end'), 0.027, 0.022, SKIN),
    ('right_hand', ('rwrist', 'start'), ('rhand', 'end'), 0.027, 0.022, SKIN),
    ('neck', ('lowerneck', 'start'), ('upperneck', 'end'), 0.052, 0.045, SKIN),
    ('shoulders', ('lclavicle', 'end'), ('rclavicle', 'end'), 0.055, 0.055, SHIRT),
    ('left_clavicle', ('lclavicle', 'start'), ('lclavicle', 'end'), 0.07, 0.055, SHIRT),
    ('right_clavicle', ('rclavicle', 'start'), ('rclavicle', 'end'), 0.07, 0.055, SHIRT),
)
ROUND_CONE_NAMES = tuple(c[0] for c in _ROUND_CONES)

# Ellipsoids: semi-axes (forward, lateral, along the spine / head axis) in metres.
_ELLIPSOIDS = (
    ('pelvis', (0.105, 0.16, 0.12), TROUSERS),
    ('abdomen', (0.095, 0.145, 0.12), SHIRT),
    ('chest', (0.11, 0.16, 0.16), SHIRT),
    ('head', (0.1, 0.08, 0.115), SKIN),
)
ELLIPSOID_NAMES = tuple(e[0] for e in _ELLIPSOIDS)

# Clothing is saturated or dark: a shaded white or grey garment in front of the grey room has
# the background's own chromaticity at a lower brightness, which background subtraction with
# shadow detection (the tracker's evidence) takes for a shadow.
_PALETTES = {
    'shirt': ((200, 60, 50), (50, 90, 170), (60, 140, 80), (220, 190, 60), (150, 70, 150),
              (230, 120, 40), (40, 150, 160)),
    'trousers': ((40, 45, 70), (150, 130, 90), (120, 95, 70), (30, 30, 35), (95, 40, 40)),
    'skin': ((225, 180, 150), (190, 140, 105), (140, 95, 65), (235, 195, 170)),
    'shoes': ((25, 25, 28), (200, 60, 45), (90, 50, 30)),
    'hair': ((40, 28, 20), (90, 60, 30), (20, 20, 20), (170, 140, 90)),
}
_REFERENCE_STATURE_M = 1.75


@dataclass(frozen=True, eq=False)
class PersonAppearance:
    """Size and colours of one rendered subject.

    Attributes
    ----------
    size_scale : float
        Multiplies every radius and semi-axis (stature / 1.75 m times a build factor), > 0.
    colours : numpy.ndarray, shape (5, 3), float32
        RGB in [0, 255] per material (:data:`MATERIALS` order).
    stripe_contrast : float
        Relative amplitude of the shirt's horizontal stripes, in [0, 1).
    """

    size_scale: float = 1.0
    colours: np.ndarray = None
    stripe_contrast: float = 0.15

    def __post_init__(self):
        if not np.isfinite(self.size_scale) or not 0.3 < self.size_scale < 3.0:
            raise ConfigError(f'size_scale must be in (0.3, 3), got {self.size_scale}')
        colours = (np.array([[200, 60, 50], [40, 45, 70], [225, 180, 150], [25, 25, 28],
                             [40, 28, 20]], dtype=np.float32)
                   if self.colours is None else np.array(self.colours, dtype=np.float32))
        if colours.shape != (len(MATERIALS), 3) or not np.all((colours >= 0) & (colours <= 255)):
            raise ConfigError(f'colours must be ({len(MATERIALS)}, 3) values in [0, 255], '
                              f'got shape {colours.shape}')
        if not 0.0 <= self.stripe_contrast < 1.0:
            raise ConfigError(f'stripe_contrast must be in [0, 1), got {self.stripe_contrast}')
        colours.setflags(write=False)
        object.__setattr__(self, 'colours', colours)


def subject_appearance(subject, stature_m, rng):
    """Draw a subject's appearance: size from its stature, build and clothing colours at random.

    Parameters
    ----------
    subject : str
        Subject id (only recorded; the randomness comes from ``rng``).
    stature_m : float
        Height of the subject's skeleton (e.g. :func:`skeleton_stature_m`), metres.
    rng : numpy.random.Generator
        Draws the build factor (0.92-1.08) and one colour per material.

    Returns
    -------
    PersonAppearance
    """
    del subject
    if not np.isfinite(stature_m) or stature_m <= 0.5:
        raise ConfigError(f'stature_m must be > 0.5 m, got {stature_m}')
    build = float(rng.uniform(0.92, 1.08))
    colours = [_PALETTES[m][int(rng.integers(len(_PALETTES[m])))] for m in MATERIALS]
    return PersonAppearance(size_scale=stature_m / _REFERENCE_STATURE_M * build,
                            colours=np.array(colours, dtype=np.float32),
                            stripe_contrast=float(rng.uniform(0.0, 0.25)))


@dataclass(frozen=True, eq=False)
class PersonSolids:
    """The person's solids over ``n`` frames (world frame, metres).

    Attributes
    ----------
    cone_a, cone_b : numpy.ndarray, shape (n, c, 3), float64
        End points of the round cones (:data:`ROUND_CONE_NAMES` order).
    cone_ra, cone_rb : numpy.ndarray, shape (c,), float64
        Their end radii.
    cone_material : numpy.ndarray, shape (c,), int
    ellipsoid_centre : numpy.ndarray, shape (n, e, 3), float64
        Centres of the ellipsoids (:data:`ELLIPSOID_NAMES` order).
    ellipsoid_R : numpy.ndarray, shape (n, e, 3, 3), float64
        Their axes (columns: forward, lateral, up) in the world.
    ellipsoid_semi : numpy.ndarray, shape (e, 3), float64
        Semi-axes along those columns.
    ellipsoid_material : numpy.ndarray, shape (e,), int
    appearance : PersonAppearance
    """

    cone_a: np.ndarray
    cone_b: np.ndarray
    cone_ra: np.ndarray
    cone_rb: np.ndarray
    cone_material: np.ndarray
    ellipsoid_centre: np.ndarray
    ellipsoid_R: np.ndarray
    ellipsoid_semi: np.ndarray
    ellipsoid_material: np.ndarray
    appearance: PersonAppearance

    @property
    def n_frames(self):
        """int: Number of frames."""
        return self.cone_a.shape[0]

    def frame(self, index):
        """Return the solids of one frame (as a 1-frame PersonSolids)."""
        s = slice(index, index + 1)
        return PersonSolids(self.cone_a[s], self.cone_b[s], self.cone_ra, self.cone_rb,
                            self.cone_material, self.ellipsoid_centre[s], self.ellipsoid_R[s],
                            self.ellipsoid_semi, self.ellipsoid_material, self.appearance)

    def surface_samples(self, index, n_around=12):
        """Points on each solid's horizontal outline, for the floor shadow.

        Parameters
        ----------
        index : int
            Frame.
        n_around : int
            Points per sphere or ellipsoid outline.

        Returns
        -------
        numpy.ndarray, shape (c + e, 2 * n_around, 3), float64
            Per solid, points whose floor projections' convex hull is its overhead footprint.
        """
        theta = np.linspace(0.0, 2.0 * np.pi, n_around, endpoint=False)
        ring = np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=-1)
        cones = np.concatenate([
            self.cone_a[index][:, None] + self.cone_ra[:, None, None] * ring,
            self.cone_b[index][:, None] + self.cone_rb[:, None, None] * ring], axis=1)
        # An ellipsoid's footprint: its outline in the planes of its first two axes and of its
        # first and third (enough for an upright torso and a head).
        local = np.concatenate([
            np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=-1),
            np.stack([np.cos(theta), np.zeros_like(theta), np.sin(theta)], axis=-1)], axis=0)
        ell = self.ellipsoid_centre[index][:, None] + np.einsum(
            'eij,ej,kj->eki', self.ellipsoid_R[index], self.ellipsoid_semi, local)
        return np.concatenate([cones, ell], axis=0)


def _normalise(v):
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(norm, 1e-12)


def _frame_from(up, lateral):
    """Columns (forward, lateral, up) from an up axis and an approximate lateral (left) axis."""
    up = _normalise(up)
    lateral = _normalise(lateral - np.sum(lateral * up, axis=-1, keepdims=True) * up)
    forward = np.cross(lateral, up)
    return np.stack([forward, lateral, up], axis=-1)


def skeleton_stature_m(bone_names, bone_starts, bone_ends):
    """Stature of a CMU skeleton: head top to ankle plus a sole, median over frames.

    Parameters
    ----------
    bone_names : sequence of str
    bone_starts, bone_ends : array_like, shape (n, b, 3)
        Bones in metres, z up.

    Returns
    -------
    float
        Metres.
    """
    index = _bone_index(bone_names)
    ends = np.asarray(bone_ends, dtype=np.float64)
    top = ends[:, index['head'], 2]
    ankle = np.minimum(ends[:, index['ltibia'], 2], ends[:, index['rtibia'], 2])
    # The CMU head bone ends at the crown's base; the rendered head adds ~0.09 m above it.
    return float(np.median(top - ankle) + 0.09 + 0.07)


def _bone_index(bone_names):
    index = {str(name): i for i, name in enumerate(bone_names)}
    missing = [name for name in REQUIRED_BONES if name not in index]
    if missing:
        raise ConfigError(f'the skeleton lacks the bones {missing} (have {sorted(index)})')
    return index


def build_person(bone_names, bone_starts, bone_ends, appearance):
    """Place the person's solids on a CMU skeleton, frame by frame.

    Parameters
    ----------
    bone_names : sequence of str
        CMU bone names; must include :data:`REQUIRED_BONES`.
    bone_starts, bone_ends : array_like, shape (n, b, 3) or (b, 3)
        The bones in the world, metres, z up.
    appearance : PersonAppearance

    Returns
    -------
    PersonSolids

    Raises
    ------
    ConfigError
        On missing bones or mismatched shapes.
    """
    starts = np.asarray(bone_starts, dtype=np.float64)
    ends = np.asarray(bone_ends, dtype=np.float64)
    if starts.ndim == 2:
        starts, ends = starts[None], ends[None]
    if starts.shape != ends.shape or starts.ndim != 3 or starts.shape[1:] != (len(bone_names), 3):
        raise ConfigError(f'bone_starts and bone_ends must have shape (n, {len(bone_names)}, 3), '
                          f'got {starts.shape} and {ends.shape}')
    if not (np.all(np.isfinite(starts)) and np.all(np.isfinite(ends))):
        raise ConfigError('bones must be finite')
    index = _bone_index(bone_names)
    scale = appearance.size_scale

    def point(spec):
        bone, which = spec
        return (starts if which == 'start' else ends)[:, index[bone]]

    cone_a = np.stack([point(c[1]) for c in _ROUND_CONES], axis=1)
    cone_b = np.stack([point(c[2]) for c in _ROUND_CONES], axis=1)
    cone_ra = np.array([c[3] for c in _ROUND_CONES]) * scale
    cone_rb = np.array([c[4] for c in _ROUND_CONES]) * scale
    cone_material = np.array([c[5] for c in _ROUND_CONES])

    hips_mid = 0.5 * (ends[:, index['lhipjoint']] + ends[:, index['rhipjoint']])
    hip_lateral = ends[:, index['lhipjoint']] - ends[:, index['rhipjoint']]
    shoulder_lateral = ends[:, index['lclavicle']] - ends[:, index['rclavicle']]
    spine_base = starts[:, index['lowerback']]
    neck_base = ends[:, index['thorax']]
    waist = ends[:, index['lowerback']]
    chest_base = ends[:, index['upperback']]
    pelvis_frame = _frame_from(waist - hips_mid, hip_lateral)
    abdomen_frame = _frame_from(chest_base - spine_base, 0.5 * (hip_lateral + shoulder_lateral))
    chest_frame = _frame_from(neck_base - waist, shoulder_lateral)
    head_axis = ends[:, index['head']] - starts[:, index['upperneck']]
    head_frame = _frame_from(head_axis, shoulder_lateral)
    semi = np.array([e[1] for e in _ELLIPSOIDS]) * scale
    centres = np.stack([
        hips_mid + pelvis_frame[..., 2] * (0.35 * semi[0, 2]),
        waist + abdomen_frame[..., 0] * (0.1 * semi[1, 0]),
        neck_base - chest_frame[..., 2] * (0.75 * semi[2, 2]),
        # The head ellipsoid rises ~0.09 m above the CMU head bone's end (the crown).
        ends[:, index['head']] + head_frame[..., 2] * (0.8 * semi[3, 2] - 0.1 * scale)
        + head_frame[..., 0] * (0.15 * semi[3, 0]),
    ], axis=1)
    rotations = np.stack([pelvis_frame, abdomen_frame, chest_frame, head_frame], axis=1)
    return PersonSolids(cone_a, cone_b, cone_ra, cone_rb, cone_material, centres, rotations,
                        semi, np.array([e[2] for e in _ELLIPSOIDS]), appearance)
