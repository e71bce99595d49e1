"""The paper's experiments (Sec. 7-8) on rendered bags of the held-out trials, in parallel.

:func:`run_tasks` runs (bag, configuration, seed) tasks over worker processes (each worker reads
a bag's cached evidence once); :func:`paper_experiments` defines the experiments:

* (a) 2 cameras, known subject (``walk_known_SS``, the subject's limb lengths) and unknown
  subject (``walk_unknown_except_SS``: leave one subject out; the body shape is the average
  of the other subjects' limb lengths): HMM-APF 40 x 5 against APF 40 x 5 and APF 200 x 5;
* (b) 1 camera, known subject, the model trained without standing-still frames: APF 200 x 5
  weighted by edges and silhouette with W = 1, and HMM-APF 40 x 5 weighted by the silhouette
  alone with gamma = 0 and gamma = 5 (rho_T = 0.6; g_x the pose's own silhouette, the union
  of its cones), and gamma = 5 with g_x the cones' areas summed;
* (c) sweeps of rho_T and of the particles per layer (HMM-APF, 2 cameras, one subject);
* (d) automatic initialisation (no ground truth) over the first 30 frames.

As in Sec. 7, every run re-estimates its model from the training data, with the run's seed
(:attr:`RunConfig.retrain <hmmapf_ros.evaluation.offline.RunConfig>`): run s of a
configuration tracks with the HMM trained from seed s, and every configuration's run s uses
the same model.

:func:`write_report` writes ``docs/results.md`` with the tables, the Fig. 2-style plots, the
paper's claims checked against the numbers, and when, where and from which commit it came.
"""

from dataclasses import dataclass, field, replace
import multiprocessing
import os
from pathlib import Path
import platform
import subprocess
import sys
import time

import numpy as np

from hmmapf_ros.activity.training import TrainingSettings
from hmmapf_ros.evaluation.offline import extract_evidence, run_tracker, RunConfig
from hmmapf_ros.evaluation.results import (
    format_mean_std, group_runs, markdown_table, MEASURES, plot_fig2, summarise)
from hmmapf_ros.evidence import EvidenceSettings
from hmmapf_ros.filters import FilterSettings
from hmmapf_ros.likelihood import WeightingSettings
from hmmapf_ros.mocap.dataset import HELD_OUT_TRIALS
from hmmapf_ros.tracking import TrackerSettings


@dataclass(frozen=True)
class Task:
    """One run: a configuration and seed on a bag.

    Attributes
    ----------
    bag_path : str
    config : RunConfig
    seed : int
    experiment : str
        The experiment's key (results are grouped by it).
    cache_dir : str, optional
        The evidence cache (None: extract in the worker, uncached).
    evidence : EvidenceSettings
        Default: the node's (scale 0.5).
    """

    bag_path: str
    config: RunConfig
    seed: int
    experiment: str = ''
    cache_dir: str = None
    evidence: EvidenceSettings = field(default_factory=lambda: EvidenceSettings(scale=0.5))


@dataclass(frozen=True)
class Experiment:
    """A set of configurations run on some bags.

    Attributes
    ----------
    key : str
        Short id ('a_2cam', ...), also the figure file stem.
    title : str
    bags : tuple of str
        Bag paths.
    configs : tuple of RunConfig
    seeds : tuple of int
    measures : tuple of str
        Which measures to plot.
    """

    key: str
    title: str
    bags: tuple
    configs: tuple
    seeds: tuple
    measures: tuple = ('optimistic_mm',)

    def tasks(self, cache_dir=None, evidence=None):
        """list of Task."""
        evidence = EvidenceSettings(scale=0.5) if evidence is None else evidence
        return [Task(str(bag), config, seed, self.key, cache_dir, evidence)
                for bag in self.bags for config in self.configs for seed in self.seeds]


_SEQUENCES = {}


