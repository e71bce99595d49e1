"""The evaluate and bench command-line entry points."""

import json

import numpy as np
import pytest

from hmmapf_ros.bags.dataset_writer import DatasetBagSettings
from hmmapf_ros.body import default_body_shape
from hmmapf_ros.cli import bench, evaluate
from hmmapf_ros.evaluation.results import read_results_csv, read_results_json
from hmmapf_ros.mocap.dataset import load_motion_dataset
from hmmapf_ros.render.dataset import render_dataset_bag
from hmmapf_ros.camera.rig import load_rig
from helpers.paths import REPO



@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    """A 2-camera 320x240 bag: 3 empty-room frames, then 4 frames of trial 07_01."""
    dataset = load_motion_dataset()
    trial = dataset.trials['07_01']
    shape = default_body_shape().with_lengths(dataset.limb_lengths_m(trial.subject))
    path = tmp_path_factory.mktemp('cli') / 'bag_07_01'
    render_dataset_bag(trial, load_rig(REPO / 'config' / 'rig_2cam.yaml').scaled(0.5), path,
                       seed=1, n_frames=4, n_background_frames=3,
                       bag_settings=DatasetBagSettings(compression='jpeg'), body_shape=shape)
    return str(path)


def test_executables_are_listed():
    lines = (REPO / 'resource' / 'executables.txt').read_text().splitlines()
    entries = dict(line.split() for line in lines if line.strip() and not line.startswith('#'))
    assert entries['evaluate'] == 'hmmapf_ros.cli.evaluate:main'
    assert entries['bench'] == 'hmmapf_ros.cli.bench:main'


def test_evaluate_one_configuration(bag, tmp_path, capsys):
    out = tmp_path / 'out'
    code = evaluate.main(['--bag', bag, '--seeds', '2', '--frames', '4', '--particles', '10',
                          '--layers', '2', '--processes', '1', '--evidence-scale', '1.0',
                          '--cache-dir', str(tmp_path / 'cache'), '--out', str(out),
                          '--quiet'])
    assert code == 0
    printed = capsys.readouterr().out
    assert '| HMM-APF 10x2 | 2 |' in printed
    runs, meta = read_results_json(out / 'results.json')
    assert [r.seed for r in runs] == [0, 1] and meta['cores'] >= 1
    assert all(len(r.absolute_mm) == 4 and np.all(np.isfinite(r.absolute_mm)) for r in runs)
    # started from the ground truth: the first frame is close to it
    assert all(r.absolute_mm[0] < 80.0 for r in runs)
    csv_runs = read_results_csv(out / 'results.csv')
    np.testing.assert_allclose(csv_runs[1].optimistic_mm, runs[1].optimistic_mm, atol=1e-3)
    for name in ('absolute.png', 'optimistic.png', 'weighted_relative.png', 'summary.md'):
        assert (out / name).stat().st_size > 100
    data = json.loads((out / 'results.json').read_text())
    assert data['summaries'][0]['n_runs'] == 2


def test_evaluate_bad_input_exits_2(tmp_path, capsys):
    code = evaluate.main(['--bag', str(tmp_path / 'missing'), '--seeds', '1',
                          '--processes', '1', '--cache-dir', str(tmp_path), '--quiet',
                          '--out', str(tmp_path / 'o')])
    assert code == 2
    assert 'evaluate: error:' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        evaluate.main([])                  # --bag or --all is required


def test_bench_quick_writes_its_report(tmp_path, capsys):
    out = tmp_path / 'bench.md'
    assert bench.main(['--quick', '--quiet', '--out', str(out)]) == 0
    text = out.read_text()
    for heading in ('Per-stage time per frame', 'Scaling with particles', 'Scaling with cameras',
                    'Scaling with resolution', 'Memory'):
        assert heading in text
    assert 'cores' in text and 'median' in text and '1 thread' in text
    assert 'filter layers native' in text or 'filter layers numpy' in text
    assert bench.main(['--resolutions', 'big', '--quiet', '--out', str(out)]) == 2
