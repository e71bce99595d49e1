"""The import rules of docs/architecture.md, checked on the source (every import statement,
also those inside functions)."""

import ast
from helpers.paths import REPO

PACKAGE = REPO / 'hmmapf_ros'
ROS_SIDE = ('ros', 'nodes')
# cli/demo.py runs the nodes (as processes) and first checks that the built package has its
# generated messages: the one library-side module that may import hmmapf_ros.msg.
MAY_IMPORT_MESSAGES = {PACKAGE / 'cli' / 'demo.py': ('hmmapf_ros.msg',)}


def _imports(path):
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module


def _modules():
    for path in sorted(PACKAGE.rglob('*.py')):
        parts = path.relative_to(PACKAGE).parts
        yield parts[0] if len(parts) > 1 else parts[0][:-3], path


def _is_ros(name):
    top = name.split('.')[0]
    return top in ('rclpy', 'rosidl_runtime_py', 'rcl_interfaces', 'builtin_interfaces',
                   'rosgraph_msgs') or top.endswith('_msgs') or name.startswith('hmmapf_ros.msg')


def test_the_library_imports_no_ros_and_nothing_of_the_ros_side():
    broken = []
    for area, path in _modules():
        if area in ROS_SIDE:
            continue
        for name in _imports(path):
            if name in MAY_IMPORT_MESSAGES.get(path, ()):
                continue
            if _is_ros(name) or name.startswith(('hmmapf_ros.ros', 'hmmapf_ros.nodes')):
                broken.append(f'{path.relative_to(PACKAGE.parent)} imports {name}')
    assert not broken, '\n'.join(broken)


def test_ros_helpers_do_not_import_the_nodes():
    broken = [f'{path.relative_to(PACKAGE.parent)} imports {name}'
              for area, path in _modules() if area == 'ros'
              for name in _imports(path) if name.startswith('hmmapf_ros.nodes')]
    assert not broken, '\n'.join(broken)


def test_the_rules_see_imports():
    """The checker finds what it must (a rule that sees nothing passes for nothing)."""
    found = set(_imports(PACKAGE / 'nodes' / 'tracker.py'))
    assert {'rclpy.lifecycle', 'hmmapf_ros.tracking.live', 'hmmapf_ros.msg'} <= found
    assert _is_ros('sensor_msgs.msg') and not _is_ros('hmmapf_ros.tracking')


# The rosdep key that provides each third-party module the package imports (rosdistro's
# rosdep/python.yaml for the Python ones); hmmlearn has none (pip, documented in package.xml).
ROSDEP_KEYS = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'cv2': 'python3-opencv',
               'yaml': 'python3-yaml', 'rosbags': 'python3-rosbags-pip',
               'matplotlib': 'python3-matplotlib', 'mcap': 'mcap-ros2-support',
               'mcap_ros2': 'mcap-ros2-support', 'pytest': 'python3-pytest',
               'launch': 'launch', 'launch_ros': 'launch_ros'}
NO_ROSDEP_KEY = {'hmmlearn'}


def _third_party(paths):
    import sys
    paths = list(paths)
    local = {'hmmapf_ros', 'helpers'} | {p.stem for p in (REPO / 'test').rglob('*.py')}
    found = set()
    for path in paths:
        for name in _imports(path):
            top = name.split('.')[0]
            if top not in sys.stdlib_module_names and top not in local:
                found.add(top)
    return found


def _declared():
    import xml.etree.ElementTree as ElementTree
    root = ElementTree.parse(REPO / 'package.xml').getroot()
    run = {e.text for tag in ('depend', 'exec_depend') for e in root.iter(tag)}
    return run, run | {e.text for e in root.iter('test_depend')}


def test_every_import_is_declared_in_package_xml():
    run, test = _declared()
    library = _third_party(list(PACKAGE.rglob('*.py')) + list((REPO / 'launch').glob('*.py')))
    tests = _third_party((REPO / 'test').rglob('*.py')) - NO_ROSDEP_KEY
    missing = sorted(f'{m} ({ROSDEP_KEYS.get(m, m)})' for m in library
                     if ROSDEP_KEYS.get(m, m) not in run)
    assert not missing, f'package.xml lacks exec_depends for {missing}'
    missing = sorted(f'{m} ({ROSDEP_KEYS.get(m, m)})' for m in tests
                     if ROSDEP_KEYS.get(m, m) not in test)
    assert not missing, f'package.xml lacks test_depends for {missing}'
    assert 'hmmlearn' in (REPO / 'package.xml').read_text()      # the documented exception