def _sequence(bag_path, evidence, cache_dir, n_frames):
    key = (bag_path, repr(evidence), n_frames)
    if key not in _SEQUENCES:
        _SEQUENCES.clear()
        _SEQUENCES[key] = extract_evidence(bag_path, evidence, n_frames, cache_dir=cache_dir)
    return _SEQUENCES[key]


def run_task(task):
    """Run one Task in this process.

    Returns
    -------
    tuple
        (task's experiment key, RunResult, wall seconds).
    """
    start = time.perf_counter()
    sequence = _sequence(task.bag_path, task.evidence, task.cache_dir, None)
    result = run_tracker(sequence, task.config, task.seed, model_cache_dir=task.cache_dir)
    return task.experiment, result, time.perf_counter() - start


def _pin_threads():
    for name in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
        os.environ[name] = '1'


def run_tasks(tasks, processes=2, progress=None):
    """Run tasks over worker processes (evidence of each bag extracted first, once).

    Parameters
    ----------
    tasks : sequence of Task
    processes : int
        Worker processes (1: run here, in order).
    progress : callable, optional
        ``progress(done, total, experiment, result, seconds)`` after each task.

    Returns
    -------
    list of (str, RunResult)
        (experiment key, result), in the order of ``tasks``.
    """
    tasks = list(tasks)
    # Extract (or find cached) evidence per bag before forking work out, so no two workers
    # run the background model on the same bag.
    for bag_path, evidence, cache_dir in dict.fromkeys(
            (t.bag_path, t.evidence, t.cache_dir) for t in tasks):
        if cache_dir is not None:
            extract_evidence(bag_path, evidence, cache_dir=cache_dir)
    results = [None] * len(tasks)
    if processes <= 1 or len(tasks) <= 1:
        for i, task in enumerate(tasks):
            key, result, seconds = run_task(task)
            results[i] = (key, result)
            if progress is not None:
                progress(i + 1, len(tasks), key, result, seconds)
        return results
    _pin_threads()
    context = multiprocessing.get_context('spawn')
    # Bags in order, so a worker mostly meets one bag's evidence at a time.
    order = sorted(range(len(tasks)), key=lambda i: tasks[i].bag_path)
    with context.Pool(processes) as pool:
        done = 0
        for i, (key, result, seconds) in zip(
                order, pool.imap(run_task, [tasks[i] for i in order], chunksize=1)):
            results[i] = (key, result)
            done += 1
            if progress is not None:
                progress(done, len(tasks), key, result, seconds)
    return results


# -- the paper's experiments ----------------------------------------------------------------

#: Sec. 7: the HMM is re-estimated from the training data for every run (seed = the run's).
PER_RUN_TRAINING = TrainingSettings()
#: The monocular models: trained without the frames where the subject stands still (Sec. 7).
MONOCULAR_TRAINING = TrainingSettings(min_walking_speed_m_s=0.3)


def _tracker(kind, n, *, temperature=0.6, gamma=0.0, use_edges=True, **weighting):
    # The rows name their weighting, whatever the rig (follow_camera_count off).
    return TrackerSettings(
        filter=FilterSettings(kind=kind, n_particles=n, n_layers=5, temperature=temperature),
        weighting=WeightingSettings(use_edges=use_edges, gamma=gamma, follow_camera_count=False,
                                    **weighting))


