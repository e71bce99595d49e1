"""Evaluation summaries, results files, tables, plots and the claims check, on known inputs."""

import json

import numpy as np
import pytest

from hmmapf_ros.errors import ConfigError
from hmmapf_ros.evaluation.experiments import (
    auto_init_outcome, check_claims, git_commit, machine_metadata, write_report)
from hmmapf_ros.evaluation.offline import RunResult
from hmmapf_ros.evaluation.results import (
    group_runs, markdown_table, plot_fig2, read_results_csv, read_results_json, summarise,
    write_results_csv, write_results_json)


def _run(values, config='HMM-APF 40x5', bag='07_01_2cam', seed=0, rng=None):
    values = np.asarray(values, dtype=float)
    n = len(values)
    markers = rng.normal(size=(n, 15, 3)) if rng is not None else np.full((n, 15, 3), np.nan)
    return RunResult(config=config, bag=bag, seed=seed, absolute_mm=values + 10.0,
                     optimistic_mm=values, weighted_relative_mm=values / 2.0,
                     status=['tracking'] * n, processing_s=np.full(n, 0.01 * (seed + 1)),
                     mean_markers=markers)


def test_summary_mean_and_std_on_known_inputs():
    runs = [_run([10.0, 20.0, 30.0], seed=0),      # mean 20
            _run([40.0, np.nan, 40.0], seed=1),    # mean 40 (the missing frame left out)
            _run([60.0, 60.0, 60.0], seed=2)]      # mean 60
    s = summarise(runs)
    np.testing.assert_allclose(s.per_run['optimistic_mm'], [20.0, 40.0, 60.0])
    assert s.mean['optimistic_mm'] == pytest.approx(40.0)
    assert s.std['optimistic_mm'] == pytest.approx(20.0)    # sample std of 20, 40, 60
    assert s.mean['absolute_mm'] == pytest.approx(50.0)
    assert s.std['weighted_relative_mm'] == pytest.approx(10.0)
    np.testing.assert_allclose(s.per_frame['optimistic_mm'], [110 / 3, 40.0, 130 / 3])
    assert s.missing_frames == 1
    assert s.processing_s == pytest.approx(0.02)
    assert s.n_runs == 3 and s.bag == '07_01_2cam'
    single = summarise([_run([5.0, 7.0])])
    assert single.mean['optimistic_mm'] == 6.0 and single.std['optimistic_mm'] == 0.0


def test_summary_refuses_empty_or_ragged_runs():
    with pytest.raises(ConfigError):
        summarise([])
    with pytest.raises(ConfigError, match='equal lengths'):
        summarise([_run([1.0, 2.0]), _run([1.0])])


def test_groups_are_per_bag_and_configuration():
    runs = [_run([1.0], 'A', 'x'), _run([2.0], 'B', 'x'), _run([3.0], 'A', 'y'),
            _run([4.0], 'A', 'x', seed=1)]
    groups = group_runs(runs)
    assert list(groups) == [('x', 'A'), ('x', 'B'), ('y', 'A')]
    assert [r.seed for r in groups[('x', 'A')]] == [0, 1]


def test_json_and_csv_round_trip(tmp_path, rng):
    runs = [_run(rng.uniform(20, 80, 6), seed=s, rng=rng) for s in range(3)]
    runs[1].optimistic_mm[2] = np.nan
    runs[1].status[2] = 'no_person'
    write_results_json(tmp_path / 'r.json', runs, {'machine': 'test'})
    back, meta = read_results_json(tmp_path / 'r.json')
    assert meta == {'machine': 'test'}
    for a, b in zip(runs, back):
        for name in ('absolute_mm', 'optimistic_mm', 'weighted_relative_mm', 'processing_s'):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert (a.config, a.bag, a.seed, a.status) == (b.config, b.bag, b.seed, b.status)
    data = json.loads((tmp_path / 'r.json').read_text())
    assert data['summaries'][0]['mean']['optimistic_mm'] == pytest.approx(
        summarise(runs).mean['optimistic_mm'])
    write_results_csv(tmp_path / 'r.csv', runs)
    back = read_results_csv(tmp_path / 'r.csv')
    for a, b in zip(runs, back):
        np.testing.assert_allclose(a.optimistic_mm, b.optimistic_mm, atol=5e-4)
        assert a.status == b.status
    assert summarise(back).mean['optimistic_mm'] == pytest.approx(
        summarise(runs).mean['optimistic_mm'], abs=1e-3)
    with pytest.raises(ConfigError, match='not an evaluation'):
        (tmp_path / 'bad.json').write_text('{"format": "other"}')
        read_results_json(tmp_path / 'bad.json')


def test_markdown_table_rows():
    table = markdown_table([summarise([_run([50.0], seed=0), _run([60.0], seed=1)])])
    lines = table.strip().splitlines()
    assert len(lines) == 3
    assert '| HMM-APF 40x5 | 2 | 65 ± 7 | 55 ± 7 | 28 ± 4 |' in lines[2]


