"""The speed study (:mod:`reactionless.speed`, ``reactionless speed``): a study per law and swing time.

Checked against the studies' own per-run files (recounted here, not through the module), the shortest time
recomputed from worked rows, the resume (nothing recomputed), the figure, and bad input refused by name.
"""

from __future__ import annotations

import csv
import json

import pytest

from conftest import count_computed_runs, run_cli
from reactionless.errors import ConfigError
from reactionless.gait import WalkConfig
from reactionless.config import from_mapping
from reactionless.speed import run_speed_study, shortest_times


def _config():
    """One cycle of planar-6dof's walk with the issue's gripper (spring grip, 15 mN / 20 mN)."""
    return from_mapping(WalkConfig, {"cycles": 1, "grip": {"tangential_limit": 0.015, "pull_out_limit": 0.02}},
                        "test")


def test_shortest_times_from_worked_rows():
    rows = [{"law": "qp", "swing_time_s": 8.0, "completed": 50}, {"law": "qp", "swing_time_s": 4.0, "completed": 49},
            {"law": "qp", "swing_time_s": 3.0, "completed": 20}, {"law": "no-rns", "swing_time_s": 8.0, "completed": 0},
            {"law": "dls", "swing_time_s": 6.0, "completed": 49}, {"law": "dls", "swing_time_s": 4.0, "completed": 48}]
    assert shortest_times(rows, 49) == {"qp": 4.0, "no-rns": None, "dls": 6.0}


def test_speed_study_counts_every_runs_file_and_resumes(tmp_path, monkeypatch):
    out = tmp_path / "speed"
    res = run_speed_study(_config(), law_names=["qp", "no-rns"], swing_times=[8.0, 4.0], runs=2, seed=0, target=2,
                          out=out, workers=0, progress=False)
    assert [(r["law"], r["swing_time_s"]) for r in res["rows"]] == [("qp", 8.0), ("qp", 4.0), ("no-rns", 8.0),
                                                                     ("no-rns", 4.0)]
    for r in res["rows"]:  # recount from the study's own files
        files = sorted((out / f"{r['law']}-{r['swing_time_s']:g}s" / "runs").glob("run_*.json"))
        assert len(files) == 2
        outcomes = [json.loads(f.read_text())["row"]["outcome"] for f in files]
        assert r["completed"] == outcomes.count("completed") and r["detached"] == outcomes.count("detached")
        assert r["completion_rate"] == r["completed"] / 2
        cfg = json.loads((out / f"{r['law']}-{r['swing_time_s']:g}s" / "summary.json").read_text())["settings"]
        assert cfg["step_time"] == r["swing_time_s"] and cfg["control"]["controller"] == r["law"]
    by = {(r["law"], r["swing_time_s"]): r for r in res["rows"]}
    assert by[("qp", 8.0)]["completed"] == 2  # the limits hold on one cycle at the default 8 s swing
    assert by[("no-rns", 8.0)]["completed"] + by[("no-rns", 8.0)]["detached"] == 2
    assert res["shortest_swing_time_s"] == shortest_times(res["rows"], 2)
    with open(out / "speed.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 4
    assert (out / "speed.png").stat().st_size > 0
    computed = count_computed_runs(monkeypatch)
    again = run_speed_study(_config(), law_names=["qp", "no-rns"], swing_times=[8.0, 4.0], runs=2, seed=0, target=2,
                            out=out, workers=0, progress=False, figure=False)
    assert computed == [] and again["rows"] == res["rows"]


@pytest.mark.parametrize("kw,message", [
    ({"law_names": []}, "at least one law"), ({"law_names": ["pid"]}, "unknown controller 'pid'"),
    ({"swing_times": []}, "at least one swing time"), ({"swing_times": [0.0]}, "swing time must be"),
    ({"target": 3}, "between 1 and the runs"),
])
def test_speed_study_refuses_bad_input(tmp_path, kw, message):
    args = {"law_names": ["qp"], "swing_times": [8.0], "runs": 2, "target": 1, "out": tmp_path, "workers": 0}
    with pytest.raises(ConfigError, match=message):
        run_speed_study(_config(), **(args | kw))
    assert not list(tmp_path.iterdir())  # refused before anything is written


def test_speed_cli_refuses_bad_flags(tmp_path):
    for flags, message in ((["--laws", "qp,pid"], "--laws"), (["--swing-times", "8,-1"], "--swing-times"),
                           (["--controller", "qp"], "--controller"), (["--runs", "2", "--target", "5"], "--target")):
        r = run_cli("speed", *flags, "--out", str(tmp_path / "s"))
        assert r.returncode != 0 and message in r.stderr and "Traceback" not in r.stderr, (flags, r.stderr)


def test_speed_study_of_a_spatial_robot_holds_the_round_limits(tmp_path):
    """spatial-dual-arm, one 1-cycle walk per law at a 4 s swing with the issue's gripper: qp completes within
    margin x the round limits (its median peaks, from the spatial record, below 0.9 x 15 mN and 0.9 x 20 mN),
    the baseline detaches; the rows carry the spatial record's peaks."""
    from reactionless.spatial_walk import SpatialWalkConfig

    cfg = from_mapping(SpatialWalkConfig, {"cycles": 1, "settle_time": 1.0, "grip": {
        "model": "spring", "tangential_limit": 0.015, "pull_out_limit": 0.02}}, "test")
    res = run_speed_study(cfg, law_names=["qp", "no-rns"], swing_times=[4.0], runs=1, seed=0, target=1,
                          out=tmp_path / "speed", workers=0, progress=False, figure=False)
    by = {r["law"]: r for r in res["rows"]}
    assert by["qp"]["completed"] == 1 and by["no-rns"]["detached"] == 1
    assert 0.0 < by["qp"]["median_peak_spring_tangential"] <= 0.9 * 0.015 + 1e-9
    assert by["qp"]["median_peak_spring_normal"] <= 0.9 * 0.02 + 1e-9
    assert res["shortest_swing_time_s"] == {"qp": 4.0, "no-rns": None}
