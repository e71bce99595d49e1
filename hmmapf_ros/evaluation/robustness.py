"""The robustness experiment: the held-out walks placed every way, with other rigs.

The paper evaluates on one walk seen by one rig. A tracker that people can use must not care
which way the person walks relative to the world's axes, nor exactly how fast, nor where the
cameras are. This experiment renders each held-out trial (:data:`HELD_OUT_TRIALS`) as
variants of the walk (:mod:`hmmapf_ros.render.placement`) and tracks each with the unknown-
subject model (``walk_unknown_except_SS``, body shape the other subjects' mean), HMM-APF
40 x 5, from automatic initialisation and from the ground truth:

* ``heading000`` ... ``heading315``: the straight walk travelling towards 0, 45, ..., 315
  degrees (from the world's +x, anticlockwise), seen by the shipped rig (2 cameras:
  ``config/rig_2cam.yaml``; 3 cameras: the first three of ``config/rig_4cam.yaml``);
* ``curve_left``, ``curve_right``: the walk bent by +-:data:`CURVATURE_DEG_PER_M` degrees
  per metre (about a quarter turn over the walk), starting along +x;
* ``speed0.75``, ``speed1.30``: along +x at 0.75 and 1.3 times the recorded pace;
* ``rig_a``, ``rig_b``: along +x seen by a random rig (:func:`random_rig`, seeds
  :data:`RANDOM_RIG_SEEDS`: other distances, heights, focal lengths, principal points and
  distortion, every camera seeing the whole walk).

A run *loses the person* when its absolute error stays above :data:`LOST_MM` for more than
:data:`LOST_FRAMES` frames in a row. :func:`write_robustness_report` writes the table (mean,
worst run, worst frame, runs lost), the polar plot of the error against the heading, and the
targets checked against the figures.
"""

from dataclasses import dataclass, replace
import os
from pathlib import Path

import numpy as np

from hmmapf_ros.evaluation.experiments import Experiment
from hmmapf_ros.evaluation.offline import RunConfig
from hmmapf_ros.evaluation.results import format_mean_std
from hmmapf_ros.filters import FilterSettings
from hmmapf_ros.mocap.dataset import HELD_OUT_TRIALS
from hmmapf_ros.render.placement import WalkPlacement
from hmmapf_ros.tracking import TrackerSettings
from hmmapf_ros.tracking.adaptation import AdaptationSettings

HEADINGS_DEG = tuple(range(0, 360, 45))
CURVATURE_DEG_PER_M = 30.0
SPEED_FACTORS = (0.75, 1.3)
RANDOM_RIG_SEEDS = {'rig_a': 11, 'rig_b': 12}
CAMERA_COUNTS = (2, 3)
LOST_MM = 250.0
LOST_FRAMES = 30
#: The first second of a track at the datasets' 60 fps (the initialisation's frames).
FIRST_SECOND_FRAMES = 60
BACKGROUND_FRAMES = 60
#: Targets of the 2-camera, automatic-initialisation runs (and the 3-camera mean).
TARGET_MEAN_MM = 60.0
TARGET_RATIO_TO_BEST_HEADING = 1.25
TARGET_3CAM_MM = 45.0


@dataclass(frozen=True)
class Variant:
    """One way of placing the walk.

    Attributes
    ----------
    name : str
    placement : WalkPlacement
    rig_seed : int or None
        Seed of a random rig; None: the shipped rig.
    """

    name: str
    placement: WalkPlacement
    rig_seed: int = None


def variants():
    """list of Variant: the variants of the module docstring, in report order."""
    out = [Variant(f'heading{h:03d}', WalkPlacement(heading_deg=float(h))) for h in HEADINGS_DEG]
    out += [Variant('curve_left', WalkPlacement(heading_deg=0.0,
                                                curvature_deg_per_m=CURVATURE_DEG_PER_M)),
            Variant('curve_right', WalkPlacement(heading_deg=0.0,
                                                 curvature_deg_per_m=-CURVATURE_DEG_PER_M))]
    out += [Variant(f'speed{f:.2f}', WalkPlacement(heading_deg=0.0, speed_factor=f))
            for f in SPEED_FACTORS]
    out += [Variant(name, WalkPlacement(heading_deg=0.0), seed)
            for name, seed in RANDOM_RIG_SEEDS.items()]
    return out


