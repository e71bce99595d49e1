"""The ``player`` node (``ros2 run hmmapf_ros player``).

Not yet implemented: this entry point exists so that the install layout is in place. It
prints what it will do and exits with status 2 when asked to run.
"""

import sys

USAGE = """usage: ros2 run hmmapf_ros player --ros-args -p bag:=PATH

Republishes a rosbag2 MCAP bag's topics with their recorded timing, and /clock.
Status: not implemented yet.
"""


def main(argv=None):
    """Run the player node; ``-h``/``--help`` prints the usage."""
    argv = sys.argv[1:] if argv is None else argv
    if '-h' in argv or '--help' in argv:
        print(USAGE, end='')
        return 0
    print('player: not implemented yet', file=sys.stderr)
    return 2
