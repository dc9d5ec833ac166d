"""Shared fixtures and helpers of the test suite."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import reactionless


@pytest.fixture
def rng():
    """A seeded generator, fresh for every test (runs are reproducible)."""
    return np.random.default_rng(20240613)


def run_cli(*args: str, cwd=None, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``python -m reactionless ARGS`` on the same package the tests import.

    The child's ``PYTHONPATH`` starts with the folder holding the imported
    ``reactionless`` (the installed one in CI, ``src`` in a checkout run with
    ``PYTHONPATH=src``), so the command line under test is the code under test,
    compiled engine included.
    """
    env = dict(os.environ)
    root = str(Path(reactionless.__file__).resolve().parents[1])
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "reactionless", *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=timeout)
