"""Monte Carlo studies: independence of runs, resume without recomputation, serial == parallel.

Tiny walks (1 s swings, one cycle) so a study of a few runs takes seconds.
"""

from __future__ import annotations

import json
import os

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


# ------------------------------------------------------------------ pinned behaviours
#
# Each observable behaviour of ``study`` that the tests above leave open:
# argument checks and their messages, the study key, the folder's files and
# their contents, the outcome counts and summary, the table, the progress
# bar, the callback, and how runs reach Dask (a recording stand-in for the
# cluster and client, plus one real in-process cluster). Expectations come
# from hand-made rows, literals, the documented file layout, or the runs
# recomputed with ``walk``.

import csv  # noqa: E402
import hashlib  # noqa: E402
import re  # noqa: E402
import time  # noqa: E402

from reactionless.config import GripConfig, to_dict  # noqa: E402
from reactionless.study import StudyResult, run_one, study_key, write_table  # noqa: E402


def _documented_key(config, seed):
    """The study key by its definition: SHA-256 of the sorted-keys JSON of {config, seed}, first 16 hex digits."""
    blob = json.dumps({"config": to_dict(config), "seed": seed}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _no_runs(monkeypatch):
    """Make any attempt to compute a run fail loudly (for tests where none may run)."""

    def boom(*args, **kwargs):
        raise AssertionError("no run may be computed here")

    monkeypatch.setattr(study, "run_one", boom)
    monkeypatch.setattr(study, "_run_dask", boom)


def _csv_rows(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.reader(fh))


@pytest.mark.parametrize("runs", [0, -1, 2.0, "3", None])
def test_run_study_rejects_a_bad_run_count(tmp_path, monkeypatch, runs):
    """``runs`` must be a whole number >= 1: the exact message names the value; nothing runs, nothing is written."""
    _no_runs(monkeypatch)
    out = tmp_path / "s"
    with pytest.raises(ConfigError, match=rf"^{re.escape(f'runs: must be a whole number >= 1, got {runs!r}')}$"):
        run_study(TINY, runs=runs, out=out, workers=0, progress=False)
    assert not out.exists()


@pytest.mark.parametrize("workers", [-1, 1.5, "2"])
def test_run_study_rejects_a_bad_worker_count(tmp_path, monkeypatch, workers):
    """``workers`` must be None or a whole number >= 0: the exact message names the value; nothing runs."""
    _no_runs(monkeypatch)
    out = tmp_path / "s"
    with pytest.raises(ConfigError, match=rf"^{re.escape(f'workers: must be a whole number >= 0, got {workers!r}')}$"):
        run_study(TINY, runs=2, out=out, workers=workers, progress=False)
    assert not out.exists()


def test_study_key_is_sixteen_hex_digits_of_config_and_seed():
    """The key is 16 lower-case hex digits, equal for equal settings, different when any setting or the seed changes.

    It is pinned to its definition (SHA-256 of the sorted-keys JSON of the
    config and seed): a change of the recipe would make every existing study
    folder refuse to resume.
    """
    key = study_key(TINY, 0)
    assert re.fullmatch(r"[0-9a-f]{16}", key)
    assert key == _documented_key(TINY, 0)
    same = WalkConfig(cycles=1, step_time=1.0, settle_time=0.5).with_control(axis="normal")
    assert study_key(same, 0) == key
    variants = [
        study_key(TINY, 1),
        study_key(TINY.replace(stride=0.05), 0),
        study_key(TINY.replace(step_time=1.5), 0),
        study_key(TINY.replace(cycles=2), 0),
        study_key(TINY.replace(settle_time=0.25), 0),
        study_key(TINY.replace(pos_tol=2e-3), 0),
        study_key(TINY.replace(ang_tol_deg=2.0), 0),
        study_key(TINY.replace(start_x=0.01), 0),
        study_key(TINY.with_control(axis="tangential"), 0),
        study_key(TINY.with_engine("reference"), 0),
        study_key(TINY.replace(grip=GripConfig(model="spring", kp=2000.0)), 0),
    ]
    assert all(re.fullmatch(r"[0-9a-f]{16}", k) for k in variants)
    assert len(set(variants + [key])) == len(variants) + 1
    assert variants[0] == _documented_key(TINY, 1)


def test_unreadable_study_record_is_refused(tmp_path, monkeypatch):
    """A folder whose study.json is not JSON is refused with the exact message naming the file; no run is computed."""
    _no_runs(monkeypatch)
    out = tmp_path / "s"
    out.mkdir()
    (out / "study.json").write_text("{not json", encoding="utf-8")
    msg = f"{out / 'study.json'}: unreadable study record; remove the folder or choose another --out"
    with pytest.raises(ConfigError, match=rf"^{re.escape(msg)}$"):
        run_study(TINY, runs=1, out=out, workers=0, progress=False)


@pytest.mark.parametrize("old", [{"study_key": "0123456789abcdef", "seed": 0}, {"seed": 0}])
def test_folder_of_another_study_names_both_keys(tmp_path, monkeypatch, old):
    """A study.json with another key (or none) is refused with the message naming the folder and both keys."""
    _no_runs(monkeypatch)
    out = tmp_path / "s"
    out.mkdir()
    (out / "study.json").write_text(json.dumps(old), encoding="utf-8")
    msg = (f"{out}: holds a study with other settings (key {old.get('study_key')} != {_documented_key(TINY, 3)}); "
           "choose another --out or remove it")
    with pytest.raises(ConfigError, match=rf"^{re.escape(msg)}$"):
        run_study(TINY, runs=1, seed=3, out=out, workers=0, progress=False)


def test_study_folder_holds_the_documented_files(tmp_path, monkeypatch, capsys):
    """A serial study writes study.json, runs/run_NNNN.json, runs.csv and summary.json with the documented contents.

    The rows are the walks' own records (recomputed with ``walk``); each is
    handed to ``on_result`` once, in run order, and written as
    ``{"study_key", "run", "row"}``; runs.csv has the first row's keys as its
    header and one line per run; summary.json has every key of the summary
    with its value; no ``.tmp`` file is left; ``progress=False`` prints
    nothing; serial runs never touch Dask; a folder that does not exist yet
    (two levels deep) is created.
    """
    monkeypatch.setattr(study, "_run_dask", lambda *a, **k: pytest.fail("workers=0 must run serially"))
    out = tmp_path / "deep" / "er" / "s"
    seen = []
    t_before = time.perf_counter()
    res = run_study(TINY, runs=2, seed=4, out=out, workers=0, progress=False, on_result=lambda i, r: seen.append((i, r)))
    t_after = time.perf_counter()
    expect = [walk(TINY, seed=4, run=i).record() for i in range(2)]
    key = _documented_key(TINY, 4)
    assert res.rows == expect
    assert seen == [(0, expect[0]), (1, expect[1])]
    assert res.computed == 2 and res.seed == 4 and res.config is TINY
    assert 0.0 < res.wall_s <= t_after - t_before
    assert capsys.readouterr() == ("", "")
    # the folder
    assert sorted(p.name for p in out.iterdir()) == ["runs", "runs.csv", "study.json", "summary.json"]
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["run_0000.json", "run_0001.json"]
    assert not list(out.rglob("*.tmp"))
    meta_text = (out / "study.json").read_text(encoding="utf-8")
    assert json.loads(meta_text) == {"study_key": key, "seed": 4, "settings": json.loads(json.dumps(to_dict(TINY)))}
    assert meta_text == json.dumps(json.loads(meta_text), indent=2)
    for i in range(2):
        rec = json.loads((out / "runs" / f"run_{i:04d}.json").read_text(encoding="utf-8"))
        assert rec == {"study_key": key, "run": i, "row": expect[i]}
    table = _csv_rows(out / "runs.csv")
    assert table[0] == list(expect[0])
    assert table[1:] == [["" if v is None else str(v) for v in row.values()] for row in expect]
    text = (out / "summary.json").read_text(encoding="utf-8")
    assert text == json.dumps(json.loads(text), indent=2) + "\n"
    summary = json.loads(text)
    outcomes = [r["outcome"] for r in expect]
    counts = {"completed": outcomes.count("completed"), "diverged": outcomes.count("diverged"),
              "target_not_reached": outcomes.count("target_not_reached")}
    counts |= {o: outcomes.count(o) for o in outcomes if o not in counts}
    assert list(summary) == ["runs", "outcomes", "seed", "axis", "wall_s", "computed_this_call", "study_key", "settings"]
    assert summary == {"runs": 2, "outcomes": counts, "seed": 4, "axis": "normal", "wall_s": res.wall_s,
                       "computed_this_call": 2, "study_key": key, "settings": json.loads(json.dumps(to_dict(TINY)))}


def test_resumed_study_shows_its_progress_from_the_loaded_runs(tmp_path, monkeypatch, capsys):
    """With one of two runs on disk, the bar starts at 1/2, ends at 2/2 with the run's outcome, in runs, on stderr.

    The callback sees only the computed run; summary.json counts one run
    computed in this call; a third call computes nothing and starts at 2/2.
    """
    out = tmp_path / "s"
    first = run_study(TINY, runs=2, seed=6, out=out, workers=0, progress=False)
    (out / "runs" / "run_0001.json").unlink()
    capsys.readouterr()
    seen = []
    res = run_study(TINY, runs=2, seed=6, out=out, workers=0, progress=True, on_result=lambda i, r: seen.append(i))
    err = capsys.readouterr().err
    assert seen == [1] and res.computed == 1 and res.rows == first.rows
    assert re.search(r"(^|\r)study: +50%.*\| 1/2 \[", err), err
    assert re.search(r"\rstudy: 100%.*\| 2/2 \[.*(run/s|s/run), " + re.escape(first.rows[1]["outcome"]) + r"\]", err), err
    assert "0/2" not in err and "3/2" not in err and err.endswith("\n")
    assert json.loads((out / "summary.json").read_text(encoding="utf-8"))["computed_this_call"] == 1
    computed = count_computed_runs(monkeypatch)
    again = run_study(TINY, runs=2, seed=6, out=out, workers=0, progress=True)
    err = capsys.readouterr().err
    assert computed == [] and again.computed == 0 and again.rows == first.rows
    assert re.search(r"(^|\r)study: 100%.*\| 2/2 \[", err) and "1/2" not in err


def test_defaults_are_seed_zero_with_a_progress_bar(monkeypatch, capsys):
    """Without ``seed`` a study uses seed 0 (run 0 is walk(seed=0, run=0)); without ``progress`` it shows the bar."""
    monkeypatch.setattr(study, "_run_dask", lambda *a, **k: pytest.fail("workers=0 must run serially"))
    res = run_study(TINY, runs=1, workers=0)
    err = capsys.readouterr().err
    assert res.seed == 0 and res.summary()["seed"] == 0
    assert res.rows == [walk(TINY, seed=0, run=0).record()]
    assert re.search(r"(^|\r)study: 100%.*\| 1/1 \[", err), err


def test_outcomes_list_the_three_standard_ones_first_then_the_others():
    """``outcomes()`` counts rows by outcome: completed, diverged, target_not_reached always (0 if absent), then others in order of appearance."""
    rows = [{"outcome": "detached", "axis": "normal"}, {"outcome": "completed", "axis": "tangential"},
            {"outcome": "completed", "axis": "x"}, {"outcome": "zzz", "axis": "y"}, {"outcome": "detached", "axis": "z"}]
    res = StudyResult(config=TINY, seed=9, rows=rows, wall_s=1.5, computed=1)
    counts = res.outcomes()
    assert counts == {"completed": 2, "diverged": 0, "target_not_reached": 0, "detached": 2, "zzz": 1}
    assert list(counts) == ["completed", "diverged", "target_not_reached", "detached", "zzz"]
    nothing = StudyResult(config=TINY, seed=9, rows=[], wall_s=0.0, computed=0).outcomes()
    assert nothing == {"completed": 0, "diverged": 0, "target_not_reached": 0}
    assert list(nothing) == ["completed", "diverged", "target_not_reached"]
    all_three = [{"outcome": o} for o in ("target_not_reached", "diverged", "completed", "diverged")]
    counts = StudyResult(config=TINY, seed=0, rows=all_three, wall_s=0.0, computed=0).outcomes()
    assert counts == {"completed": 1, "diverged": 2, "target_not_reached": 1}
    assert list(counts) == ["completed", "diverged", "target_not_reached"]


def test_summary_of_a_hand_made_result():
    """``summary()``: every key and value of a hand-made result, in order; the axis of the first row; none without rows."""
    rows = [{"outcome": "completed", "axis": "normal"}, {"outcome": "diverged", "axis": "tangential"}]
    res = StudyResult(config=TINY, seed=9, rows=rows, wall_s=1.5, computed=1)
    summary = res.summary()
    assert list(summary) == ["runs", "outcomes", "seed", "axis", "wall_s", "computed_this_call", "study_key", "settings"]
    assert summary == {
        "runs": 2, "outcomes": {"completed": 1, "diverged": 1, "target_not_reached": 0}, "seed": 9, "axis": "normal",
        "wall_s": 1.5, "computed_this_call": 1, "study_key": _documented_key(TINY, 9), "settings": to_dict(TINY)}
    empty = StudyResult(config=TINY.replace(stride=0.05), seed=2, rows=[], wall_s=0.25, computed=0).summary()
    assert empty == {
        "runs": 0, "outcomes": {"completed": 0, "diverged": 0, "target_not_reached": 0}, "seed": 2, "axis": None,
        "wall_s": 0.25, "computed_this_call": 0, "study_key": _documented_key(TINY.replace(stride=0.05), 2),
        "settings": to_dict(TINY.replace(stride=0.05))}


def test_write_table_header_rows_and_atomic_replace(tmp_path):
    """The CSV has the first row's keys, in order, as its header and one line per row; it replaces an older file;
    no rows write nothing; no temporary file is left."""
    path = tmp_path / "runs.csv"
    rows = [{"b": 1, "a": 0.5, "c": None}, {"a": 2.25, "c": "x", "b": -3}]
    write_table(rows, path)
    assert path.read_bytes() == b"b,a,c\r\n1,0.5,\r\n-3,2.25,x\r\n"
    write_table([{"z": "only"}], path)
    assert path.read_bytes() == b"z\r\nonly\r\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs.csv"]
    empty = tmp_path / "empty.csv"
    write_table([], empty)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs.csv"]


