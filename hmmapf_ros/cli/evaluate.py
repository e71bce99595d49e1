"""evaluate: run tracker configurations offline over dataset bags and report their errors.

One configuration on one bag (10 seeds, results in ``--out``)::

    python -m hmmapf_ros.cli.evaluate --bag /tmp/bags/07_01_2cam --filter hmm_apf \\
        --particles 40 --model known --seeds 10 --out /tmp/eval_07

The paper's experiments and the robustness experiment (renders the held-out trials' bags if
missing, writes ``docs/results.md`` and ``docs/figures/``)::

    python -m hmmapf_ros.cli.evaluate --all --bags-dir /tmp/hmmapf_eval/bags

``--only e_robust`` runs the robustness experiment alone
(:mod:`hmmapf_ros.evaluation.robustness`).
"""

import os

for _name in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_name, '1')

import argparse  # noqa: E402
import shlex  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from hmmapf_ros.activity.training import TrainingSettings  # noqa: E402
from hmmapf_ros.errors import HmmapfError  # noqa: E402
from hmmapf_ros.filters import FilterSettings  # noqa: E402
from hmmapf_ros.filters.propagation import TRANSLATION_NOISE_MODES  # noqa: E402
from hmmapf_ros.likelihood import G_X_METHODS, RATIO_MODES, WeightingSettings  # noqa: E402
from hmmapf_ros.tracking import TrackerSettings  # noqa: E402
from hmmapf_ros.tracking.adaptation import ADAPTATION_MODES, AdaptationSettings  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def _parser():
    parser = argparse.ArgumentParser(
        prog='evaluate',
        description='Track dataset bags offline (no DDS) and compute the paper\'s error '
                    'measures against the ground truth.')
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument('--bag', help='one dataset bag to evaluate one configuration on')
    what.add_argument('--all', action='store_true',
                      help='run every experiment of the paper and write docs/results.md')
    f, w, t = FilterSettings(), WeightingSettings(), TrackerSettings()
    parser.add_argument('--filter', choices=('hmm_apf', 'apf'), default=f.kind)
    parser.add_argument('--particles', type=int, default=f.n_particles, help='per layer')
    parser.add_argument('--layers', type=int, default=f.n_layers, help='annealing layers')
    parser.add_argument('--temperature', type=float, default=f.temperature, help='rho_T')
    parser.add_argument('--translation-noise', choices=TRANSLATION_NOISE_MODES,
                        default=f.translation_noise,
                        help="the global translation's noise (auto: isotropic with 2+ cameras)")
    parser.add_argument('--adaptation', choices=ADAPTATION_MODES, default=t.adaptation.mode,
                        help="the person's mean pose estimated while tracking (auto: for "
                             'unknown-subject models)')
    parser.add_argument('--adapt-state-means', action='store_true',
                        help="also re-estimate the HMM's state means while tracking")
    parser.add_argument('--reorient-after-deg', type=float, default=t.reorient_after_deg,
                        help='seed the particles facing the walk when the heading is this far '
                             'off (180: never)')
    parser.add_argument('--mirror-fraction', type=float, default=t.mirror_fraction,
                        help='particles replaced by their left-right mirror per step')
    parser.add_argument('--travel-weight', type=float, default=t.travel_heading_weight,
                        help='kappa of the walking-direction prior (0: off)')
    parser.add_argument('--gamma', type=float, default=None,
                        help=f'Eq. 9 exponent (default {w.gamma} with 2+ cameras, '
                             f'{w.monocular_gamma} with one; giving it or --no-edges sets both '
                             f'for every rig)')
    parser.add_argument('--no-edges', action='store_true', help='silhouette-only weighting')
    parser.add_argument('--ratio-mode', choices=RATIO_MODES, default=w.ratio_mode,
                        help='how the Eq. 9 factor enters (divide = Eq. 8 as printed)')
    parser.add_argument('--g-x-method', choices=G_X_METHODS, default=w.g_x_method,
                        help="the pose's foreground fraction g_x: the union of its cones' "
                             "images, or their areas summed")
    parser.add_argument('--retrain', action='store_true',
                        help="re-estimate the named model for every run with the run's seed "
                             "(Sec. 7); default: the shipped model file")
    parser.add_argument('--min-walking-speed', type=float,
                        default=TrainingSettings().min_walking_speed_m_s,
                        help='with --retrain: train without the frames slower than this (m/s), '
                             'as the paper\'s monocular models')
    parser.add_argument('--name', default=None, help='label of the configuration')
    parser.add_argument('--model', default='known',
                        help="'known', 'unknown_except', 'unknown' or a model file (known)")
    parser.add_argument('--shape', choices=('subject', 'others_mean', 'default'),
                        default='subject', help='body shape (subject)')
    parser.add_argument('--init-mode', choices=('ground_truth', 'auto'), default='ground_truth')
    parser.add_argument('--frames', type=int, default=150, help='person frames (150)')
    parser.add_argument('--seeds', type=int, default=10, help='runs, seeds 0..n-1 (10)')
    parser.add_argument('--evidence-scale', type=float, default=0.5,
                        help='evidence resolution factor, as the node (0.5)')
    parser.add_argument('--processes', type=int, default=2, help='worker processes (2)')
    parser.add_argument('--cache-dir', default='/tmp/hmmapf_eval/cache',
                        help='evidence cache (default /tmp/hmmapf_eval/cache)')
    parser.add_argument('--out', default=None,
                        help='directory for results.json, results.csv, summary.md and plots '
                             '(default: /tmp/hmmapf_eval/results)')
    parser.add_argument('--bags-dir', default='/tmp/hmmapf_eval/bags',
                        help='--all: where the held-out trials\' bags are (rendered if missing)')
    parser.add_argument('--docs', default=str(REPO / 'docs'),
                        help='--all: where results.md and figures/ go (the repo\'s docs/)')
    parser.add_argument('--subjects', nargs='*', default=None,
                        help='--all: held-out trials to use (default all three)')
    parser.add_argument('--only', nargs='*', default=None,
                        help='--all: only these experiment keys (a_known a_unknown b_mono '
                             'c_rho c_particles d_auto e_robust e_person f_body_size)')
    parser.add_argument('--robustness-seeds', type=int, default=5,
                        help='--all: runs per configuration of e_robust and f_body_size (5; '
                             'e_person runs at most 3)')
    parser.add_argument('--quiet', action='store_true', help='no progress output')
    return parser


