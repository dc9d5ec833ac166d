"""``--log-every N``: the written time series keep every N-th sample; the summaries use every sample."""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow.parquet as pq
import pytest

from reactionless import cli
from reactionless.errors import ConfigError
from reactionless.gait import WalkConfig, walk
from reactionless.spatial_experiment import SpatialExperimentConfig, run_spatial_experiment
from reactionless.spatial_walk import SpatialWalkConfig, spatial_walk


def _csv(path):
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def test_experiment_log_every_decimates_the_csv_only(tmp_path, capsys):
    """The command line: rows 0, N, 2N, ... of the full log; summary.json (peaks, final errors) unchanged."""
    cfg = tmp_path / "short.toml"
    cfg.write_text("control_time = 0.5\nmeasure_time = 0.6\n")
    full, thin = tmp_path / "full", tmp_path / "thin"
    assert cli.main(["experiment", "--config", str(cfg), "--no-figures", "--out", str(full)]) == 0
    assert cli.main(["experiment", "--config", str(cfg), "--no-figures", "--out", str(thin), "--log-every", "7"]) == 0
    a, b = _csv(full / "timeseries.csv"), _csv(thin / "timeseries.csv")
    assert len(a) == 601 and len(b) == math.ceil(601 / 7)
    np.testing.assert_array_equal(b, a[::7])  # the first row kept, then every 7th
    assert (thin / "timeseries.csv").read_text().splitlines()[0] == (full / "timeseries.csv").read_text().splitlines()[0]
    assert json.loads((thin / "summary.json").read_text()) == json.loads((full / "summary.json").read_text())
    capsys.readouterr()


@pytest.fixture(scope="module")
def short_walk():
    return walk(WalkConfig(cycles=1, step_time=1.0, settle_time=0.5), seed=3)


@pytest.mark.parametrize("every", [1, 5, 10**9])
def test_walk_write_log_every(tmp_path, short_walk, every):
    """``N = 1`` writes every sample (the default); an N beyond the log keeps the first sample alone."""
    full, thin = tmp_path / "full", tmp_path / "thin"
    short_walk.write(full, figures=False, animation=False)
    short_walk.write(thin, figures=False, animation=False, log_every=every)
    a, b = _csv(full / "timeseries.csv"), _csv(thin / "timeseries.csv")
    assert len(a) == len(short_walk.series)
    assert len(b) == math.ceil(len(a) / every)
    np.testing.assert_array_equal(b, a[::every])
    assert json.loads((thin / "summary.json").read_text()) == json.loads((full / "summary.json").read_text())


@pytest.mark.parametrize("bad", [0, -1, 2.0, True, "3"])
def test_a_bad_log_every_is_refused_before_writing(tmp_path, short_walk, bad):
    with pytest.raises(ConfigError, match=r"^log_every: (expected a whole number|must be a whole number >= 1), got "):
        short_walk.write(tmp_path / "w", figures=False, animation=False, log_every=bad)
    assert not (tmp_path / "w").exists()


def test_spatial_results_decimate_their_parquet(tmp_path):
    exp = run_spatial_experiment(SpatialExperimentConfig(control_time=0.5, measure_time=0.6))
    exp.write(tmp_path / "e1", figures=False)
    exp.write(tmp_path / "e4", figures=False, csv=True, log_every=4)
    a, b = pq.read_table(tmp_path / "e1" / "timeseries.parquet"), pq.read_table(tmp_path / "e4" / "timeseries.parquet")
    assert a.num_rows == len(exp.series) and b.num_rows == math.ceil(a.num_rows / 4)
    assert b.to_pydict() == a.take(list(range(0, a.num_rows, 4))).to_pydict()
    assert len((tmp_path / "e4" / "timeseries.csv").read_text().splitlines()) == 1 + b.num_rows
    assert (json.loads((tmp_path / "e4" / "summary.json").read_text())
            == json.loads((tmp_path / "e1" / "summary.json").read_text()))

    w = spatial_walk(SpatialWalkConfig(cycles=1, step_time=1.0, settle_time=0.5), seed=1)
    w.write(tmp_path / "w1", figures=False, animation=False)
    w.write(tmp_path / "w9", figures=False, animation=False, log_every=9)
    a, b = pq.read_table(tmp_path / "w1" / "timeseries.parquet"), pq.read_table(tmp_path / "w9" / "timeseries.parquet")
    assert a.num_rows == sum(len(p.series) for p in w.phases) and b.num_rows == math.ceil(a.num_rows / 9)
    assert b.to_pydict() == a.take(list(range(0, a.num_rows, 9))).to_pydict()
    assert b.column("step").to_pylist()[0] == 0  # the first sample kept
    assert (json.loads((tmp_path / "w9" / "summary.json").read_text())
            == json.loads((tmp_path / "w1" / "summary.json").read_text()))


def test_paper_checks_log_every_before_writing(tmp_path):
    from reactionless.paper import run_paper

    with pytest.raises(ConfigError, match="log_every: must be a whole number >= 1, got 0"):
        run_paper(tmp_path / "p", log_every=0)
    assert not (tmp_path / "p").exists()


def test_the_help_says_the_summary_uses_every_sample(capsys):
    for command in ("walk", "experiment", "paper"):
        with pytest.raises(SystemExit):
            cli.main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "--log-every N" in text and "still use every sample" in text