def test_run_one_is_the_walk_record():
    """``run_one(config, seed, run)`` is ``walk(config, seed=seed, run=run).record()`` of that very run."""
    row = run_one(TINY, 3, 1)
    assert row == walk(TINY, seed=3, run=1).record()
    assert row["run"] == 1 and row["seed"] == 3
    assert row != walk(TINY, seed=3, run=0).record()  # the test tells runs apart


class _FakeCluster:
    """Stands in for ``dask.distributed.LocalCluster``: records its settings and whether it was closed."""

    made: list = []

    def __init__(self, **kwargs):
        import dask

        self.kwargs = kwargs
        self.environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))  # what its workers get
        self.closed = False
        self.scheduler_address = f"tcp://fake-{len(_FakeCluster.made)}:8786"
        _FakeCluster.made.append(self)

    def close(self):
        self.closed = True


class _FakeFuture:
    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value


class _FakeClient:
    """Stands in for ``dask.distributed.Client``: runs each submitted call at once, records it and its options."""

    made: list = []

    def __init__(self, address):
        self.address = address
        self.submitted = []
        self.closed = False
        _FakeClient.made.append(self)

    def submit(self, fn, *args, key=None, pure=True):
        self.submitted.append((fn, args, key, pure))
        return _FakeFuture(fn(*args))

    def close(self):
        self.closed = True


