"""``recover_bag``: turn a bag whose recording did not finish, or whose file is damaged, back into
a complete bag.

    python -m hmmapf_ros.cli.recover_bag BAG [--out NEW_BAG]

Walks BAG's MCAP file record by record, skipping every chunk whose CRC fails and, where the
framing is broken, resynchronising on the next intact chunk, and writes every message found, in
log-time order, as the new bag NEW_BAG (default ``BAG_recovered`` beside it; written as
``NEW_BAG.partial`` and renamed when complete); BAG itself is not changed. What was skipped is
listed. Exit status 0 when the new bag holds every complete record of BAG, 3 when it is
written but something was skipped or no message was found, 1 when BAG cannot be read or
NEW_BAG cannot be written, 2 for bad usage.
"""

import argparse
import sys

EXIT_OK = 0
EXIT_CANNOT = 1
EXIT_USAGE = 2
EXIT_INCOMPLETE = 3


def build_parser():
    """Return the argument parser."""
    parser = argparse.ArgumentParser(
        prog='recover_bag', description='Write the readable part of an unfinished or damaged '
        'rosbag2 MCAP bag (e.g. of a killed recorder) as a new, complete bag. Exit status 0: '
        'everything read; 3: written, but chunks were skipped or no message was found; 1: '
        'cannot read or write; 2: usage.')
    parser.add_argument('bag', help='the bag directory or its .mcap file')
    parser.add_argument('--out', default=None,
                        help='the bag directory to create (default: BAG_recovered beside BAG)')
    return parser


def main(argv=None):
    """Run the recovery; return the exit status (0 all, 3 incomplete, 1 cannot, 2 usage)."""
    from hmmapf_ros.bags.salvage import recover_bag
    from hmmapf_ros.errors import BagError
    args = build_parser().parse_args(argv)
    try:
        recovery = recover_bag(args.bag, args.out)
    except BagError as error:
        print(f'recover_bag: {error}', file=sys.stderr)
        return EXIT_CANNOT
    print(recovery.describe())
    if not recovery.complete:
        what = 'some of the file was skipped' if recovery.skipped else 'no message was found'
        print(f'recover_bag: {what}; the new bag holds what could be read', file=sys.stderr)
        return EXIT_INCOMPLETE
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
