"""Shared fixtures: where the BROAD bags live, random generators, ROS isolation."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
BROAD = Path(os.environ.get('BROAD_DIR', REPO.parent / 'shared' / 'broad'))


def broad_trials() -> list[Path]:
    """Return the BROAD sidecar JSON paths, sorted (empty when the data set is absent)."""
    return sorted(BROAD.glob('*.json')) if BROAD.is_dir() else []


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def broad_dir() -> Path:
    if not broad_trials():
        pytest.skip(f'BROAD bags not found at {BROAD} (set BROAD_DIR, or place ../shared/broad)')
    return BROAD


def random_quaternion(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)