def _fake_row(config, seed, run):
    """A cheap row that shows which arguments a run got."""
    return {"run": run, "seed": seed, "axis": config.control.axis, "outcome": "completed"}


@pytest.fixture
def fake_dask(monkeypatch):
    """Dask's cluster, client and ``as_completed`` replaced by recorders; runs finish in reverse order of submission."""
    import dask.distributed

    _FakeCluster.made, _FakeClient.made = [], []
    monkeypatch.setattr(dask.distributed, "LocalCluster", _FakeCluster)
    monkeypatch.setattr(dask.distributed, "Client", _FakeClient)
    monkeypatch.setattr(dask.distributed, "as_completed", lambda futures: list(futures)[::-1])
    monkeypatch.setattr(study, "run_one", _fake_row)
    monkeypatch.setattr(study.os, "cpu_count", lambda: 5)
    return _FakeCluster.made, _FakeClient.made


@pytest.mark.parametrize("workers", [0, 2])
def test_a_runs_own_error_stops_the_study_once_the_other_runs_are_kept(tmp_path, fake_dask, monkeypatch, workers):
    """A ConfigError raised by runs 1 and 3 (in a worker it comes back as a value): the other runs finish and are
    kept on disk, each once, and then the study raises the first refusal, saying how many there were; serial
    and on the cluster alike."""
    def row_or_refuse(config, seed, run):
        if run in (1, 3):
            raise ConfigError(f"simulation.dt: refused at run {run}")
        return _fake_row(config, seed, run)

    monkeypatch.setattr(study, "run_one", row_or_refuse)
    seen = []
    out = tmp_path / "s"
    with pytest.raises(ConfigError, match=r"^simulation\.dt: refused at run 1 \(run 1: 2 of the 4 runs refused; "
                                          rf"the other 2 finished, kept in {out}\)$"):
        run_study(TINY, runs=4, seed=2, out=out, workers=workers, progress=False,
                  on_result=lambda i, r: seen.append(i))
    assert sorted(seen) == [0, 2] and len(seen) == 2
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["run_0000.json", "run_0002.json"]
    assert not (out / "runs.csv").exists()  # the study is not whole: no table
    if workers:
        assert _FakeClient.made[0].closed and _FakeCluster.made[0].closed
    # run again with the runs fixed: the two kept are loaded, the two refused computed
    monkeypatch.setattr(study, "run_one", _fake_row)
    res = run_study(TINY, runs=4, seed=2, out=out, workers=workers, progress=False)
    assert res.computed == 2 and res.rows == [_fake_row(TINY, 2, i) for i in range(4)]


