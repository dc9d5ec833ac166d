"""Shared fixtures and helpers of the test suite."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import reactionless

# The generated dynamics (reactionless.generated) of the tests' robots are cached beside the tests, not in the
# user's home; a second run (or mutmut's next mutant) finds them there.
os.environ.setdefault("REACTIONLESS_CACHE", str(Path(__file__).resolve().parents[1] / ".cache"))


@pytest.fixture
def rng():
    """A seeded generator, fresh for every test (runs are reproducible)."""
    return np.random.default_rng(20240613)


def count_computed_runs(monkeypatch) -> list[int]:
    """Replace ``study.run_one`` by a wrapper that records, in the list returned, which runs are computed."""
    from reactionless import study

    computed: list[int] = []
    real = study.run_one

    def counting(config, seed, run):
        computed.append(run)
        return real(config, seed, run)

    monkeypatch.setattr(study, "run_one", counting)
    return computed


def without_generation_notices(err: str) -> str:
    """``err`` without the two lines that a first use of a robot's generated dynamics prints
    (:mod:`reactionless.generated`: it says what it is doing), which appear or not as the cache has it."""
    notices = ("reactionless: generating the dynamics of ", "reactionless: generated the dynamics of ")
    return "".join(line for line in err.splitlines(keepends=True) if not line.startswith(notices))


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
    # Under mutation testing (docs/mutation.md) the child runs the active mutant
    # too; only mutmut's coverage pass ("stats") is not wanted there: it needs
    # mutmut's configuration, which the child's working folder lacks.
    if env.get("MUTANT_UNDER_TEST") == "stats":
        del env["MUTANT_UNDER_TEST"]
    return subprocess.run([sys.executable, "-m", "reactionless", *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=timeout)


def pytest_collection_modifyitems(session, config, items):
    """Under mutation testing (docs/mutation.md), run the cheapest test files first.

    mutmut stops at the first failing test, so a mutant that some quick test
    kills is not made to wait for the slow ones. Files keep their own order (and
    their module fixtures); the order comes from the test durations that mutmut
    recorded (``mutmut-stats.json`` in its working folder). Outside mutmut
    nothing changes.
    """
    if os.environ.get("MUTANT_UNDER_TEST", "") in ("", "stats", "fail", "mutant_generation"):
        return
    stats = Path("mutmut-stats.json")
    if not stats.exists():
        return
    import json

    try:
        durations = json.loads(stats.read_text(encoding="utf-8")).get("duration_by_test", {})
    except (OSError, ValueError):
        return
    per_file: dict[str, float] = {}
    for nodeid, seconds in durations.items():
        name = nodeid.split("::")[0]
        per_file[name] = per_file.get(name, 0.0) + float(seconds)
    position = {id(item): k for k, item in enumerate(items)}
    items.sort(key=lambda item: (per_file.get(item.nodeid.split("::")[0], 0.0), position[id(item)]))
