"""A URDF of the 31-DOF, 10-cone body model, whose joints are exactly the JointState names.

:func:`body_urdf` writes the model of :mod:`hmmapf_ros.body.kinematics` as a URDF, so that
``robot_state_publisher`` (fed ``hmmapf/joint_states`` and ``robot_description``), RViz's
RobotModel display and tf2 lookups see the tracked body. The tree:

* the pelvis floats: prismatic ``pelvis_tx``, ``pelvis_ty``, ``pelvis_tz`` along the world's
  axes, then revolute ``pelvis_rz``, ``pelvis_rx``, ``pelvis_ry`` (``E = Rz Rx Ry``);
* every other joint enters inverted (``R_child = R_parent Offset E(a)^T`` with
  ``E(a)^T = Ry(-a_y) Rx(-a_x) Rz(-a_z)``): a fixed joint holds the constant offset rotation and
  the joint's position, then revolute joints about -y, -x and -z in that order, each named as
  its DOF (a joint with fewer DOF skips the others: the knees and elbows only -y);
* fixed joints place the 16 marker frames (``<prefix>marker_<name>``, :data:`MARKER_FRAMES`):
  the 15 markers but ``thorax``, which is the midpoint of two points on different links
  (``torso_top`` on the pelvis and ``chest`` on the chest), as in the body model, so it has
  no fixed frame; those two have frames instead.

The root link is the world frame (``world``); the others are named ``<prefix><part>``
(``pelvis``, ``left_thigh``, ..., ``chest``, the clavicles, ``head``); intermediate links between
the revolute joints of one body joint are ``<prefix><dof>_link``. Cones are drawn as cylinders
of the mean radius (visual only). Pure Python: no ROS needed.

The frames the tracker broadcasts itself (:func:`part_frame_names`, ``publish_tf``) are named
from the same tables: the 10 links that carry a cone (:data:`CONE_LINKS`) and the 16 marker
frames, each with the pose the URDF gives it, so ``/tf`` names the same frames whether the
tracker or ``robot_state_publisher`` makes it (the latter adds the URDF's other links: the
chest, the clavicles and the links between the revolute joints).
"""

from xml.sax.saxutils import quoteattr

import numpy as np

from hmmapf_ros.body.kinematics import (
    CONE_NAMES, MARKER_NAMES, SHOULDER_OFFSET, X_ROT_180, X_ROT_270, X_ROT_90, Y_ROT_180)

#: Marker name -> (link it sits on, position in that link's frame as a function of the lengths).
#: 'thorax' is (torso_top + chest) / 2 (see the module docstring).
_MARKER_FRAMES = {
    'torso_top': ('pelvis', lambda L: (0.0, 0.0, L[0])),
    'pelvis': ('pelvis', lambda L: (0.0, 0.0, 0.0)),
    'chest': ('chest', lambda L: (0.0, 0.0, -L[0])),
    'left_shoulder': ('left_upper_arm', lambda L: (0.0, 0.0, 0.0)),
    'left_elbow': ('left_forearm', lambda L: (0.0, 0.0, 0.0)),
    'left_wrist': ('left_forearm', lambda L: (0.0, 0.0, -L[11])),
    'right_shoulder': ('right_upper_arm', lambda L: (0.0, 0.0, 0.0)),
    'right_elbow': ('right_forearm', lambda L: (0.0, 0.0, 0.0)),
    'right_wrist': ('right_forearm', lambda L: (0.0, 0.0, -L[15])),
    'left_hip': ('left_thigh', lambda L: (0.0, 0.0, 0.0)),
    'left_knee': ('left_calf', lambda L: (0.0, 0.0, 0.0)),
    'left_ankle': ('left_calf', lambda L: (0.0, 0.0, L[3])),
    'right_hip': ('right_thigh', lambda L: (0.0, 0.0, 0.0)),
    'right_knee': ('right_calf', lambda L: (0.0, 0.0, 0.0)),
    'right_ankle': ('right_calf', lambda L: (0.0, 0.0, L[7])),
    'head': ('head', lambda L: (0.0, 0.0, L[17])),
}

