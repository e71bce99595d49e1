"""The algorithm library imports and works with rclpy and every ROS message type unavailable."""

import subprocess
import sys

from helpers.paths import REPO


# Run in a fresh interpreter: a meta-path finder refuses rclpy, rosidl, rmw and every ROS
# message package, then every library module is imported.
PROBE = r'''
import importlib, pkgutil, sys

BLOCKED = ('rclpy', 'rosidl', 'rmw', 'rcl_interfaces', 'rosgraph_msgs', 'builtin_interfaces',
           'hmmapf_ros.msg')

class Refuse:
    def find_spec(self, name, path=None, target=None):
        if name.startswith(BLOCKED) or name.split('.')[0].endswith('_msgs'):
            raise ImportError(f'blocked for this test: {name}')
        return None

sys.meta_path.insert(0, Refuse())
try:
    import rclpy  # noqa: F401
except ImportError:
    pass
else:
    sys.exit('the blocker does not work')

import hmmapf_ros
ROS_SIDE = ('hmmapf_ros.nodes', 'hmmapf_ros.ros', 'hmmapf_ros.msg')
imported = []
for info in pkgutil.walk_packages(hmmapf_ros.__path__, 'hmmapf_ros.'):
    if info.name.startswith(ROS_SIDE):
        continue
    importlib.import_module(info.name)
    imported.append(info.name)
leaked = sorted(m for m in sys.modules if m.startswith(BLOCKED) or m.endswith('_msgs'))
if leaked:
    sys.exit(f'ROS modules imported: {leaked}')
print('\n'.join(imported))
'''


def test_library_imports_without_rclpy():
    # The source tree first on the path: the library as checked out, not the install.
    result = subprocess.run([sys.executable, '-c', PROBE], capture_output=True, text=True,
                            cwd=REPO, timeout=120,
                            env={'PATH': '/usr/bin:/bin', 'PYTHONPATH': str(REPO)})
    assert result.returncode == 0, result.stderr + result.stdout
    imported = set(result.stdout.split())
    assert {'hmmapf_ros.errors', 'hmmapf_ros.bags.types'} <= imported
