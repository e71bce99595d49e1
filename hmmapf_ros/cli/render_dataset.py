"""render_dataset: render a CMU walking trial for a camera rig into a dataset bag.

Example (the demo bag: 1 s of empty room, then the held-out trial 07_01, 4 cameras)::

    python -m hmmapf_ros.cli.render_dataset --trial 07_01 --rig config/rig_4cam.yaml \\
        --out demo_07_01 --contact-sheet demo_07_01.png

``--trial synthetic`` renders the built-in synthetic walker instead (no mocap data needed).
``--lens equidistant`` (or ``rational_polynomial``, ``plumb_bob``) gives every camera of the rig
a typical lens of that model (``hmmapf_ros.camera.rig.TYPICAL_LENSES``); a rig file can also
set ``distortion_model`` and ``D`` per camera. The images are rendered through the lens, and
the bag's camera_info carries its model and coefficients.

A walk unlike the recording (turned towards +x, bent, 30 % faster, a taller and broader
person in other clothes, three cameras laid out at random)::

    python -m hmmapf_ros.cli.render_dataset --trial 35_01 --out walk_variant --heading-deg 0 \
        --curvature-deg-per-m 20 --speed 1.3 --body-scale 1.08 --build 1.15 \
        --clothes-seed 4 --random-rig 3 --rig-seed 7
"""

import argparse
import sys
import time

import numpy as np

from hmmapf_ros.errors import HmmapfError


def _parser():
    parser = argparse.ArgumentParser(
        prog='render_dataset',
        description='Render a walking trial seen by a calibrated camera rig into a rosbag2 '
                    'MCAP dataset bag (docs/interfaces.md).')
    parser.add_argument('--trial', default='07_01',
                        help="trial name of the shipped CMU dataset (e.g. 07_01), or "
                             "'synthetic' for the built-in walker (default 07_01)")
    parser.add_argument('--rig', default=None,
                        help='rig YAML (default config/rig_4cam.yaml)')
    parser.add_argument('--out', required=True, help='bag directory to create')
    parser.add_argument('--frames', type=int, default=None,
                        help='person frames to render (default: the whole trial)')
    parser.add_argument('--first-frame', type=int, default=0,
                        help='first trial frame (default 0)')
    parser.add_argument('--background-frames', type=int, default=60,
                        help='empty-room frames before the person appears (default 60 = 1 s)')
    parser.add_argument('--compression', choices=('jpeg', 'png', 'none'), default='jpeg',
                        help='image storage: compressed jpeg (default), png, or raw rgb8')
    parser.add_argument('--jpeg-quality', type=int, default=85, help='JPEG quality (85)')
    parser.add_argument('--lens', choices=('plumb_bob', 'rational_polynomial', 'equidistant'),
                        default=None,
                        help='give every camera a typical lens of this distortion model '
                             "(default: the rig's own lenses)")
    parser.add_argument('--scale', type=float, default=1.0,
                        help='resize every camera of the rig by this factor (default 1)')
    parser.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    parser.add_argument('--dataset', default=None,
                        help='motion dataset .npz (default: the shipped cmu_walk.npz)')
    parser.add_argument('--then', nargs='+', default=[], metavar='TRIAL',
                        help='trials of the same subject that follow --trial, each blended '
                             'into the one before (a walk, then a jog: '
                             'hmmapf_ros.mocap.joining); the bag description lists which '
                             'frames show which trial and activity')
    parser.add_argument('--blend-frames', type=int, default=6,
                        help='frames over which each --then trial blends in (default 6)')
    parser.add_argument('--contact-sheet', default=None, metavar='PNG',
                        help='also write a PNG with one frame from every camera')
    parser.add_argument('--sheet-frame', type=int, default=None,
                        help='sequence frame of the contact sheet (default: mid-walk)')
    parser.add_argument('--sheet-scale', type=float, default=1.0,
                        help='resize factor of each contact-sheet tile (default 1)')
    walk = parser.add_argument_group(
        'placing the walk', 'turn, move, bend, re-time or resize the recorded walk '
        '(hmmapf_ros/render/placement.py); the ground truth moves with it')
    walk.add_argument('--heading-deg', type=float, default=None,
                      help='direction of travel, degrees anticlockwise from world +x '
                           '(default: the recording\'s)')
    walk.add_argument('--offset', type=float, nargs=2, default=(0.0, 0.0), metavar=('X', 'Y'),
                      help='where the walk\'s midpoint goes, metres (default 0 0)')
    walk.add_argument('--curvature-deg-per-m', type=float, default=0.0,
                      help='turn per metre walked, positive to the left (default 0)')
    walk.add_argument('--speed', type=float, default=1.0,
                      help='pace relative to the recording, e.g. 0.75 or 1.3 (default 1)')
    walk.add_argument('--stop-s', type=float, default=0.0,
                      help='a standstill of this many seconds mid-walk (default 0)')
    walk.add_argument('--body-scale', type=float, default=1.0,
                      help='size of the person (stature and stride) relative to the subject')
    walk.add_argument('--build', type=float, default=1.0,
                      help='girth of the rendered person (slimmer < 1 < broader)')
    walk.add_argument('--clothes-seed', type=int, default=None,
                      help='draw other clothing colours from this seed')
    walk.add_argument('--random-rig', type=int, default=None, metavar='N',
                      help='instead of --rig, lay out N cameras at random around the walk '
                           '(distances, heights, focal lengths, principal points, distortion), '
                           'each seeing the whole walk')
    walk.add_argument('--rig-seed', type=int, default=0, help='seed of --random-rig (0)')
    parser.add_argument('--quiet', action='store_true', help='no progress output')
    return parser


