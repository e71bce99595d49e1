"""``recover_bag``: turn a bag whose recording did not finish back into a complete bag.

    python -m hmmapf_ros.cli.recover_bag BAG [--out NEW_BAG]

Reads BAG's MCAP file up to its first incomplete or corrupt record (every chunk's CRC checked)
and writes the messages found, in log-time order, as the new bag NEW_BAG (default
``BAG_recovered`` beside it); BAG itself is not changed. Exit status 0 when the new bag is
written, 1 when BAG cannot be read or NEW_BAG cannot be written, 2 for bad usage.
"""

import argparse
import sys


def build_parser():
    """Return the argument parser."""
    parser = argparse.ArgumentParser(
        prog='recover_bag', description='Write the readable part of an unfinished or damaged '
        'rosbag2 MCAP bag (e.g. of a killed recorder) as a new, complete bag.')
    parser.add_argument('bag', help='the bag directory or its .mcap file')
    parser.add_argument('--out', default=None,
                        help='the bag directory to create (default: BAG_recovered beside BAG)')
    return parser


def main(argv=None):
    """Run the recovery; return the exit status (0 written, 1 bad bag or output, 2 usage)."""
    from hmmapf_ros.bags.salvage import recover_bag
    from hmmapf_ros.errors import BagError
    args = build_parser().parse_args(argv)
    try:
        recovery = recover_bag(args.bag, args.out)
    except BagError as error:
        print(f'recover_bag: {error}', file=sys.stderr)
        return 1
    print(recovery.describe())
    return 0


if __name__ == '__main__':
    sys.exit(main())
