"""Command line: regenerate the motion dataset from ASF/AMC files.

Example (the shipped file)::

    python -m hmmapf_ros.cli.import_mocap --data-dir /work/shared/data/cmu-walk \\
        --out hmmapf_ros/data/cmu_walk.npz

Your own data: ``--asf my.asf --amc my_01.amc my_02.amc --out my.npz``.

CMU subject 35's walks and jogs at 30 Hz, brought to 60 Hz
(:mod:`hmmapf_ros.mocap.walkjog`)::

    python -m hmmapf_ros.cli.import_mocap \\
        --walkjog-mat /work/shared/data/cmu35-walkjog/cmu35WalkJog.mat \\
        --asf /work/shared/data/cmu-walk/35/35.asf --out /tmp/cmu35_walkjog.npz
"""

import argparse
import sys
import time

import numpy as np

from hmmapf_ros.body import MARKER_NAMES
from hmmapf_ros.errors import HmmapfError
from hmmapf_ros.mocap.dataset import DEFAULT_DATASET_PATH, save_motion_dataset
from hmmapf_ros.mocap.importer import import_trials, sources_from_dir, sources_from_lists

JOINT_GROUPS = (
    ('pelvis', ('pelvis',)), ('hips', ('left_hip', 'right_hip')),
    ('knees', ('left_knee', 'right_knee')), ('ankles', ('left_ankle', 'right_ankle')),
    ('thorax', ('thorax',)), ('head', ('head',)),
    ('shoulders', ('left_shoulder', 'right_shoulder')),
    ('elbows', ('left_elbow', 'right_elbow')), ('wrists', ('left_wrist', 'right_wrist')),
)


def build_parser():
    """Return the argument parser."""
    p = argparse.ArgumentParser(
        prog='import_mocap',
        description='Fit the 31-DOF body model to Acclaim ASF/AMC motion capture and write '
                    'a motion dataset (.npz).')
    p.add_argument('--data-dir', help='folder with <subject>/<subject>.asf and *.amc files')
    p.add_argument('--asf', nargs='+', default=[], help='ASF skeleton files')
    p.add_argument('--amc', nargs='+', default=[], help='AMC motion files')
    p.add_argument('--walkjog-mat', help='cmu35WalkJog.mat (CMU subject 35 at 30 Hz; with '
                   '--asf 35.asf): its walks and jogs, fitted and brought to 60 Hz')
    p.add_argument('--out', default=str(DEFAULT_DATASET_PATH), help='output .npz path')
    p.add_argument('--subsample', type=int, default=2,
                   help='keep every n-th frame (default 2: 120 Hz -> 60 Hz)')
    p.add_argument('--source-fps', type=float, default=120.0, help='AMC frame rate')
    p.add_argument('--max-frames', type=int, default=None,
                   help='at most this many frames per trial (quick runs)')
    p.add_argument('--quiet', action='store_true', help='no per-trial progress')
    return p


def _walkjog(args):
    """The --walkjog-mat path of main()."""
    if args.data_dir or args.amc or len(args.asf) != 1:
        print('import_mocap: --walkjog-mat takes one --asf (35.asf) and no --data-dir/--amc',
              file=sys.stderr)
        return 2
    from hmmapf_ros.mocap.walkjog import activity_of, import_walkjog
    start = time.perf_counter()
    try:
        dataset = import_walkjog(args.walkjog_mat, args.asf[0], progress=None if args.quiet
                                 else (lambda message: print(message, flush=True)),
                                 max_frames=args.max_frames)
        save_motion_dataset(args.out, dataset)
    except (HmmapfError, OSError) as exc:
        print(f'import_mocap: {exc}', file=sys.stderr)
        return 1
    jogs = sum(activity_of(name) == 'jog' for name in dataset.trials)
    frames = sum(t.n_frames for t in dataset.trials.values())
    print(f'wrote {args.out}: {len(dataset.trials)} trials ({jogs} jogs), {frames} frames at '
          f'60 Hz in {time.perf_counter() - start:.1f} s')
    return 0


def main(argv=None):
    """Run the importer; return the exit status (0 ok, 1 bad input, 2 usage)."""
    args = build_parser().parse_args(argv)
    if args.walkjog_mat:
        return _walkjog(args)
    if bool(args.data_dir) == bool(args.asf or args.amc):
        print('import_mocap: give either --data-dir or --asf/--amc', file=sys.stderr)
        return 2
    try:
        if args.data_dir:
            sources = sources_from_dir(args.data_dir)
        else:
            sources = sources_from_lists(args.asf, args.amc)

        def progress(message):
            if not args.quiet:
                print(message, flush=True)

        dataset, report = import_trials(sources, subsample=args.subsample,
                                        source_fps=args.source_fps, progress=progress,
                                        max_frames=args.max_frames)
        save_motion_dataset(args.out, dataset)
    except (HmmapfError, OSError) as exc:
        print(f'import_mocap: {exc}', file=sys.stderr)
        return 1
    print(f'wrote {args.out}: {len(dataset.trials)} trials, {report["n_frames"]} frames at '
          f'{args.source_fps / args.subsample:g} Hz in {report["seconds"]:.1f} s')
    if report['dropped']:
        print(f'dropped an incomplete last frame in: {", ".join(report["dropped"])}')
    index = {name: i for i, name in enumerate(MARKER_NAMES)}
    residual = np.concatenate([t.fit_residual_mm for t in dataset.trials.values()])
    for subject in dataset.subjects:
        res = np.concatenate([t.fit_residual_mm for t in dataset.trials_of(subject)])
        print(f'subject {subject}: mean residual {res.mean():.2f} mm over {len(res)} frames')
    groups = ', '.join(f'{g} {residual[:, [index[m] for m in members]].mean():.1f}'
                       for g, members in JOINT_GROUPS)
    print(f'mean residual per joint group (mm): {groups}')
    print(f'all joints: mean {residual.mean():.2f} mm, 95th percentile '
          f'{np.percentile(residual, 95):.1f} mm, max {residual.max():.1f} mm')
    return 0


if __name__ == '__main__':
    sys.exit(main())