def _load_trial(name, dataset_path, then=(), blend_frames=6):
    """Return (trial, body shape of its subject, segments or None)."""
    from hmmapf_ros.body import default_body_shape
    if then:
        from hmmapf_ros.mocap.dataset import load_motion_dataset
        from hmmapf_ros.mocap.joining import join_trials
        from hmmapf_ros.mocap.walkjog import activity_of
        dataset = load_motion_dataset(dataset_path)
        missing = [n for n in (name, *then) if n not in dataset.trials]
        if missing:
            raise HmmapfError(f'unknown trials {missing}; the dataset has '
                              f'{sorted(dataset.trials)}')
        trial, segments = join_trials([dataset.trials[n] for n in (name, *then)], blend_frames)
        shape = default_body_shape().with_lengths(dataset.limb_lengths_m(trial.subject))
        return trial, shape, [{'trial': s.trial, 'activity': activity_of(s.trial),
                               'first_frame': s.first, 'n_frames': s.n_frames}
                              for s in segments]
    if name == 'synthetic':
        from hmmapf_ros.render.synthetic import synthetic_walk_trial
        shape = default_body_shape()
        return synthetic_walk_trial(300, 60.0, shape), shape, None
    from hmmapf_ros.mocap.dataset import load_motion_dataset
    dataset = load_motion_dataset(dataset_path)
    if name not in dataset.trials:
        raise HmmapfError(f'unknown trial {name!r}; the dataset has {sorted(dataset.trials)}')
    trial = dataset.trials[name]
    return trial, default_body_shape().with_lengths(dataset.limb_lengths_m(trial.subject)), \
        None


