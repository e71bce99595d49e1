"""Draw the paper's Fig. 1: training data and a synthetic HMM sequence on the first 3 PCs.

(a) the training feature vectors f of every training trial of the model (each trial projected
about its own subject's mean pose, Eq. 2), coloured by subject; (b) a synthetic sequence of
`--n` (500) feature vectors emitted by the model's HMM, with the state means.

    python scripts/plot_fig1.py [--model hmmapf_ros/data/walk_unknown.npz]
        [--out docs/figures/fig1_pca_hmm.png] [--n 500] [--seed 0]
"""

import argparse
from pathlib import Path
import sys

import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hmmapf_ros.activity import ActivityModel  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--model', default=str(ROOT / 'hmmapf_ros/data/walk_unknown.npz'))
    p.add_argument('--dataset', default=None, help='motion dataset (default: shipped)')
    p.add_argument('--out', default=str(ROOT / 'docs/figures/fig1_pca_hmm.png'))
    p.add_argument('--n', type=int, default=500, help='length of the synthetic sequence')
    p.add_argument('--seed', type=int, default=0)
    args = p.parse_args(argv)

    from hmmapf_ros.mocap.dataset import load_motion_dataset
    model = ActivityModel.load(args.model)
    dataset = load_motion_dataset(args.dataset)
    sp = model.subspace
    if sp.eta < 3:
        print('the model keeps fewer than 3 components', file=sys.stderr)
        return 2

    fig = plt.figure(figsize=(12, 5.5))
    ax = fig.add_subplot(1, 2, 1, projection='3d')
    colours = plt.rcParams['axes.prop_cycle'].by_key()['color']
    lims = []
    for i, s in enumerate(sp.subject_ids):
        first = True
        for name in model.provenance.training_trials:
            trial = dataset.trials[name]
            if trial.subject != s:
                continue
            f = sp.project(trial.poses, sp.subject_mean_pose(s))[1]
            lims.append(f[:, :3])
            ax.plot(f[:, 0], f[:, 1], f[:, 2], '-', lw=0.4, color=colours[i % len(colours)],
                    alpha=0.6, label=f'subject {s}' if first else None)
            first = False
    ax.set_title(f'(a) training data ({model.provenance.training_frames} frames, '
                 f'{len(model.provenance.training_trials)} trials)')
    ax.legend(loc='upper left', fontsize=8)

    f_syn, states = model.hmm.sample(args.n, np.random.default_rng(args.seed))
    ax2 = fig.add_subplot(1, 2, 2, projection='3d')
    ax2.plot(f_syn[:, 0], f_syn[:, 1], f_syn[:, 2], '-', lw=0.6, color='0.5')
    ax2.scatter(f_syn[:, 0], f_syn[:, 1], f_syn[:, 2], c=states, cmap='tab20', s=6)
    mu = model.hmm.means_
    ax2.scatter(mu[:, 0], mu[:, 1], mu[:, 2], marker='x', color='k', s=30, label='state means')
    ax2.set_title(f'(b) {model.n_states}-state HMM: synthetic sequence of {args.n}')
    ax2.legend(loc='upper left', fontsize=8)
    allf = np.concatenate(lims + [f_syn[:, :3]])
    lo, hi = allf.min(axis=0), allf.max(axis=0)
    for a in (ax, ax2):
        a.set_xlim(lo[0], hi[0])
        a.set_ylim(lo[1], hi[1])
        a.set_zlim(lo[2], hi[2])
        a.set_xlabel('PC 1 (rad)')
        a.set_ylabel('PC 2 (rad)')
        a.set_zlabel('PC 3 (rad)')
    fig.suptitle(f'{model.mode}-subject walking model: eta = {sp.eta} keeps '
                 f'{100 * sp.variance_kept:.1f} % of the variance (cf. Darby et al. 2008, Fig. 1)')
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
