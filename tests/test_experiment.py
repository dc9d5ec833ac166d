"""The air-floating experiment end to end (paper section 4), and its command line.

Checks the issue's acceptance numbers on the full 18 s runs, on both engines
(``engine`` parametrised over ``reference`` and ``fast``): with reactionless
control the peak tangential (reactionless-axis) reaction is below 1e-3 of the
peak without it, and both runs end within 1 mm and 1 deg of the target; the
joint servo is the documented one (kv = 50, km = 10 1/s). A full run costs ~4 s
on the reference engine and ~0.2 s on the fast one, so both keep the paper's
horizon (a shorter swing is faster and lags more, 8.6 mm with 8 s of control,
so the bounds below would not carry over). Also the files the command writes
(fast engine), and that bad input gets one clear line and exit 2. The same full runs
compare the engines number for number (the compiled one against the reference).
"""

from __future__ import annotations

import csv
import json
import math
from functools import lru_cache

import numpy as np
import pytest
from planar_engines import needs_engine

from conftest import run_cli
from reactionless import dynamics as dyn
from reactionless.control import selection_matrix
from reactionless.errors import ConfigError
from reactionless.experiment import ExperimentConfig, load_experiment_config, run_experiment

ENGINES = ("reference", pytest.param("fast", marks=needs_engine))  # the general core's two loops
KV, KM = 50.0, 10.0  # the servo's documented gains [1/s] (docs/inferences.md, "Joint servo")


@lru_cache(maxsize=None)
def experiment_runs(engine: str) -> dict:
    """The paper's two runs (with and without reactionless control) on ``engine``."""
    cfg = ExperimentConfig().with_engine(engine)
    return {"rns": run_experiment(cfg), "no-rns": run_experiment(cfg.with_control(controller="no-rns"))}


@pytest.fixture(scope="module", params=ENGINES)
def runs(request):
    """Both runs on each engine."""
    out = experiment_runs(request.param)
    assert all(r.config.simulation.engine == request.param for r in out.values())
    return out


def test_reactionless_control_cancels_the_tangential_reaction(runs):
    """The peak tangential reaction with RNS is below 1e-3 of the baseline's; the normal one is not suppressed."""
    with_rns = runs["rns"].peak_reaction()["tangential"]
    without = runs["no-rns"].peak_reaction()["tangential"]
    assert without > 1e-3  # the baseline really pushes on the gripper (N)
    assert with_rns < 1e-3 * without
    # the other components are not suppressed: reactionless is about one axis only
    assert runs["rns"].peak_reaction()["normal"] > 100 * with_rns


@pytest.mark.parametrize("tag", ["rns", "no-rns"])
def test_both_runs_reach_the_target(runs, tag):
    """Each run completes within 1 mm and 1 deg of the target, having moved the commanded (8, 4) cm."""
    res = runs[tag]
    assert res.outcome.value == "completed"
    pos, ang = res.final_errors()
    assert pos < 1e-3
    assert ang < math.radians(1.0)
    # the tip actually moved the commanded offset
    moved = res.series.x_h[-1, :2] - res.series.x_h[0, :2]
    np.testing.assert_allclose(moved, [0.08, 0.04], atol=1e-3)


@needs_engine
@pytest.mark.parametrize("tag", ["rns", "no-rns"])
def test_fast_engine_equals_the_reference_one(tag):
    """Both laws' full runs: every logged time series of the compiled engine equals the reference's to 1e-9
    of its scale, the outcomes alike (test_fast.assert_series_equal)."""
    from test_fast import assert_series_equal

    ref, fst = experiment_runs("reference")[tag], experiment_runs("fast")[tag]
    assert fst.outcome == ref.outcome
    assert_series_equal(ref.series, fst.series)


def test_tip_follows_the_ellipse(runs):
    """The tip never lags the planned ellipse by 5 mm or more."""
    s = runs["rns"].series
    err = np.hypot(*(s.x_h[:, :2] - s.x_d[:, :2]).T)
    # K = 2 1/s on a ~5.6 mm/s path: a lag of a few mm at most, never more
    assert np.max(err) < 5e-3


