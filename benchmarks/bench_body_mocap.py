"""Benchmark: body-model forward kinematics and the per-frame mocap fit (prints figures).

Run from the repository root::

    python -m benchmarks.bench_body_mocap [--cmu-dir /work/shared/data/cmu-walk]
"""

import argparse
from pathlib import Path
import time

import numpy as np

from hmmapf_ros.body import default_body_shape, forward_kinematics, forward_kinematics_loop, \
    self_intersecting
from hmmapf_ros.mocap.acclaim import acclaim_forward_kinematics, read_amc, read_asf
from hmmapf_ros.mocap.fit import cmu_targets, fit_trial, subject_limb_lengths


def _best_of(fn, repeats=5):
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument('--cmu-dir', default=None,
                   help='CMU walking folder (default: <repo>/../shared/data/cmu-walk, or one up)')
    args = p.parse_args()
    repo = Path(__file__).resolve().parents[1]
    candidates = [repo.parent / 'shared' / 'data' / 'cmu-walk',
                  repo.parent.parent / 'shared' / 'data' / 'cmu-walk']
    root = Path(args.cmu_dir) if args.cmu_dir else next(
        (c for c in candidates if c.is_dir()), candidates[0])
    rng = np.random.default_rng(0)
    shape = default_body_shape()
    for n in (1, 32, 1000, 4000):
        q = rng.uniform(-np.pi, np.pi, size=(n, 31))
        t = _best_of(lambda: forward_kinematics(q, shape))
        g = forward_kinematics(q, shape)
        ts = _best_of(lambda: self_intersecting(g, shape))
        print(f'forward_kinematics n={n:5d}: {1e3 * t:8.3f} ms ({1e6 * t / n:7.2f} us/pose); '
              f'self_intersecting {1e3 * ts:8.3f} ms')
    q = rng.uniform(-np.pi, np.pi, size=(200, 31))
    t = _best_of(lambda: [forward_kinematics_loop(x, shape) for x in q], repeats=2)
    print(f'forward_kinematics_loop: {1e6 * t / len(q):.1f} us/pose')

    if not (root / '07' / '07.asf').is_file():
        print(f'no CMU data at {root}: fit benchmark skipped')
        return
    skeleton = read_asf(root / '35' / '35.asf')
    t0 = time.perf_counter()
    motion = read_amc(root / '35' / '35_01.amc', skeleton)
    t_read = time.perf_counter() - t0
    rows = np.arange(0, motion.n_frames, 2)
    pose = acclaim_forward_kinematics(skeleton, motion, frames=rows)
    targets = cmu_targets(pose)
    shape = shape.with_lengths(subject_limb_lengths(targets.markers))
    t0 = time.perf_counter()
    _, residual = fit_trial(targets, shape)
    t_fit = time.perf_counter() - t0
    print(f'35_01: read {1e3 * t_read:.0f} ms for {motion.n_frames} frames; fit {len(rows)} '
          f'frames at 60 Hz in {t_fit:.2f} s ({1e3 * t_fit / len(rows):.1f} ms/frame), '
          f'mean residual {residual.mean():.2f} mm')


if __name__ == '__main__':
    main()
