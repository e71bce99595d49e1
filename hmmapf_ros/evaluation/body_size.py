"""The body-size experiment: people shorter and taller than the subject, no body shape given.

A tracker given no body shape starts from the default one and estimates a global scale of it
from the stature its silhouettes show (:mod:`hmmapf_ros.filters.initialisation`). This experiment
renders each held-out trial walking along the world's +x by a person :data:`BODY_SCALES` times
the subject's size (stature and stride; :class:`hmmapf_ros.render.placement.WalkPlacement`),
seen by ``config/rig_2cam.yaml``, and tracks it with the unknown-subject model from automatic
initialisation, HMM-APF 40 x 5:

* ``estimated``: the default shape, scaled by the estimate (what the node does without
  ``body_shape_file``);
* ``candidate search``: the same, with the scale found by weighing the initialisation's
  candidates at every scale (``body_scale_method`` 'search', the earlier method);
* ``true shape``: the person's own shape (the subject's limb lengths times the size);
* ``default, fixed``: the default shape, not scaled (what the tracker did before).

The report gives per size the estimated scale, the height error (the body's height in the
model with the estimated shape less that with the true shape,
:func:`hmmapf_ros.filters.initialisation.model_height`) and the tracking errors.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np

from hmmapf_ros.evaluation.experiments import Experiment
from hmmapf_ros.evaluation.offline import RunConfig
from hmmapf_ros.evaluation.results import format_mean_std
from hmmapf_ros.filters import FilterSettings
from hmmapf_ros.filters.initialisation import InitialisationSettings
from hmmapf_ros.mocap.dataset import HELD_OUT_TRIALS
from hmmapf_ros.render.placement import WalkPlacement
from hmmapf_ros.tracking import TrackerSettings

BODY_SCALES = (0.88, 1.12)
BACKGROUND_FRAMES = 60


def bag_name(trial, size):
    """str: the bag directory name of one trial at one body size."""
    return f'{trial}_size{size:.2f}_2cam'


def render_body_size_bags(bags_dir, trials=None, n_frames=150, progress=None):
    """Render every missing (trial, size) bag (JPEG, seed 0); return their directories."""
    from hmmapf_ros.bags.dataset_writer import DatasetBagSettings
    from hmmapf_ros.body import default_body_shape
    from hmmapf_ros.mocap.dataset import load_motion_dataset
    from hmmapf_ros.render.dataset import render_dataset_bag
    from hmmapf_ros.camera.rig import config_dir, load_rig
    dataset = load_motion_dataset()
    rig_path = config_dir() / 'rig_2cam.yaml'
    paths = []
    for trial_name in trials or HELD_OUT_TRIALS:
        trial = dataset.trials[trial_name]
        shape = default_body_shape().with_lengths(dataset.limb_lengths_m(trial.subject))
        for size in BODY_SCALES:
            path = Path(bags_dir) / bag_name(trial_name, size)
            paths.append(str(path))
            if (path / 'metadata.yaml').is_file():
                continue
            if progress is not None:
                progress(f'rendering {path}')
            frames = min(n_frames, int(np.shape(trial.poses)[0]))
            render_dataset_bag(trial, load_rig(rig_path), path, seed=0, n_frames=frames,
                               n_background_frames=BACKGROUND_FRAMES,
                               bag_settings=DatasetBagSettings(compression='jpeg'),
                               body_shape=shape, rig_file=str(rig_path),
                               placement=WalkPlacement(heading_deg=0.0, body_scale=size))
    return paths


def body_size_experiment(bags_dir, seeds=5, n_frames=150, trials=None):
    """The experiment as one :class:`Experiment` (key ``f_body_size``)."""
    trials = tuple(trials or HELD_OUT_TRIALS)
    bags = tuple(str(Path(bags_dir) / bag_name(t, s)) for t in trials for s in BODY_SCALES)
    fixed = TrackerSettings(filter=FilterSettings(kind='hmm_apf', n_particles=40, n_layers=5))
    estimated = replace(fixed, initialisation=InitialisationSettings(estimate_body_scale=True))
    base = RunConfig('estimated', estimated, model='unknown_except', shape='default',
                     init_mode='auto', n_frames=n_frames)
    search = replace(estimated, initialisation=InitialisationSettings(
        estimate_body_scale=True, body_scale_method='search'))
    configs = (base, replace(base, name='candidate search', tracker=search),
               replace(base, name='true shape', tracker=fixed, shape='subject'),
               replace(base, name='default, fixed', tracker=fixed))
    return Experiment('f_body_size', '(f) unknown body size (2 cameras, unknown subject, '
                      'HMM-APF 40x5, automatic initialisation)', bags, configs,
                      tuple(range(seeds)), ('absolute_mm',))


def body_size_section(runs):
    """list of str: the Markdown table of the experiment."""
    cells = {}
    for run in runs:
        size = float(run.bag.split('_size')[1].split('_')[0])
        cells.setdefault((size, run.config), []).append(run)
    out = ['| size | shape | runs | mean abs. error (mm) | worst run | estimated scale | '
           'height error (mm) |', '|---|---|---|---|---|---|---|']
    for (size, config), group in sorted(cells.items()):
        per_run = np.array([np.nanmean(r.absolute_mm) for r in group])
        scales = np.array([r.body_scale for r in group])
        heights = np.array([r.height_error_mm for r in group])
        scale_text = (f'{scales.mean():.3f} ({scales.min():.3f}-{scales.max():.3f})'
                      if config in ('estimated', 'candidate search') else '-')
        height_text = (f'{format_mean_std(np.nanmean(heights), np.nanstd(heights, ddof=1))} '
                       f'(worst {np.nanmax(np.abs(heights)):.0f})'
                       if np.isfinite(heights).any() else '-')
        spread = per_run.std(ddof=1) if len(group) > 1 else 0.0
        out.append(f'| {size:.2f} | {config} | {len(group)} | '
                   f'{format_mean_std(per_run.mean(), spread)} | {per_run.max():.0f} | '
                   f'{scale_text} | {height_text} |')
    return ['The estimated scale is relative to the default shape; the subjects\' own shapes '
            'are within a few % of it, so a size of 0.88 asks for about 0.88.', '',
            '\n'.join(out), '']