def paper_experiments(bags_dir, seeds=10, n_frames=150, subjects=None, sweep_subject=None):
    """The experiments (a)-(d) of the module docstring.

    Parameters
    ----------
    bags_dir : str or os.PathLike
        Holds ``<trial>_2cam`` and ``<trial>_1cam`` bags of the held-out trials
        (:func:`render_bags` makes them).
    seeds : int
        Runs per configuration (the paper: 10).
    n_frames : int
        Person frames tracked (the paper: 150).
    subjects : sequence of str, optional
        Held-out trials to use (default all of HELD_OUT_TRIALS).
    sweep_subject : str, optional
        Trial of the sweeps (default the first).

    Returns
    -------
    list of Experiment
    """
    trials = tuple(subjects or HELD_OUT_TRIALS)
    sweep = sweep_subject or trials[0]
    bags = Path(bags_dir)
    seed_list = tuple(range(seeds))
    two = tuple(str(bags / f'{t}_2cam') for t in trials)
    one = tuple(str(bags / f'{t}_1cam') for t in trials)

    def cfg(name, tracker, model='known', shape='subject', retrain=PER_RUN_TRAINING, **kw):
        return RunConfig(name, tracker, model=model, shape=shape, n_frames=n_frames,
                         retrain=retrain, **kw)

    known = (cfg('HMM-APF 40x5', _tracker('hmm_apf', 40)),
             cfg('APF 40x5', _tracker('apf', 40)),
             cfg('APF 200x5', _tracker('apf', 200)))
    unknown = tuple(replace(c, name=c.name + ' (unknown subject)', model='unknown_except',
                            shape='others_mean') for c in known)
    walking = MONOCULAR_TRAINING
    mono = (cfg('APF 200x5', _tracker('apf', 200), retrain=walking),
            cfg('HMM-APF 40x5 gamma=0', _tracker('hmm_apf', 40, use_edges=False),
                retrain=walking),
            cfg('HMM-APF 40x5 gamma=5', _tracker('hmm_apf', 40, use_edges=False, gamma=5.0),
                retrain=walking),
            # Eq. 9 with g_x the cones' areas summed, overlaps counted twice (see
            # docs/evaluation.md, the monocular investigation).
            cfg('HMM-APF 40x5 gamma=5 g_x=area',
                _tracker('hmm_apf', 40, use_edges=False, gamma=5.0, g_x_method='area'),
                retrain=walking))
    rho = tuple(cfg(f'HMM-APF 40x5 rho_T={r:g}', _tracker('hmm_apf', 40, temperature=r))
                for r in (0.0, 0.3, 0.6, 0.8, 0.95))
    particles = tuple(cfg(f'HMM-APF {n}x5', _tracker('hmm_apf', n))
                      for n in (10, 20, 40, 100, 200))
    auto = (replace(known[0], name='HMM-APF 40x5 auto init', init_mode='auto',
                    n_frames=min(30, n_frames)),)
    return [
        Experiment('a_known', '(a) 2 cameras, known subject', two, known, seed_list,
                   MEASURES),
        Experiment('a_unknown', '(a) 2 cameras, unknown subject (leave one subject out)', two,
                   unknown, seed_list, MEASURES),
        Experiment('b_mono', '(b) 1 camera, known subject', one, mono, seed_list, MEASURES),
        Experiment('c_rho', f'(c) sweep of rho_T (HMM-APF 40x5, 2 cameras, {sweep})',
                   (str(bags / f'{sweep}_2cam'),), rho, seed_list, ('optimistic_mm',)),
        Experiment('c_particles', f'(c) sweep of particles per layer (HMM-APF, 5 layers, '
                   f'2 cameras, {sweep})', (str(bags / f'{sweep}_2cam'),), particles,
                   seed_list, ('optimistic_mm',)),
        Experiment('d_auto', '(d) automatic initialisation (2 cameras, known subject, '
                   'first 30 frames)', two, auto, seed_list, ('absolute_mm',)),
    ]


