"""Acclaim ASF/AMC reader with forward kinematics (CMU motion-capture conventions).

Conventions (cmu-mocap.md Sec. 3.1):

* A bone's ``axis ax ay az XYZ`` gives ``C = Rz(az) Ry(ay) Rx(ax)``; its AMC values follow its
  ``dof`` list and give ``M = Rz(rz) Ry(ry) Rx(rx)``.
* Local to global: ``L = L_parent C M C^-1`` and ``end = start + L (direction * length)``,
  with the root's rotation built the same way from its ``axis`` order and ``orientation``.
* Lengths and root translation in ASF units: metres = value / units_length * 0.0254
  (CMU: ``length 0.45``, so mm = value / 0.45 * 25.4).
* CMU's world is y up; it is converted to this library's z-up world with
  ``(x, y, z) -> (x, -z, y)`` (a proper rotation, Rx(+90 deg)).

All returned positions are in metres, in the z-up world.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hmmapf_ros.errors import MocapFormatError

INCH_M = 0.0254
#: CMU y-up world -> z-up world: (x, y, z) -> (x, -z, y).
R_ZUP_YUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
_DOF_ORDER = ('rx', 'ry', 'rz')
_ROOT_CHANNELS = ('TX', 'TY', 'TZ', 'RX', 'RY', 'RZ')


def _rot(axis, angle):
    """Rotations about one axis ('x', 'y', 'z') for an array of angles (radians) -> (..., 3, 3)."""
    angle = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(angle), np.zeros_like(angle)
    if axis == 'x':
        rows = ((o, z, z), (z, c, -s), (z, s, c))
    elif axis == 'y':
        rows = ((c, z, s), (z, o, z), (-s, z, c))
    else:
        rows = ((c, -s, z), (s, c, z), (z, z, o))
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def euler_matrix(angles, order):
    """Rotation for Euler angles applied in ``order`` (first letter applied first).

    Parameters
    ----------
    angles : array_like, shape (..., 3)
        Angles about x, y and z (always in x, y, z slots), radians.
    order : str
        Application order, e.g. 'XYZ' gives ``Rz Ry Rx``.

    Returns
    -------
    numpy.ndarray, shape (..., 3, 3)
    """
    angles = np.asarray(angles, dtype=np.float64)
    out = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    for letter in order.upper():
        k = 'XYZ'.index(letter)
        out = _rot(letter.lower(), angles[..., k]) @ out
    return out


@dataclass(frozen=True, eq=False)
class AsfBone:
    """One bone of an ASF skeleton (lengths in metres, y-up CMU frame, angles radians).

    Attributes
    ----------
    name : str
    parent : str
        Parent bone name, 'root' for the root's children.
    direction : numpy.ndarray, shape (3,)
        Unit direction in the (y-up) world at rest.
    length_m : float
    C : numpy.ndarray, shape (3, 3)
        The axis frame ``C`` (from ``axis``).
    dofs : tuple of str
        The AMC channels in file order (subset of 'rx', 'ry', 'rz').
    """

    name: str
    parent: str
    direction: np.ndarray
    length_m: float
    C: np.ndarray
    dofs: tuple


@dataclass(frozen=True, eq=False)
class AsfSkeleton:
    """A parsed ASF skeleton.

    Attributes
    ----------
    name : str
        The file stem (e.g. '07').
    bones : tuple of AsfBone
        In topological order (every parent before its children).
    root_order : tuple of str
        The root's AMC channels, e.g. ('TX', 'TY', 'TZ', 'RX', 'RY', 'RZ').
    root_axis : str
        The root's rotation order, e.g. 'XYZ'.
    root_position_m : numpy.ndarray, shape (3,)
    root_C : numpy.ndarray, shape (3, 3)
        The root's orientation matrix.
    length_to_m : float
        Metres per ASF length unit.
    angle_to_rad : float
        Radians per ASF angle unit.
    """

    name: str
    bones: tuple
    root_order: tuple
    root_axis: str
    root_position_m: np.ndarray
    root_C: np.ndarray
    length_to_m: float
    angle_to_rad: float

    @property
    def bone_names(self):
        """tuple of str: Bone names in topological order."""
        return tuple(b.name for b in self.bones)

    def bone(self, name):
        """Return the bone called ``name`` (MocapFormatError if absent)."""
        for b in self.bones:
            if b.name == name:
                return b
        raise MocapFormatError(f'{self.name}: skeleton has no bone {name!r}')


class _Lines:
    """Iterate over meaningful lines with their numbers, for error messages."""

    def __init__(self, path):
        self.path = Path(path)
        try:
            text = self.path.read_text(encoding='utf-8', errors='replace')
        except OSError as exc:
            raise MocapFormatError(f'cannot read {self.path}: {exc}') from None
        self.lines = text.splitlines()

    def error(self, lineno, message):
        return MocapFormatError(f'{self.path}:{lineno}: {message}')


def _floats(lines, lineno, tokens, count, what):
    if len(tokens) < count:
        raise lines.error(lineno, f'{what}: expected {count} numbers, got {len(tokens)}')
    try:
        return [float(t) for t in tokens[:count]]
    except ValueError:
        raise lines.error(lineno, f'{what}: expected numbers, got {" ".join(tokens)!r}') from None


def read_asf(path):
    """Parse an ASF skeleton file.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    AsfSkeleton

    Raises
    ------
    MocapFormatError
        With the file name and line number when the file is malformed.
    """
    lines = _Lines(path)
    section = None
    length_unit = 1.0
    angle_unit = np.pi / 180.0
    root = {'order': _ROOT_CHANNELS, 'axis': 'XYZ', 'position': [0.0] * 3,
            'orientation': [0.0] * 3}
    raw_bones = {}
    bone_order = []
    current = None
    parents = {}
    for lineno, raw in enumerate(lines.lines, start=1):
        line = raw.split('#', 1)[0].strip()
        if not line:
            continue
        tokens = line.split()
        key = tokens[0]
        if key.startswith(':'):
            section = key[1:].lower()
            if section in ('version', 'name', 'documentation'):
                continue
            if section not in ('units', 'root', 'bonedata', 'hierarchy'):
                raise lines.error(lineno, f'unknown section {key!r}')
            continue
        if section in ('version', 'name', 'documentation'):
            continue
        if section == 'units':
            if key == 'length':
                length_unit = _floats(lines, lineno, tokens[1:], 1, 'units length')[0]
                if length_unit <= 0:
                    raise lines.error(lineno, f'units length must be > 0, got {length_unit}')
            elif key == 'angle':
                if len(tokens) < 2 or tokens[1].lower() not in ('deg', 'rad'):
                    raise lines.error(lineno, "units angle must be 'deg' or 'rad'")
                angle_unit = np.pi / 180.0 if tokens[1].lower() == 'deg' else 1.0
        elif section == 'root':
            if key == 'order':
                order = tuple(t.upper() for t in tokens[1:])
                if not order or any(t not in _ROOT_CHANNELS for t in order):
                    raise lines.error(lineno, f'bad root order {" ".join(tokens[1:])!r}')
                root['order'] = order
            elif key == 'axis':
                if len(tokens) < 2 or sorted(tokens[1].upper()) != ['X', 'Y', 'Z']:
                    raise lines.error(lineno, 'root axis must be a permutation of XYZ')
                root['axis'] = tokens[1].upper()
            elif key in ('position', 'orientation'):
                root[key] = _floats(lines, lineno, tokens[1:], 3, f'root {key}')
        elif section == 'bonedata':
            if key == 'begin':
                current = {'line': lineno, 'dofs': ()}
            elif key == 'end':
                if current is None:
                    raise lines.error(lineno, "'end' without 'begin'")
                for field in ('name', 'direction', 'length', 'axis'):
                    if field not in current:
                        raise lines.error(current['line'], f'bone without {field!r}')
                if current['name'] in raw_bones:
                    raise lines.error(lineno, f'duplicate bone {current["name"]!r}')
                raw_bones[current['name']] = current
                bone_order.append(current['name'])
                current = None
            elif current is None:
                raise lines.error(lineno, f'{key!r} outside a begin/end block')
            elif key == 'name':
                if len(tokens) < 2:
                    raise lines.error(lineno, 'bone name missing')
                current['name'] = tokens[1]
            elif key == 'direction':
                current['direction'] = _floats(lines, lineno, tokens[1:], 3, 'direction')
            elif key == 'length':
                current['length'] = _floats(lines, lineno, tokens[1:], 1, 'length')[0]
            elif key == 'axis':
                current['axis'] = _floats(lines, lineno, tokens[1:], 3, 'axis')
                order = tokens[4].upper() if len(tokens) > 4 else 'XYZ'
                if sorted(order) != ['X', 'Y', 'Z']:
                    raise lines.error(lineno, f'bad axis order {order!r}')
                current['axis_order'] = order
            elif key == 'dof':
                dofs = tuple(t.lower() for t in tokens[1:])
                bad = [d for d in dofs if d not in _DOF_ORDER]
                if bad:
                    raise lines.error(lineno, f'unsupported dof {bad[0]!r} (rx, ry, rz only)')
                current['dofs'] = dofs
        elif section == 'hierarchy':
            if key in ('begin', 'end'):
                continue
            for child in tokens[1:]:
                if child in parents:
                    raise lines.error(lineno, f'bone {child!r} has two parents')
                parents[child] = key
        else:
            raise lines.error(lineno, f'unexpected line outside any section: {line!r}')
    if current is not None:
        raise lines.error(current['line'], "bone block without 'end'")
    if not raw_bones:
        raise lines.error(len(lines.lines), 'no bones found (missing :bonedata?)')
    for name in bone_order:
        if name not in parents:
            raise lines.error(raw_bones[name]['line'], f'bone {name!r} is not in :hierarchy')
    for child, parent in parents.items():
        if child not in raw_bones:
            raise lines.error(len(lines.lines), f':hierarchy names unknown bone {child!r}')
        if parent != 'root' and parent not in raw_bones:
            raise lines.error(len(lines.lines), f':hierarchy names unknown parent {parent!r}')

    to_m = INCH_M / length_unit
    ordered = []
    placed = {'root'}
    pending = list(bone_order)
    while pending:
        ready = [n for n in pending if parents[n] in placed]
        if not ready:
            raise lines.error(len(lines.lines), f'cycle in :hierarchy among {pending}')
        for name in ready:
            rb = raw_bones[name]
            direction = np.asarray(rb['direction'])
            norm = np.linalg.norm(direction)
            if rb['length'] != 0.0 and norm == 0.0:
                raise lines.error(rb['line'], f'bone {name!r} has a zero direction')
            ordered.append(AsfBone(
                name=name, parent=parents[name],
                direction=direction / norm if norm > 0 else direction,
                length_m=rb['length'] * to_m,
                C=euler_matrix(np.asarray(rb['axis']) * angle_unit, rb['axis_order']),
                dofs=rb['dofs']))
            placed.add(name)
            pending.remove(name)
    return AsfSkeleton(
        name=lines.path.stem, bones=tuple(ordered), root_order=tuple(root['order']),
        root_axis=root['axis'], root_position_m=np.asarray(root['position']) * to_m,
        root_C=euler_matrix(np.asarray(root['orientation']) * angle_unit, root['axis']),
        length_to_m=to_m, angle_to_rad=angle_unit)


@dataclass(frozen=True, eq=False)
class AmcMotion:
    """A parsed AMC motion: per-frame channel values (file units: degrees, ASF lengths).

    Attributes
    ----------
    name : str
        The file stem (e.g. '07_01').
    frame_numbers : numpy.ndarray, shape (n,), int
    channels : dict of str -> numpy.ndarray, shape (n, k)
        Per bone (and 'root') its values in the order of its ``dof`` list (root: root order).
    dropped_last_frame : bool
        True if an incomplete last frame was dropped.
    """

    name: str
    frame_numbers: np.ndarray
    channels: dict
    dropped_last_frame: bool = False

    @property
    def n_frames(self):
        """int: Number of frames."""
        return len(self.frame_numbers)


def read_amc(path, skeleton, drop_incomplete_last_frame=False):
    """Parse an AMC motion file against its skeleton.

    Parameters
    ----------
    path : str or os.PathLike
    skeleton : AsfSkeleton
    drop_incomplete_last_frame : bool
        If True, a last frame that lacks bones (a file cut off in its last frame, like the
        public copy of CMU 07_12) is dropped and reported in
        :attr:`AmcMotion.dropped_last_frame`; otherwise it is an error.

    Returns
    -------
    AmcMotion

    Raises
    ------
    MocapFormatError
        With the file name and line number on malformed lines, unknown bones, wrong value
        counts, or frames missing a bone.
    """
    lines = _Lines(path)
    expected = {b.name: len(b.dofs) for b in skeleton.bones if b.dofs}
    expected['root'] = len(skeleton.root_order)
    values = {name: [] for name in expected}
    frame_numbers = []
    seen = None
    frame_line = 0

    def close_frame():
        if seen is not None and len(seen) != len(expected):
            missing = sorted(set(expected) - seen)
            raise lines.error(frame_line, f'frame {frame_numbers[-1]} lacks {missing[:5]}')

    for lineno, raw in enumerate(lines.lines, start=1):
        line = raw.strip()
        if not line or line.startswith('#') or line.startswith(':'):
            continue
        tokens = line.split()
        if len(tokens) == 1 and tokens[0].isdigit():
            close_frame()
            frame_numbers.append(int(tokens[0]))
            seen = set()
            frame_line = lineno
            continue
        if seen is None:
            raise lines.error(lineno, f'data before the first frame number: {line[:40]!r}')
        name = tokens[0]
        if name not in expected:
            if any(b.name == name for b in skeleton.bones):
                raise lines.error(lineno, f'bone {name!r} has no dof in {skeleton.name}.asf')
            raise lines.error(lineno, f'unknown bone {name!r} (not in {skeleton.name}.asf)')
        if name in seen:
            raise lines.error(lineno, f'bone {name!r} twice in frame {frame_numbers[-1]}')
        if len(tokens) - 1 != expected[name]:
            raise lines.error(lineno, f'bone {name!r}: expected {expected[name]} values, '
                                      f'got {len(tokens) - 1}')
        try:
            values[name].append([float(t) for t in tokens[1:]])
        except ValueError:
            raise lines.error(lineno, f'bone {name!r}: non-numeric value in {line!r}') from None
        seen.add(name)
    dropped = False
    if drop_incomplete_last_frame and seen is not None and len(seen) != len(expected) \
            and len(frame_numbers) > 1:
        for name in seen:
            values[name].pop()
        frame_numbers.pop()
        dropped = True
    else:
        close_frame()
    if not frame_numbers:
        raise lines.error(len(lines.lines), 'no frames found')
    channels = {name: np.asarray(v, dtype=np.float64).reshape(len(frame_numbers), -1)
                for name, v in values.items()}
    for name, arr in channels.items():
        if not np.all(np.isfinite(arr)):
            raise MocapFormatError(f'{lines.path}: non-finite values for bone {name!r}')
    return AmcMotion(name=lines.path.stem, frame_numbers=np.asarray(frame_numbers),
                     channels=channels, dropped_last_frame=dropped)


@dataclass(frozen=True, eq=False)
class AcclaimPose:
    """Forward kinematics of an ASF/AMC motion, in the z-up world, metres.

    Attributes
    ----------
    bone_names : tuple of str
        Topological order.
    root_position : numpy.ndarray, shape (n, 3)
    bone_starts, bone_ends : numpy.ndarray, shape (n, n_bones, 3)
    global_rotations : numpy.ndarray, shape (n, n_bones, 3, 3)
        ``L`` of each bone: the rotation from its rest pose to the current pose, world frame.
    axis_frames : numpy.ndarray, shape (n, n_bones, 3, 3)
        ``L C``: the bone's local axis frame in the world (columns = its x, y, z axes).
    """

    bone_names: tuple
    root_position: np.ndarray
    bone_starts: np.ndarray
    bone_ends: np.ndarray
    global_rotations: np.ndarray
    axis_frames: np.ndarray

    def end(self, name):
        """Return the end points (n, 3) of the bone ``name``."""
        return self.bone_ends[:, self.bone_names.index(name)]


def acclaim_forward_kinematics(skeleton, motion, frames=None):
    """Compute every bone's start and end for the frames of a motion (vectorised over frames).

    Parameters
    ----------
    skeleton : AsfSkeleton
    motion : AmcMotion
    frames : array_like of int, optional
        Indices (0-based rows) of the frames to compute; all by default.

    Returns
    -------
    AcclaimPose
        In the z-up world, metres.
    """
    rows = np.arange(motion.n_frames) if frames is None else np.asarray(frames)
    n = len(rows)
    root_vals = motion.channels['root'][rows]
    trans = np.zeros((n, 3))
    rot = np.zeros((n, 3))
    for k, ch in enumerate(skeleton.root_order):
        if ch[0] == 'T':
            trans[:, 'XYZ'.index(ch[1])] = root_vals[:, k] * skeleton.length_to_m
        else:
            rot[:, 'XYZ'.index(ch[1])] = root_vals[:, k] * skeleton.angle_to_rad
    M_root = euler_matrix(rot, skeleton.root_axis)
    L_root = skeleton.root_C @ M_root @ skeleton.root_C.T
    root_pos = skeleton.root_position_m + trans
    L = {'root': L_root}
    end = {'root': root_pos}
    starts, ends, rots, frames_ax = [], [], [], []
    for bone in skeleton.bones:
        ang = np.zeros((n, 3))
        if bone.dofs:
            vals = motion.channels[bone.name][rows] * skeleton.angle_to_rad
            for k, d in enumerate(bone.dofs):
                ang[:, _DOF_ORDER.index(d)] = vals[:, k]
        M = euler_matrix(ang, 'XYZ')
        Lb = L[bone.parent] @ bone.C @ M @ bone.C.T
        start = end[bone.parent]
        stop = start + Lb @ (bone.direction * bone.length_m)
        L[bone.name] = Lb
        end[bone.name] = stop
        starts.append(start)
        ends.append(stop)
        rots.append(Lb)
        frames_ax.append(Lb @ bone.C)
    # CMU's y-up world -> z-up world.
    R = R_ZUP_YUP
    return AcclaimPose(
        bone_names=skeleton.bone_names,
        root_position=root_pos @ R.T,
        bone_starts=np.stack(starts, axis=1) @ R.T,
        bone_ends=np.stack(ends, axis=1) @ R.T,
        global_rotations=R @ np.stack(rots, axis=1) @ R.T,
        axis_frames=R @ np.stack(frames_ax, axis=1))
