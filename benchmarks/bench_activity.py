"""Speed of the activity model: HMM state lookup per frame, emission, sampling, Baum-Welch.

    python benchmarks/bench_activity.py [--model hmmapf_ros/data/walk_unknown.npz]

Without a model file a random 30-state, 4-D HMM is used. Prints figures; asserts nothing.
"""

import argparse
from pathlib import Path
import sys
import time

import numpy as np

from hmmapf_ros.activity import ActivityModel, GaussianHMM

ROOT = Path(__file__).resolve().parents[1]


def _time(fn, repeat):
    fn()
    t0 = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t0) / repeat


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--model', default=str(ROOT / 'hmmapf_ros/data/walk_unknown.npz'))
    args = p.parse_args(argv)
    rng = np.random.default_rng(0)
    if Path(args.model).is_file():
        hmm = ActivityModel.load(args.model).hmm
        print(f'model {args.model}: N = {hmm.n_states}, d = {hmm.n_features}')
    else:
        a = rng.normal(size=(30, 4, 4))
        covars = a @ a.transpose(0, 2, 1) + np.eye(4)
        hmm = GaussianHMM.from_params(rng.normal(size=(30, 4)), covars, np.full((30, 30), 1 / 30))
        print('random model: N = 30, d = 4')
    for n in (40, 200, 1000):
        F = rng.normal(size=(n, hmm.n_features))
        t = _time(lambda: hmm.most_likely_state(F), 200)
        print(f'most_likely_state, {n:5d} particles: {1e6 * t:8.1f} us per call '
              f'({1e9 * t / n:.0f} ns per particle)')
    X, _ = hmm.sample(20000, rng)
    t = _time(lambda: hmm.sample(500, rng), 20)
    print(f'sample(500): {1e3 * t:.2f} ms')
    t = _time(lambda: hmm.log_likelihood(X), 3)
    print(f'log_likelihood, 20000 frames: {1e3 * t:.0f} ms')
    fit = GaussianHMM(n_states=hmm.n_states, max_iter=3, tol=0.0)
    t0 = time.perf_counter()
    fit.fit(X, [5000] * 4, rng=rng)
    print(f'Baum-Welch, 20000 frames in 4 sequences: {(time.perf_counter() - t0) / 3:.2f} s '
          'per iteration (incl. K-means init amortised)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
