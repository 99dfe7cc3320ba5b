"""Linters as tests: ruff with the ament flake8/pep257 settings, mypy --strict on core, io, sim."""

from pathlib import Path
import shutil
import subprocess

REPO = Path(__file__).resolve().parents[1]


def run(*argv: str) -> subprocess.CompletedProcess[str]:
    tool = shutil.which(argv[0])
    assert tool is not None, f'{argv[0]} is not installed in this environment'
    return subprocess.run([tool, *argv[1:]], cwd=REPO, capture_output=True, text=True)


def test_ruff_finds_nothing_in_the_package_tests_launch_files_and_benchmarks():
    result = run('ruff', 'check', '--no-cache', 'feature_localizer', 'test', 'launch',
                 'benchmarks')
    assert result.returncode == 0, result.stdout + result.stderr


def test_mypy_strict_passes_on_the_ros_free_layers():
    result = run('mypy', '--no-incremental', 'feature_localizer/core', 'feature_localizer/io',
                 'feature_localizer/sim', 'feature_localizer/errors.py')
    assert result.returncode == 0, result.stdout + result.stderr