def bag_name(trial, variant, n_cameras):
    """str: the bag directory name of one trial, variant and camera count."""
    return f'{trial}_{variant.name}_{n_cameras}cam'


def _rig(variant, n_cameras, placed):
    from hmmapf_ros.render.placement import random_rig
    from hmmapf_ros.camera.rig import config_dir, load_rig
    if variant.rig_seed is not None:
        return random_rig(np.random.default_rng(variant.rig_seed), n_cameras, placed.markers,
                          centre_xy=variant.placement.offset_m), None
    path = config_dir() / ('rig_2cam.yaml' if n_cameras == 2 else 'rig_4cam.yaml')
    rig = load_rig(path)
    return rig.subset([c.name for c in rig.cameras[:n_cameras]]), path


def render_robustness_bags(bags_dir, trials=None, n_frames=150, progress=None):
    """Render every (trial, variant, camera count) bag that is missing (JPEG, seed 0).

    Returns
    -------
    list of str
        The bag directories.
    """
    from hmmapf_ros.bags.dataset_writer import DatasetBagSettings
    from hmmapf_ros.body import default_body_shape
    from hmmapf_ros.mocap.dataset import load_motion_dataset
    from hmmapf_ros.render.dataset import render_dataset_bag
    from hmmapf_ros.render.placement import place_trial
    dataset = load_motion_dataset()
    paths = []
    for trial_name in trials or HELD_OUT_TRIALS:
        trial = dataset.trials[trial_name]
        shape = default_body_shape().with_lengths(dataset.limb_lengths_m(trial.subject))
        for variant in variants():
            frames = _frames(trial, variant.placement, n_frames)
            placed = place_trial(trial, variant.placement, frames)
            for n_cameras in CAMERA_COUNTS:
                path = Path(bags_dir) / bag_name(trial_name, variant, n_cameras)
                paths.append(str(path))
                if (path / 'metadata.yaml').is_file():
                    continue
                rig, rig_file = _rig(variant, n_cameras, placed)
                if progress is not None:
                    progress(f'rendering {path}')
                render_dataset_bag(trial, rig, path, seed=0, n_frames=frames,
                                   n_background_frames=BACKGROUND_FRAMES,
                                   bag_settings=DatasetBagSettings(compression='jpeg'),
                                   body_shape=shape, placement=variant.placement,
                                   rig_file=None if rig_file is None else str(rig_file))
    return paths


def _frames(trial, placement, n_frames):
    from hmmapf_ros.render.placement import source_times
    available = int(np.shape(trial.poses)[0])
    n = int(n_frames)
    while n > 2 and source_times(n, trial.fps, placement.speed_factor,
                                 placement.stop_s)[-1] > available - 1:
        n -= 1
    return n


def robustness_experiment(bags_dir, seeds=5, n_frames=150, trials=None):
    """The experiment as one :class:`Experiment` (key ``e_robust``) over every bag.

    Returns
    -------
    Experiment
    """
    trials = tuple(trials or HELD_OUT_TRIALS)
    bags = tuple(str(Path(bags_dir) / bag_name(t, v, n))
                 for t in trials for v in variants() for n in CAMERA_COUNTS)
    tracker = TrackerSettings(filter=FilterSettings(kind='hmm_apf', n_particles=40, n_layers=5))
    base = RunConfig('HMM-APF 40x5 auto init', tracker, model='unknown_except',
                     shape='others_mean', init_mode='auto', n_frames=n_frames)
    configs = (base, replace(base, name='HMM-APF 40x5 ground-truth start',
                             init_mode='ground_truth'))
    return Experiment('e_robust', '(e) robustness: headings, curves, pace, rigs (unknown '
                      'subject, HMM-APF 40x5)', bags, configs, tuple(range(seeds)),
                      ('absolute_mm',))


