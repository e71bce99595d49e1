"""What the launch files start, as plain data: their arguments and the nodes each value gives.

``launch/tracker.launch.py`` and ``launch/play_and_track.launch.py`` declare the arguments of
:data:`TRACKER_ARGUMENTS` and :data:`PLAY_AND_TRACK_ARGUMENTS` and turn the plan that
:func:`tracker_plan` / :func:`play_and_track_plan` make of their values into launch actions
(:func:`launch_actions`). The plan itself needs neither ``launch`` nor ``launch_ros``, so what
each argument does is tested where they are not installed, and :func:`command_line` runs a
plan's processes as ``ros2 launch`` would (the tests do, over real DDS).

An argument left at ``''`` sets nothing: the node's value comes from ``params_file`` (by
default the installed ``config/<node>.yaml``), else from its settings dataclass, so every
default lives once.
"""

from dataclasses import dataclass
from pathlib import Path

import yaml

from hmmapf_ros.errors import ConfigError
from hmmapf_ros.ros.node_parameters import check_camera_names, resolve_frame_prefix, \
    TrackerNodeSettings

PACKAGE = 'hmmapf_ros'
#: The robot_state_publisher node a launch starts next to the tracker (in its namespace).
ROBOT_STATE_PUBLISHER = 'robot_state_publisher'


@dataclass(frozen=True)
class LaunchArgument:
    """One launch argument: its name, default ('' = not given; None = required), meaning."""

    name: str
    default: str
    description: str


_COMMON = (
    LaunchArgument('params_file', '', "Parameters file of the tracker; '': the installed "
                   'config/tracker.yaml'),
    LaunchArgument('world_frame', '', "The world frame (cameras' poses are looked up in it on "
                   "TF; the body's root link); '': the params file's"),
    LaunchArgument('cameras', '', "The tracker's cameras, e.g. cam0,cam1 or [cam0, cam1]; '': "
                   "the params file's"),
    LaunchArgument('frame_prefix', '', "Prefix of the body's frames; '': the params file's "
                   "(default auto: the namespace)"),
    LaunchArgument('autostart', '', 'The tracker (a lifecycle node) configures and activates '
                   "itself at start; false: it waits for change_state; '': the params file's"),
    LaunchArgument('rviz', 'false', 'Start rviz2 with config/hmmapf.rviz'),
    LaunchArgument('robot_state_publisher', 'false',
                   "Start robot_state_publisher with the tracker's URDF (the tracker hands it "
                   'over as its robot_description parameter and then sends no /tf itself)'),
)
TRACKER_ARGUMENTS = (
    LaunchArgument('namespace', '', 'Namespace of the tracker and all its topics'),
    LaunchArgument('use_sim_time', 'false', 'Follow /clock (a bag player)'),
    LaunchArgument('calibration_file', '', "Rig YAML with every camera; '': TF or the "
                   'camera_pose topics'),
) + _COMMON
PLAY_AND_TRACK_ARGUMENTS = (
    LaunchArgument('bag', None, 'Dataset bag directory (or .mcap file)'),
    LaunchArgument('rate', '1.0', 'Playback speed'),
    LaunchArgument('init_mode', 'auto', "auto, or ground_truth from the bag's "
                   '/ground_truth/joint_states'),
) + _COMMON


@dataclass(frozen=True)
class NodePlan:
    """One process a launch starts.

    Attributes
    ----------
    package, executable, name : str
    namespace : str
    parameters : tuple
        Parameter file paths (str) and dicts of name -> value, in order (later ones win).
    remappings : tuple of (str, str)
    arguments : tuple of str
        Command-line arguments before ``--ros-args``.
    ends_launch : bool
        The whole launch ends when this process exits (the player at the end of the bag).
    """

    package: str
    executable: str
    name: str
    namespace: str = ''
    parameters: tuple = ()
    remappings: tuple = ()
    arguments: tuple = ()
    ends_launch: bool = False