@pytest.mark.parametrize("tag", ["rns", "no-rns"])
def test_joint_servo_is_the_documented_one(runs, tag):
    """Over each 1 ms step the joints accelerate at ``kv (phid_d - phid)``; the RNS residual is ``km |S H_sm phid|``.

    The servo's velocity loop asks ``phidd = kv (phid_d - phid)``; with RNS the
    projection keeps its part in the null space of ``h = S H_sm`` (one row:
    ``R = I - h h^T / |h|^2``) and adds a part along ``h`` only, and the
    reaction along the axis is then ``-km h phid``. The computed torque realises
    the acceleration and holds it over the step, so the finite difference of the
    logged rates, ``(phid_{k+1} - phid_k) / dt``, projected by ``R``, is
    ``kv R (phid_d - phid)`` to ~1e-4 of its peak (the plant's drift within a
    step); kv off by 1 % would leave 1e-2. Every 20th sample.
    """
    res = runs[tag]
    s, chain = res.series, res.chain
    data = chain.create_data()
    S = selection_matrix("tangential", math.radians(res.config.support_tangent_deg))
    dt = res.config.simulation.dt
    ks = np.arange(0, len(s) - 1, 20)
    lhs, rhs, m = [], [], []
    for k in ks:
        h = (S @ dyn.compute_terms(chain, data, s.q[k], s.v[k]).H_sm)[0]
        R = np.eye(len(h)) - np.outer(h, h) / (h @ h) if tag == "rns" else np.eye(len(h))
        lhs.append(R @ (s.v[k + 1, 3:] - s.v[k, 3:]) / dt)
        rhs.append(KV * R @ (s.phid_d[k] - s.v[k, 3:]))
        m.append(h @ s.v[k, 3:])
    lhs, rhs = np.array(lhs), np.array(rhs)
    assert np.max(np.abs(rhs)) > 1e-2  # rad/s^2: the servo does work
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-3 * np.max(np.abs(rhs)))
    if tag == "rns":
        np.testing.assert_allclose(s.reaction_axis[ks], KM * np.abs(m), rtol=1e-6,
                                   atol=1e-12 * np.max(np.abs(s.reaction_rigid)))


def test_written_files(tmp_path):
    """summary.json, timeseries.csv (one finite row per sample) and the four figures are written (fast engine)."""
    runs = experiment_runs("fast")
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
    """A TOML file overrides fields and sections; unknown keys and bad values raise ConfigError naming them."""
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
        (["walk", "--axis", "sideways"], "unknown reactionless axis 'sideways'"),
        (["walk", "--robot", "spatial-dual-arm", "--axis", "sideways"], "unknown reactionless axis 'sideways'"),
    ],
)
def test_cli_bad_input_is_one_clear_line(args, needle, tmp_path):
    """Bad input exits 2 with a message naming the problem, no traceback, nothing written."""
    proc = _cli(*args, "--out", str(tmp_path / "o"), cwd=tmp_path) if args[0] == "experiment" and "--bogus-flag" not in args else _cli(*args, cwd=tmp_path)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert needle in proc.stderr
    assert not (tmp_path / "o").exists()  # nothing half-written


def test_cli_infeasible_trajectory(tmp_path):
    """A target no ellipse reaches exits 2 with exactly one line on stderr."""
    cfg = tmp_path / "bad.toml"
    cfg.write_text("target_offset = [0.0, 0.0]\n[trajectory]\neps0_deg = 0.0\nepsd_deg = 0.0\n")
    proc = _cli("experiment", "--config", str(cfg), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1


def test_unreachable_target_is_refused(tmp_path):
    """A target beyond the arm's reach raises SimulationError (API) and exits 2 (command line)."""
    from reactionless.errors import SimulationError

    with pytest.raises(SimulationError, match="out of reach"):
        run_experiment(ExperimentConfig(target_offset=(0.9, 0.0)))
    cfg = tmp_path / "far.toml"
    cfg.write_text("target_offset = [0.9, 0.0]\n")
    proc = _cli("experiment", "--config", str(cfg), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "out of reach" in proc.stderr and "Traceback" not in proc.stderr


def test_cli_success_path(tmp_path):
    """A short experiment from the command line exits 0 and writes a completed summary."""
    cfg = tmp_path / "short.toml"
    cfg.write_text("control_time = 1.0\nmeasure_time = 1.0\ntarget_offset = [0.005, 0.0025]\n")
    proc = _cli("experiment", "--no-figures", "--config", str(cfg), "--out", str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["outcome"] == "completed" and summary["config"]["control_time"] == 1.0