#: The configurations of the person experiment, beside e_robust's automatic start.
PERSON_CONFIGS = ('unknown subject, no adaptation', 'known subject')


def person_experiment(bags_dir, seeds=3, n_frames=150, trials=None):
    """The robustness bags seen by 2 cameras, tracked without the mean-pose adaptation and with
    the known-subject model (key ``e_person``), to set beside e_robust's automatic start.

    Returns
    -------
    Experiment
    """
    trials = tuple(trials or HELD_OUT_TRIALS)
    bags = tuple(str(Path(bags_dir) / bag_name(t, v, 2)) for t in trials for v in variants())
    tracker = TrackerSettings(filter=FilterSettings(kind='hmm_apf', n_particles=40, n_layers=5))
    unadapted = RunConfig(PERSON_CONFIGS[0], replace(
        tracker, adaptation=AdaptationSettings(mode='off')), model='unknown_except',
        shape='others_mean', init_mode='auto', n_frames=n_frames)
    known = RunConfig(PERSON_CONFIGS[1], tracker, model='known', shape='subject',
                      init_mode='auto', n_frames=n_frames)
    return Experiment('e_person', "(e') people the model never saw: the robustness bags, 2 "
                      'cameras, automatic start, HMM-APF 40x5', bags, (unadapted, known),
                      tuple(range(seeds)), ('absolute_mm',))


def person_section(person_runs, robust_runs):
    """list of str: the Markdown of e_person beside e_robust's 2-camera automatic start."""
    adapted = [r for r in robust_runs if r.config.endswith('auto init')
               and _parse_bag(r.bag)[2] == 2]
    rows = robustness_rows(adapted + list(person_runs))
    by_variant = {}
    for row in rows:
        by_variant.setdefault(row['variant'], {})[row['config']] = row
    names = ['HMM-APF 40x5 auto init'] + list(PERSON_CONFIGS)
    labels = ['unknown subject, adapted (the default)'] + list(PERSON_CONFIGS)
    out = ['Mean absolute error (mm) per variant, mean over the held-out trials and runs; '
           '"first s" is the first second (60 frames), "swapped" the frames with the legs '
           'the other way round. The unknown-subject rows track with the others\' model and '
           'mean shape (the adapted one is e_robust\'s automatic start, 5 runs; the others 3 '
           'runs), the known-subject row with the subject\'s own model and shape.', '',
           '| variant | ' + ' | '.join(labels) + ' |',
           '|---|' + '---|' * len(labels)]
    for variant, cells in by_variant.items():
        out.append(f'| {variant} | ' + ' | '.join(
            f'{cells[n]["mean_mm"]:.0f} (first s {cells[n]["first_second_mm"]:.0f}, swapped '
            f'{cells[n]["swapped_pct"]:.0f} %)' if n in cells else '-' for n in names) + ' |')
    summary = []
    for name, label in zip(names, labels):
        means = [c[name]['mean_mm'] for c in by_variant.values() if name in c]
        if means:
            summary.append((label, float(np.mean(means)), float(np.max(means))))
    out.append('')
    for label, mean, worst in summary:
        out.append(f'- {label}: mean over variants {mean:.1f} mm, worst variant {worst:.1f} mm')
    if len(summary) == 3:
        out.append(f'- unknown (adapted) / known subject: {summary[0][1] / summary[2][1]:.2f}; '
                   f'without adaptation: {summary[1][1] / summary[2][1]:.2f}')
    return out + ['']


def lost_for_good(absolute_mm, threshold_mm=LOST_MM, frames=LOST_FRAMES):
    """bool: whether the error stays above ``threshold_mm`` for more than ``frames`` frames."""
    run = 0
    for value in np.asarray(absolute_mm, dtype=np.float64):
        run = run + 1 if (not np.isfinite(value) or value > threshold_mm) else 0
        if run > frames:
            return True
    return False


