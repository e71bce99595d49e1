"""The launch files and viewer layouts name executables, parameters and topics that exist.

`launch` and `launch_ros` do not install here, so the launch files are compiled and read, not
run: every executable they start is one the package installs, every parameter they set is one
the node declares (or use_sim_time), every launch argument they use is declared.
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


@pytest.mark.parametrize('path', LAUNCH, ids=lambda p: p.name)
def test_launch_files_start_real_executables_with_declared_parameters(path):
    tree = ast.parse(path.read_text())
    declared_args = {c.args[0].value for c in _calls(tree, 'DeclareLaunchArgument')}
    used_args = {c.args[0].value for c in _calls(tree, 'LaunchConfiguration')}
    assert used_args <= declared_args, used_args - declared_args
    nodes = _calls(tree, 'Node')
    assert nodes
    for node in nodes:
        assert _keyword(node, 'package').value == 'hmmapf_ros'
        executable = _keyword(node, 'executable').value
        assert executable in _executables()
        declared = {s.name for s in NODE_TABLES[executable][0]} | {'use_sim_time'}
        for item in _keyword(node, 'parameters').elts:
            if isinstance(item, ast.Dict):
                names = {k.value for k in item.keys}
                assert names <= declared, names - declared
    assert 'launch' in (REPO / 'package.xml').read_text()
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
