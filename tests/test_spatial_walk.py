"""The spatial walk over 3-D terrain (:mod:`reactionless.spatial_walk`) and its Monte Carlo study, short.

Checked: the second gripper is put on the terrain along its inward normal (to
the tolerance, within the joint limits); a one-cycle walk on the fast engine
completes on a terrain where it can, each step ending on its target, re-rooted
at the gripper that arrived, with the reaction along the normal axis far below
the baseline's; the same walk on the Python loop gives the same record (the
engines agree); determinism; a study through the Dask machinery resumes
without recomputing; the command line walks and reports.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest

from conftest import count_computed_runs, run_cli
from reactionless.gait import terrain_rng
from reactionless.model import load_tree
from reactionless.model import rooted as R
from reactionless.model.terrain import generate_terrain_3d
from reactionless.spatial_walk import SpatialWalkConfig, place_second_gripper, spatial_walk

SHORT = SpatialWalkConfig(cycles=1, step_time=4.0, settle_time=1.0)
SEED = 1  # a terrain the dual arm walks (seeds 1, 6, 7 of the 8 first; the others hit the elbow's limit)


def test_second_gripper_is_put_on_the_terrain():
    tree = load_tree("spatial-dual-arm")
    terrain = generate_terrain_3d(SHORT.terrain, terrain_rng(SEED))
    p0 = terrain.point(0.0, 0.0)
    origin = pin.SE3(pin.utils.rotate("x", math.pi), p0)
    phi = place_second_gripper(tree, "a", "b", origin, terrain)
    rm = R.build_rooted(tree, "a", origin=origin)
    data = rm.create_data()
    before = R.frame_pose(rm, data, np.concatenate([np.zeros(6), tree.initial_joints]), "b").translation
    pose = R.frame_pose(rm, data, np.concatenate([np.zeros(6), phi]), "b")
    x, y, z = pose.translation
    assert np.linalg.norm(pose.translation - terrain.point(*terrain.grip_point(*before[:2]))) < 1e-4  # on a facet
    approach = pose.rotation[:, 2]  # out of the gripper: along the inward normal
    assert math.degrees(math.acos(np.clip(-approach @ terrain.normal(x, y), -1, 1))) < 0.1
    lim = tree.joint_limits()
    assert np.all(phi >= lim[:, 0]) and np.all(phi <= lim[:, 1])


@pytest.fixture(scope="module")
def walk_fast():
    return spatial_walk(SHORT, seed=SEED)


def test_one_cycle_completes_on_its_targets_with_a_small_normal_reaction(walk_fast):
    rec = walk_fast.record()
    assert rec["outcome"] == "completed" and rec["steps_completed"] == 2 and rec["engine"] == "fast"
    assert [s["support"] for s in walk_fast.steps] == ["a", "b"]  # re-rooted at the gripper that arrived
    for step in walk_fast.steps:
        assert step["final_tip_error_m"] < 1e-3 and step["final_rotation_error_deg"] < 1.0
    base = spatial_walk(SHORT.with_control(controller="no-rns"), seed=SEED).record()
    assert rec["peak_reaction_axis"] < 1e-2 * base["peak_reaction_axis"]
    # the second step starts where the first left the robot: time runs on
    assert walk_fast.phases[1].series.t[0] > walk_fast.phases[0].series.t[-1]


def test_python_loop_gives_the_same_walk():
    """One cycle with 2 s swings (both steps, the swap between them) on both loops: the same record, the same
    last posture (half the swing time of SHORT: the reference loop took 30 s on SHORT)."""
    cfg = SpatialWalkConfig(cycles=1, step_time=2.0, settle_time=0.5)
    fast, ref = spatial_walk(cfg, seed=SEED), spatial_walk(cfg.with_engine("reference"), seed=SEED)
    a, b = fast.record(), ref.record()
    assert (a["engine"], b["engine"]) == ("fast", "reference") and a["outcome"] == b["outcome"]
    assert a["steps_completed"] == 2
    assert b["peak_reaction_axis"] == pytest.approx(a["peak_reaction_axis"], rel=1e-6)
    np.testing.assert_allclose(ref.phases[-1].series.phi[-1], fast.phases[-1].series.phi[-1], atol=1e-9)


def test_same_seed_same_bits(walk_fast):
    again = spatial_walk(SHORT, seed=SEED)
    np.testing.assert_array_equal(again.phases[-1].series.phi, walk_fast.phases[-1].series.phi)


def test_study_of_spatial_walks_resumes(tmp_path, monkeypatch):
    from reactionless.study import run_study

    cfg = SpatialWalkConfig(cycles=1, step_time=2.0, settle_time=0.5)
    first = run_study(cfg, runs=2, seed=0, out=tmp_path, workers=0, progress=False)
    assert sum(first.outcomes().values()) == 2 and all("robot" in r for r in first.rows)
    computed = count_computed_runs(monkeypatch)
    again = run_study(cfg, runs=3, seed=0, out=tmp_path, workers=0, progress=False)
    assert computed == [2] and again.rows[:2] == first.rows


def test_cli_walks_a_spatial_robot(tmp_path):
    config = tmp_path / "short.toml"
    config.write_text("step_time = 2.0\nsettle_time = 0.5\n")
    proc = run_cli("walk", "--robot", "spatial-dual-arm", "--seed", str(SEED), "--cycles", "1", "--config",
                   str(config), "--out", str(tmp_path / "out"))
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["robot"] == "spatial-dual-arm" and len(summary["steps"]) >= 1
    assert (tmp_path / "out" / "timeseries.parquet").stat().st_size > 1000
    assert "fast engine" in proc.stdout


def test_a_spatial_study_run_is_the_walk_of_its_own_terrain():
    """Run i of a study with seed S is spatial_walk(config, seed=S, run=i): its config, its seed, its terrain."""
    from reactionless.study import run_study

    cfg = SpatialWalkConfig(cycles=1, step_time=2.0, settle_time=0.5)
    rows = run_study(cfg, runs=2, seed=3, workers=0, progress=False).rows
    for i, row in enumerate(rows):
        alone = spatial_walk(cfg, seed=3, run=i).record()
        assert row == alone
        assert row["run"] == i and row["seed"] == 3 and row["steps_planned"] == 2
    assert rows[0]["peak_reaction_axis"] != rows[1]["peak_reaction_axis"]  # two terrains, two walks


def test_the_start_keeps_the_joints_inside_their_limits_where_it_can():
    """Seed 0, run 3: the least squares put the elbow on its 120 deg limit, and every law without a joint-limit
    constraint ended diverged at t = 1 ms. The start now keeps every joint PLACE_CLEARANCE_DEG (2 deg) inside,
    the tip still on the terrain, and the baseline's first step leaves its first second behind."""
    from reactionless.spatial_walk import PLACE_CLEARANCE_DEG, walk_start

    cfg = SpatialWalkConfig(cycles=1, step_time=2.0, settle_time=0.5).with_control(controller="no-rns")
    tree, terrain, origin, phi = walk_start(cfg, 0, 3)
    lim = tree.joint_limits()
    inside = np.degrees(np.minimum(phi - lim[:, 0], lim[:, 1] - phi))
    assert inside.min() >= PLACE_CLEARANCE_DEG - 1e-9
    assert inside.min() < PLACE_CLEARANCE_DEG + 1e-6  # the clearance is what bounds it here (the elbow)
    rm = R.build_rooted(tree, "a", origin=origin)
    tip = R.frame_pose(rm, rm.create_data(), np.concatenate([np.zeros(6), phi]), "b").translation
    assert abs(tip[2] - terrain.point(*tip[:2])[2]) < 1e-4  # on the terrain
    res = spatial_walk(cfg, seed=0, run=3)
    assert res.phases[0].series.t[-1] > 1.0, res.reason