def _flag(values, name):
    text = str(values.get(name, 'false')).strip().lower()
    if text not in ('true', 'false', '1', '0'):
        raise ConfigError(f'launch argument {name} must be true or false, got {text!r}')
    return text in ('true', '1')


def parse_cameras(text):
    """The ``cameras`` launch argument as a list: 'cam0,cam1', 'cam0 cam1' or '[cam0, cam1]'.

    Returns
    -------
    list of str or None
        None for ''.
    """
    text = str(text).strip()
    if not text:
        return None
    if text.startswith('['):
        try:
            names = yaml.safe_load(text)
        except yaml.YAMLError as error:
            raise ConfigError(f'launch argument cameras: not a list: {error}') from None
    else:
        names = text.replace(',', ' ').split()
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ConfigError(f'launch argument cameras must list camera names, got {text!r}')
    check_camera_names(names)
    return names


def _share(*parts):
    from ament_index_python.packages import get_package_share_directory
    return str(Path(get_package_share_directory(PACKAGE), *parts))


def _tracker_overrides(values):
    overrides = {}
    for name in ('world_frame', 'frame_prefix', 'calibration_file'):
        if values.get(name):
            overrides[name] = values[name]
    if values.get('autostart'):
        overrides['autostart'] = _flag(values, 'autostart')
    cameras = parse_cameras(values.get('cameras', ''))
    if cameras is not None:
        overrides['cameras'] = cameras
    return overrides


def initial_description(namespace='', frame_prefix='', world_frame=''):
    """The URDF robot_state_publisher starts with (it refuses to start without one).

    The default body shape; the tracker hands over its own URDF (its body shape, scaled when
    the body's size is estimated) as soon as both run.

    Parameters
    ----------
    namespace : str
        The tracker's namespace.
    frame_prefix, world_frame : str
        The launch arguments ('' = the tracker's defaults: the namespace, 'world').

    Returns
    -------
    str
    """
    from hmmapf_ros.body import default_body_shape
    from hmmapf_ros.body.urdf import body_urdf
    defaults = TrackerNodeSettings()
    prefix = resolve_frame_prefix(frame_prefix or defaults.frame_prefix, f'/{namespace}')
    return body_urdf(default_body_shape(), prefix, world_frame=world_frame or
                     defaults.world_frame)


def _companions(values, namespace, use_sim_time, tracker_parameters):
    """robot_state_publisher and rviz2, as the flags ask; the tracker's parameters for them."""
    plans = []
    if _flag(values, 'robot_state_publisher'):
        tracker_parameters[ROBOT_STATE_PUBLISHER] = ROBOT_STATE_PUBLISHER
        plans.append(NodePlan(
            'robot_state_publisher', 'robot_state_publisher', ROBOT_STATE_PUBLISHER,
            namespace=namespace,
            # The URDF's links carry the prefix already: robot_state_publisher's own
            # frame_prefix stays empty, or it would prefix the world frame too.
            parameters=({'robot_description': initial_description(
                namespace, values.get('frame_prefix', ''), values.get('world_frame', '')),
                'use_sim_time': use_sim_time},),
            remappings=(('joint_states', 'hmmapf/joint_states'),)))
    if _flag(values, 'rviz'):
        arguments = ('-d', _share('config', 'hmmapf.rviz'))
        if values.get('world_frame'):
            arguments += ('-f', values['world_frame'])
        plans.append(NodePlan('rviz2', 'rviz2', 'rviz2', arguments=arguments,
                              parameters=({'use_sim_time': use_sim_time},)))
    return plans


def tracker_plan(values):
    """The processes of ``tracker.launch.py`` for its argument values.

    Parameters
    ----------
    values : dict of str to str
        :data:`TRACKER_ARGUMENTS` by name (missing ones take their defaults).

    Returns
    -------
    list of NodePlan
        The tracker, then robot_state_publisher and rviz2 if asked for.
    """
    values = {**{a.name: a.default for a in TRACKER_ARGUMENTS}, **values}
    namespace = values['namespace'].strip('/')
    use_sim_time = _flag(values, 'use_sim_time')
    tracker_parameters = {'use_sim_time': use_sim_time, **_tracker_overrides(values)}
    companions = _companions(values, namespace, use_sim_time, tracker_parameters)
    tracker = NodePlan(PACKAGE, 'tracker', 'hmmapf_tracker', namespace=namespace, parameters=(
        values['params_file'] or _share('config', 'tracker.yaml'), tracker_parameters))
    return [tracker] + companions