@pytest.mark.parametrize("workers, n", [(None, 5), (1, 1), (3, 3)])
def test_dask_path_starts_a_local_cluster_of_single_threaded_processes(tmp_path, fake_dask, workers, n):
    """``workers=N`` (default: the CPU count) starts a LocalCluster of N single-threaded worker processes.

    Every missing run is submitted once as ``_run_in_worker(config, seed, i)``
    (``run_one``, its own errors returned as values) under
    the key ``walk-<study key>-<i>``, not pure; rows come back in run order
    although they finish in reverse; the callback sees them as they finish;
    client and cluster are closed.
    """
    clusters, clients = fake_dask
    seen = []
    res = run_study(TINY, runs=3, seed=2, out=tmp_path / "s", workers=workers, progress=False,
                    on_result=lambda i, r: seen.append(i))
    key = _documented_key(TINY, 2)
    assert len(clusters) == 1 and len(clients) == 1
    assert clusters[0].kwargs == {"n_workers": n, "threads_per_worker": 1, "processes": True,
                                  "dashboard_address": ":0", "silence_logs": 40}
    assert clients[0].address is clusters[0]
    assert clients[0].submitted == [(study._run_in_worker, (TINY, 2, i), f"walk-{key}-{i}", False) for i in range(3)]
    assert all(pure is False for *_, pure in clients[0].submitted)
    assert seen == [2, 1, 0]
    assert res.rows == [_fake_row(TINY, 2, i) for i in range(3)] and res.computed == 3
    assert clients[0].closed and clusters[0].closed
    for i in range(3):
        rec = json.loads((tmp_path / "s" / "runs" / f"run_{i:04d}.json").read_text(encoding="utf-8"))
        assert rec == {"study_key": key, "run": i, "row": _fake_row(TINY, 2, i)}