def test_a_joint_range_narrower_than_the_clearance_is_placed_within_its_limits(monkeypatch):
    """A joint whose range (2 deg) is narrower than twice the start's clearance: the placement skips the
    clearance (least squares needs lo < hi) and places within the limits themselves, the tip on the terrain."""
    from reactionless.model.tree import RobotTree
    from reactionless.spatial_walk import walk_start

    cfg = SpatialWalkConfig(cycles=1, step_time=2.0, settle_time=0.5)
    tree, terrain, origin, phi = walk_start(cfg, 0, 0)
    lim = tree.joint_limits().copy()
    lim[0] = (phi[0] - np.radians(1.0), phi[0] + np.radians(1.0))
    monkeypatch.setattr(RobotTree, "joint_limits", lambda self: lim.copy())
    placed = place_second_gripper(tree, "a", "b", origin, terrain)
    assert lim[0, 0] <= placed[0] <= lim[0, 1]
    rm = R.build_rooted(tree, "a", origin=origin)
    tip = R.frame_pose(rm, rm.create_data(), np.concatenate([np.zeros(6), placed]), "b").translation
    assert abs(tip[2] - terrain.point(*tip[:2])[2]) < 1e-4


def test_the_summary_gives_every_grippers_peak_force(tmp_path):
    """The spring grip under the baseline (one cycle: each gripper holds once): summary.json's record peaks and
    per-gripper peaks, recomputed here from the written time series (tangential the norm of t1, t2; pull-out
    the largest -n), for each step's supporting gripper."""
    import pyarrow.parquet as pq

    from reactionless.config import GripConfig

    cfg = SpatialWalkConfig(cycles=1, step_time=2.0, settle_time=0.5, grip=GripConfig(model="spring"))
    res = spatial_walk(cfg.with_control(controller="no-rns"), seed=SEED)
    out = res.write(tmp_path, figures=False, animation=False)
    summary = json.loads((out / "summary.json").read_text())
    table = pq.read_table(out / "timeseries.parquet")
    cols = {k: np.asarray(table.column(k)) for k in table.column_names}
    support = cols["support"]
    assert set(support) == {"a", "b"}
    for g in ("a", "b"):
        on = support == g
        t = np.hypot(cols["reaction_spring_t1"][on], cols["reaction_spring_t2"][on])
        assert summary["grippers"][g]["tangential"] == pytest.approx(t.max(), rel=1e-12)
        assert summary["grippers"][g]["pull_out"] == pytest.approx(max(0.0, (-cols["reaction_spring_n"][on]).max()),
                                                                    rel=1e-12, abs=1e-300)
        assert summary["grippers"][g]["tangential"] > 1e-4  # each gripper really held a load
    rigid = np.hypot(cols["reaction_t1"], cols["reaction_t2"]).max()
    assert summary["peak_rigid_tangential"] == pytest.approx(rigid, rel=1e-12)
    assert summary["peak_spring_tangential"] == pytest.approx(max(g["tangential"] for g in summary["grippers"].values()),
                                                              rel=1e-12)
    assert summary["min_grip_margin"] is None  # no limits given