def _one(args, progress):
    from hmmapf_ros.evaluation.experiments import git_commit, run_tasks, Task, machine_metadata
    from hmmapf_ros.evaluation.offline import RunConfig
    from hmmapf_ros.evaluation.results import (
        markdown_table, plot_fig2, summarise, write_results_csv, write_results_json)
    from hmmapf_ros.evidence import EvidenceSettings
    tracker = TrackerSettings(
        filter=FilterSettings(kind=args.filter, n_particles=args.particles,
                              n_layers=args.layers, temperature=args.temperature,
                              translation_noise=args.translation_noise),
        weighting=WeightingSettings(
            use_edges=not args.no_edges,
            gamma=WeightingSettings.gamma if args.gamma is None else args.gamma,
            follow_camera_count=args.gamma is None and not args.no_edges,
            ratio_mode=args.ratio_mode, g_x_method=args.g_x_method),
        travel_heading_weight=args.travel_weight,
        reorient_after_deg=args.reorient_after_deg, mirror_fraction=args.mirror_fraction,
        adaptation=AdaptationSettings(mode=args.adaptation,
                                      adapt_state_means=args.adapt_state_means))
    name = args.name or \
        f'{"HMM-APF" if args.filter == "hmm_apf" else "APF"} {args.particles}x{args.layers}'
    retrain = TrainingSettings(min_walking_speed_m_s=args.min_walking_speed) \
        if args.retrain else None
    config = RunConfig(name, tracker, model=args.model, shape=args.shape,
                       init_mode=args.init_mode, n_frames=args.frames, retrain=retrain)
    evidence = EvidenceSettings(scale=args.evidence_scale)
    tasks = [Task(args.bag, config, seed, 'single', args.cache_dir, evidence)
             for seed in range(args.seeds)]
    commit = git_commit()                # the code that runs, before any later commit
    runs = [r for _, r in run_tasks(tasks, args.processes, progress)]
    out = Path(args.out or '/tmp/hmmapf_eval/results')
    write_results_json(out / 'results.json', runs, machine_metadata(commit))
    write_results_csv(out / 'results.csv', runs)
    summary = summarise(runs)
    table = markdown_table([summary])
    (out / 'summary.md').write_text(table)
    for measure in ('absolute_mm', 'optimistic_mm', 'weighted_relative_mm'):
        plot_fig2(out / f'{measure.replace("_mm", "")}.png', [summary], measure,
                  f'{name} on {Path(args.bag).name}')
    print(table, end='')
    print(f'wrote {out}/results.json, results.csv, summary.md and 3 plots')


