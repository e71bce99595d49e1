"""Benchmark of the synthetic dataset renderer and the dataset bag writer.

Renders a 5-second 4-camera sequence (60 empty-room frames + 240 frames of a CMU walking trial,
640x480 at 60 fps: 1200 images) and writes it as a dataset bag per image compression; prints
the render time per image and, per compression, the bag size and the total time.

    python benchmarks/bench_render.py [--trial 07_05] [--compressions jpeg png none] [--keep DIR]
"""

import argparse
from pathlib import Path
import shutil
import sys
import tempfile
import time

import numpy as np


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--trial', default='07_05',
                        help='a trial with >= 240 frames (07_05: 259 frames)')
    parser.add_argument('--frames', type=int, default=240)
    parser.add_argument('--background-frames', type=int, default=60)
    parser.add_argument('--compressions', nargs='+', default=['jpeg', 'png', 'none'])
    parser.add_argument('--keep', default=None, help='keep the bags in this directory')
    args = parser.parse_args(argv)

    from hmmapf_ros.bags.dataset_writer import DatasetBagSettings
    from hmmapf_ros.body import default_body_shape
    from hmmapf_ros.mocap.dataset import load_motion_dataset
    from hmmapf_ros.render.dataset import render_dataset_bag
    from hmmapf_ros.camera.rig import load_rig
    from hmmapf_ros.render.sequence import centre_trial, SequenceRenderer

    dataset = load_motion_dataset()
    trial = dataset.trials[args.trial]
    shape = default_body_shape().with_lengths(dataset.limb_lengths_m(trial.subject))
    rig = load_rig()
    n_total = args.frames + args.background_frames
    print(f'trial {args.trial}: {args.background_frames} + {args.frames} frames x '
          f'{len(rig.cameras)} cameras = {n_total * len(rig.cameras)} images of '
          f'{rig.cameras[0].width}x{rig.cameras[0].height}')

    # Rendering alone (no encoding, no bag), per image.
    sequence = SequenceRenderer(centre_trial(trial, args.frames), rig.cameras,
                                rng=np.random.default_rng(0),
                                n_background_frames=args.background_frames)
    wall, cpu = [], []
    for index in range(sequence.n_frames):
        t0, c0 = time.perf_counter(), time.process_time()
        sequence.render(index)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    n_cams = len(rig.cameras)
    wall = np.array(wall) / n_cams * 1e3
    cpu = np.array(cpu) / n_cams * 1e3
    bg = slice(0, args.background_frames)
    person = slice(args.background_frames, None)
    print(f'render only: {wall.sum() * n_cams / 1e3:.1f} s for the sequence; per image '
          f'(wall / CPU) ms: empty room {np.mean(wall[bg]):.1f} / {np.mean(cpu[bg]):.1f}, '
          f'with the person {np.mean(wall[person]):.1f} / {np.mean(cpu[person]):.1f} '
          f'(median {np.median(wall[person]):.1f}, max {np.max(wall[person]):.1f})')

    out_root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix='bench_render_'))
    out_root.mkdir(parents=True, exist_ok=True)
    try:
        for compression in args.compressions:
            path = out_root / f'{args.trial}_4cam_{compression}'
            if path.exists():
                shutil.rmtree(path)
            summary = render_dataset_bag(
                trial, rig, path, seed=0, n_frames=args.frames,
                n_background_frames=args.background_frames,
                bag_settings=DatasetBagSettings(compression=compression), body_shape=shape)
            print(f'{compression:>5}: bag {summary.size_bytes / 2**20:7.1f} MiB '
                  f'({summary.size_bytes / (summary.n_frames * n_cams) / 1024:.0f} KiB/image), '
                  f'{summary.total_s:5.1f} s in all ({summary.render_s:.1f} s rendering)')
            if not args.keep:
                shutil.rmtree(path)
    finally:
        if not args.keep:
            shutil.rmtree(out_root, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
