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
