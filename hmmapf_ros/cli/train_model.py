"""Train an activity model (PCA subspace + Gaussian HMM, Sec. 4-7) from the motion dataset.

Examples
--------
The shipped unknown-subject model (all trials of the three subjects except the held-out ones)::

    python -m hmmapf_ros.cli.train_model --out hmmapf_ros/data/walk_unknown.npz

A known-subject model of subject 35::

    python -m hmmapf_ros.cli.train_model --mode known --subjects 35 \\
        --out hmmapf_ros/data/walk_known_35.npz
"""

import argparse
import os
import sys
import time

import numpy as np

from hmmapf_ros.activity.training import train_activity_model, TrainingSettings
from hmmapf_ros.errors import ConfigError, HmmapfError


class _Clipped:
    """A trial's first frames (for --frames-per-subject)."""

    def __init__(self, trial, n):
        self.name, self.subject, self.fps = trial.name, trial.subject, trial.fps
        self.poses = np.asarray(trial.poses)[:n]


def _parser():
    p = argparse.ArgumentParser(
        prog='train_model', description=__doc__.split('\n\n')[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument('--out', required=True, help='model file to write (.npz)')
    p.add_argument('--dataset', default=None,
                   help='motion dataset file (default: the shipped hmmapf_ros/data/cmu_walk.npz)')
    p.add_argument('--mode', choices=('unknown', 'known'), default='unknown',
                   help="'unknown': several subjects, reconstruction with their average mean "
                        "pose; 'known': one subject's own mean pose")
    p.add_argument('--subjects', nargs='+', default=None,
                   help='subjects to train on (default: all; exactly one for --mode known)')
    p.add_argument('--trials', nargs='+', default=None,
                   help='explicit trial names (overrides --subjects)')
    p.add_argument('--exclude', nargs='*', default=None,
                   help='trials to leave out (default: the held-out test trials '
                        'HELD_OUT_TRIALS); give the flag alone to exclude none')
    p.add_argument('--frames-per-subject', type=int, default=None,
                   help='use only the first N consecutive frames of each subject (in trial '
                        'order), as the paper did (700 per subject); default: all frames')
    d = TrainingSettings()
    p.add_argument('--eta', type=int, default=d.eta, help='principal components kept')
    p.add_argument('--n-states', type=int, default=d.n_states, help='HMM states')
    p.add_argument('--max-iter', type=int, default=d.max_iter, help='Baum-Welch iterations')
    p.add_argument('--tol', type=float, default=d.tol,
                   help='stop when the log-likelihood gains less than this (nats)')
    p.add_argument('--reg-covar', type=float, default=d.reg_covar,
                   help='HMM covariance regularisation psi (rad^2)')
    p.add_argument('--limit-margin-deg', type=float,
                   default=float(np.rad2deg(d.limit_margin_rad)),
                   help='joint-limit margin beyond the training range (degrees)')
    p.add_argument('--seed', type=int, default=d.seed, help='seed of the initialisation')
    p.add_argument('--min-walking-speed', type=float, default=d.min_walking_speed_m_s,
                   help='drop standing-still frames: ground-plane pelvis speed (m/s, averaged '
                        'over 0.5 s) below this (the paper\'s monocular models); 0 keeps all')
    p.add_argument('--quiet', action='store_true', help='print only the summary')
    return p


def _select(dataset, args, held_out):
    if args.trials:
        missing = [t for t in args.trials if t not in dataset.trials]
        if missing:
            raise ConfigError(f'unknown trials {missing}; the dataset has '
                              f'{sorted(dataset.trials)}')
        trials = [dataset.trials[t] for t in args.trials]
    else:
        subjects = args.subjects or list(dataset.subjects)
        unknown = [s for s in subjects if s not in dataset.subjects]
        if unknown:
            raise ConfigError(f'unknown subjects {unknown}; the dataset has {dataset.subjects}')
        trials = [t for s in subjects for t in dataset.trials_of(s)]
    exclude = set(held_out if args.exclude is None else args.exclude)
    trials = [t for t in trials if t.name not in exclude]
    if args.frames_per_subject is not None:
        if args.frames_per_subject < 2:
            raise ConfigError(f'--frames-per-subject must be >= 2, got '
                              f'{args.frames_per_subject}')
        left, clipped = {}, []
        for t in trials:
            n = min(left.setdefault(t.subject, args.frames_per_subject), len(t.poses))
            if n >= 2:
                clipped.append(_Clipped(t, n))
            left[t.subject] -= n
        trials = clipped
    if not trials:
        raise ConfigError('no training trials left after selection')
    return trials


def main(argv=None) -> int:
    """Run the training command line; return the exit status (0 ok, 2 bad input)."""
    args = _parser().parse_args(argv)
    say = (lambda *a: None) if args.quiet else (lambda *a: print(*a, flush=True))
    try:
        from hmmapf_ros.output_paths import check_output_file
        check_output_file(args.out, '--out')
        settings = TrainingSettings(
            eta=args.eta, n_states=args.n_states, max_iter=args.max_iter, tol=args.tol,
            reg_covar=args.reg_covar, limit_margin_rad=float(np.deg2rad(args.limit_margin_deg)),
            seed=args.seed, min_walking_speed_m_s=args.min_walking_speed)
        from hmmapf_ros.mocap.dataset import HELD_OUT_TRIALS, load_motion_dataset
        dataset = load_motion_dataset(args.dataset)
        trials = _select(dataset, args, HELD_OUT_TRIALS)
        subject = None
        if args.mode == 'known':
            subjects = sorted({t.subject for t in trials})
            if len(subjects) != 1:
                raise ConfigError(f'--mode known needs trials of exactly one subject, got '
                                  f'{subjects}: pass --subjects SS')
            subject = subjects[0]
        n_frames = sum(len(t.poses) for t in trials)
        say(f'training the {args.mode}-subject model on {len(trials)} trials, {n_frames} frames '
            f'({n_frames / trials[0].fps:.1f} s at {trials[0].fps:g} Hz):')
        for s in sorted({t.subject for t in trials}):
            names = [t.name for t in trials if t.subject == s]
            frames = sum(len(t.poses) for t in trials if t.subject == s)
            say(f'  subject {s}: {frames} frames from ' + ', '.join(names))
        say(f'eta = {settings.eta}, N = {settings.n_states} states, at most '
            f'{settings.max_iter} Baum-Welch iterations, tol {settings.tol:g}, '
            f'seed {settings.seed}')
        t0 = time.perf_counter()

        def progress(it, ll):
            say(f'  iteration {it:3d}: log-likelihood {ll:.4f}'
                f'  ({time.perf_counter() - t0:.1f} s)')

        model = train_activity_model(trials, args.mode, subject, settings, callback=progress)
        model.save(args.out)
    except HmmapfError as e:
        print(f'train_model: error: {e}', file=sys.stderr)
        return 2
    p = model.provenance
    print(f'variance kept by eta = {model.eta} components: '
          f'{100 * model.subspace.variance_kept:.2f} %')
    print('log-likelihood per iteration: '
          + ' '.join(f'{ll:.2f}' for ll in p.log_likelihood_history))
    stop = 'converged' if p.converged else 'iteration limit reached'
    print(f'final log-likelihood {p.final_log_likelihood:.4f} '
          f'({p.final_log_likelihood / p.training_frames:.4f} per frame) after {p.n_iter} '
          f'iterations ({stop})')
    print(f'training time {p.training_time_s:.1f} s')
    print(f'wrote {args.out} ({os.path.getsize(args.out) / 1024:.1f} KiB)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