# Body joint: (parent link, child link, position in the parent (f(L)), offset rotation,
# DOF names in the order -y, -x, -z; None where the joint has no such DOF).
_JOINTS = (
    ('pelvis', 'left_thigh', lambda L: (0.0, L[1], 0.0), Y_ROT_180,
     ('lhip_ry', 'lhip_rx', 'lhip_rz')),
    ('left_thigh', 'left_calf', lambda L: (0.0, 0.0, L[2]), np.eye(3), ('lknee_ry', None, None)),
    ('pelvis', 'right_thigh', lambda L: (0.0, -L[5], 0.0), Y_ROT_180,
     ('rhip_ry', 'rhip_rx', 'rhip_rz')),
    ('right_thigh', 'right_calf', lambda L: (0.0, 0.0, L[6]), np.eye(3),
     ('rknee_ry', None, None)),
    ('pelvis', 'chest', lambda L: (0.0, 0.0, 0.0), X_ROT_180, ('thorax_ry', None, 'thorax_rz')),
    ('chest', 'left_clavicle', lambda L: (0.0, 0.0, -L[0]), X_ROT_90,
     ('lclavicle_ry', 'lclavicle_rx', None)),
    ('left_clavicle', 'left_upper_arm', lambda L: (0.0, 0.0, -L[9]), SHOULDER_OFFSET,
     ('lshoulder_ry', 'lshoulder_rx', 'lshoulder_rz')),
    ('left_upper_arm', 'left_forearm', lambda L: (0.0, 0.0, -L[10]), np.eye(3),
     ('lelbow_ry', None, None)),
    ('chest', 'right_clavicle', lambda L: (0.0, 0.0, -L[0]), X_ROT_270,
     ('rclavicle_ry', 'rclavicle_rx', None)),
    ('right_clavicle', 'right_upper_arm', lambda L: (0.0, 0.0, -L[13]), SHOULDER_OFFSET,
     ('rshoulder_ry', 'rshoulder_rx', 'rshoulder_rz')),
    ('right_upper_arm', 'right_forearm', lambda L: (0.0, 0.0, -L[14]), np.eye(3),
     ('relbow_ry', None, None)),
    ('chest', 'head', lambda L: (0.0, 0.0, -L[0]), X_ROT_180, ('head_ry', 'head_rx', 'head_rz')),
)
_AXES = ((0.0, -1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.0, -1.0))
#: The link each cone is drawn on (the torso cone on the pelvis link).
CONE_LINKS = dict(zip(CONE_NAMES, ('pelvis', 'left_thigh', 'left_calf', 'right_thigh',
                                   'right_calf', 'left_upper_arm', 'left_forearm',
                                   'right_upper_arm', 'right_forearm', 'head')))
#: The marker frames of the URDF and of the tracker's TF, in this order (the 'thorax' marker is
#: the midpoint of torso_top and chest).
MARKER_FRAMES = tuple(_MARKER_FRAMES)
_HEAD, _THORAX = CONE_NAMES.index('head'), MARKER_NAMES.index('thorax')
# Each marker frame's row in the body model's markers followed by torso_top and chest.
_MARKER_FRAME_SOURCE = np.array(
    [MARKER_NAMES.index(m) if m in MARKER_NAMES else len(MARKER_NAMES) + ('torso_top',
     'chest').index(m) for m in MARKER_FRAMES], dtype=np.intp)


def matrix_to_rpy(rotation):
    """URDF roll, pitch, yaw (fixed axes x, y, z: R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation."""
    r = np.asarray(rotation, dtype=np.float64)
    pitch = float(np.arcsin(np.clip(-r[2, 0], -1.0, 1.0)))
    if abs(r[2, 0]) < 1.0 - 1e-12:
        roll = float(np.arctan2(r[2, 1], r[2, 2]))
        yaw = float(np.arctan2(r[1, 0], r[0, 0]))
    else:                                   # gimbal lock: put it all in yaw
        roll = 0.0
        yaw = float(np.arctan2(-r[0, 1], r[1, 1]))
    return roll, pitch, yaw


def _f(values):
    return ' '.join(repr(float(v)) for v in values)


def _link(name, visual=None):
    if visual is None:
        return f'  <link name={quoteattr(name)}/>'
    return f'  <link name={quoteattr(name)}>\n{visual}\n  </link>'


def _joint(name, kind, parent, child, xyz=(0, 0, 0), rpy=(0, 0, 0), axis=None):
    lines = [f'  <joint name={quoteattr(name)} type="{kind}">',
             f'    <parent link={quoteattr(parent)}/>', f'    <child link={quoteattr(child)}/>',
             f'    <origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/>']
    if axis is not None:
        lines.append(f'    <axis xyz="{_f(axis)}"/>')
        if kind == 'prismatic':
            lines.append('    <limit lower="-1000" upper="1000" effort="0" velocity="100"/>')
    lines.append('  </joint>')
    return '\n'.join(lines)


def _cone_visual(shape, index):
    length = float(shape.cone_axis_lengths_m[index])
    radius = float(np.mean(shape.radii_m[index]) * np.mean(shape.scales[index]))
    return (f'    <visual>\n      <origin xyz="0 0 {repr(0.5 * length)}" rpy="0 0 0"/>\n'
            f'      <geometry><cylinder radius="{repr(radius)}" length="{repr(abs(length))}"/>'
            f'</geometry>\n      <material name="hmmapf_blue"><color rgba="0.2 0.6 1.0 0.6"/>'
            f'</material>\n    </visual>')