class _Progress:
    def __init__(self, stream):
        self.stream = stream
        self.start = time.perf_counter()

    def __call__(self, done, total):
        if done == total or done % 10 == 0:
            elapsed = time.perf_counter() - self.start
            rate = done / max(elapsed, 1e-9)
            self.stream.write(f'\rframe {done}/{total} ({100 * done // total}%), '
                              f'{rate:.1f} frames/s, {elapsed:.1f} s')
            if done == total:
                self.stream.write('\n')
            self.stream.flush()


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
    args = _parser().parse_args(argv)
    try:
        from hmmapf_ros.bags.dataset_writer import DatasetBagSettings
        from hmmapf_ros.render.dataset import render_dataset_bag
        from hmmapf_ros.render.placement import place_trial, random_rig, WalkPlacement
        from hmmapf_ros.camera.rig import default_rig_path, load_rig
        trial, shape, segments = _load_trial(args.trial, args.dataset, args.then,
                                             args.blend_frames)
        placement = WalkPlacement(
            heading_deg=args.heading_deg, offset_m=tuple(args.offset),
            curvature_deg_per_m=args.curvature_deg_per_m, speed_factor=args.speed,
            stop_s=args.stop_s, body_scale=args.body_scale)
        if args.random_rig is not None:
            if args.rig is not None:
                raise HmmapfError('give either --rig or --random-rig, not both')
            placed = place_trial(trial, placement, args.frames, args.first_frame)
            rig_path = f'random rig of {args.random_rig} cameras, seed {args.rig_seed}'
            rig = random_rig(np.random.default_rng(args.rig_seed), args.random_rig,
                             placed.markers, centre_xy=placement.offset_m, fps=trial.fps)
        else:
            rig_path = default_rig_path() if args.rig is None else args.rig
            rig = load_rig(rig_path)
        if args.lens is not None:
            rig = rig.with_lens(args.lens)
            rig_path = f'{rig_path} with {args.lens} lenses'
        if args.scale != 1.0:
            rig = rig.scaled(args.scale)
        settings = DatasetBagSettings(compression=args.compression,
                                      jpeg_quality=args.jpeg_quality)
        progress = None if args.quiet else _Progress(sys.stderr)
        summary = render_dataset_bag(
            trial, rig, args.out, seed=args.seed, n_frames=args.frames,
            n_background_frames=args.background_frames, first_frame=args.first_frame,
            bag_settings=settings, body_shape=shape, rig_file=str(rig_path),
            progress=progress, placement=None if placement.is_identity else placement,
            build=args.build, colour_seed=args.clothes_seed,
            segments=_person_frames(segments, args.first_frame, args.frames))
        print(f'wrote {summary.path}: {summary.n_frames} frames ({summary.n_background_frames} '
              f'background) x {summary.n_cameras} cameras, '
              f'{summary.size_bytes / 2**20:.1f} MiB, {summary.total_s:.1f} s '
              f'(rendering {summary.render_s:.1f} s, '
              f'{1e3 * summary.render_s / (summary.n_frames * summary.n_cameras):.1f} ms/image)')
        if args.contact_sheet:
            _write_sheet(args, trial, rig, placement)
    except HmmapfError as exc:
        print(f'render_dataset: error: {exc}', file=sys.stderr)
        return 2
    return 0


def _person_frames(segments, first_frame, n_frames):
    """The segments in the rendered person frames (from first_frame, at most n_frames)."""
    if segments is None:
        return None
    out = []
    for segment in segments:
        first = max(segment['first_frame'] - first_frame, 0)
        last = segment['first_frame'] + segment['n_frames'] - first_frame
        if n_frames is not None:
            last = min(last, n_frames)
        if last > first:
            out.append(dict(segment, first_frame=first, n_frames=last - first))
    return out


def _write_sheet(args, trial, rig, placement):
    """Re-render one frame (same seed, same sequence) and write the contact sheet."""
    from hmmapf_ros.render.placement import place_trial, varied_appearance
    from hmmapf_ros.render.sequence import SequenceRenderer
    from hmmapf_ros.render.sheet import contact_sheet, write_png
    centred = place_trial(trial, placement, args.frames, args.first_frame)
    appearance = (varied_appearance(centred, args.build, args.clothes_seed)
                  if args.build != 1.0 or args.clothes_seed is not None else None)
    sequence = SequenceRenderer(centred, rig.cameras, rng=np.random.default_rng(args.seed),
                                n_background_frames=args.background_frames,
                                appearance=appearance)
    index = (args.sheet_frame if args.sheet_frame is not None
             else args.background_frames + centred.n_frames // 2)
    frame = sequence.render(index)
    write_png(args.contact_sheet, contact_sheet(
        [v.image for v in frame.views], [f'{cam.name}  frame {index}' for cam in rig.cameras],
        scale=args.sheet_scale))
    print(f'wrote {args.contact_sheet} (frame {index})')


if __name__ == '__main__':
    sys.exit(main())