def _parse_bag(bag):
    """(trial, variant name, cameras) of a :func:`bag_name`: '07_01_curve_left_2cam'."""
    subject, take, rest = bag.split('_', 2)
    variant, cams = rest.rsplit('_', 1)
    return f'{subject}_{take}', variant, int(cams.replace('cam', ''))


def _finite_mean(values):
    """float: the mean of the finite values, NaN when there are none."""
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    return float(values.mean()) if values.size else float('nan')


def robustness_rows(runs):
    """One row per (variant, cameras, configuration) over the trials and seeds.

    Returns
    -------
    list of dict
        Keys: variant, cameras, config, runs, mean_mm, std_mm (of the per-run means), worst_run_mm,
        worst_frame_mm, lost, per_trial_mm (trial -> mean), ms_per_frame, first_second_mm and
        later_mm (the mean over runs of the first :data:`FIRST_SECOND_FRAMES` frames and of the
        rest), swapped_pct (the frames with the legs the other way round, %).
    """
    cells = {}
    for run in runs:
        trial, variant, cams = _parse_bag(run.bag)
        cells.setdefault((variant, cams, run.config), []).append((trial, run))
    order = {v.name: i for i, v in enumerate(variants())}
    rows = []
    for (variant, cams, config), items in sorted(
            cells.items(), key=lambda kv: (kv[0][1], order.get(kv[0][0], 99), kv[0][2])):
        per_run = np.array([np.nanmean(r.absolute_mm) for _, r in items])
        per_trial = {}
        for trial, r in items:
            per_trial.setdefault(trial, []).append(np.nanmean(r.absolute_mm))
        rows.append({
            'variant': variant, 'cameras': cams, 'config': config, 'runs': len(items),
            'mean_mm': float(per_run.mean()),
            'std_mm': float(per_run.std(ddof=1)) if len(per_run) > 1 else 0.0,
            'worst_run_mm': float(per_run.max()),
            'worst_frame_mm': float(max(np.nanmax(r.absolute_mm) for _, r in items)),
            'lost': int(sum(lost_for_good(r.absolute_mm) for _, r in items)),
            'per_trial_mm': {t: float(np.mean(v)) for t, v in sorted(per_trial.items())},
            'first_second_mm': _finite_mean(np.concatenate(
                [r.absolute_mm[:FIRST_SECOND_FRAMES] for _, r in items])),
            'later_mm': _finite_mean(np.concatenate(
                [r.absolute_mm[FIRST_SECOND_FRAMES:] for _, r in items])),
            'swapped_pct': 100.0 * float(np.mean([np.mean(r.legs_swapped)
                                                  for _, r in items])),
            'ms_per_frame': 1e3 * float(np.median(np.concatenate(
                [r.processing_s for _, r in items])))})
    return rows


def check_targets(rows):
    """The issue's targets checked on the rows: list of Markdown lines."""
    lines = []
    auto2 = [r for r in rows if r['cameras'] == 2 and r['config'].endswith('auto init')]
    if auto2:
        headings = [r for r in auto2 if r['variant'].startswith('heading')]
        best = min(r['mean_mm'] for r in headings) if headings else float('nan')
        worst = max(auto2, key=lambda r: r['mean_mm'])
        within = all(r['mean_mm'] <= TARGET_MEAN_MM for r in auto2)
        ratio = worst['mean_mm'] / best
        lost = sum(r['lost'] for r in auto2)
        lines.append(f'- 2 cameras, automatic initialisation: worst variant `{worst["variant"]}` '
                     f'{worst["mean_mm"]:.1f} mm (target <= {TARGET_MEAN_MM:.0f} mm in every '
                     f'variant: **{"met" if within else "not met"}**); best heading '
                     f'{best:.1f} mm, worst / best heading = {ratio:.2f} (target <= '
                     f'{TARGET_RATIO_TO_BEST_HEADING}: '
                     f'**{"met" if ratio <= TARGET_RATIO_TO_BEST_HEADING else "not met"}**).')
        lines.append(f'- Runs that lose the person for good (above {LOST_MM:.0f} mm for more '
                     f'than {LOST_FRAMES} frames in a row), 2 cameras, automatic '
                     f'initialisation: {lost} of {sum(r["runs"] for r in auto2)} (target 0: '
                     f'**{"met" if lost == 0 else "not met"}**).')
    auto3 = [r for r in rows if r['cameras'] == 3 and r['config'].endswith('auto init')]
    if auto3:
        worst = max(auto3, key=lambda r: r['mean_mm'])
        mean = float(np.mean([r['mean_mm'] for r in auto3]))
        lines.append(f'- 3 cameras, automatic initialisation: mean over variants {mean:.1f} mm, '
                     f'worst variant `{worst["variant"]}` {worst["mean_mm"]:.1f} mm (target <= '
                     f'{TARGET_3CAM_MM:.0f} mm in every variant: '
                     f'**{"met" if worst["mean_mm"] <= TARGET_3CAM_MM else "not met"}**).')
    return lines