def body_urdf(shape, prefix='', name='hmmapf_body', world_frame='world'):
    """The URDF (XML text) of a body shape.

    Parameters
    ----------
    shape : hmmapf_ros.body.BodyShape
    prefix : str
        Put before every link name but the root (e.g. 'left/'), as the node's
        ``frame_prefix`` does for TF.
    name : str
        The robot's name.
    world_frame : str
        The root link: the world frame the pelvis translation is measured in.

    Returns
    -------
    str
    """
    L = np.asarray(shape.lengths_m, dtype=np.float64)
    visuals = {CONE_LINKS[c]: _cone_visual(shape, i) for i, c in enumerate(CONE_NAMES)}
    p = prefix
    parts = ['<?xml version="1.0"?>', f'<robot name={quoteattr(name)}>', _link(world_frame)]
    # The floating pelvis: x, y, z along the world's axes, then E = Rz Rx Ry.
    chain = [('pelvis_tx', 'prismatic', (1, 0, 0)), ('pelvis_ty', 'prismatic', (0, 1, 0)),
             ('pelvis_tz', 'prismatic', (0, 0, 1)), ('pelvis_rz', 'revolute', (0, 0, 1)),
             ('pelvis_rx', 'revolute', (1, 0, 0)), ('pelvis_ry', 'revolute', (0, 1, 0))]
    parent = world_frame
    for k, (dof, kind, axis) in enumerate(chain):
        child = f'{p}pelvis' if k == len(chain) - 1 else f'{p}{dof}_link'
        parts.append(_link(child, visuals.get('pelvis') if child == f'{p}pelvis' else None))
        parts.append(_joint(dof, kind if kind == 'prismatic' else 'continuous', parent, child,
                            axis=axis))
        parent = child
    for parent_part, child_part, position, offset, dofs in _JOINTS:
        frame = f'{p}{child_part}_offset'
        parts.append(_link(frame))
        parts.append(_joint(f'{child_part}_offset', 'fixed', f'{p}{parent_part}', frame,
                            xyz=position(L), rpy=matrix_to_rpy(offset)))
        present = [(dof, axis) for dof, axis in zip(dofs, _AXES) if dof is not None]
        parent = frame
        for k, (dof, axis) in enumerate(present):
            child = f'{p}{child_part}' if k == len(present) - 1 else f'{p}{dof}_link'
            parts.append(_link(child, visuals.get(child_part) if child == f'{p}{child_part}'
                               else None))
            parts.append(_joint(dof, 'continuous', parent, child, axis=axis))
            parent = child
    for marker, (link, position) in _MARKER_FRAMES.items():
        frame = f'{p}marker_{marker}'
        parts.append(_link(frame))
        parts.append(_joint(f'marker_{marker}', 'fixed', f'{p}{link}', frame,
                            xyz=position(L)))
    parts.append('</robot>')
    return '\n'.join(parts) + '\n'


def part_frames(geometry, prefix=''):
    """The frames the tracker broadcasts on TF: the cones' links and the marker frames.

    Parameters
    ----------
    geometry : hmmapf_ros.body.BodyGeometry
        The posed body of one pose (:func:`hmmapf_ros.body.forward_kinematics`).
    prefix : str
        As :func:`body_urdf`'s.

    Returns
    -------
    list of (str, numpy.ndarray (3, 3), numpy.ndarray (3,))
        ``(frame, R_world_frame, t_world_frame)``: the 10 part links of :func:`body_urdf`
        and its 16 marker frames ``<prefix>marker_<name>`` (:data:`MARKER_FRAMES`), with the
        same names and poses (the marker frames are aligned with the world: the URDF's fixed
        joints turn them with their link, TF's aligned ones are easier to read).
    """
    rotations, translations = part_frame_arrays(geometry)
    return list(zip(part_frame_names(prefix), rotations, translations))


def part_frame_names(prefix=''):
    """tuple of str: the names of :func:`part_frames`' frames, in its order (26 names)."""
    return tuple(f'{prefix}{CONE_LINKS[c]}' for c in CONE_NAMES) + tuple(
        f'{prefix}marker_{m}' for m in MARKER_FRAMES)


def marker_frame_positions(geometry):
    """The origins of the 16 marker frames (:data:`MARKER_FRAMES` order) of one posed body.

    The body model's 15 markers but ``thorax``, and the two points it is the midpoint of:
    ``chest`` is the head cone's origin (the chest link's end) and ``torso_top`` is then
    ``2 thorax - chest``.

    Parameters
    ----------
    geometry : hmmapf_ros.body.BodyGeometry
        The posed body of one pose.

    Returns
    -------
    numpy.ndarray, shape (16, 3), float64
        Metres, in the world.
    """
    markers = geometry.markers[0]
    chest = geometry.t_world_part[0, _HEAD]
    points = np.concatenate([markers, [2.0 * markers[_THORAX] - chest, chest]])
    return points[_MARKER_FRAME_SOURCE]


def part_frame_arrays(geometry):
    """The poses of :func:`part_frames`' frames as arrays.

    Parameters
    ----------
    geometry : hmmapf_ros.body.BodyGeometry
        The posed body of one pose.

    Returns
    -------
    R_world_frame : numpy.ndarray, shape (26, 3, 3), float64
        The 10 parts' rotations, then the identity for each of the 16 marker frames.
    t_world_frame : numpy.ndarray, shape (26, 3), float64
        The parts' origins, then the marker frames' origins, in the world (the geometry's
        units).
    """
    markers = marker_frame_positions(geometry)
    rotations = np.concatenate([geometry.R_world_part[0],
                                np.broadcast_to(np.eye(3), (len(markers), 3, 3))])
    translations = np.concatenate([geometry.t_world_part[0], markers])
    return rotations, translations
