"""Summaries, results files, Markdown tables and Fig. 2-style plots of evaluation runs.

Per run, each error measure is averaged over the frames (frames without an estimate are left
out of the mean and counted); across the runs of one configuration the per-run means give
mean +- standard deviation (sample standard deviation, ddof = 1, as "mean and standard
deviation of error across the 10 runs" in the paper's Sec. 7; 0 for a single run). The plots
follow the paper's Fig. 2: the error averaged over runs, drawn at every 5th frame, one line per
configuration, the legend giving the mean +- std of the per-run means.
"""

import csv
from dataclasses import dataclass
import json
from pathlib import Path

import numpy as np

from hmmapf_ros.errors import ConfigError
from hmmapf_ros.evaluation.offline import RunResult

MEASURES = ('absolute_mm', 'optimistic_mm', 'weighted_relative_mm')
MEASURE_TITLES = {'absolute_mm': 'absolute error (mm)',
                  'optimistic_mm': 'optimistic absolute error (mm)',
                  'weighted_relative_mm': 'weighted relative error (mm)'}


@dataclass(frozen=True)
class Summary:
    """One configuration's runs, summarised.

    Attributes
    ----------
    config : str
    bag : str
        The bag the runs tracked.
    n_runs : int
    per_run : dict of str to numpy.ndarray
        Measure -> (n_runs,) mean over frames of each run.
    mean, std : dict of str to float
        Measure -> mean and sample standard deviation of ``per_run``.
    per_frame : dict of str to numpy.ndarray
        Measure -> (F,) mean over runs of each frame.
    missing_frames : int
        Frames without an estimate, over all runs.
    processing_s : float
        Median tracker seconds per frame over all runs.
    """

    config: str
    bag: str
    n_runs: int
    per_run: dict
    mean: dict
    std: dict
    per_frame: dict
    missing_frames: int
    processing_s: float

    def to_dict(self):
        """dict of plain Python values."""
        def clean(v):
            return None if not np.isfinite(v) else float(v)
        return {'config': self.config, 'bag': self.bag, 'n_runs': self.n_runs,
                'missing_frames': self.missing_frames, 'processing_s': clean(self.processing_s),
                'mean': {k: clean(v) for k, v in self.mean.items()},
                'std': {k: clean(v) for k, v in self.std.items()},
                'per_run': {k: [clean(x) for x in v] for k, v in self.per_run.items()},
                'per_frame': {k: [clean(x) for x in v] for k, v in self.per_frame.items()}}


def _nanmean(values, axis=None):
    values = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(values)
    count = finite.sum(axis=axis)
    total = np.where(finite, values, 0.0).sum(axis=axis)
    with np.errstate(invalid='ignore', divide='ignore'):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def summarise(runs, config=None):
    """Summarise the runs of one configuration.

    Parameters
    ----------
    runs : sequence of RunResult
        Runs of one configuration on one bag (equal frame counts).
    config : str, optional
        Its name (default the runs').

    Returns
    -------
    Summary
    """
    runs = list(runs)
    if not runs:
        raise ConfigError('summarise needs at least one run')
    lengths = {len(r.absolute_mm) for r in runs}
    if len(lengths) != 1:
        raise ConfigError(f'runs of one configuration must have equal lengths, got {lengths}')
    per_run, mean, std, per_frame = {}, {}, {}, {}
    for name in MEASURES:
        table = np.array([getattr(r, name) for r in runs], dtype=np.float64)
        per_run[name] = _nanmean(table, axis=1)
        good = per_run[name][np.isfinite(per_run[name])]
        mean[name] = float(good.mean()) if good.size else float('nan')
        std[name] = float(good.std(ddof=1)) if good.size > 1 else 0.0 if good.size else \
            float('nan')
        per_frame[name] = _nanmean(table, axis=0)
    missing = int(sum(np.count_nonzero(~np.isfinite(r.absolute_mm)) for r in runs))
    processing = float(np.median(np.concatenate([r.processing_s for r in runs])))
    return Summary(config or runs[0].config, runs[0].bag, len(runs), per_run, mean, std,
                   per_frame, missing, processing)


def group_runs(runs):
    """dict: (bag, config name) -> list of its runs, in first-seen order."""
    groups = {}
    for run in runs:
        groups.setdefault((run.bag, run.config), []).append(run)
    return groups


# -- files ----------------------------------------------------------------------------------

