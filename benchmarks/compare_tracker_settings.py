"""Compare tracker settings on robustness bags: mean absolute error per bag, first second, rest.

A quick side-by-side of a few TrackerSettings variants on some of the robustness experiment's
bags (docs/results.md (e)), with the shipped models as the experiment uses them (the
unknown-subject model ``walk_unknown_except_SS`` with the other subjects' mean shape, or the
known-subject model with the subject's own), automatic initialisation, HMM-APF 40 x 5.

    python -P benchmarks/compare_tracker_settings.py --bags-dir /tmp/person_bags \\
        --bag 39_01:heading045:2 --bag 07_01:curve_left:2 --seeds 3 \\
        --variant 'off={"adaptation": {"mode": "off"}}' --variant 'defaults={}'

``--bag TRIAL:VARIANT:CAMERAS`` names a bag of :mod:`hmmapf_ros.evaluation.robustness` (rendered
into ``--bags-dir`` when missing, as the experiment renders it), or is the directory of any
dataset bag (e.g. the body-size experiment's, ``07_01_size0.88_2cam``); ``--variant NAME=JSON``
gives TrackerSettings fields to change (``adaptation``, ``body_adaptation``, ``filter``,
``weighting``, ``initialisation`` and ``monitor`` take a dict of their own fields). Without
``--bag`` it uses every 2-camera bag already in ``--bags-dir``. ``--shape default`` tracks with
the default shape (give ``{"initialisation": {"estimate_body_scale": true}}`` to estimate its
size, as the node does without a body shape file); the height error column then compares the
tracked shape's height with the person's (:func:`hmmapf_ros.filters.initialisation.model_height`).
Errors are deterministic for a seed, whatever the machine's load.

    python -P benchmarks/compare_tracker_settings.py --bags-dir /tmp/eval/bags --shape default \\
        --bag /tmp/eval/bags/39_01_size1.12_2cam --seeds 2 \\
        --variant 'stature={"initialisation": {"estimate_body_scale": true}}'
"""

import argparse
from dataclasses import replace
import json
from pathlib import Path
import sys
import time

import numpy as np

from hmmapf_ros.tracking import TrackerSettings

_NESTED = ('adaptation', 'body_adaptation', 'filter', 'weighting', 'initialisation', 'monitor')


def settings_from(changes):
    """TrackerSettings: the defaults with ``changes`` (nested dicts for nested settings)."""
    base = TrackerSettings()
    changes = dict(changes)
    nested = {k: replace(getattr(base, k), **changes.pop(k)) for k in _NESTED if k in changes}
    return replace(base, **changes, **nested)


def render_bag(bags_dir, spec):
    """The bag of ``TRIAL:VARIANT:CAMERAS`` in ``bags_dir``, rendered if missing."""
    from hmmapf_ros.bags.dataset_writer import DatasetBagSettings
    from hmmapf_ros.body import default_body_shape
    from hmmapf_ros.evaluation import robustness
    from hmmapf_ros.mocap.dataset import load_motion_dataset
    from hmmapf_ros.render.dataset import render_dataset_bag
    from hmmapf_ros.render.placement import place_trial
    if Path(spec).is_dir():
        return Path(spec)
    trial_name, variant_name, cameras = spec.split(':')
    variant = {v.name: v for v in robustness.variants()}[variant_name]
    path = Path(bags_dir) / robustness.bag_name(trial_name, variant, int(cameras))
    if (path / 'metadata.yaml').is_file():
        return path
    dataset = load_motion_dataset()
    trial = dataset.trials[trial_name]
    shape = default_body_shape().with_lengths(dataset.limb_lengths_m(trial.subject))
    frames = robustness._frames(trial, variant.placement, 150)
    placed = place_trial(trial, variant.placement, frames)
    rig, rig_file = robustness._rig(variant, int(cameras), placed)
    print(f'rendering {path}', file=sys.stderr, flush=True)
    render_dataset_bag(trial, rig, path, seed=0, n_frames=frames,
                       n_background_frames=robustness.BACKGROUND_FRAMES,
                       bag_settings=DatasetBagSettings(compression='jpeg'), body_shape=shape,
                       placement=variant.placement,
                       rig_file=None if rig_file is None else str(rig_file))
    return path


def track(sequence, model, shape, settings, seed, n_frames=150):
    """Per-frame absolute error (mm) of one automatically initialised run, and the tracker."""
    from hmmapf_ros.evaluation.offline import frame_errors
    from hmmapf_ros.tracking import Tracker
    tracker = Tracker(model, shape, settings, np.random.default_rng(seed))
    errors = np.full(min(n_frames, sequence.n_frames), np.nan)
    for k in range(len(errors)):
        result = tracker.process(sequence.evidence(k))
        if result.estimate is not None:
            errors[k] = frame_errors(result.estimate, result.shape or shape,
                                     sequence.truth_markers[k])[0]
    return errors, tracker


def main(argv=None):
    """Print one row per variant: the mean error of every bag, their mean and worst."""
    from hmmapf_ros.evaluation.offline import extract_evidence, resolve_model, resolve_shape
    from hmmapf_ros.filters.initialisation import model_height
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--bags-dir', required=True)
    parser.add_argument('--bag', action='append', default=[], help='TRIAL:VARIANT:CAMERAS')
    parser.add_argument('--variant', action='append', default=[], help='NAME=JSON')
    parser.add_argument('--model', choices=('unknown_except', 'known'), default='unknown_except')
    parser.add_argument('--shape', choices=('auto', 'others_mean', 'subject', 'default'),
                        default='auto', help='auto: others_mean with an unknown-subject model, '
                        'subject with the known one')
    parser.add_argument('--seeds', type=int, default=3)
    parser.add_argument('--cache-dir', default='/tmp/hmmapf_eval/cache')
    args = parser.parse_args(argv)
    bags = [render_bag(args.bags_dir, spec) for spec in args.bag] or sorted(
        p for p in Path(args.bags_dir).glob('*_2cam') if (p / 'metadata.yaml').is_file())
    variants = [v.split('=', 1) for v in args.variant] or [('defaults', '{}')]
    sequences = [extract_evidence(b, cache_dir=args.cache_dir) for b in bags]
    print('bags: ' + ' '.join(b.name for b in bags))
    for name, changes in variants:
        settings = settings_from(json.loads(changes))
        start = time.perf_counter()
        per_bag, first, rest, heights = [], [], [], []
        for sequence in sequences:
            subject = str(sequence.description['subject'])
            model = resolve_model(args.model, subject)
            shape_mode = args.shape if args.shape != 'auto' else (
                'others_mean' if args.model != 'known' else 'subject')
            shape = resolve_shape(shape_mode, sequence.description)
            truth = resolve_shape('subject', sequence.description)
            runs = [track(sequence, model, shape, settings, seed) for seed in range(args.seeds)]
            per_bag.append(np.mean([np.nanmean(e) for e, _ in runs]))
            first += [np.nanmean(e[:60]) for e, _ in runs]
            rest += [np.nanmean(e[60:]) for e, _ in runs if len(e) > 60]
            heights += [1000.0 * (model_height(model, t.shape) - model_height(model, truth))
                        for _, t in runs]
        heights = np.abs(heights)
        print(f'{name:32s} ' + ' '.join(f'{x:6.1f}' for x in per_bag)
              + f' | mean {np.mean(per_bag):6.1f} worst {np.max(per_bag):6.1f} | first 60 '
              f'frames {np.mean(first):5.1f}, after {np.mean(rest):5.1f} | height error '
              f'{heights.mean():.0f} (worst {heights.max():.0f}) mm '
              f'({time.perf_counter() - start:.0f} s)', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
