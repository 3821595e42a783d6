"""Linters as tests: flake8 and pep257 with ament_lint's settings (setup.cfg holds flake8's)."""

import subprocess
import sys

import pytest

from conftest import REPO

TARGETS = ['orientation_estimator', 'test', 'bench', 'launch', 'setup.py']
# ament_pep257's defaults: the pep257 convention, public docstrings not required.
PEP257_IGNORE = 'D100,D101,D102,D103,D104,D105,D106,D107'


@pytest.mark.linter
def test_flake8():
    r = subprocess.run([sys.executable, '-m', 'flake8', *TARGETS], cwd=REPO,
                       capture_output=True, text=True)
    assert r.returncode == 0, f'flake8 found problems:\n{r.stdout}{r.stderr}'


@pytest.mark.linter
def test_pep257():
    r = subprocess.run([sys.executable, '-m', 'pydocstyle', '--convention=pep257',
                        f'--add-ignore={PEP257_IGNORE}',
                        '--match=.*\\.py', *TARGETS], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, f'pep257 found problems:\n{r.stdout}{r.stderr}'