def write_results_json(path, runs, metadata=None):
    """Write runs (per-frame errors) and their summaries to a JSON file.

    Parameters
    ----------
    path : str or os.PathLike
    runs : sequence of RunResult
    metadata : dict, optional
        Anything JSON-serialisable (machine, commit, settings).
    """
    runs = list(runs)
    data = {'format': 'hmmapf_ros/evaluation_results', 'version': 1,
            'metadata': metadata or {},
            'summaries': [summarise(group).to_dict() for group in group_runs(runs).values()],
            'runs': [r.to_dict() for r in runs]}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1))


def read_results_json(path):
    """Read a file of :func:`write_results_json`.

    Returns
    -------
    runs : list of RunResult
    metadata : dict
    """
    data = json.loads(Path(path).read_text())
    if data.get('format') != 'hmmapf_ros/evaluation_results':
        raise ConfigError(f'{path}: not an evaluation results file')
    return [RunResult.from_dict(r) for r in data['runs']], data.get('metadata', {})


def write_results_csv(path, runs):
    """Write one row per run and frame: config, bag, seed, frame, status, errors, seconds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(['config', 'bag', 'seed', 'frame', 'status', *MEASURES, 'processing_s'])
        for run in runs:
            for k in range(len(run.absolute_mm)):
                values = [getattr(run, m)[k] for m in MEASURES] + [run.processing_s[k]]
                writer.writerow([run.config, run.bag, run.seed, k, run.status[k],
                                 *('' if not np.isfinite(v) else f'{v:.3f}' for v in values)])


def read_results_csv(path):
    """Read a file of :func:`write_results_csv` back into RunResults (without markers)."""
    rows = {}
    with Path(path).open(newline='') as stream:
        for row in csv.DictReader(stream):
            key = (row['config'], row['bag'], int(row['seed']))
            rows.setdefault(key, []).append(row)
    runs = []
    for (config, bag, seed), items in rows.items():
        items.sort(key=lambda r: int(r['frame']))

        def column(name, items=items):
            return np.array([float(r[name]) if r[name] != '' else np.nan for r in items])
        runs.append(RunResult(config=config, bag=bag, seed=seed,
                              absolute_mm=column('absolute_mm'),
                              optimistic_mm=column('optimistic_mm'),
                              weighted_relative_mm=column('weighted_relative_mm'),
                              status=[r['status'] for r in items],
                              processing_s=column('processing_s'),
                              mean_markers=np.full((len(items), 15, 3), np.nan)))
    return runs


# -- tables and plots -----------------------------------------------------------------------

def format_mean_std(mean, std):
    """str: '57 +- 5' style (whole millimetres)."""
    if not np.isfinite(mean):
        return 'n/a'
    return f'{mean:.0f} ± {std:.0f}'


def markdown_table(summaries, measures=MEASURES):
    """A Markdown table: one row per configuration, mean +- std (mm) per measure.

    Parameters
    ----------
    summaries : sequence of Summary
    measures : sequence of str

    Returns
    -------
    str
    """
    head = ['configuration', 'runs'] + [MEASURE_TITLES[m] for m in measures] + \
        ['ms / frame']
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for s in summaries:
        cells = [s.config, str(s.n_runs)] + [format_mean_std(s.mean[m], s.std[m])
                                              for m in measures]
        cells.append(f'{1000 * s.processing_s:.1f}')
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def plot_fig2(path, summaries, measure='optimistic_mm', title=None, every=5):
    """Plot the mean-over-runs error every ``every``-th frame, one line per configuration.

    Parameters
    ----------
    path : str or os.PathLike
        PNG file to write.
    summaries : sequence of Summary
    measure : str
        One of :data:`MEASURES`.
    title : str, optional
    every : int
        Frame step of the markers (the paper: 5).
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    if measure not in MEASURES:
        raise ConfigError(f'measure must be one of {MEASURES}, got {measure!r}')
    figure, axes = plt.subplots(figsize=(6.4, 4.0), dpi=100)
    markers = 'os^vD<>ph*'
    for i, s in enumerate(summaries):
        values = s.per_frame[measure]
        frames = np.arange(0, len(values), every)
        axes.plot(frames + 1, values[frames], marker=markers[i % len(markers)], markersize=4,
                  linewidth=1.2,
                  label=f'{s.config} ({format_mean_std(s.mean[measure], s.std[measure])} mm)')
    axes.set_xlabel('frame')
    axes.set_ylabel(MEASURE_TITLES[measure])
    axes.set_ylim(bottom=0)
    axes.grid(True, alpha=0.3)
    axes.legend(fontsize=8)
    if title:
        axes.set_title(title, fontsize=10)
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path)
    plt.close(figure)
    return path