def test_dask_path_without_a_cpu_count_uses_one_worker(fake_dask, monkeypatch):
    """When the CPU count is unknown (None) the cluster gets one worker."""
    clusters, _ = fake_dask
    monkeypatch.setattr(study.os, "cpu_count", lambda: None)
    run_study(TINY, runs=1, progress=False)
    assert clusters[0].kwargs["n_workers"] == 1


def test_dask_path_submits_only_the_missing_runs(tmp_path, fake_dask):
    """Resuming through Dask submits exactly the runs not on disk."""
    _, clients = fake_dask
    out = tmp_path / "s"
    run_study(TINY, runs=3, seed=1, out=out, workers=2, progress=False)
    (out / "runs" / "run_0001.json").unlink()
    res = run_study(TINY, runs=3, seed=1, out=out, workers=2, progress=False)
    assert [args[2] for _, args, _, _ in clients[1].submitted] == [1]
    assert res.computed == 1 and res.rows == [_fake_row(TINY, 1, i) for i in range(3)]


def test_scheduler_address_overrides_workers(fake_dask):
    """With ``scheduler`` the client connects to that address (even with ``workers=0``); no cluster is started."""
    clusters, clients = fake_dask
    res = run_study(TINY, runs=2, seed=5, workers=0, scheduler="tcp://127.0.0.1:8786", progress=False)
    assert clusters == []
    assert len(clients) == 1 and clients[0].address == "tcp://127.0.0.1:8786" and clients[0].closed
    assert [args for _, args, _, _ in clients[0].submitted] == [(TINY, 5, 0), (TINY, 5, 1)]
    assert res.rows == [_fake_row(TINY, 5, i) for i in range(2)]


