"""The ASF/AMC reader and its forward kinematics."""

import numpy as np
import pytest

from hmmapf_ros.errors import MocapFormatError
from hmmapf_ros.mocap.acclaim import acclaim_forward_kinematics, euler_matrix, read_amc, read_asf

from helpers.mocap_data import cmu_dir, TEST_DATA

INCH = 0.0254


def test_tiny_skeleton_parses():
    s = read_asf(TEST_DATA / 'tiny.asf')
    assert s.bone_names == ('spine', 'leg', 'arm') or s.bone_names == ('spine', 'arm', 'leg')
    assert s.bone('arm').parent == 'spine'
    assert s.bone('leg').dofs == ()
    np.testing.assert_allclose(s.bone('arm').length_m, 0.508, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s.length_to_m, INCH / 0.45, rtol=1e-15)


def test_tiny_forward_kinematics_by_hand():
    s = read_asf(TEST_DATA / 'tiny.asf')
    m = read_amc(TEST_DATA / 'tiny.amc', s)
    assert m.n_frames == 2
    p = acclaim_forward_kinematics(s, m)
    # Frame 1, rest: y-up spine (0, .254, 0), arm end (.508, .254, 0), leg (0, -.254, 0),
    # converted to z-up with (x, y, z) -> (x, -z, y).
    np.testing.assert_allclose(p.end('spine')[0], [0, 0, 0.254], atol=1e-12)
    np.testing.assert_allclose(p.end('arm')[0], [0.508, 0, 0.254], atol=1e-12)
    np.testing.assert_allclose(p.end('leg')[0], [0, 0, -0.254], atol=1e-12)
    # Frame 2: root moved 4.5 units (.254 m) along x and turned 90 deg about y (x -> -z);
    # the arm's rx of 90 deg is about its axis frame's x = CMU +y (axis 0 0 90), which turns
    # the arm from +x to -z, and the root's turn takes -z to -x.
    np.testing.assert_allclose(p.root_position[1], [0.254, 0, 0], atol=1e-12)
    np.testing.assert_allclose(p.end('spine')[1], [0.254, 0, 0.254], atol=1e-12)
    np.testing.assert_allclose(p.end('arm')[1], [-0.254, 0, 0.254], atol=1e-12)
    np.testing.assert_allclose(p.end('leg')[1], [0.254, 0, -0.254], atol=1e-12)
    i = p.bone_names.index('arm')
    np.testing.assert_allclose(p.bone_starts[:, i], p.end('spine'), atol=0)


def test_euler_matrix_order():
    a = np.radians([30.0, -40.0, 70.0])
    rx = euler_matrix([a[0], 0, 0], 'XYZ')
    ry = euler_matrix([0, a[1], 0], 'XYZ')
    rz = euler_matrix([0, 0, a[2]], 'XYZ')
    np.testing.assert_allclose(euler_matrix(a, 'XYZ'), rz @ ry @ rx, atol=1e-15)
    np.testing.assert_allclose(euler_matrix(a, 'ZYX'), rx @ ry @ rz, atol=1e-15)
    np.testing.assert_allclose(rx[1, 2], -np.sin(a[0]), atol=1e-15)


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize('old, new, message, line', [
    ('length 9\n', 'length nine\n', 'length: expected numbers', 32),
    ('    spine arm\n', '', "bone 'arm' is not in :hierarchy", 28),
    ('    dof rx\n', '    dof rq\n', "unsupported dof 'rq'", 34),
    ('  angle deg\n', '  angle grad\n', "units angle must be 'deg' or 'rad'", 8),
    (':hierarchy', ':bogus', "unknown section ':bogus'", 44),
])
def test_malformed_asf(tmp_path, old, new, message, line):
    text = (TEST_DATA / 'tiny.asf').read_text()
    assert old in text
    path = _write(tmp_path, 'bad.asf', text.replace(old, new, 1))
    with pytest.raises(MocapFormatError, match=message) as info:
        read_asf(path)
    assert f'bad.asf:{line}:' in str(info.value)


@pytest.mark.parametrize('old, new, message, line', [
    ('arm 90\n', 'arm 90 5\n', "bone 'arm': expected 1 values, got 2", 11),
    ('arm 90\n', 'hand 90\n', "unknown bone 'hand'", 11),
    ('arm 90\n', 'arm ninety\n', 'non-numeric', 11),
    ('spine 0 0 0\narm 0\n', 'spine 0 0 0\n', 'frame 1 lacks', 4),
    ('arm 0\n', 'arm 0\narm 0\n', "bone 'arm' twice", 8),
    ('leg', 'leg', "bone 'leg' has no dof in tiny.asf", 0),
])
def test_malformed_amc(tmp_path, old, new, message, line):
    skeleton = read_asf(TEST_DATA / 'tiny.asf')
    text = (TEST_DATA / 'tiny.amc').read_text()
    if line == 0:   # a bone without dofs must not appear
        text = text + 'leg 1\n'
        line = 12
    else:
        assert old in text
        text = text.replace(old, new, 1)
    path = _write(tmp_path, 'bad.amc', text)
    with pytest.raises(MocapFormatError, match=message) as info:
        read_amc(path, skeleton)
    assert f'bad.amc:{line}:' in str(info.value)


def test_truncated_last_frame(tmp_path):
    skeleton = read_asf(TEST_DATA / 'tiny.asf')
    text = (TEST_DATA / 'tiny.amc').read_text()
    path = _write(tmp_path, 'cut.amc', text[:text.rindex('arm 90')])
    with pytest.raises(MocapFormatError, match=r'cut.amc:8: frame 2 lacks'):
        read_amc(path, skeleton)
    m = read_amc(path, skeleton, drop_incomplete_last_frame=True)
    assert m.n_frames == 1 and m.dropped_last_frame
    assert not read_amc(TEST_DATA / 'tiny.amc', skeleton).dropped_last_frame


def test_missing_files(tmp_path):
    with pytest.raises(MocapFormatError, match='cannot read'):
        read_asf(tmp_path / 'none.asf')


def test_real_skeleton_bone_lengths():
    root = cmu_dir()
    s = read_asf(root / '07' / '07.asf')
    m = read_amc(root / '07' / '07_01.amc', s)
    p = acclaim_forward_kinematics(s, m, frames=np.arange(0, 40))
    lengths = np.linalg.norm(p.bone_ends - p.bone_starts, axis=-1)
    want = np.array([b.length_m for b in s.bones])
    np.testing.assert_allclose(lengths, np.broadcast_to(want, lengths.shape), rtol=0, atol=1e-12)
    # 07.asf: lfemur length 6.92462 units = 6.92462 / 0.45 * 25.4 mm = 390.9 mm
    np.testing.assert_allclose(s.bone('lfemur').length_m, 6.92462 / 0.45 * INCH, rtol=1e-15)
    assert 0.39 < s.bone('lfemur').length_m < 0.392
    # z up: the head is above the knees, the ankles near the floor
    assert np.all(p.end('head')[:, 2] > p.end('lfemur')[:, 2] + 0.8)
    assert np.all(np.abs(p.end('ltibia')[:, 2]) < 0.3)
    # rotations are orthonormal
    R = p.global_rotations
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)
