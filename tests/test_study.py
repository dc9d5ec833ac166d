"""Monte Carlo studies: independence of runs, resume without recomputation, serial == parallel.

Tiny walks (1 s swings, one cycle) so a study of a few runs takes seconds.
"""

from __future__ import annotations

import json

import pytest

from conftest import count_computed_runs, run_cli
from reactionless import study
from reactionless.errors import ConfigError
from reactionless.gait import WalkConfig, walk
from reactionless.study import run_study

TINY = WalkConfig(cycles=1, step_time=1.0, settle_time=0.5).with_control(axis="normal")


class Stop(Exception):
    pass


def test_run_alone_equals_run_in_study(tmp_path):
    res = run_study(TINY, runs=3, seed=7, out=tmp_path / "s", workers=0, progress=False)
    alone = walk(TINY, seed=7, run=2).record()
    assert res.rows[2] == alone
    # a bigger study has the same first runs: run i does not depend on the run count
    res5 = run_study(TINY, runs=4, seed=7, workers=0, progress=False)
    assert res5.rows[:3] == res.rows


def test_interrupted_study_resumes_without_recomputing(tmp_path, monkeypatch):
    out = tmp_path / "s"
    seen = []

    def stop_after_two(i, row):
        seen.append(i)
        if len(seen) == 2:
            raise Stop

    with pytest.raises(Stop):
        run_study(TINY, runs=4, seed=1, out=out, workers=0, progress=False, on_result=stop_after_two)
    finished = sorted(p.name for p in (out / "runs").glob("run_*.json"))
    assert finished == ["run_0000.json", "run_0001.json"]
    computed = count_computed_runs(monkeypatch)
    res = run_study(TINY, runs=4, seed=1, out=out, workers=0, progress=False)
    assert computed == [2, 3]
    assert res.computed == 2
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == 4 and sum(summary["outcomes"].values()) == 4
    lines = (out / "runs.csv").read_text().strip().splitlines()
    assert len(lines) == 5
    # the same call again computes nothing
    computed.clear()
    run_study(TINY, runs=4, seed=1, out=out, workers=0, progress=False)
    assert computed == []


def test_folder_with_other_settings_is_refused(tmp_path):
    out = tmp_path / "s"
    run_study(TINY, runs=1, seed=0, out=out, workers=0, progress=False)
    with pytest.raises(ConfigError, match="other settings"):
        run_study(TINY.with_control(axis="tangential"), runs=1, seed=0, out=out, workers=0, progress=False)


def test_serial_and_parallel_tables_are_identical(tmp_path):
    serial = run_study(TINY, runs=3, seed=3, out=tmp_path / "serial", workers=0, progress=False)
    parallel = run_study(TINY, runs=3, seed=3, out=tmp_path / "parallel", workers=2, progress=False)
    assert serial.rows == parallel.rows
    assert (tmp_path / "serial" / "runs.csv").read_bytes() == (tmp_path / "parallel" / "runs.csv").read_bytes()


def test_montecarlo_cli(tmp_path):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text("cycles = 1\nstep_time = 1.0\nsettle_time = 0.5\n")
    args = ["montecarlo", "--axis", "normal", "--runs", "2", "--workers", "0", "--config", str(cfg),
            "--out", str(tmp_path / "mc")]
    proc = run_cli(*args)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "mc" / "summary.json").read_text())
    assert summary["runs"] == 2 and summary["axis"] == "normal"
    bad = run_cli(*args[:-2], "--runs", "0", timeout=60)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr and "--runs" in bad.stderr
