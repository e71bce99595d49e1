"""Where the tests find the repository, their helper scripts and their data files."""

from pathlib import Path

HELPERS = Path(__file__).resolve().parent
TESTS = HELPERS.parent
REPO = TESTS.parent
TEST_DATA = TESTS / 'data'
