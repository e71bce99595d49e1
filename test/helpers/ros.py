"""Helpers for tests that need the colcon-built package and real DDS."""

import os
import random
import sys

import pytest


def require_built_package():
    """Fail (not skip) with a clear message if the colcon install is not on the path."""
    try:
        import hmmapf_ros.msg  # noqa: F401
        import rclpy  # noqa: F401
    except ImportError as error:
        pytest.fail(f'the ROS tests need the colcon-built package: run them through '
                    f'scripts/test.sh ({error})')


def isolated_ros_env():
    """Return an environment for subprocesses with its own ROS_DOMAIN_ID, loopback only."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 100))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


PYTHON = sys.executable


def executable(name):
    """Path of an installed executable of the package (what ``ros2 run hmmapf_ros NAME`` runs)."""
    from pathlib import Path
    from ament_index_python.packages import get_package_prefix
    return str(Path(get_package_prefix('hmmapf_ros')) / 'lib' / 'hmmapf_ros' / name)


def render_small_bag(path, n_background, n_person):
    """Render trial 07_01 seen by the 2-camera rig at half size into a dataset bag."""
    require_built_package()
    from hmmapf_ros.cli import render_dataset
    assert render_dataset.main([
        '--trial', '07_01', '--rig', 'rig_2cam.yaml', '--scale', '0.5',
        '--frames', str(n_person), '--background-frames', str(n_background),
        '--out', str(path), '--quiet']) == 0
    return path
