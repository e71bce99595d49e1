"""Shared pytest fixtures: a seeded random generator that reports its seed."""

import numpy as np
import pytest


@pytest.fixture
def rng(request):
    """Return a numpy Generator seeded from the test's name, printing the seed.

    The seed is stable across runs (derived from the test node id), so a failure reproduces.
    """
    seed = sum(ord(c) * (i + 1) for i, c in enumerate(request.node.nodeid)) % (2**31)
    print(f'rng seed: {seed}')
    return np.random.default_rng(seed)
