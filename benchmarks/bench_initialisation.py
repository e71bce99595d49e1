"""What one automatic initialisation costs, with and without estimating the body's size.

    python -P benchmarks/bench_initialisation.py --bag /tmp/eval/bags/07_01_size1.12_2cam \\
        [--repeats 5] [--cache-dir /tmp/hmmapf_eval/cache]

The tracker node initialises on the first person frame, and again after a loss, inside one
callback: while it runs no set is tracked. This times ``Tracker.process`` on a bag's first
person frame with a fresh tracker (the shipped unknown-subject model, HMM-APF 40 x 5, the
default shape, evidence as the node extracts it), for: a given body shape (no size estimate),
the size from the stature (the node's default without ``body_shape_file``), and the earlier
candidate search (``body_scale_method: search``), and then one ordinary step for comparison.
Each setting is timed ``--repeats`` times, the settings interleaved, and the median printed
with the ratio to a tracked step: ratios measured back to back hold on a loaded machine.
"""

import os

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

import argparse  # noqa: E402
from dataclasses import replace  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from hmmapf_ros.evaluation.experiments import cpu_model  # noqa: E402
from hmmapf_ros.evaluation.offline import extract_evidence, resolve_model  # noqa: E402
from hmmapf_ros.body import default_body_shape  # noqa: E402
from hmmapf_ros.filters import FilterSettings  # noqa: E402
from hmmapf_ros.filters.initialisation import InitialisationSettings  # noqa: E402
from hmmapf_ros.tracking import Tracker, TrackerSettings  # noqa: E402

SETTINGS = {
    'given shape': InitialisationSettings(),
    'size from the stature': InitialisationSettings(estimate_body_scale=True),
    'size by candidate search': InitialisationSettings(estimate_body_scale=True,
                                                       body_scale_method='search'),
}


def first_person_frame(sequence):
    """int: the first frame in which a camera sees the person."""
    tracker = Tracker(resolve_model('unknown', '07'), default_body_shape(), TrackerSettings(),
                      np.random.default_rng(0))
    for k in range(sequence.n_frames):
        if tracker.person_visible(sequence.evidence(k)):
            return k
    raise SystemExit('no person in the bag')


def main(argv=None):
    """Print the median time of an initialisation per setting, and of a tracked step."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--bag', required=True)
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument('--cache-dir', default='/tmp/hmmapf_eval/cache')
    args = parser.parse_args(argv)
    sequence = extract_evidence(args.bag, cache_dir=args.cache_dir)
    model = resolve_model('unknown_except', str(sequence.description['subject']))
    k = first_person_frame(sequence)
    first, second = sequence.evidence(k), sequence.evidence(k + 1)
    base = TrackerSettings(filter=FilterSettings(kind='hmm_apf', n_particles=40, n_layers=5))
    times = {name: [] for name in SETTINGS}
    times['one tracked step'] = []
    for repeat in range(args.repeats):
        for name, init in SETTINGS.items():
            tracker = Tracker(model, default_body_shape(), replace(base, initialisation=init),
                              np.random.default_rng(repeat))
            start = time.perf_counter()
            tracker.process(first)
            times[name].append(time.perf_counter() - start)
            if name == 'given shape':
                start = time.perf_counter()
                tracker.process(second)
                times['one tracked step'].append(time.perf_counter() - start)
    step = float(np.median(times['one tracked step']))
    print(f'{cpu_model()}; bag {args.bag}, frame {k}, {args.repeats} repeats, medians')
    for name, values in times.items():
        median = float(np.median(values))
        print(f'{name:28s} {1e3 * median:8.1f} ms  {median / step:6.1f} x a tracked step')
    return 0


if __name__ == '__main__':
    sys.exit(main())
