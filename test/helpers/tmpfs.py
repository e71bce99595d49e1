"""A small tmpfs for tests of a full disk (mounting needs root, as in the CI container)."""

import contextlib
import subprocess

import pytest


@contextlib.contextmanager
def small_tmpfs(path, size):
    """Mount a tmpfs of ``size`` (e.g. ``'256k'``) at ``path`` for the block; skip the test
    where it cannot be mounted (not root)."""
    path.mkdir(parents=True, exist_ok=True)
    result = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={size}', 'tmpfs', str(path)],
                            capture_output=True, text=True)
    if result.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {result.stderr.strip()}')
    try:
        yield path
    finally:
        subprocess.run(['umount', str(path)], check=True)
