"""Shared fixtures and markers of kinboot's tests.

Markers (registered in ``pyproject.toml``): ``slow`` (a test that runs more than about 10 s: evolution,
screening, long recordings) and ``notebook`` (a papermill run of a notebook). ``pytest -m "not slow and
not notebook"`` is the quick loop.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from kinboot.core.robotmodel import RobotModel, load_robot

REPO = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).resolve().parent / "fixtures"


@pytest.fixture(scope="session")
def model() -> RobotModel:
    """The shipped Type A robot model."""
    return load_robot()


@pytest.fixture(scope="session")
def repo() -> Path:
    """The repository checkout the tests run in."""
    return REPO


@pytest.fixture(scope="session")
def fixtures() -> Path:
    """``tests/fixtures``: small files the project made itself."""
    return FIXTURES


@pytest.fixture(scope="session")
def tiny_standup() -> dict:
    """``EvolveConfig`` fields of a tiny stand-up run (seconds to evolve; a copy per use is the caller's)."""
    return dict(skill="standup", demo="data/standup_demo.csv", n_control_points=6, population=4, generations=3,
                trial_s=2.0, workers=1, ga={"mutation_prob": 0.3, "mutation_sigma": 0.1})