def render_bags(bags_dir, trials=None, n_frames=150, background_frames=60, rigs=None,
                progress=None):
    """Render the held-out trials' dataset bags (2-camera and 1-camera rigs, JPEG) if missing.

    Returns
    -------
    list of str
        The bag directories.
    """
    from hmmapf_ros.body import default_body_shape
    from hmmapf_ros.bags.dataset_writer import DatasetBagSettings
    from hmmapf_ros.mocap.dataset import load_motion_dataset
    from hmmapf_ros.render.dataset import render_dataset_bag
    from hmmapf_ros.camera.rig import load_rig
    config_dir = Path(__file__).resolve().parents[2] / 'config'
    rigs = rigs or {'2cam': config_dir / 'rig_2cam.yaml', '1cam': config_dir / 'rig_1cam.yaml'}
    dataset = None
    paths = []
    for trial_name in trials or HELD_OUT_TRIALS:
        for suffix, rig_path in rigs.items():
            path = Path(bags_dir) / f'{trial_name}_{suffix}'
            paths.append(str(path))
            if (path / 'metadata.yaml').is_file():
                continue
            dataset = dataset or load_motion_dataset()
            trial = dataset.trials[trial_name]
            shape = default_body_shape().with_lengths(dataset.limb_lengths_m(trial.subject))
            if progress is not None:
                progress(f'rendering {path}')
            render_dataset_bag(trial, load_rig(rig_path), path, seed=0, n_frames=n_frames,
                               n_background_frames=background_frames,
                               bag_settings=DatasetBagSettings(compression='jpeg'),
                               body_shape=shape, rig_file=str(rig_path))
    return paths


# -- the report -----------------------------------------------------------------------------

def cpu_model():
    """str: the CPU model name (/proc/cpuinfo, else the platform's)."""
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or 'unknown'


def git_commit(directory=None):
    """str: the commit of the source tree (with '-dirty' if it has changes), or 'unknown'."""
    directory = directory or Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(['git', 'rev-parse', '--short=12', 'HEAD'], cwd=directory,
                              capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no'],
                               cwd=directory, capture_output=True, text=True,
                               check=True).stdout.strip()
        return head + ('-dirty' if dirty else '')
    except (OSError, subprocess.CalledProcessError):
        return 'unknown'


def machine_metadata(commit=None):
    """dict: when, where and from what the results come.

    Parameters
    ----------
    commit : str, optional
        :func:`git_commit` as read when the work started (the code that ran); default: read
        now. A long run should read it first: the tree may be committed to meanwhile.
    """
    return {'utc': time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()),
            'cpu': cpu_model(), 'cores': os.cpu_count(), 'python': platform.python_version(),
            'numpy': np.__version__, 'host': platform.node(),
            'commit': git_commit() if commit is None else commit,
            'numpy_threads': os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}


def _summaries(runs):
    return [summarise(group) for group in group_runs(runs).values()]


def _lookup(summaries, bag_suffix, config):
    for s in summaries:
        if s.bag.endswith(bag_suffix) and s.config == config:
            return s
    return None


def auto_init_outcome(runs, frame=30, threshold_mm=150.0):
    """Success rate of automatic initialisation.

    A run succeeds when the absolute error of its estimate at ``frame`` (1-based) is at most
    ``threshold_mm``.

    Returns
    -------
    dict
        bag -> (successes, runs, list of errors at ``frame`` in mm).
    """
    outcome = {}
    for run in runs:
        k = min(frame, len(run.absolute_mm)) - 1
        error = float(run.absolute_mm[k])
        ok = bool(np.isfinite(error) and error <= threshold_mm)
        n_ok, n, errors = outcome.get(run.bag, (0, 0, []))
        outcome[run.bag] = (n_ok + ok, n + 1, errors + [error])
    return outcome


