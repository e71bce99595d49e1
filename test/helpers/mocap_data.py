"""Where the tests find data: the tiny hand-written files and the real CMU walking data."""

import os
from pathlib import Path

import pytest

from helpers.paths import REPO, TEST_DATA  # noqa: F401 - TEST_DATA is imported from here


def cmu_dir():
    """The CMU walking folder (HMMAPF_CMU_DIR, else <repo>/../shared/data/cmu-walk), or skip."""
    env = os.environ.get('HMMAPF_CMU_DIR')
    candidates = [Path(env)] if env else []
    candidates.append(REPO.parent / 'shared' / 'data' / 'cmu-walk')
    # A git worktree may live one level deeper than the main clone (e.g. /work/wt/<name>).
    candidates.append(REPO.parent.parent / 'shared' / 'data' / 'cmu-walk')
    for path in candidates:
        if (path / '07' / '07.asf').is_file():
            return path
    looked = [str(c) for c in candidates]
    pytest.skip('CMU walking data not found: set HMMAPF_CMU_DIR or put a copy of '
                f'shared/data/cmu-walk beside the clone (looked in {looked})')


def walkjog_file():
    """shared/data/cmu35-walkjog/cmu35WalkJog.mat beside the clone, or skip."""
    env = os.environ.get('HMMAPF_WALKJOG_MAT')
    candidates = [Path(env)] if env else []
    for root in (REPO.parent, REPO.parent.parent):
        candidates.append(root / 'shared' / 'data' / 'cmu35-walkjog' / 'cmu35WalkJog.mat')
    for path in candidates:
        if path.is_file():
            return path
    pytest.skip('CMU walk/jog data not found: set HMMAPF_WALKJOG_MAT or put a copy of '
                f'shared/data/cmu35-walkjog beside the clone (looked in '
                f'{[str(c) for c in candidates]})')