def _all(args, progress, argv):
    from hmmapf_ros.evaluation.experiments import (
        git_commit, machine_metadata, paper_experiments, render_bags, run_experiments,
        write_report)
    from hmmapf_ros.evaluation.results import write_results_csv, write_results_json
    from hmmapf_ros.evaluation.body_size import body_size_experiment, render_body_size_bags
    from hmmapf_ros.evaluation.robustness import (
        person_experiment, render_robustness_bags, robustness_experiment)
    start = time.perf_counter()
    commit = git_commit()                # the code that runs, before any later commit
    note = None if args.quiet else (lambda m: print(m, file=sys.stderr))
    wanted = set(args.only or ('a_known', 'a_unknown', 'b_mono', 'c_rho', 'c_particles',
                               'd_auto', 'e_robust', 'e_person', 'f_body_size'))
    experiments = []
    if wanted - {'e_robust', 'e_person', 'f_body_size'}:
        render_bags(args.bags_dir, args.subjects, n_frames=args.frames, progress=note)
        experiments += [e for e in paper_experiments(args.bags_dir, args.seeds, args.frames,
                                                     args.subjects) if e.key in wanted]
    if wanted & {'e_robust', 'e_person'}:
        render_robustness_bags(args.bags_dir, args.subjects, args.frames, progress=note)
    if 'e_robust' in wanted:
        experiments.append(robustness_experiment(args.bags_dir, args.robustness_seeds,
                                                 args.frames, args.subjects))
    if 'e_person' in wanted:
        experiments.append(person_experiment(args.bags_dir, min(3, args.robustness_seeds),
                                             args.frames, args.subjects))
    if 'f_body_size' in wanted:
        render_body_size_bags(args.bags_dir, args.subjects, args.frames, progress=note)
        experiments.append(body_size_experiment(args.bags_dir, args.robustness_seeds,
                                                args.frames, args.subjects))
    results, seconds = run_experiments(experiments, args.cache_dir, args.processes, progress)
    metadata = machine_metadata(commit)
    metadata['experiments'] = {e.key: {'title': e.title, 'measures': list(e.measures)}
                               for e in experiments}
    metadata['experiment_wall_s'] = seconds
    command = 'python -m hmmapf_ros.cli.evaluate ' + ' '.join(shlex.quote(a) for a in argv)
    metadata['command'] = command
    metadata['wall_s'] = time.perf_counter() - start
    docs = Path(args.docs)
    out = Path(args.out or '/tmp/hmmapf_eval/results')
    all_runs = [r for runs in results.values() for r in runs]
    for key, runs in results.items():
        write_results_json(out / f'{key}.json', runs, metadata)
        write_results_csv(out / f'{key}.csv', runs)
    _write_summaries(docs / 'results' / 'summaries.json', results, metadata)
    write_report(docs / 'results.md', results, metadata, docs / 'figures',
                 time.perf_counter() - start, command)
    print(f'{len(all_runs)} runs in {(time.perf_counter() - start) / 60:.1f} min; wrote '
          f'{docs / "results.md"}, figures in {docs / "figures"}, per-frame results in {out}')


def _write_summaries(path, results, metadata):
    """A compact JSON of every configuration's summary (per-frame means over runs, 0.1 mm)."""
    import json
    from hmmapf_ros.evaluation.results import group_runs, summarise
    def rounded(value, digits=1):
        if isinstance(value, float):
            return round(value, digits)
        if isinstance(value, dict):
            return {k: rounded(v, 5 if k.endswith('_s') else digits) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [rounded(v, digits) for v in value]
        return value
    data = {'format': 'hmmapf_ros/evaluation_summaries', 'version': 1, 'metadata': metadata,
            'experiments': {key: [rounded(summarise(g).to_dict())
                                  for g in group_runs(runs).values()]
                            for key, runs in results.items()}}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, separators=(',', ':')))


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
    from hmmapf_ros.evaluation.experiments import main_progress
    progress = None if args.quiet else main_progress()
    try:
        if args.all:
            _all(args, progress, argv)
        else:
            _one(args, progress)
    except HmmapfError as exc:
        print(f'evaluate: error: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