def check_claims(results):
    """The paper's two quantitative claims, checked per subject.

    Parameters
    ----------
    results : dict
        Experiment key -> list of RunResult.

    Returns
    -------
    list of str
        Markdown lines.
    """
    lines = []
    for key, label in (('a_known', 'known subject'), ('a_unknown', 'unknown subject')):
        summaries = _summaries(results.get(key, []))
        suffix = '' if key == 'a_known' else ' (unknown subject)'
        for bag in dict.fromkeys(s.bag for s in summaries):
            hmm = _lookup(summaries, bag, 'HMM-APF 40x5' + suffix)
            apf = _lookup(summaries, bag, 'APF 200x5' + suffix)
            if hmm is None or apf is None:
                continue
            a, b = hmm.mean['optimistic_mm'], apf.mean['optimistic_mm']
            reduction = 100.0 * (1.0 - a / b)
            holds = 'holds' if reduction > 50.0 else 'does not hold'
            lines.append(f'- 2 cameras, {label}, {bag}: HMM-APF 40x5 optimistic error '
                         f'{format_mean_std(a, hmm.std["optimistic_mm"])} mm vs APF 200x5 '
                         f'{format_mean_std(b, apf.std["optimistic_mm"])} mm: '
                         f'{reduction:.0f}% lower -> the >50% claim **{holds}**.')
    mono = results.get('b_mono', [])
    for (bag, config), group in group_runs(mono).items():
        if not config.startswith('HMM-APF 40x5 gamma=5'):
            continue
        s = summarise(group)
        per_run = s.per_run['weighted_relative_mm']
        recovered = int(np.sum(per_run <= 100.0))
        within = abs(s.mean['weighted_relative_mm'] - 57.0) <= 10.0
        verdict = 'holds' if recovered == s.n_runs and within else 'does not hold'
        relative = format_mean_std(s.mean['weighted_relative_mm'],
                                   s.std['weighted_relative_mm'])
        lines.append(f'- 1 camera, known subject, {bag}: {config} weighted relative '
                     f'error {relative} mm (paper 57 ± 5), {recovered}/{s.n_runs} runs with a '
                     f'mean weighted relative error <= 100 mm; absolute error '
                     f'{format_mean_std(s.mean["absolute_mm"], s.std["absolute_mm"])} mm '
                     f'-> the claim **{verdict}**.')
    return lines