def test_dask_client_and_cluster_are_closed_when_a_run_fails(fake_dask, monkeypatch):
    """A run that raises ends the study with its exception, and the client and the cluster are still closed."""
    clusters, clients = fake_dask

    def failing(config, seed, run):
        raise Stop

    monkeypatch.setattr(study, "run_one", failing)
    with pytest.raises(Stop):
        run_study(TINY, runs=2, workers=1, progress=False)
    assert clients[0].closed and clusters[0].closed


def test_one_worker_local_cluster_gives_the_serial_rows(tmp_path):
    """A real in-process LocalCluster with one worker gives exactly the rows of the serial study (two tiny runs)."""
    serial = [walk(TINY, seed=8, run=i).record() for i in range(2)]
    res = run_study(TINY, runs=2, seed=8, out=tmp_path / "d", workers=1, progress=False)
    assert res.rows == serial and res.computed == 2


@pytest.mark.parametrize("config, message", [
    ("quadruped", "robot 'quadruped-hubrobo' has 4 grippers; the spatial walk steps with two"),
    ("unknown", "no-such-robot"),
    ("posture", "joints_deg: expected 6 angles"),
])
def test_a_robot_the_walk_cannot_take_is_refused_before_anything_is_written(tmp_path, monkeypatch, config,
                                                                              message):
    """A study of a robot its walk refuses (a crawler, an unknown name, a posture of the wrong size) fails with that walk's own message before
    the study starts: no run, no ``study.json``, no folder."""
    from reactionless.spatial_walk import SpatialWalkConfig

    _no_runs(monkeypatch)
    cfg = {"quadruped": lambda: SpatialWalkConfig(robot="quadruped-hubrobo", cycles=1),
           "unknown": lambda: WalkConfig(robot="no-such-robot"),
           "posture": lambda: WalkConfig(joints_deg=[1.0, 2.0])}[config]()
    out = tmp_path / "s"
    with pytest.raises(ConfigError, match=re.escape(message)):
        run_study(cfg, runs=2, out=out, workers=0, progress=False)
    assert not out.exists()


