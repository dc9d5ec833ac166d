"""The spatial experiment end to end (:mod:`reactionless.spatial_experiment`), short horizons.

Checked: reactionless control over the force components keeps their peak below
1e-3 of the baseline's (the issue's criterion, here on a 2 s swing); the tip
reaches its target; ``timeseries.parquet`` holds the logged numbers to the
last bit, with self-describing columns; the command line runs it and refuses
bad input with one line.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import run_cli, without_generation_notices
from reactionless.errors import ConfigError, SimulationError
from reactionless.spatial_experiment import SpatialExperimentConfig, run_spatial_experiment

SHORT = dict(control_time=2.0, measure_time=4.0, target_offset=(0.02, 0.01, 0.0))


@pytest.fixture(scope="module")
def runs():
    cfg = SpatialExperimentConfig(**SHORT)
    return run_spatial_experiment(cfg), run_spatial_experiment(cfg.with_control(controller="no-rns"))


def test_force_reaction_is_below_a_thousandth_of_the_baseline_and_the_tip_arrives(runs):
    rns, base = runs
    a, b = rns.summary(), base.summary()
    assert a["outcome"] == b["outcome"] == "completed"
    assert a["peak_reaction_axis"] < 1e-3 * b["peak_reaction_axis"]
    assert max(a["peak_reaction"][c] for c in ("t1", "t2", "n")) < 1e-3 * b["peak_reaction_axis"]
    for s in (a, b):
        assert s["final_tip_error_m"] < 1e-3 and s["final_rotation_error_deg"] < 1.0
    assert a["engine"] == "fast" and a["axis"] == "force"


def test_parquet_holds_the_log_to_the_last_bit(runs, tmp_path):
    import pyarrow.parquet as pq

    rns, _ = runs
    rns.write(tmp_path, figures=False, csv=True)
    table = pq.read_table(tmp_path / "timeseries.parquet")
    s = rns.series
    assert table.num_rows == len(s)
    names = rns.tree.joint_names
    np.testing.assert_array_equal(table.column(f"phi_{names[3]}").to_numpy(), s.phi[:, 3])
    np.testing.assert_array_equal(table.column("reaction_world_fz").to_numpy(), s.reaction_world[:, 2])
    np.testing.assert_array_equal(table.column("tau_" + names[-1]).to_numpy(), s.tau[:, -1])
    for col in ("support_x", "support_qw", "support_vx", "tip_qx", "desired_z", "reaction_n", "reaction_mn", "u", "w"):
        assert col in table.column_names
    q = np.column_stack([table.column(f"tip_{c}").to_numpy() for c in ("qx", "qy", "qz", "qw")])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert table.schema.metadata[b"robot"] == b"spatial-dual-arm"
    header = (tmp_path / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header == table.column_names
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["samples"] == len(s) and summary["robot_description"]["name"] == "spatial-dual-arm"


def test_bad_spatial_settings_name_the_field():
    with pytest.raises(ConfigError, match="control.gains: the pose task has 6 rows"):
        SpatialExperimentConfig().with_control(gains=(2.0, 2.0, 2.0))
    with pytest.raises(ConfigError, match="grip.model"):
        from reactionless.config import GripConfig

        SpatialExperimentConfig(grip=GripConfig(model="spring"))
    with pytest.raises(SimulationError, match="out of reach"):
        run_spatial_experiment(SpatialExperimentConfig(target_offset=(2.0, 0.0, 0.0)))
    with pytest.raises(ConfigError, match="is planar"):
        run_spatial_experiment(SpatialExperimentConfig(robot="planar-6dof"))
    with pytest.raises(ConfigError, match="unknown reactionless axis 'sideways'"):
        run_spatial_experiment(SpatialExperimentConfig(**SHORT).with_control(axis="sideways"))


def test_cli_runs_the_spatial_experiment_and_writes_figures(tmp_path):
    config = tmp_path / "short.toml"
    config.write_text("control_time = 1.0\nmeasure_time = 1.0\ntarget_offset = [0.01, 0.0, 0.0]\n"
                      "target_turn_deg = 5.0\n")
    proc = run_cli("experiment", "--robot", "spatial-dual-arm", "--config", str(config), "--axis", "t1,t2",
                   "--out", str(tmp_path / "out"))
    assert proc.returncode == 0, proc.stderr
    assert "along the axis" in proc.stdout
    # nothing at exit either (a compiled result kept alive made nanobind report a leak); a first use of the robot's
    # generated dynamics says so, as it should
    assert without_generation_notices(proc.stderr) == ""
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["axis"] == "t1,t2" and summary["outcome"] == "completed"
    for png in ("motion_3d.png", "reactions.png", "manipulability.png"):
        assert (tmp_path / "out" / png).stat().st_size > 10_000
    bad = run_cli("experiment", "--robot", "spatial-dual-arm", "--config", str(config), "--axis", "up",
                  "--out", str(tmp_path / "bad"), "--no-figures")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "'up'" in bad.stderr
