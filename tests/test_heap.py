"""The compiled engine's step allocates nothing on the heap (issue 13: "no heap allocation per step").

Measured, not assumed: a malloc counter (a few lines of C, compiled here and preloaded into a fresh
interpreter) counts every malloc, calloc, realloc and aligned allocation while ``engine.run()`` runs (after a
first run of the same engine), on every law, both grips, gravity, flexible joints, a planar and the spatial
presets, on the generated dynamics and on Pinocchio's generic algorithms. A run of twice the steps must
allocate no more than the shorter one: what a run allocates (its output arrays) does not depend on its length.
Python's own small objects come from its pymalloc arenas and are not seen; the claim is the engine's, whose
allocations all go through malloc. (The desired pose's product of a dynamic and a fixed-size matrix made a
heap temporary twice a step until this test found it.)
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

import reactionless
from reactionless import generated

pytest.importorskip("reactionless._engine")

COUNTER = r"""
#include <errno.h>
#include <stddef.h>
extern void *__libc_malloc(size_t);
extern void *__libc_calloc(size_t, size_t);
extern void *__libc_realloc(void *, size_t);
extern void *__libc_memalign(size_t, size_t);
static unsigned long long calls;
static int on;
void *malloc(size_t n) { if (on) calls++; return __libc_malloc(n); }
void *calloc(size_t a, size_t b) { if (on) calls++; return __libc_calloc(a, b); }
void *realloc(void *p, size_t n) { if (on) calls++; return __libc_realloc(p, n); }
void *memalign(size_t a, size_t n) { if (on) calls++; return __libc_memalign(a, n); }
void *aligned_alloc(size_t a, size_t n) { if (on) calls++; return __libc_memalign(a, n); }
int posix_memalign(void **p, size_t a, size_t n) {
  if (on) calls++;
  *p = __libc_memalign(a, n);
  return *p ? 0 : ENOMEM;
}
void rl_count_on(int v) { on = v; }
unsigned long long rl_count(void) { return calls; }
"""


@pytest.fixture(scope="module")
def counts(tmp_path_factory):
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        pytest.skip("the counter wraps glibc's malloc")
    cc = generated.compiler()
    if cc is None:
        pytest.skip("no C compiler for the counter")
    d = tmp_path_factory.mktemp("heap")
    (d / "counter.c").write_text(COUNTER)
    subprocess.run([cc, "-O2", "-fPIC", "-shared", "-o", str(d / "counter.so"), str(d / "counter.c")], check=True)
    tests = Path(__file__).parent
    root = Path(reactionless.__file__).resolve().parents[1]  # the package the tests import (as conftest.run_cli)
    path = [str(root), str(tests)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    preload = [str(d / "counter.so")] + [p for p in os.environ.get("LD_PRELOAD", "").split() if p]
    env = dict(os.environ, LD_PRELOAD=" ".join(preload), PYTHONPATH=os.pathsep.join(path))
    if env.get("MUTANT_UNDER_TEST") == "stats":  # mutmut's coverage pass needs its own folder (conftest.run_cli)
        del env["MUTANT_UNDER_TEST"]
    run = subprocess.run([sys.executable, str(tests / "heap_probe.py")], env=env, capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    return json.loads(run.stdout)


def test_the_counter_counts_what_the_probe_allocates(counts):
    """The counter is live: each run allocates its output arrays (a few dozen blocks), so a count of zero would
    mean the preload did not take."""
    assert len(counts) >= 20
    assert all(a[1] > 0 for a, _ in counts.values()), counts


def test_a_run_of_twice_the_steps_allocates_no_more(counts):
    labels = set(counts)
    assert {"quadruped-hubrobo (generated)", "quadruped-hubrobo (generic)", "dual-arm qp (generated)",
            "dual-arm w-gradient (generic)", "dual-arm flexible, spring (generated)",
            "planar-6dof walk swing (generated)"} <= labels, labels
    for label, ((short_steps, short), (long_steps, long)) in counts.items():
        assert long_steps >= 2 * short_steps - 1 > 100, (label, short_steps, long_steps)  # both ran to the end
        assert long <= short, f"{label}: {short} allocations in {short_steps} samples, {long} in {long_steps}"
