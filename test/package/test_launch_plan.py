"""What each launch argument starts (hmmapf_ros.ros.launch_plan), without launch installed."""

import xml.etree.ElementTree as ElementTree

import pytest

from hmmapf_ros.errors import ConfigError
from hmmapf_ros.ros.launch_plan import command_line, NodePlan, parse_cameras, \
    play_and_track_plan, tracker_plan
from helpers.ros import require_built_package


def _by_name(plans):
    return {p.name: p for p in plans}


def _overrides(plan):
    merged = {}
    for item in plan.parameters:
        if isinstance(item, dict):
            merged.update(item)
    return merged


def test_by_default_only_the_tracker_with_the_installed_parameters():
    require_built_package()
    (tracker,) = tracker_plan({})
    assert (tracker.package, tracker.executable, tracker.name) == \
        ('hmmapf_ros', 'tracker', 'hmmapf_tracker')
    assert tracker.namespace == '' and tracker.parameters[0].endswith('config/tracker.yaml')
    # nothing the params file says is overridden but use_sim_time
    assert _overrides(tracker) == {'use_sim_time': False}


def test_the_arguments_reach_the_tracker():
    (tracker,) = tracker_plan({'namespace': '/left', 'params_file': 'mine.yaml',
                               'use_sim_time': 'true', 'world_frame': 'map',
                               'cameras': '[rig/a, rig/b]', 'frame_prefix': 'body/',
                               'calibration_file': 'rig.yaml', 'autostart': 'false'})
    assert tracker.namespace == 'left' and tracker.parameters[0] == 'mine.yaml'
    assert _overrides(tracker) == {'use_sim_time': True, 'world_frame': 'map',
                                   'cameras': ['rig/a', 'rig/b'], 'frame_prefix': 'body/',
                                   'calibration_file': 'rig.yaml', 'autostart': False}


def test_robot_state_publisher_gets_the_urdf_and_the_tracker_hands_over():
    plans = _by_name(tracker_plan({'namespace': 'left', 'robot_state_publisher': 'true'}))
    assert set(plans) == {'hmmapf_tracker', 'robot_state_publisher'}
    rsp = plans['robot_state_publisher']
    assert (rsp.package, rsp.executable, rsp.namespace) == \
        ('robot_state_publisher', 'robot_state_publisher', 'left')
    assert rsp.remappings == (('joint_states', 'hmmapf/joint_states'),)
    parameters = _overrides(rsp)
    assert 'frame_prefix' not in parameters          # the URDF's links carry it already
    links = [link.get('name') for link in ElementTree.fromstring(
        parameters['robot_description']).iter('link')]
    assert links[0] == 'world' and all(n.startswith('left/') for n in links[1:])
    # the tracker sets that node's robot_description and then sends no /tf of its own
    assert _overrides(plans['hmmapf_tracker'])['robot_state_publisher'] == \
        'robot_state_publisher'
    # frame_prefix and world_frame arguments shape the starting URDF the same way
    plans = _by_name(tracker_plan({'namespace': 'left', 'robot_state_publisher': 'true',
                                   'frame_prefix': 'p/', 'world_frame': 'map'}))
    links = [link.get('name') for link in ElementTree.fromstring(_overrides(
        plans['robot_state_publisher'])['robot_description']).iter('link')]
    assert links[0] == 'map' and all(n.startswith('p/') for n in links[1:])


def test_rviz_starts_with_the_shipped_layout_in_the_world_frame():
    require_built_package()
    plans = _by_name(tracker_plan({'rviz': 'true', 'world_frame': 'map'}))
    rviz = plans['rviz2']
    assert rviz.arguments[0] == '-d' and rviz.arguments[1].endswith('config/hmmapf.rviz')
    assert rviz.arguments[2:] == ('-f', 'map')
    assert 'rviz2' not in _by_name(tracker_plan({'rviz': 'false'}))


def test_play_and_track_ends_with_the_player_and_follows_its_clock():
    plans = _by_name(play_and_track_plan({'bag': 'b', 'rate': '0.5', 'init_mode':
                                          'ground_truth', 'cameras': 'cam0 cam1'}))
    assert set(plans) == {'hmmapf_tracker', 'player'}
    assert plans['player'].ends_launch and not plans['hmmapf_tracker'].ends_launch
    assert _overrides(plans['player']) == {'bag': 'b', 'rate': 0.5, 'publish_clock': True,
                                           'wait_for_subscribers_s': 10.0}
    assert _overrides(plans['hmmapf_tracker']) == {
        'use_sim_time': True, 'init_mode': 'ground_truth', 'cameras': ['cam0', 'cam1']}


@pytest.mark.parametrize('values, message', [
    ({}, 'bag is required'), ({'bag': 'b', 'rate': 'fast'}, 'rate must be a number'),
    ({'bag': 'b', 'rviz': 'yes please'}, 'rviz must be true or false'),
    ({'bag': 'b', 'cameras': '[cam0, 3]'}, 'cameras must list camera names'),
    ({'bag': 'b', 'cameras': 'cam0,cam0'}, 'cameras must be distinct'),
    ({'bag': 'b', 'cameras': '[cam0'}, 'cameras: not a list')])
def test_bad_arguments_are_refused_naming_them(values, message):
    with pytest.raises(ConfigError, match=message):
        play_and_track_plan(values)


def test_camera_lists_in_every_spelling():
    assert parse_cameras('') is None
    for text in ('cam0,cam1', 'cam0 cam1', ' cam0, cam1 ', '[cam0, cam1]', "['cam0','cam1']"):
        assert parse_cameras(text) == ['cam0', 'cam1']


def test_command_line_is_what_ros2_launch_runs():
    plan = NodePlan('hmmapf_ros', 'tracker', 'hmmapf_tracker', namespace='left',
                    parameters=('t.yaml', {'use_sim_time': True, 'cameras': ['a', 'b'],
                                           'rate': 0.5}),
                    remappings=(('joint_states', 'hmmapf/joint_states'),))
    assert command_line(plan, '/x/tracker') == [
        '/x/tracker', '--ros-args', '-r', '__node:=hmmapf_tracker', '-r', '__ns:=/left',
        '--params-file', 't.yaml', '-p', 'use_sim_time:=true', '-p', 'cameras:=[a, b]',
        '-p', 'rate:=0.5', '-r', 'joint_states:=hmmapf/joint_states']
