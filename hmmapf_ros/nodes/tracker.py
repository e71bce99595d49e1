"""The ``tracker`` node (``ros2 run hmmapf_ros tracker``).

Not yet implemented: this entry point exists so that the install layout is in place. It
prints what it will do and exits with status 2 when asked to run.
"""

import sys

USAGE = """usage: ros2 run hmmapf_ros tracker [--ros-args --params-file config/tracker.yaml]

Tracks a walking person from synchronised, calibrated camera topics with the HMM-guided
annealed particle filter, publishing /hmmapf/joint_states, /hmmapf/markers and the estimate.
Status: not implemented yet.
"""


def main(argv=None):
    """Run the tracker node; ``-h``/``--help`` prints the usage."""
    argv = sys.argv[1:] if argv is None else argv
    if '-h' in argv or '--help' in argv:
        print(USAGE, end='')
        return 0
    print('tracker: not implemented yet', file=sys.stderr)
    return 2