def test_studies_share_one_local_cluster_that_is_closed_at_the_end(fake_dask):
    """``shared_cluster`` (what ``reactionless paper`` runs its two studies on) starts one LocalCluster, as
    ``workers`` asks, hands its address to every study, which then starts none of its own, and closes it at the
    end, also when a study fails."""
    clusters, clients = fake_dask
    with study.shared_cluster(3) as address:
        assert len(clusters) == 1 and clusters[0].kwargs["n_workers"] == 3 and not clusters[0].closed
        assert address == clusters[0].scheduler_address
        for seed in (1, 2):
            res = run_study(TINY, runs=2, seed=seed, workers=3, scheduler=address, progress=False)
            assert res.rows == [_fake_row(TINY, seed, i) for i in range(2)]
    assert len(clusters) == 1 and clusters[0].closed
    assert [c.address for c in clients] == [address, address] and all(c.closed for c in clients)

    with pytest.raises(Stop):
        with study.shared_cluster() as address:
            raise Stop
    assert len(clusters) == 2 and clusters[1].closed and clusters[1].kwargs["n_workers"] == 5


@pytest.mark.parametrize("workers, scheduler", [(0, None), (2, "tcp://10.0.0.1:8786"), (0, "tcp://10.0.0.1:8786")])
def test_a_shared_cluster_is_not_started_for_serial_studies_or_an_existing_scheduler(fake_dask, workers, scheduler):
    """Serial studies (``workers=0``) share no cluster (None: each runs in this process); an existing scheduler is
    shared as it is."""
    clusters, _ = fake_dask
    with study.shared_cluster(workers, scheduler) as address:
        assert address == scheduler
    assert clusters == []


@pytest.mark.parametrize("workers", [-1, 1.5])
def test_a_shared_cluster_refuses_a_bad_worker_count_before_starting(fake_dask, workers):
    """A bad ``workers`` is refused with the studies' own message, before any cluster starts."""
    clusters, _ = fake_dask
    with pytest.raises(ConfigError, match=r"^workers: must be a whole number >= 0, got "):
        with study.shared_cluster(workers):
            pass
    assert clusters == []


def test_local_cluster_workers_get_our_malloc_settings_and_one_blas_thread(fake_dask):
    """The workers start with ``_memory.WORKER_ENVIRONMENT`` in place of Dask's ``MALLOC_TRIM_THRESHOLD_=65536``
    (which slows a walk by about a fifth), with the rest of Dask's worker environment (one BLAS thread each);
    Dask's own setting is left as it was."""
    import dask

    from reactionless._memory import WORKER_ENVIRONMENT

    clusters, _ = fake_dask
    before = dict(dask.config.get("distributed.nanny.pre-spawn-environ"))
    assert before.get("MALLOC_TRIM_THRESHOLD_") not in (None, WORKER_ENVIRONMENT["MALLOC_TRIM_THRESHOLD_"])
    run_study(TINY, runs=1, workers=1, progress=False)
    env = clusters[0].environ
    assert {k: env[k] for k in WORKER_ENVIRONMENT} == WORKER_ENVIRONMENT
    assert {k: v for k, v in env.items() if k not in WORKER_ENVIRONMENT} == \
        {k: v for k, v in before.items() if k not in WORKER_ENVIRONMENT}
    assert env.get("OPENBLAS_NUM_THREADS") in (1, "1")
    assert dict(dask.config.get("distributed.nanny.pre-spawn-environ")) == before


def test_a_real_local_clusters_worker_runs_with_our_malloc_settings():
    """In a real worker process (one, started by ``_local_cluster``) glibc's variables are ours, and one BLAS
    thread; this process's environment is not changed."""
    from dask.distributed import Client

    from reactionless._memory import WORKER_ENVIRONMENT

    names = (*WORKER_ENVIRONMENT, "OPENBLAS_NUM_THREADS")
    ours = {k: os.environ.get(k) for k in names}
    cluster = study._local_cluster(1)
    try:
        with Client(cluster) as client:
            env = client.submit(lambda: {k: os.environ.get(k) for k in names}, pure=False).result()
    finally:
        cluster.close()
    assert env == WORKER_ENVIRONMENT | {"OPENBLAS_NUM_THREADS": "1"}
    assert {k: os.environ.get(k) for k in names} == ours