def play_and_track_plan(values):
    """The processes of ``play_and_track.launch.py``: the player (whose end ends the launch),
    the tracker on the player's /clock, and the companions of :func:`tracker_plan`.

    Parameters
    ----------
    values : dict of str to str
        :data:`PLAY_AND_TRACK_ARGUMENTS` by name; ``bag`` is required.

    Returns
    -------
    list of NodePlan
    """
    values = {**{a.name: a.default for a in PLAY_AND_TRACK_ARGUMENTS}, **values}
    if not values.get('bag'):
        raise ConfigError('launch argument bag is required (a dataset bag directory)')
    try:
        rate = float(values['rate'])
    except ValueError:
        raise ConfigError(f'launch argument rate must be a number, got '
                          f'{values["rate"]!r}') from None
    tracker_parameters = {'use_sim_time': True, 'init_mode': values['init_mode'],
                          **_tracker_overrides(values)}
    companions = _companions(values, '', True, tracker_parameters)
    tracker = NodePlan(PACKAGE, 'tracker', 'hmmapf_tracker', parameters=(
        values['params_file'] or _share('config', 'tracker.yaml'), tracker_parameters))
    # The player waits for the tracker's image subscriptions, plays the bag once and exits 0.
    player = NodePlan(PACKAGE, 'player', 'player', parameters=({
        'bag': values['bag'], 'rate': rate, 'publish_clock': True,
        'wait_for_subscribers_s': 10.0},), ends_launch=True)
    return [tracker, player] + companions


def _value_text(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(str(v) for v in value) + ']'
    return str(value)


def command_line(plan, executable_path):
    """The command ``ros2 launch`` runs for a plan: the executable and its ``--ros-args``.

    Parameters
    ----------
    plan : NodePlan
    executable_path : str
        Where the plan's executable is (``lib/<package>/<executable>``).

    Returns
    -------
    list of str
    """
    args = [executable_path, *plan.arguments, '--ros-args', '-r', f'__node:={plan.name}']
    if plan.namespace:
        args += ['-r', f'__ns:=/{plan.namespace}']
    for item in plan.parameters:
        if isinstance(item, dict):
            for name, value in item.items():
                args += ['-p', f'{name}:={_value_text(value)}']
        else:
            args += ['--params-file', str(item)]
    for source, target in plan.remappings:
        args += ['-r', f'{source}:={target}']
    return args


def launch_actions(plans):
    """The launch actions of a plan (needs ``launch`` and ``launch_ros``).

    Every plan becomes a ``launch_ros.actions.Node``; one that ``ends_launch`` also gets an
    ``OnProcessExit`` handler that shuts the launch down (so ``play_and_track`` ends with the
    bag).

    Parameters
    ----------
    plans : sequence of NodePlan

    Returns
    -------
    list of launch.Action
    """
    from launch.actions import EmitEvent, RegisterEventHandler
    from launch.event_handlers import OnProcessExit
    from launch.events import Shutdown
    from launch_ros.actions import Node
    actions = []
    for plan in plans:
        node = Node(package=plan.package, executable=plan.executable, name=plan.name,
                    namespace=plan.namespace, output='screen',
                    parameters=list(plan.parameters), remappings=list(plan.remappings),
                    arguments=list(plan.arguments))
        actions.append(node)
        if plan.ends_launch:
            actions.append(RegisterEventHandler(OnProcessExit(
                target_action=node,
                on_exit=[EmitEvent(event=Shutdown(reason=f'{plan.name} ended'))])))
    return actions
