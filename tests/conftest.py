"""Shared fixtures for the robot, dynamics, control and simulation tests."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def rng():
    """A seeded generator, fresh for every test (runs are reproducible)."""
    return np.random.default_rng(20240613)
