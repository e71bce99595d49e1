"""README, docs and docstrings state what is true now: no machine names, dates or run tallies.

History lives in commit messages and issue notes; measurements over time in docs/notes/.
The generated reports (docs/results.md, docs/benchmarks.md) name their machine and date in
their header line ("Produced ... on ..."), and only there.
"""

import ast
from pathlib import Path
import re

import pytest

ROOT = Path(__file__).resolve().parents[2]
GENERATED = ('docs/results.md', 'docs/benchmarks.md')
FORBIDDEN = (
    (re.compile(r'\b(EPYC|Xeon|Ryzen|Threadripper|Intel|AMD)\b'), 'a machine name'),
    (re.compile(r'\b20[0-9]{2}-[01][0-9]-[0-3][0-9]\b'), 'a date'),
    (re.compile(r'\b[0-9]+ (passed|failed|skipped)\b'), 'a test run tally'),
    (re.compile(r'\b(yesterday|last session|this session|last stop|this stop)\b', re.I),
     'history'),
)


def _documents():
    yield ROOT / 'README.md'
    for path in sorted((ROOT / 'docs').rglob('*.md')):
        if 'notes' not in path.relative_to(ROOT / 'docs').parts:
            yield path


def _docstrings(path):
    tree = ast.parse(path.read_text(encoding='utf-8'))
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            text = ast.get_docstring(node, clean=False)
            if text:
                yield getattr(node, 'lineno', 1), text


def _findings(text, where):
    for pattern, what in FORBIDDEN:
        for match in pattern.finditer(text):
            yield f'{where}: {what}: {match.group(0)!r}'


def test_readme_and_docs_name_no_machine_date_or_run_tally():
    found = []
    for path in _documents():
        rel = path.relative_to(ROOT).as_posix()
        for number, line in enumerate(path.read_text(encoding='utf-8').splitlines(), 1):
            if rel in GENERATED and line.startswith('Produced '):
                continue
            found += _findings(line, f'{rel}:{number}')
    assert not found, '\n'.join(found)


def test_docstrings_name_no_machine_date_or_run_tally():
    found = []
    for folder in ('hmmapf_ros', 'benchmarks', 'scripts', 'launch'):
        for path in sorted((ROOT / folder).rglob('*.py')):
            for number, text in _docstrings(path):
                found += _findings(text, f'{path.relative_to(ROOT).as_posix()}:{number}')
    assert not found, '\n'.join(found)


@pytest.mark.parametrize('text', ['measured on the AMD EPYC host', 'on 2026-12-21 it gave',
                                  '916 passed, 4 skipped', 'as the last session found'])
def test_the_check_would_notice(text):
    assert list(_findings(text, 'x'))