def robustness_table(rows):
    """str: the Markdown table of :func:`robustness_rows`."""
    trials = sorted({t for r in rows for t in r['per_trial_mm']})
    head = ('| cameras | variant | start | mean ± std (mm) | worst run | worst frame | lost | '
            + ' | '.join(trials) + ' | first 1 s | after 1 s | legs swapped | ms / frame |')
    out = [head, '|' + '---|' * (11 + len(trials))]
    for r in rows:
        start = 'auto' if r['config'].endswith('auto init') else 'truth'
        out.append(f'| {r["cameras"]} | {r["variant"]} | {start} | '
                   f'{format_mean_std(r["mean_mm"], r["std_mm"])} | {r["worst_run_mm"]:.0f} | '
                   f'{r["worst_frame_mm"]:.0f} | {r["lost"]}/{r["runs"]} | '
                   + ' | '.join(f'{r["per_trial_mm"].get(t, float("nan")):.0f}' for t in trials)
                   + f' | {r["first_second_mm"]:.0f} | {r["later_mm"]:.0f} | '
                   f'{r["swapped_pct"]:.0f} % | {r["ms_per_frame"]:.1f} |')
    return '\n'.join(out) + '\n'


def plot_heading_polar(path, rows):
    """Polar plot of the mean absolute error (and the worst run) against the walk's heading."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    figure = plt.figure(figsize=(5.6, 5.6), dpi=100)
    axes = figure.add_subplot(projection='polar')
    styles = {(2, 'auto'): ('C0', 'o'), (2, 'truth'): ('C1', 's'), (3, 'auto'): ('C2', '^'),
              (3, 'truth'): ('C3', 'v')}
    for (cams, start), (colour, marker) in styles.items():
        sel = [r for r in rows if r['variant'].startswith('heading') and r['cameras'] == cams
               and (r['config'].endswith('auto init')) == (start == 'auto')]
        if not sel:
            continue
        angles = np.deg2rad([int(r['variant'][7:]) for r in sel] + [int(sel[0]['variant'][7:])])
        mean = [r['mean_mm'] for r in sel] + [sel[0]['mean_mm']]
        worst = [r['worst_run_mm'] for r in sel] + [sel[0]['worst_run_mm']]
        axes.plot(angles, mean, color=colour, marker=marker,
                  label=f'{cams} cameras, {start} start: mean')
        axes.plot(angles, worst, color=colour, linestyle=':', linewidth=1.0,
                  label=f'{cams} cameras, {start} start: worst run')
    axes.set_title('absolute error (mm) against the walk\'s heading', fontsize=10)
    axes.legend(fontsize=7, loc='lower left', bbox_to_anchor=(-0.15, -0.2))
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path)
    plt.close(figure)
    return path


def robustness_section(runs, report_path, figures_dir):
    """list of str: the Markdown section of the experiment (table, plot, targets)."""
    rows = robustness_rows(runs)
    figure = plot_heading_polar(Path(figures_dir) / 'e_robust_heading_polar.png', rows)
    rel = os.path.relpath(figure, Path(report_path).parent)
    return (['Targets:', ''] + check_targets(rows) + ['', robustness_table(rows),
            f'![error against heading]({rel})', ''])
