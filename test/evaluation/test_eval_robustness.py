"""The robustness experiment's bookkeeping: variants, bag names, loss rule, rows, targets."""

import numpy as np

from hmmapf_ros.evaluation.offline import RunResult
from hmmapf_ros.evaluation.robustness import (
    _parse_bag, bag_name, check_targets, CAMERA_COUNTS, lost_for_good, robustness_rows,
    robustness_table, variants)


def test_variants_cover_headings_curves_pace_and_rigs():
    names = [v.name for v in variants()]
    assert names[:8] == [f'heading{h:03d}' for h in range(0, 360, 45)]
    assert {'curve_left', 'curve_right', 'speed0.75', 'speed1.30', 'rig_a', 'rig_b'} <= set(names)
    assert len(set(names)) == len(names) == 14
    for v in variants():
        for n in CAMERA_COUNTS:
            assert _parse_bag(bag_name('35_01', v, n)) == ('35_01', v.name, n)


def test_a_run_is_lost_only_after_more_than_30_frames_in_a_row_above_250_mm():
    errors = np.full(100, 50.0)
    errors[10:40] = 300.0                     # 30 frames: not lost
    assert not lost_for_good(errors)
    errors[40] = np.nan                       # a 31st frame without an estimate: lost
    assert lost_for_good(errors)
    errors[:] = 50.0
    errors[::2] = 400.0                       # alternating never makes a run
    assert not lost_for_good(errors)


def _run(bag, config, seed, level):
    n = 50
    errors = np.full(n, float(level))
    return RunResult(config=config, bag=bag, seed=seed, absolute_mm=errors,
                     optimistic_mm=errors, weighted_relative_mm=errors, status=['tracking'] * n,
                     processing_s=np.full(n, 0.01), mean_markers=np.zeros((n, 15, 3)))


def test_rows_and_targets():
    runs = []
    for seed in range(2):
        runs.append(_run('07_01_heading000_2cam', 'HMM-APF 40x5 auto init', seed, 40 + seed))
        runs.append(_run('07_01_heading045_2cam', 'HMM-APF 40x5 auto init', seed, 48))
        runs.append(_run('35_01_heading045_2cam', 'HMM-APF 40x5 auto init', seed, 58))
        runs.append(_run('07_01_curve_left_3cam', 'HMM-APF 40x5 auto init', seed, 44))
    rows = robustness_rows(runs)
    assert [(r['variant'], r['cameras']) for r in rows] == [
        ('heading000', 2), ('heading045', 2), ('curve_left', 3)]
    h45 = rows[1]
    assert h45['runs'] == 4 and h45['mean_mm'] == 53.0 and h45['worst_run_mm'] == 58.0
    assert h45['per_trial_mm'] == {'07_01': 48.0, '35_01': 58.0}
    lines = check_targets(rows)
    # worst 53 <= 60, but 53 / 40.5 = 1.31 > 1.25; nobody lost; 3 cameras 44 <= 45
    assert '**met**' in lines[0] and '1.31' in lines[0] and '**not met**' in lines[0]
    assert '0 of 6' in lines[1] and '**met**' in lines[1]
    assert 'worst variant `curve_left` 44.0 mm' in lines[2] and '**met**' in lines[2]
    table = robustness_table(rows)
    assert table.count('\n') == 2 + len(rows)
    assert all(line.count('|') == table.splitlines()[0].count('|')
               for line in table.splitlines())


def test_the_person_section_sets_known_and_unknown_side_by_side(tmp_path):
    from hmmapf_ros.evaluation.robustness import person_experiment, person_section
    experiment = person_experiment(tmp_path, seeds=3)
    assert {c.name for c in experiment.configs} == {'unknown subject, no adaptation',
                                                     'known subject'}
    assert all(b.endswith('_2cam') for b in experiment.bags)
    assert len(experiment.bags) == 3 * len(variants())
    robust = [_run('07_01_heading000_2cam', 'HMM-APF 40x5 auto init', s, 60) for s in range(2)]
    robust += [_run('07_01_heading000_3cam', 'HMM-APF 40x5 auto init', 0, 999),
               _run('07_01_heading000_2cam', 'HMM-APF 40x5 ground-truth start', 0, 999)]
    person = [_run('07_01_heading000_2cam', 'unknown subject, no adaptation', 0, 75),
              _run('07_01_heading000_2cam', 'known subject', 0, 40)]
    lines = person_section(person, robust)
    row = next(line for line in lines if line.startswith('| heading000 |'))
    assert row.split('|')[2].strip().startswith('60 ')      # 3 cameras and ground truth left out
    assert row.split('|')[3].strip().startswith('75 ') and row.split('|')[4].strip().startswith(
        '40 ')
    assert any('/ known subject: 1.50' in line and 'without adaptation: 1.88' in line
               for line in lines)
