"""Shared pytest fixtures: a seeded random generator that reports its seed."""

import numpy as np
import pytest


@pytest.fixture
def rng(request):
    """Return a numpy Generator seeded from the test's name, printing the seed.

    The seed is stable across runs, so a failure reproduces. It is derived from the test's
    name and its file's name as ``test/<file>::<test>``, not from where the file lies under
    test/, so moving a test file between folders keeps its seed.
    """
    key = f'test/{request.node.path.name}::{request.node.name}'
    seed = sum(ord(c) * (i + 1) for i, c in enumerate(key)) % (2**31)
    print(f'rng seed: {seed}')
    return np.random.default_rng(seed)
