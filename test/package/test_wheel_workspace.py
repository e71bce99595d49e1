"""A colcon workspace with ROS 2 from the PyPI wheels only builds and runs, as the README says.

The README's colcon command (read from it, so the two cannot drift) builds a copy of the
package and the vendored tf2_msgs in a fresh workspace, with this checkout's own install taken
off every path; the workspace's tracker then starts (it imports tf2_msgs), publishes its URDF
and exits 0 on SIGINT.
"""

import os
from pathlib import Path
import re
import shlex
import shutil
import signal
import subprocess
import time

import pytest

from helpers.paths import REPO
from helpers.ros import isolated_ros_env, require_built_package

pytestmark = pytest.mark.ros


def _readme_colcon_command():
    match = re.search(r'^colcon build --base-paths .*$', (REPO / 'README.md').read_text(),
                      re.MULTILINE)
    assert match, 'README.md has no colcon build command for a wheel-only workspace'
    return match.group(0)


def _without_this_install(env):
    """``env`` with every path into this checkout's install/ and build/ removed."""
    own = (str(REPO / 'install'), str(REPO / 'build'))
    clean = {}
    for name, value in env.items():
        if name in ('AMENT_PREFIX_PATH', 'CMAKE_PREFIX_PATH', 'PYTHONPATH', 'LD_LIBRARY_PATH',
                    'PATH', 'COLCON_PREFIX_PATH'):
            value = os.pathsep.join(p for p in value.split(os.pathsep)
                                    if p and not p.startswith(own))
        clean[name] = value
    return clean


def test_a_wheel_only_workspace_builds_and_its_tracker_runs(tmp_path):
    require_built_package()
    venv = os.environ.get('VIRTUAL_ENV')
    if not venv:
        pytest.skip('needs the virtual environment with the ROS wheels (source scripts/env.sh)')
    workspace = tmp_path / 'ws'
    package = workspace / 'src' / 'hmmapf_ros'
    # what a clone holds: the files git tracks (with their changes in this checkout)
    tracked = subprocess.run(['git', 'ls-files', '-z'], cwd=REPO, capture_output=True,
                             check=True).stdout.decode().split('\0')
    for name in filter(None, tracked):
        if (REPO / name).is_file():
            (package / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, package / name)
    env = _without_this_install(isolated_ros_env())
    env['AMENT_PREFIX_PATH'] = venv                  # the README's export
    command = _readme_colcon_command().replace('$VIRTUAL_ENV', venv)
    build = subprocess.run(shlex.split(command) + ['--event-handlers', 'console_cohesion-'],
                           cwd=workspace, env=env, capture_output=True, text=True, timeout=900)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    installed = workspace / 'install'
    assert (installed / 'tf2_msgs').is_dir() and (installed / 'hmmapf_ros').is_dir()

    tracker = installed / 'hmmapf_ros' / 'lib' / 'hmmapf_ros' / 'tracker'
    log = tmp_path / 'tracker.log'
    with open(log, 'w') as stream:
        process = subprocess.Popen(
            ['bash', '-c', f'source {installed}/setup.bash && exec {tracker}'],
            cwd=workspace, env=env, stdout=stream, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and process.poll() is None and \
                    'learning the background' not in log.read_text():
                time.sleep(0.2)
            assert process.poll() is None, log.read_text()
        finally:
            process.send_signal(signal.SIGINT)
            code = process.wait(timeout=30)
    text = log.read_text()
    assert code == 0, text
    assert 'learning the background' in text and 'tf2_msgs' not in text, text
    # the tracker ran from the workspace, not from this checkout
    assert str(REPO / 'install') not in Path(log).read_text()
