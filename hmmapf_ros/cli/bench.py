"""bench: time the tracking pipeline per stage and its scaling; write docs/benchmarks.md.

    python -m hmmapf_ros.cli.bench                 # the full set (a few minutes)
    python -m hmmapf_ros.cli.bench --quick --out /tmp/bench.md

numpy/BLAS and OpenCV run on one thread (per-core figures); the figures are medians over frames.
"""

import os

for _name in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_name] = '1'

import argparse  # noqa: E402
import shlex  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from hmmapf_ros.errors import HmmapfError  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def _parser():
    parser = argparse.ArgumentParser(
        prog='bench', description='Per-stage time per frame, real-time factor, scaling over '
                                  'particles, cameras and resolution, and peak memory.')
    parser.add_argument('--frames', type=int, default=20, help='person frames per setting (20)')
    parser.add_argument('--background-frames', type=int, default=10,
                        help='background frames learned first (10)')
    parser.add_argument('--particles', type=int, nargs='+', default=[40, 200, 1000, 4000],
                        help='particles per layer of the scaling table')
    parser.add_argument('--cameras', type=int, nargs='+', default=[1, 2, 4])
    parser.add_argument('--resolutions', nargs='+', default=['320x240', '640x480', '1280x960'])
    parser.add_argument('--quick', action='store_true',
                        help='a small smoke run: 4 frames, few particles, small images')
    parser.add_argument('--out', default=str(REPO / 'docs' / 'benchmarks.md'),
                        help='Markdown file to write (default docs/benchmarks.md)')
    parser.add_argument('--quiet', action='store_true')
    return parser


def main(argv=None):
    """Run the command line tool.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 2 on bad input.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    args = _parser().parse_args(argv)
    try:
        import cv2
        cv2.setNumThreads(1)
        from hmmapf_ros.evaluation.benchmark import (
            BenchmarkSettings, markdown_report, run_benchmark)
        from hmmapf_ros.evaluation.experiments import machine_metadata
        from hmmapf_ros.evidence.background import resolve_background_backend
        from hmmapf_ros.filters.native_step import resolve_filter_backend
        from hmmapf_ros.likelihood import resolve_backend
        try:
            sizes = tuple(tuple(int(v) for v in r.lower().split('x')) for r in args.resolutions)
        except ValueError:
            print(f'bench: error: resolutions must look like 640x480, got {args.resolutions}',
                  file=sys.stderr)
            return 2
        if args.quick:
            settings = BenchmarkSettings(frames=4, background_frames=3, particles=(10, 20),
                                         cameras=(1, 2), resolutions=((320, 240),))
        else:
            settings = BenchmarkSettings(frames=args.frames,
                                         background_frames=args.background_frames,
                                         particles=tuple(args.particles),
                                         cameras=tuple(args.cameras), resolutions=sizes)
        progress = None if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
        metadata = machine_metadata()
        metadata['openblas_coretype'] = os.environ.get('OPENBLAS_CORETYPE', 'unset')
        metadata['weighting_backend'] = resolve_backend('auto')
        metadata['background_backend'] = resolve_background_backend('auto')
        metadata['filter_backend'] = resolve_filter_backend('auto')
        metadata['command'] = 'python -m hmmapf_ros.cli.bench ' + ' '.join(
            shlex.quote(a) for a in argv)
        print(f'CPU: {metadata["cpu"]}, {metadata["cores"]} cores; numpy/BLAS and OpenCV on 1 '
              f'thread; medians over frames')
        results = run_benchmark(settings, progress)
        text = markdown_report(results, metadata)
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
        print(text)
        print(f'wrote {out}')
    except HmmapfError as exc:
        print(f'bench: error: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