def write_report(path, results, metadata, figures_dir, wall_s=None, command=None):
    """Write the Markdown report (tables, plots, claims) of the experiments.

    Parameters
    ----------
    path : str or os.PathLike
        The Markdown file (docs/results.md).
    results : dict
        Experiment key -> list of RunResult.
    metadata : dict
        :func:`machine_metadata` plus anything else.
    figures_dir : str or os.PathLike
        Where the PNG plots go (linked relative to ``path``).
    wall_s : float, optional
        Wall time of the whole set.
    command : str, optional
        The command that produced it.
    """
    path = Path(path)
    figures_dir = Path(figures_dir)
    experiments = metadata.get('experiments', {})
    out = ['# Evaluation results', '',
           f'Produced {metadata["utc"]} on {metadata["cpu"]} ({metadata["cores"]} cores, shared '
           f'with other work), Python {metadata["python"]}, numpy {metadata["numpy"]} '
           f'(1 thread per process), from commit `{metadata["commit"]}`'
           + (f', in {wall_s / 60:.1f} min wall time' if wall_s else '') + '.', '']
    if command:
        out += ['Command:', '', '```bash', command, '```', '']
    out += ['Errors are over the 15 markers in mm against the bag\'s `/ground_truth/markers` '
            '(the CMU skeleton\'s joints). Per run the error is averaged over the frames; the '
            'tables give mean ± sample standard deviation of those per-run means over the runs '
            '(seeds); the plots show the mean over runs at every 5th frame (as Fig. 2 of the '
            'paper). Runs start from the ground-truth fit (`/ground_truth/joint_states`) of the '
            'first walking frame unless said otherwise. In (a)-(d) run s re-estimates its '
            'model from the training data with seed s (Sec. 7; the shipped files are seed 0); '
            '(e) and (f) track with the shipped model files, as the node does. "ms / frame" is '
            'the median tracker time per frame (evidence excluded).', '']
    out += ['How the runs are set up (data, models, body shapes, settings) and what we found '
            'where a claim does not hold: [evaluation.md](evaluation.md).', '']
    out += ['## The paper\'s claims', '',
            'Claim 1 (Sec. 8): with 2 cameras HMM-APF 40x5 has > 50% lower optimistic absolute '
            'error than APF 200x5. Claim 2: monocular HMM-APF with gamma = 5, rho_T = 0.6 '
            'recovers the pose in all 10 runs with a weighted relative error of 57 ± 5 mm '
            '(checked here as: every run\'s mean weighted relative error <= 100 mm, and the '
            'mean within 10 mm of 57).', ''] + check_claims(results) + ['']
    for key, info in experiments.items():
        runs = results.get(key, [])
        if not runs:
            continue
        out += [f'## {info["title"]}', '']
        if key == 'e_robust':
            from hmmapf_ros.evaluation.robustness import robustness_section
            out += robustness_section(runs, path, figures_dir)
            continue
        if key == 'e_person':
            from hmmapf_ros.evaluation.robustness import person_section
            out += person_section(runs, results.get('e_robust', []))
            continue
        if key == 'f_body_size':
            from hmmapf_ros.evaluation.body_size import body_size_section
            out += body_size_section(runs)
            continue
        summaries = _summaries(runs)
        for bag in dict.fromkeys(s.bag for s in summaries):
            rows = [s for s in summaries if s.bag == bag]
            out += [f'### {bag}', '', markdown_table(rows)]
            for measure in info['measures']:
                name = f'{key}_{bag}_{measure.replace("_mm", "")}.png'
                plot_fig2(figures_dir / name, rows, measure, f'{info["title"]}: {bag}')
                rel = os.path.relpath(figures_dir / name, path.parent)
                out += [f'![{key} {bag} {measure}]({rel})', '']
        if key == 'd_auto':
            out += ['Success = absolute error of the estimate at frame 30 at most 150 mm.', '']
            for bag, (n_ok, n, errors) in auto_init_outcome(runs).items():
                finite = [e for e in errors if np.isfinite(e)]
                out.append(f'- {bag}: {n_ok}/{n} runs succeed; error at frame 30: median '
                           f'{np.median(finite):.0f} mm, range {min(finite):.0f}-'
                           f'{max(finite):.0f} mm' if finite else f'- {bag}: no estimates')
            out.append('')
    timings = metadata.get('experiment_wall_s', {})
    if timings:
        out += ['## Run times', '', '| experiment | runs | worker seconds (sum over runs) |',
                '|---|---|---|']
        for key, (n, seconds) in timings.items():
            out.append(f'| {key} | {n} | {seconds:.0f} |')
        out.append('')
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(out))
    return path


def run_experiments(experiments, cache_dir, processes=2, progress=None):
    """Run experiments; return (dict key -> runs, dict key -> (n runs, summed seconds))."""
    tasks = [t for e in experiments for t in e.tasks(cache_dir)]
    results = {e.key: [] for e in experiments}
    seconds = {e.key: [0, 0.0] for e in experiments}

    def note(done, total, key, result, wall):
        seconds[key][0] += 1
        seconds[key][1] += wall
        if progress is not None:
            progress(done, total, key, result, wall)
    for key, result in run_tasks(tasks, processes, note):
        results[key].append(result)
    return results, {k: tuple(v) for k, v in seconds.items()}


def main_progress(stream=sys.stderr):
    """A progress printer for run_tasks."""
    start = time.perf_counter()

    def progress(done, total, key, result, seconds):
        elapsed = time.perf_counter() - start
        eta = elapsed / done * (total - done)
        opt = np.nanmean(result.optimistic_mm) if np.isfinite(result.optimistic_mm).any() \
            else float('nan')
        stream.write(f'[{done}/{total}] {key} {result.bag} {result.config} seed {result.seed}: '
                     f'optimistic {opt:.0f} mm ({seconds:.1f} s; elapsed {elapsed:.0f} s, '
                     f'eta {eta:.0f} s)\n')
        stream.flush()
    return progress
