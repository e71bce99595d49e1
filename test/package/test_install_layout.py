"""The colcon install has the layout `ros2 run` needs, and pip shares its sources of truth.

There is no ros2 CLI here. `ros2 run PKG EXE` resolves the package prefix through the ament
index and execs PREFIX/lib/PKG/EXE; these tests do exactly that.
"""

import os
from pathlib import Path
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ElementTree
import zipfile

import pytest

from helpers.ros import require_built_package
from helpers.paths import REPO

pytestmark = pytest.mark.ros


def _executables():
    lines = (REPO / 'resource' / 'executables.txt').read_text().splitlines()
    return dict(line.split() for line in lines if line.strip() and not line.startswith('#'))


def _prefix():
    from ament_index_python.packages import get_package_prefix
    return Path(get_package_prefix('hmmapf_ros'))


def test_ament_index_resolves_the_install_prefix():
    require_built_package()
    prefix = _prefix()
    assert prefix == REPO / 'install' / 'hmmapf_ros'
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' /
            'hmmapf_ros').is_file()
    assert (prefix / 'share' / 'hmmapf_ros' / 'package.xml').is_file()


@pytest.mark.parametrize('name', sorted(_executables()))
def test_executable_runs_like_ros2_run(name):
    require_built_package()
    exe = _prefix() / 'lib' / 'hmmapf_ros' / name
    assert exe.is_file() and os.access(exe, os.X_OK), f'{exe} missing or not executable'
    result = subprocess.run([str(exe), '--help'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert 'usage' in result.stdout.lower()


def test_required_executables_are_listed():
    assert {'tracker', 'player'} <= set(_executables())


def test_config_is_installed_to_share():
    require_built_package()
    installed = _prefix() / 'share' / 'hmmapf_ros' / 'config'
    source = sorted(p.name for p in (REPO / 'config').iterdir() if p.is_file())
    assert source, 'config/ is empty'
    assert sorted(p.name for p in installed.iterdir()) == source


def test_package_xml_is_format_3_and_the_version_source():
    import hmmapf_ros
    root = ElementTree.parse(REPO / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'hmmapf_ros'
    assert hmmapf_ros.__version__ == root.findtext('version')


def test_pip_wheel_shares_version_executables_and_data(tmp_path):
    """Build the pip wheel from a copy of the sources and compare with the colcon inputs."""
    source = tmp_path / 'src'
    source.mkdir()
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc')
    for entry in ('setup.py', 'package.xml', 'resource', 'config', 'msg', 'src', 'hmmapf_ros'):
        path = REPO / entry
        if path.is_dir():
            shutil.copytree(path, source / entry, ignore=ignore)
        else:
            shutil.copy2(path, source / entry)
    result = subprocess.run(
        [sys.executable, '-m', 'pip', 'wheel', '--no-deps', '--no-build-isolation', '-q',
         '-w', str(tmp_path / 'dist'), str(source)],
        capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    wheel = next((tmp_path / 'dist').glob('hmmapf_ros-*.whl'))
    version = ElementTree.parse(REPO / 'package.xml').getroot().findtext('version')
    assert wheel.name.startswith(f'hmmapf_ros-{version}-')
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        entry_points = archive.read(f'hmmapf_ros-{version}.dist-info/entry_points.txt').decode()
    scripts = dict(line.split(' = ') for line in entry_points.splitlines() if ' = ' in line)
    assert scripts == _executables()
    data = {p.relative_to(REPO).as_posix() for p in (REPO / 'hmmapf_ros' / 'data').glob('*')
            if p.is_file()} if (REPO / 'hmmapf_ros' / 'data').is_dir() else set()
    assert data <= names
    for config in (REPO / 'config').iterdir():
        assert any(n.endswith(f'data/share/hmmapf_ros/config/{config.name}') for n in names)
    assert 'hmmapf_ros/nodes/tracker.py' in names
    # The compiled weighting function is in the wheel and loads from where pip puts it.
    assert any(n.startswith('hmmapf_ros/_hmmapf_native') and n.endswith('.so') for n in names)
    unpacked = tmp_path / 'unpacked'
    with zipfile.ZipFile(wheel) as archive:
        archive.extractall(unpacked)
    check = subprocess.run(
        [sys.executable, '-P', '-c',
         'import sys; sys.path.insert(0, sys.argv[1]); from hmmapf_ros import native; '
         'assert native.available(), native.unavailable_reason(); print(native.library_path())',
         str(unpacked)], capture_output=True, text=True, timeout=120,
        env={k: v for k, v in os.environ.items() if k != 'HMMAPF_NATIVE_LIBRARY'})
    assert check.returncode == 0, check.stderr
    assert check.stdout.strip().startswith(str(unpacked))


def test_colcon_test_runs_the_pytest_suite(tmp_path):
    """With BUILD_TESTING on (a workspace's default), CMake registers the suite for ctest."""
    require_built_package()
    cmake = shutil.which('cmake')
    if cmake is None:
        pytest.skip('cmake is not installed')
    configure = subprocess.run(
        [cmake, '-S', str(REPO), '-B', str(tmp_path), '-DBUILD_TESTING=ON',
         f'-DPython3_EXECUTABLE={sys.executable}'], capture_output=True, text=True, timeout=300)
    assert configure.returncode == 0, configure.stdout[-2000:] + configure.stderr[-2000:]
    listed = subprocess.run(['ctest', '-N', '--test-dir', str(tmp_path)], capture_output=True,
                            text=True, timeout=60)
    assert 'hmmapf_ros_pytest' in listed.stdout, listed.stdout
    registered = (tmp_path / 'CTestTestfile.cmake').read_text()
    assert '"-m" "pytest"' in registered and f'"{REPO / "test"}"' in registered
