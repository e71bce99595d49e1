"""The import_mocap command line."""

from hmmapf_ros.cli.import_mocap import main
from hmmapf_ros.mocap.dataset import load_motion_dataset

from helpers.mocap_data import cmu_dir, TEST_DATA


def test_import_two_short_trials(tmp_path, capsys):
    root = cmu_dir()
    out = tmp_path / 'mine.npz'
    rc = main(['--asf', str(root / '07' / '07.asf'), '--amc', str(root / '07' / '07_01.amc'),
               str(root / '07' / '07_12.amc'), '--max-frames', '12', '--out', str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert 'trial 1/2 07_01: 12 frames' in text and 'trial 2/2 07_12' in text
    assert f'wrote {out}' in text
    assert 'subject 07: mean residual' in text
    ds = load_motion_dataset(out)
    assert list(ds.trials) == ['07_01', '07_12']
    assert ds.trials['07_01'].n_frames == 12
    assert ds.trials['07_01'].fit_residual_mm.mean() < 8.0


def test_usage_and_bad_input(tmp_path, capsys):
    assert main([]) == 2
    assert 'either --data-dir or --asf/--amc' in capsys.readouterr().err
    assert main(['--data-dir', str(tmp_path / 'nowhere')]) == 1
    assert 'does not exist' in capsys.readouterr().err
    # the tiny test skeleton lacks the CMU bones the fit needs
    rc = main(['--asf', str(TEST_DATA / 'tiny.asf'), '--amc', str(TEST_DATA / 'tiny.amc'),
               '--out', str(tmp_path / 'x.npz')])
    assert rc == 1
    assert 'lacks the bones' in capsys.readouterr().err
    assert not (tmp_path / 'x.npz').exists()


def test_import_the_walks_and_jogs_at_30_hz(tmp_path, capsys):
    from helpers.mocap_data import walkjog_file
    asf = cmu_dir() / '35' / '35.asf'
    out = tmp_path / 'walkjog.npz'
    rc = main(['--walkjog-mat', str(walkjog_file()), '--asf', str(asf), '--max-frames', '3',
               '--out', str(out), '--quiet'])
    text = capsys.readouterr().out
    assert rc == 0 and 'wrote' in text and '33 trials (10 jogs)' in text
    ds = load_motion_dataset(out)
    assert len(ds.trials) == 33 and ds.trials['35_20'].fps == 60.0
    assert ds.trials['35_20'].n_frames == 5             # 3 frames at 30 Hz -> 5 at 60 Hz
    assert main(['--walkjog-mat', str(walkjog_file())]) == 2
    assert 'one --asf' in capsys.readouterr().err
