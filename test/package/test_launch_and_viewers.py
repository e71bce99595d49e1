"""The launch files and viewer layouts name executables, parameters and topics that exist.

`launch` and `launch_ros` have no Jazzy wheels, so here the launch files are compiled and read;
what they start is hmmapf_ros.ros.launch_plan's plan, checked here (every executable one the
package installs or depends on, every parameter one the node declares) and run for real in
test/graph/test_launch.py.
"""

import ast
import json

import pytest
import yaml

from helpers.paths import REPO
from hmmapf_ros.ros.node_parameters import NODE_TABLES

LAUNCH = sorted((REPO / 'launch').glob('*.launch.py'))
OUTPUT_TOPICS = {'/hmmapf/visualization', '/hmmapf/debug/cam0/image', '/hmmapf/estimate',
                 '/diagnostics'}


def _executables():
    lines = (REPO / 'resource' / 'executables.txt').read_text().splitlines()
    return {line.split()[0] for line in lines if line.strip() and not line.startswith('#')}


def _calls(tree, name):
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call) and (
        getattr(n.func, 'id', None) == name or getattr(n.func, 'attr', None) == name)]


def _keyword(call, key):
    return next((k.value for k in call.keywords if k.arg == key), None)


def test_the_launch_files_exist_and_compile():
    assert {p.name for p in LAUNCH} == {'tracker.launch.py', 'play_and_track.launch.py'}
    for path in LAUNCH:
        compile(path.read_text(), str(path), 'exec')


def _every_plan():
    from hmmapf_ros.ros.launch_plan import play_and_track_plan, tracker_plan
    flags = {'rviz': 'true', 'robot_state_publisher': 'true', 'cameras': 'cam0,cam1',
             'world_frame': 'map', 'frame_prefix': 'auto'}
    return tracker_plan({'namespace': 'left', 'calibration_file': 'rig.yaml', **flags}) + \
        play_and_track_plan({'bag': 'some_bag', **flags})


@pytest.mark.parametrize('path', LAUNCH, ids=lambda p: p.name)
def test_the_launch_files_declare_the_plans_arguments(path):
    """Each launch file declares its argument table and starts what the plan makes of it."""
    tree = ast.parse(path.read_text())
    table = {'tracker.launch.py': 'TRACKER_ARGUMENTS',
             'play_and_track.launch.py': 'PLAY_AND_TRACK_ARGUMENTS'}[path.name]
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    plan = table.replace('_ARGUMENTS', '').lower() + '_plan'
    assert {table, plan, 'launch_actions', 'DeclareLaunchArgument', 'OpaqueFunction'} <= names


def test_the_plans_start_real_executables_with_declared_parameters():
    package = (REPO / 'package.xml').read_text()
    for plan in _every_plan():
        if plan.package != 'hmmapf_ros':        # robot_state_publisher and rviz2
            assert f'<exec_depend>{plan.package}</exec_depend>' in package
            continue
        assert plan.executable in _executables()
        declared = {s.name for s in NODE_TABLES[plan.executable][0]} | {'use_sim_time'}
        for item in plan.parameters:
            if isinstance(item, dict):
                assert set(item) <= declared, set(item) - declared
    assert 'launch' in package
    assert 'install(DIRECTORY launch/' in (REPO / 'CMakeLists.txt').read_text()


def test_the_viewer_layouts_show_the_trackers_outputs():
    rviz = yaml.safe_load((REPO / 'config' / 'hmmapf.rviz').read_text())
    manager = rviz['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == 'world'
    displays = {d['Class']: d for d in manager['Displays']}
    assert displays['rviz_default_plugins/MarkerArray']['Topic']['Value'] == \
        '/hmmapf/visualization'
    assert displays['rviz_default_plugins/Image']['Topic']['Value'] == '/hmmapf/debug/cam0/image'
    assert 'rviz_default_plugins/TF' in displays
    layout = json.loads((REPO / 'config' / 'hmmapf_foxglove_layout.json').read_text())
    text = json.dumps(layout)
    topics = {t for t in OUTPUT_TOPICS if t in text}
    assert topics == OUTPUT_TOPICS
    panels = set(layout['configById'])

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node['first']) + \
            leaves(node['second'])
    assert set(leaves(layout['layout'])) == panels
