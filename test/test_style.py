"""Linters as tests: ruff with the ament flake8/pep257 settings, mypy --strict on every layer."""

from pathlib import Path
import shutil
import subprocess

import pytest

REPO = Path(__file__).resolve().parents[1]


def run(*argv: str) -> subprocess.CompletedProcess[str]:
    tool = shutil.which(argv[0])
    assert tool is not None, f'{argv[0]} is not installed in this environment'
    return subprocess.run([tool, *argv[1:]], cwd=REPO, capture_output=True, text=True)


def test_ruff_finds_nothing_in_the_package_tests_launch_files_and_benchmarks():
    result = run('ruff', 'check', '--no-cache', 'feature_localizer', 'test', 'launch',
                 'benchmarks')
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.slow
@pytest.mark.ros  # the nodes are checked against rclpy's own annotations
def test_mypy_strict_passes_on_every_layer_nodes_and_command_line_included():
    result = run('mypy', '--no-incremental', 'feature_localizer')
    assert result.returncode == 0, result.stdout + result.stderr


def test_every_test_the_fault_table_names_exists():
    """docs/reliability.md stays true: each test it cites is a test of the file it names.

    A citation is `file.py::test_name` (a parametrized one may end in ``[…]``); a
    `::test_name` right after one is of the same file.
    """
    import re

    cited = set()
    for line in (REPO / 'docs' / 'reliability.md').read_text().splitlines():
        file = None
        for token in re.findall(r'`([^`]+)`', line):
            match = re.fullmatch(r'(?:test/)?(test_\w+\.py)?::(test_\w+)(?:\[…\])?.*', token)
            if match:
                file = match.group(1) or file
                assert file is not None, line
                cited.add((file, match.group(2)))
    assert len(cited) >= 25
    for file, name in sorted(cited):
        source = (REPO / 'test' / file).read_text()
        assert re.search(rf'^def {name}\(', source, re.MULTILINE), f'{file}::{name}'
