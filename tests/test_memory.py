"""glibc's malloc keeping freed memory (reactionless._memory): the mechanism, measured by page faults.

Each check runs in a fresh interpreter (a process's malloc settings are its own) and writes 80 MB three times,
freeing it in between. Without the settings every round faults its pages in again; with them (by ``mallopt``, or
by the environment a Dask worker gets) only the first does. That is what saves a walk's phases the kernel's time.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

from reactionless import _memory

SRC = str(Path(_memory.__file__).resolve().parents[1])

ROUNDS = """
import json, resource, sys
import numpy as np
sys.path.insert(0, {src!r})
if {call!r}:
    from reactionless._memory import keep_freed_memory
    took = keep_freed_memory()
else:
    took = None
faults = []
for _ in range(3):
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    arrays = [np.ones(1_250_000) for _ in range(8)]  # 8 x 10 MB, written
    del arrays
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
print(json.dumps({{"took": took, "faults": faults}}))
"""

glibc = pytest.mark.skipif(not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc",
                           reason="the settings are glibc's")


def _rounds(call: bool, env: dict | None = None) -> dict:
    environ = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")} | (env or {})
    out = subprocess.run([sys.executable, "-c", ROUNDS.format(src=SRC, call=call)], env=environ, check=True,
                         capture_output=True, text=True, timeout=120)
    return json.loads(out.stdout)


@glibc
def test_without_the_settings_every_round_faults_its_pages_again():
    """The control: glibc's defaults hand the freed 80 MB back, so the test below measures something."""
    got = _rounds(call=False)
    first, *later = got["faults"]
    assert first > 1000
    assert min(later) > 0.5 * first


@glibc
def test_keep_freed_memory_makes_later_rounds_reuse_the_pages():
    got = _rounds(call=True)
    assert got["took"] is True  # glibc accepted both values (32 MiB is its largest mmap threshold on 64 bits)
    first, *later = got["faults"]
    assert first > 1000
    assert max(later) < 0.05 * first


@glibc
def test_the_worker_environment_has_the_same_effect_at_start():
    got = _rounds(call=False, env=_memory.WORKER_ENVIRONMENT)
    first, *later = got["faults"]
    assert first > 1000
    assert max(later) < 0.05 * first


def test_the_worker_environment_is_made_of_the_same_numbers():
    assert _memory.WORKER_ENVIRONMENT == {"MALLOC_MMAP_THRESHOLD_": str(_memory.MMAP_THRESHOLD),
                                          "MALLOC_TRIM_THRESHOLD_": str(_memory.TRIM_THRESHOLD)}


def test_without_mallopt_it_does_nothing_and_says_so(monkeypatch):
    """A C library without ``mallopt`` (not glibc): False, no error."""
    class NoMallopt:
        def __init__(self, name):
            pass

    monkeypatch.setattr(_memory.ctypes, "CDLL", NoMallopt)
    assert _memory.keep_freed_memory() is False

    def missing(name):
        raise OSError("no C library")

    monkeypatch.setattr(_memory.ctypes, "CDLL", missing)
    assert _memory.keep_freed_memory() is False


def test_the_command_line_sets_them_before_running_a_command(monkeypatch, capsys):
    """Called once, before the command has printed anything."""
    from reactionless import cli

    printed_before = []
    monkeypatch.setattr(cli, "keep_freed_memory", lambda: printed_before.append(capsys.readouterr().out) or True)
    assert cli.main(["robot", "planar-6dof"]) == 0
    assert printed_before == [""]
    assert "planar-6dof" in capsys.readouterr().out  # the command ran after it
