"""The air-floating experiment end to end (paper section 4), and its command line.

Checks the issue's acceptance numbers on the full 18 s runs: with reactionless
control the peak tangential (reactionless-axis) reaction is below 1e-3 of the
peak without it, and both runs end within 1 mm and 1 deg of the target. Also the
files the command writes, and that bad input gets one clear line and exit 2.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from conftest import run_cli
from reactionless.errors import ConfigError
from reactionless.experiment import ExperimentConfig, load_experiment_config, run_experiment


@pytest.fixture(scope="module")
def runs():
    return {
        "rns": run_experiment(ExperimentConfig()),
        "no-rns": run_experiment(ExperimentConfig().with_control(controller="no-rns")),
    }


def test_reactionless_control_cancels_the_tangential_reaction(runs):
    with_rns = runs["rns"].peak_reaction()["tangential"]
    without = runs["no-rns"].peak_reaction()["tangential"]
    assert without > 1e-3  # the baseline really pushes on the gripper (N)
    assert with_rns < 1e-3 * without
    # the other components are not suppressed: reactionless is about one axis only
    assert runs["rns"].peak_reaction()["normal"] > 100 * with_rns


@pytest.mark.parametrize("tag", ["rns", "no-rns"])
def test_both_runs_reach_the_target(runs, tag):
    res = runs[tag]
    assert res.outcome.value == "completed"
    pos, ang = res.final_errors()
    assert pos < 1e-3
    assert ang < math.radians(1.0)
    # the tip actually moved the commanded offset
    moved = res.series.x_h[-1, :2] - res.series.x_h[0, :2]
    np.testing.assert_allclose(moved, [0.08, 0.04], atol=1e-3)


def test_tip_follows_the_ellipse(runs):
    s = runs["rns"].series
    err = np.hypot(*(s.x_h[:, :2] - s.x_d[:, :2]).T)
    # K = 2 1/s on a ~5.6 mm/s path: a lag of a few mm at most, never more
    assert np.max(err) < 5e-3


def test_written_files(runs, tmp_path):
    out = runs["rns"].write(tmp_path / "exp")
    summary = json.loads((out / "summary.json").read_text())
    for key in ("reactionless", "outcome", "peak_reaction", "final_tip_error_m", "final_posture_error_rad", "config",
                "robot", "trajectory"):
        assert key in summary
    assert summary["reactionless"] is True
    assert set(summary["peak_reaction"]) == {"tangential", "normal", "moment"}
    assert summary["config"]["simulation"]["dt"] == pytest.approx(1e-3)
    assert summary["config"]["control"]["gains"] == [2.0, 2.0, 2.0]
    with (out / "timeseries.csv").open() as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = [list(map(float, r)) for r in reader]
    for col in ("t", "xs_x", "phi_1", "phid_4", "tau_1", "reaction_tangential", "tip_x", "des_gamma", "u", "v", "w"):
        assert col in header
    arr = np.array(rows)
    assert arr.shape == (len(runs["rns"].series), len(header))
    assert np.all(np.isfinite(arr))
    for name in ("motion_sequence.png", "reactions.png", "tip_path.png", "posture.png"):
        assert (out / name).stat().st_size > 10_000


def test_config_file_overrides(tmp_path):
    cfg_file = tmp_path / "c.toml"
    cfg_file.write_text('control_time = 4.0\nmeasure_time = 5.0\n[control]\naxis = "normal"\ngains = [3, 3, 3]\n')
    cfg = load_experiment_config(cfg_file)
    assert cfg.control_time == 4.0 and cfg.control.axis == "normal" and cfg.control.gains == (3.0, 3.0, 3.0)
    cfg_file.write_text("[control]\ngainz = [3, 3, 3]\n")
    with pytest.raises(ConfigError, match="control.*gainz"):
        load_experiment_config(cfg_file)
    cfg_file.write_text("[simulation]\ndt = -1\n")
    with pytest.raises(ConfigError, match="simulation.dt"):
        load_experiment_config(cfg_file)
    cfg_file.write_text("measure_time = 1.0\n")
    with pytest.raises(ConfigError, match="measure_time"):
        load_experiment_config(cfg_file)


def _cli(*args, cwd=None):
    return run_cli(*args, cwd=cwd)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["experiment", "--config", "/nonexistent/x.toml"], "not found"),
        (["experiment", "--robot", "/nonexistent/robot.toml"], "robot"),
        (["experiment", "--bogus-flag"], "unrecognized"),
        (["walk", "--axis", "sideways"], "invalid choice"),
    ],
)
def test_cli_bad_input_is_one_clear_line(args, needle, tmp_path):
    proc = _cli(*args, "--out", str(tmp_path / "o"), cwd=tmp_path) if args[0] == "experiment" and "--bogus-flag" not in args else _cli(*args, cwd=tmp_path)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert needle in proc.stderr
    assert not (tmp_path / "o").exists()  # nothing half-written


def test_cli_infeasible_trajectory(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("target_offset = [0.0, 0.0]\n[trajectory]\neps0_deg = 0.0\nepsd_deg = 0.0\n")
    proc = _cli("experiment", "--config", str(cfg), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1


def test_unreachable_target_is_refused(tmp_path):
    from reactionless.errors import SimulationError

    with pytest.raises(SimulationError, match="out of reach"):
        run_experiment(ExperimentConfig(target_offset=(0.9, 0.0)))
    cfg = tmp_path / "far.toml"
    cfg.write_text("target_offset = [0.9, 0.0]\n")
    proc = _cli("experiment", "--config", str(cfg), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "out of reach" in proc.stderr and "Traceback" not in proc.stderr


def test_cli_success_path(tmp_path):
    cfg = tmp_path / "short.toml"
    cfg.write_text("control_time = 1.0\nmeasure_time = 1.0\ntarget_offset = [0.005, 0.0025]\n")
    proc = _cli("experiment", "--no-figures", "--config", str(cfg), "--out", str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["outcome"] == "completed" and summary["config"]["control_time"] == 1.0