def test_fig2_plot_is_written(tmp_path):
    summaries = [summarise([_run(np.linspace(20, 60, 150), c, seed=s) for s in range(2)])
                 for c in ('HMM-APF 40x5', 'APF 200x5')]
    path = plot_fig2(tmp_path / 'fig' / 'a.png', summaries, 'optimistic_mm', 'test')
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 5000
    with pytest.raises(ConfigError, match='measure'):
        plot_fig2(tmp_path / 'b.png', summaries, 'speed')


def test_claims_and_auto_init_outcome_on_known_inputs(tmp_path):
    hmm = [_run([40.0, 40.0], 'HMM-APF 40x5', seed=s) for s in range(2)]
    apf = [_run([100.0, 100.0], 'APF 200x5', seed=s) for s in range(2)]
    lines = check_claims({'a_known': hmm + apf})
    assert len(lines) == 1 and '60% lower' in lines[0] and '**holds**' in lines[0]
    lines = check_claims({'a_known': [_run([60.0], 'HMM-APF 40x5'), _run([100.0], 'APF 200x5')]})
    assert '**does not hold**' in lines[0]
    mono = [_run([114.0, 114.0], 'HMM-APF 40x5 gamma=5', '07_01_1cam', s) for s in range(3)]
    lines = check_claims({'b_mono': mono})      # weighted relative = 57 in every run
    assert '57 ± 0' in lines[0] and '3/3 runs' in lines[0] and '**holds**' in lines[0]
    auto = [_run(np.full(30, e), 'auto', seed=s) for s, e in enumerate((50.0, 140.0, 300.0))]
    (n_ok, n, errors), = auto_init_outcome(auto).values()
    assert (n_ok, n) == (2, 3) and errors == [60.0, 150.0, 310.0]
    meta = {'utc': 'now', 'cpu': 'cpu', 'cores': 2, 'python': '3', 'numpy': '2',
            'commit': 'abc', 'experiments': {'a_known': {'title': '(a)',
                                                         'measures': ['optimistic_mm']}}}
    report = write_report(tmp_path / 'docs' / 'results.md', {'a_known': hmm + apf}, meta,
                          tmp_path / 'docs' / 'figures', 60.0, 'evaluate --all')
    text = report.read_text()
    assert 'commit `abc`' in text and '](figures/a_known_07_01_2cam_optimistic.png)' in text
    assert (tmp_path / 'docs' / 'figures' / 'a_known_07_01_2cam_optimistic.png').is_file()


def test_the_paper_experiments_follow_its_protocol(tmp_path):
    """Sec. 7-8: model re-estimated per run; monocular APF with edges and W = 1; HMM-APF
    monocular on the silhouette alone with g_x the pose's own silhouette; the monocular model
    trained without standing-still frames."""
    from hmmapf_ros.evaluation.experiments import paper_experiments
    experiments = {e.key: e for e in paper_experiments(tmp_path)}
    for e in experiments.values():
        assert e.seeds == tuple(range(10))
        for c in e.configs:
            assert c.retrain is not None and c.retrain.seed == 0   # replaced by the run's seed
    mono = {c.name: c for c in experiments['b_mono'].configs}
    apf = mono['APF 200x5'].tracker
    assert apf.filter.kind == 'apf' and apf.weighting.use_edges and apf.weighting.gamma == 0
    hmm = mono['HMM-APF 40x5 gamma=5'].tracker
    assert not hmm.weighting.use_edges and hmm.weighting.gamma == 5.0
    assert hmm.weighting.g_x_method == 'union' and hmm.filter.temperature == 0.6
    for c in mono.values():
        assert c.retrain.min_walking_speed_m_s > 0
    for key in ('a_known', 'a_unknown'):
        assert all(c.retrain.min_walking_speed_m_s == 0 for c in experiments[key].configs)


def test_the_commit_of_a_run_is_the_one_read_at_its_start(tmp_path):
    import subprocess
    repo = tmp_path / 'repo'
    repo.mkdir()

    def git(*args):
        return subprocess.run(['git', '-c', 'user.name=t', '-c', 'user.email=t@t', *args],
                              cwd=repo, check=True, capture_output=True, text=True).stdout
    git('init', '-q')
    (repo / 'a.txt').write_text('1\n')
    git('add', 'a.txt')
    git('commit', '-q', '-m', 'one')
    first = git_commit(repo)
    assert first == git('rev-parse', '--short=12', 'HEAD').strip()
    (repo / 'a.txt').write_text('2\n')
    assert git_commit(repo) == first + '-dirty'         # a changed tracked file
    git('commit', '-q', '-am', 'two')
    assert git_commit(repo) != first
    # a run that read the commit at its start reports that one, not the tree's later state
    assert machine_metadata(first)['commit'] == first
    (tmp_path / 'not-a-repo').mkdir()
    assert git_commit(tmp_path / 'not-a-repo') == 'unknown'
