"""Start-up pieces the three nodes share: ``--help`` and refused ROS arguments."""

import sys


def wants_help(argv):
    """bool: whether ``-h``/``--help`` comes before ``--ros-args`` in the arguments."""
    ros_start = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    return '-h' in argv[:ros_start] or '--help' in argv[:ros_start]


def report_bad_ros_arguments(program, error):
    """Say on stderr, in one line and without a traceback, why rcl refused the arguments."""
    message = str(error).splitlines()[0] if str(error) else type(error).__name__
    print(f'{program}: bad ROS arguments: {message}', file=sys.stderr)
