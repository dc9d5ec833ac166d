"""The rough-terrain gait: placement, grip points, re-rooting at each grip, step targets.

Short walks (2 s swings, one cycle) keep this fast; the physics is the same as
the paper's 8 s steps. The walks' physics runs on both engines (``engine``
parametrised over ``reference`` and ``fast``; a one-cycle walk costs ~1.3 s on
the reference engine, ~0.1 s on the fast one), so a mistake in either engine's
law, servo or grip model fails here, not only in the engines' comparison
(``tests/test_fast.py``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from planar_engines import needs_engine

from reactionless import dynamics as dyn
from reactionless.gait import WalkConfig, grip_x, place_robot, terrain_rng, walk
from reactionless.robot import preset
from reactionless.simulation import Outcome
from reactionless.surface import TerrainParams, generate_terrain

SHORT = WalkConfig(cycles=1, step_time=2.0, settle_time=1.0).with_control(axis="normal")
ENGINES = ("reference", pytest.param("fast", marks=needs_engine))  # the general core's two loops
engines = pytest.mark.parametrize("engine", ENGINES)


@pytest.fixture(scope="module", params=ENGINES)
def short_walk(request):
    """One cycle (two steps) on terrain (0, 2), normal axis, on each engine."""
    res = walk(SHORT.with_engine(request.param), seed=0, run=2)
    assert res.config.simulation.engine == request.param
    return res


def test_grip_x_avoids_connectors():
    """Grip points land on the 9 mm lines, 1 mm clear of their ends, never on a 1 mm connector."""
    terrain = generate_terrain(TerrainParams(), terrain_rng(0, 0))
    xs = np.asarray(terrain.xs)
    lengths = np.diff(xs)
    for x in np.linspace(-0.1, 0.5, 301):
        g = grip_x(terrain, x)
        seg = np.searchsorted(xs, g, side="right") - 1
        assert lengths[seg] >= 0.002  # on a 9 mm line, not a 1 mm connector
        assert xs[seg] + 0.001 - 1e-12 <= g <= xs[seg + 1] - 0.001 + 1e-12
        assert abs(g - x) <= 0.0055  # never far: a connector is 1 mm, margins 1 mm


@pytest.mark.parametrize("run", range(4))
def test_placement_puts_both_grippers_on_the_terrain(run):
    """Arm a grips along the outward normal, arm b's tip sits on the terrain along the inward normal."""
    robot = preset("planar-6dof")
    terrain = generate_terrain(TerrainParams(), terrain_rng(0, run))
    q = place_robot(robot, terrain, start_x=0.0, phi0=np.array(robot.initial_joints))
    chain = dyn.build_chain(robot, root="a")
    data = chain.create_data()
    # supporting gripper: on the surface, along the outward normal
    assert q[1] == pytest.approx(terrain.height(q[0]), abs=1e-12)
    assert q[2] == pytest.approx(terrain.normal_angle(q[0]), abs=1e-12)
    tip = dyn.tip_pose(chain, data, q)
    assert tip[1] == pytest.approx(terrain.height(tip[0]), abs=1e-4)
    inward = terrain.normal_angle(tip[0]) - math.pi
    assert abs(math.remainder(tip[2] - inward, 2 * math.pi)) < math.radians(0.1)


def test_steps_alternate_and_reach_their_targets(short_walk):
    """Arm b swings, then arm a; each step ends within the tolerances of a target a stride ahead on the terrain."""
    res = short_walk
    assert res.outcome == Outcome.COMPLETED, res.reason
    assert [s.arm for s in res.steps] == ["b", "a"]
    for st in res.steps:
        assert st.final_tip_error_m <= SHORT.pos_tol
        assert st.final_posture_error_rad <= math.radians(SHORT.ang_tol_deg)
        assert st.target[0] - st.start[0] == pytest.approx(SHORT.stride, abs=0.0085)
        assert st.target[1] == pytest.approx(res.terrain.height(st.target[0]), abs=1e-12)


def test_rerooting_at_the_grip_keeps_geometry(short_walk):
    """The last sample of step 0 and the first of step 1 are the same robot, walked backwards."""
    res = short_walk
    s = res.series
    i_end = int(np.flatnonzero(s.step == 0)[-1])
    i_new = i_end + 1
    assert s.support[i_end] == 0 and s.support[i_new] == 1
    ca, cb = res.chains["a"], res.chains["b"]
    pa = dyn.body_positions(ca, ca.create_data(), s.q[i_end])
    pb = dyn.body_positions(cb, cb.create_data(), s.q[i_new])
    np.testing.assert_allclose(pb[::-1], pa, atol=1e-12)
    # the new supporting gripper sits where the idling tip arrived, the new idling tip at the old grip point
    np.testing.assert_allclose(s.q[i_new, :2], s.x_h[i_end, :2], atol=1e-12)
    np.testing.assert_allclose(s.x_h[i_new, :2], s.q[i_end, :2], atol=1e-12)
    # and it starts the next swing at rest
    assert np.all(s.v[i_new] == 0.0)


def test_reactionless_axis_is_kept_on_terrain(short_walk):
    """Along the normal axis the rigid-grip reaction and the spring force stay within 2e-4 / 1e-4 of the tangential."""
    s = short_walk.series
    peak_cross = np.max(np.abs(s.reaction_rigid[:, 0]))
    # What leaks is the zero-order hold within each 1 ms step (it grows with the
    # swing's speed: ~1e-7 relative for the paper's 8 s swings, ~5e-5 for these 2 s ones).
    assert np.max(s.reaction_axis) < 2e-4 * peak_cross
    # eq. 24's spring force along the normal stays tiny too
    assert np.max(np.abs(s.reaction_spring[:, 1])) < 1e-4 * np.max(np.abs(s.reaction_spring[:, 0]))


@engines
def test_walk_is_deterministic(engine):
    """Two walks over the same terrain give the same record and bit-identical states."""
    a = walk(SHORT.with_engine(engine), seed=5)
    b = walk(SHORT.with_engine(engine), seed=5)
    assert a.record() == b.record()
    assert np.array_equal(a.series.q, b.series.q)


@engines
def test_tangential_axis_moves_the_base_backwards(engine):
    """The paper's explanation for case 1: the base moves against the direction of travel."""
    cfg = SHORT.with_control(axis="tangential").with_engine(engine)
    res = walk(cfg, seed=0, run=0)
    first = res.steps[0]
    assert first.base_dx < 0.0
    res_n = walk(SHORT.with_engine(engine), seed=0, run=0)
    assert res_n.steps[0].base_dx > 0.0


# ------------------------------------------------------------------ pinned behaviours
#
# Each observable behaviour of ``gait`` that the tests above leave open:
# the configuration's checks and file loading, the one-row record and the
# summary (against hand-made logs and against a walk's own log), the files a
# walk writes, the helpers' worked numbers (angle wrapping, grip points,
# target offsets), the planner's fall-back order (with a recording stand-in
# for ``plan_swing``), the step records, the placement's failure, and the
# three ways a walk ends early. Walks are one short cycle on the fast engine.

import json  # noqa: E402
import re  # noqa: E402
from types import SimpleNamespace  # noqa: E402

from reactionless import gait  # noqa: E402
from reactionless.config import SimulationConfig, TrajectoryConfig, to_dict  # noqa: E402
from reactionless.errors import ConfigError, SimulationError, TrajectoryError  # noqa: E402
from reactionless.gait import StepRecord, WalkResult, load_walk_config  # noqa: E402
from reactionless.simulation import TimeSeries  # noqa: E402
from reactionless.surface import PolylineSurface  # noqa: E402

RECORD_KEYS = [
    "run", "seed", "axis", "controller", "outcome", "reason", "steps_completed", "steps_planned", "end_step", "t_end_s",
    "min_u", "min_v", "min_w", "peak_spring_tangential", "peak_spring_normal", "peak_spring_moment",
    "peak_rigid_tangential", "peak_rigid_normal", "peak_rigid_moment", "peak_axis_reaction", "max_base_backward_m",
    "mean_base_dx_m", "max_tracking_error_m", "max_final_tip_error_m",
]
STEP_KEYS = ["index", "arm", "outcome", "reason", "t_start", "t_end", "start", "target", "final_tip_error_m",
             "final_posture_error_rad", "base_dx", "base_backward_m"]
FLAT = PolylineSurface.flat(0.0, x_range=(-1.0, 1.0))


@pytest.fixture(scope="module")
def fast_walk():
    """One cycle (two steps) on terrain (0, 2), normal axis, fast engine."""
    return walk(SHORT.with_engine("fast"), seed=0, run=2)


def _wrapped(a):
    """An angle difference in (-pi, pi] (by hand, with math.remainder)."""
    return math.remainder(a, 2.0 * math.pi)


@pytest.mark.parametrize("field, value, message", [
    ("stride", 0.0, "stride: must be a number > 0, got 0.0"),
    ("stride", -0.01, "stride: must be a number > 0, got -0.01"),
    ("stride", math.nan, "stride: must be a number > 0, got nan"),
    ("stride", math.inf, "stride: must be a number > 0, got inf"),
    ("step_time", 0.0, "step_time: must be a number > 0, got 0.0"),
    ("step_time", math.inf, "step_time: must be a number > 0, got inf"),
    ("pos_tol", 0.0, "pos_tol: must be a number > 0, got 0.0"),
    ("pos_tol", -1e-3, "pos_tol: must be a number > 0, got -0.001"),
    ("ang_tol_deg", 0.0, "ang_tol_deg: must be a number > 0, got 0.0"),
    ("ang_tol_deg", math.nan, "ang_tol_deg: must be a number > 0, got nan"),
    ("settle_time", -0.5, "settle_time: must be >= 0, got -0.5"),
    ("settle_time", math.nan, "settle_time: must be >= 0, got nan"),
    ("settle_time", math.inf, "settle_time: must be >= 0, got inf"),
    ("cycles", 0, "cycles: must be a whole number >= 1, got 0"),
    ("cycles", -2, "cycles: must be a whole number >= 1, got -2"),
    ("cycles", 2.0, "cycles: must be a whole number >= 1, got 2.0"),
])
def test_walk_config_rejects_bad_values(field, value, message):
    """Each checked field refuses values outside its range with its own exact message."""
    with pytest.raises(ConfigError, match=rf"^{re.escape(message)}$"):
        WalkConfig(**{field: value})


def test_walk_config_accepts_its_boundaries():
    """Tiny positive stride, step time, tolerances; a settle time of exactly 0; one cycle; values below 1 are fine."""
    cfg = WalkConfig(stride=1e-9, step_time=1e-9, pos_tol=1e-9, ang_tol_deg=1e-9, settle_time=0.0, cycles=1)
    assert (cfg.stride, cfg.step_time, cfg.pos_tol, cfg.ang_tol_deg, cfg.settle_time, cfg.cycles) == (
        1e-9, 1e-9, 1e-9, 1e-9, 0.0, 1)
    assert WalkConfig(step_time=0.5, pos_tol=0.5, ang_tol_deg=0.5, stride=0.5, settle_time=0.5).settle_time == 0.5


def test_load_walk_config_defaults_and_file(tmp_path):
    """No path: the defaults. A TOML file overrides the fields it names (top level and sections), nothing else;
    its errors name the file."""
    assert load_walk_config() == WalkConfig()
    path = tmp_path / "walk.toml"
    path.write_text('stride = 0.05\ncycles = 2\nsettle_time = 0.0\n[trajectory]\nclearance = 0.003\n'
                    '[simulation]\nengine = "reference"\n', encoding="utf-8")
    expect = WalkConfig(stride=0.05, cycles=2, settle_time=0.0, trajectory=TrajectoryConfig(clearance=0.003),
                        simulation=SimulationConfig(engine="reference"))
    assert load_walk_config(path) == expect
    assert load_walk_config(str(path)) == expect
    bad = tmp_path / "bad.toml"
    bad.write_text("bogus = 1\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(bad))}: unknown key\(s\) 'bogus' \(allowed: robot, "):
        load_walk_config(bad)
    bad.write_text("[control]\nbogus = 1\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(bad))}\.control: unknown key\(s\) 'bogus'"):
        load_walk_config(bad)


def _assert_same(got, expect):
    """The same keys in the same order; numbers equal to 1e-12 (relative), everything else exactly."""
    assert list(got) == list(expect)
    for k, v in expect.items():
        if isinstance(v, float):
            assert got[k] == pytest.approx(v, rel=1e-12, abs=1e-15), k
        else:
            assert got[k] == v and type(got[k]) is type(v), k


def _hand_series(n=4):
    """A log of four samples with distinct, hand-picked values in every summarised column."""
    s = TimeSeries.empty(n, 6)
    s.t[:] = [0.0, 0.5, 1.0, 1.5]
    s.reaction_rigid[:] = [[1.0, -2.0, 0.5], [-3.0, 1.0, -0.25], [2.0, 0.5, 0.1], [0.0, -1.0, 0.0]]
    s.reaction_spring[:] = [[0.1, -0.4, 0.02], [-0.3, 0.2, -0.05], [0.2, 0.1, 0.01], [0.0, 0.0, 0.0]]
    s.reaction_axis[:] = [0.01, 0.03, 0.02, 0.0]
    s.u[:] = [0.9, 0.7, 0.8, 0.95]
    s.v_m[:] = [0.5, 0.45, 0.6, 0.4]
    s.w[:] = [0.2, 0.1, 0.3, 0.15]
    s.x_d[:] = [[0.1, 0.2, 0.0]] * 4
    s.x_h[:] = s.x_d + [[0.003, 0.004, 1.0], [0.0, 0.001, 1.0], [0.006, 0.008, 1.0], [0.001, 0.0, 1.0]]
    return s


def _hand_step(index, outcome, err, dx, back):
    return StepRecord(index=index, arm="ab"[(index + 1) % 2], outcome=outcome, reason="", t_start=0.5 * index,
                      t_end=0.5 * index + 0.4, start=(0.0, 0.0, 0.0), target=(0.04, 0.0, 0.0), final_tip_error_m=err,
                      final_posture_error_rad=0.01, base_dx=dx, base_backward_m=back)


HAND_CFG = SHORT.replace(cycles=3).with_control(axis=["normal", "moment"], controller="dls")


def _hand_result():
    steps = [_hand_step(0, "completed", 4e-4, 0.01, 0.002), _hand_step(1, "completed", 7e-4, -0.004, 0.003),
             _hand_step(2, "target_not_reached", 9e-3, 0.0, 0.0)]
    return WalkResult(config=HAND_CFG, seed=11, run=7, outcome=Outcome.TARGET_NOT_REACHED, reason="given reason",
                      steps=steps, series=_hand_series(), terrain=FLAT)


def test_record_of_a_hand_made_walk():
    """Every entry of the record, in order, for a hand-made log and steps (values worked out by hand).

    Peaks are the largest magnitudes per column; u, v, w their minima; the
    tracking error the largest position distance |x_h - x_d| (posture left
    out); the final tip error the largest over *completed* steps only; the
    end step the last step's index; 2 steps per planned cycle; the axis as
    JSON when it is a list.
    """
    rec = _hand_result().record()
    assert list(rec) == RECORD_KEYS
    _assert_same(rec, {
        "run": 7, "seed": 11, "axis": '["normal", "moment"]', "controller": "dls", "outcome": "target_not_reached",
        "reason": "given reason", "steps_completed": 2, "steps_planned": 6, "end_step": 2, "t_end_s": 1.5,
        "min_u": 0.7, "min_v": 0.4, "min_w": 0.1,
        "peak_spring_tangential": 0.3, "peak_spring_normal": 0.4, "peak_spring_moment": 0.05,
        "peak_rigid_tangential": 3.0, "peak_rigid_normal": 2.0, "peak_rigid_moment": 0.5,
        "peak_axis_reaction": 0.03, "max_base_backward_m": 0.003, "mean_base_dx_m": 0.002,
        "max_tracking_error_m": 0.01, "max_final_tip_error_m": 7e-4,
    })
    assert all(type(v) is float for k, v in rec.items() if k.startswith(("peak", "min", "max", "mean", "t_end")))


def test_record_of_a_walk_with_no_samples_and_no_steps():
    """Without samples or steps: end step -1, times, peaks, distances 0, minima NaN, no completed step."""
    res = WalkResult(config=SHORT, seed=1, run=None, outcome=Outcome.TARGET_NOT_REACHED, reason="nothing",
                     steps=[], series=TimeSeries.empty(0, 6), terrain=FLAT)
    rec = res.record()
    assert list(rec) == RECORD_KEYS
    for k in ("min_u", "min_v", "min_w"):
        assert math.isnan(rec.pop(k))
    assert rec == {
        "run": None, "seed": 1, "axis": "normal", "controller": "paper", "outcome": "target_not_reached",
        "reason": "nothing", "steps_completed": 0, "steps_planned": 2, "end_step": -1, "t_end_s": 0.0,
        "peak_spring_tangential": 0.0, "peak_spring_normal": 0.0, "peak_spring_moment": 0.0,
        "peak_rigid_tangential": 0.0, "peak_rigid_normal": 0.0, "peak_rigid_moment": 0.0, "peak_axis_reaction": 0.0,
        "max_base_backward_m": 0.0, "mean_base_dx_m": 0.0, "max_tracking_error_m": 0.0, "max_final_tip_error_m": 0.0,
    }


def test_record_of_a_walk_is_its_log_summarised(fast_walk):
    """The record of a real walk, recomputed entry by entry from its logged series and steps."""
    res = fast_walk
    s = res.series
    rec = res.record()
    assert list(rec) == RECORD_KEYS
    assert res.config is not None and res.config == SHORT.with_engine("fast")
    last = [int(np.flatnonzero(s.step == k)[-1]) for k in range(2)]
    final_err = [math.hypot(*(np.array(st.target[:2]) - s.x_h[i, :2])) for st, i in zip(res.steps, last)]
    dx = [s.p_base[i, 0] - s.p_base[np.flatnonzero(s.step == k)[0], 0] for k, i in enumerate(last)]
    back = []
    for k in range(2):
        bx = s.p_base[s.step == k, 0]
        back.append(max(0.0, bx[0] - bx.min()))
    _assert_same(rec, {
        "run": 2, "seed": 0, "axis": "normal", "controller": "paper", "outcome": "completed", "reason": "",
        "steps_completed": 2, "steps_planned": 2, "end_step": 1, "t_end_s": float(s.t[-1]),
        "min_u": float(s.u.min()), "min_v": float(s.v_m.min()), "min_w": float(s.w.min()),
        "peak_spring_tangential": float(np.abs(s.reaction_spring[:, 0]).max()),
        "peak_spring_normal": float(np.abs(s.reaction_spring[:, 1]).max()),
        "peak_spring_moment": float(np.abs(s.reaction_spring[:, 2]).max()),
        "peak_rigid_tangential": float(np.abs(s.reaction_rigid[:, 0]).max()),
        "peak_rigid_normal": float(np.abs(s.reaction_rigid[:, 1]).max()),
        "peak_rigid_moment": float(np.abs(s.reaction_rigid[:, 2]).max()),
        "peak_axis_reaction": float(s.reaction_axis.max()),
        "max_base_backward_m": max(back), "mean_base_dx_m": (dx[0] + dx[1]) / 2,
        "max_tracking_error_m": max(math.hypot(*(a - b)) for a, b in zip(s.x_h[:, :2], s.x_d[:, :2])),
        "max_final_tip_error_m": max(final_err),
    })
    assert rec["t_end_s"] == res.steps[-1].t_end


def test_steps_of_a_walk_follow_each_other_in_time(fast_walk):
    """Step 0 starts at t = 0; each next step one sample (1 ms) after the previous ended; each lasts at least the
    swing time; its start is the logged tip pose at its first sample rounded to 1 nm / 1 nrad; its errors and
    base motion are those of its logged samples."""
    res = fast_walk
    s = res.series
    assert s.t[0] == 0.0 and res.steps[0].t_start == 0.0
    assert res.steps[1].t_start == pytest.approx(res.steps[0].t_end + 0.001, abs=1e-12)
    for k, st in enumerate(res.steps):
        idx = np.flatnonzero(s.step == k)
        assert st.index == k and st.arm == "ba"[k] and st.outcome == "completed" and st.reason == ""
        assert st.t_start == s.t[idx[0]] and st.t_end == s.t[idx[-1]]
        assert st.t_end - st.t_start >= SHORT.step_time - 1e-9
        np.testing.assert_array_equal(st.start, np.round(s.x_h[idx[0]], 9))
        e = np.array(st.target) - s.x_h[idx[-1]]
        assert st.final_tip_error_m == pytest.approx(math.hypot(e[0], e[1]), rel=1e-12)
        assert st.final_posture_error_rad == pytest.approx(abs(_wrapped(e[2])), rel=1e-9, abs=1e-15)
        bx = s.p_base[idx, 0]
        assert st.base_dx == pytest.approx(bx[-1] - bx[0], rel=1e-12)
        assert st.base_backward_m == pytest.approx(max(0.0, bx[0] - bx.min()), rel=1e-12)
        assert all(type(v) is float for v in (*st.start, *st.target, st.t_start, st.t_end))


def test_walk_terrain_comes_from_the_seed_and_run():
    """The terrain is generated from ``default_rng([seed, run])``, from ``[seed]`` for a single walk, seed 0 by
    default; a given terrain is used as is."""
    from reactionless.surface import generate_terrain

    res = walk(SHORT.with_engine("fast"))  # seed 0, single walk
    expect = generate_terrain(TerrainParams(), np.random.default_rng([0]))
    np.testing.assert_array_equal(res.terrain.xs, expect.xs)
    np.testing.assert_array_equal(res.terrain.ys, expect.ys)
    assert res.seed == 0 and res.run is None and res.record()["seed"] == 0


def test_walk_terrain_of_a_study_run(fast_walk):
    """Run 2 of seed 0 walks ``generate_terrain(default_rng([0, 2]))``."""
    from reactionless.surface import generate_terrain

    expect = generate_terrain(TerrainParams(), np.random.default_rng([0, 2]))
    np.testing.assert_array_equal(fast_walk.terrain.xs, expect.xs)
    np.testing.assert_array_equal(fast_walk.terrain.ys, expect.ys)


def test_summary_is_the_record_with_steps_and_config():
    """``summary()``: the record's entries, then each step as a dict of its fields, then the configuration."""
    res = _hand_result()
    summary = res.summary()
    assert list(summary) == RECORD_KEYS + ["grippers", "steps", "config"]  # gripper_peaks: worked numbers below
    assert {k: summary[k] for k in RECORD_KEYS} == res.record()
    assert summary["config"] == to_dict(HAND_CFG)
    assert [list(st) for st in summary["steps"]] == [STEP_KEYS] * 3
    assert summary["steps"][1] == {
        "index": 1, "arm": "a", "outcome": "completed", "reason": "", "t_start": 0.5, "t_end": 0.9,
        "start": (0.0, 0.0, 0.0), "target": (0.04, 0.0, 0.0), "final_tip_error_m": 7e-4,
        "final_posture_error_rad": 0.01, "base_dx": -0.004, "base_backward_m": 0.003}


def test_gripper_peaks_in_worked_numbers():
    """Each gripper's peaks over the samples it supported (a: the first two, b: the last two), of the rigid
    reaction with the rigid grip, of the spring's force with the spring grip."""
    from reactionless.config import GripConfig

    res = _hand_result()
    assert res.config.grip.model == "spring"
    res.series.support[:] = [0, 0, 1, 1]
    assert res.gripper_peaks() == {"a": {"tangential": 0.3, "normal": 0.4, "pull_out": 0.4, "moment": 0.05},
                                   "b": {"tangential": 0.2, "normal": 0.1, "pull_out": 0.0, "moment": 0.01}}
    rigid = dataclasses.replace(res, config=HAND_CFG.replace(grip=GripConfig(model="rigid")))
    assert rigid.gripper_peaks() == {"a": {"tangential": 3.0, "normal": 2.0, "pull_out": 2.0, "moment": 0.5},
                                     "b": {"tangential": 2.0, "normal": 1.0, "pull_out": 1.0, "moment": 0.1}}
    res.series.support[:] = 0
    assert res.gripper_peaks()["b"] == {"tangential": 0.0, "normal": 0.0, "pull_out": 0.0, "moment": 0.0}


def test_write_without_figures_writes_the_log_and_the_summary(tmp_path):
    """``write(figures=False, animation=False)`` creates the folder (parents too), writes timeseries.csv (header
    and one line per sample) and summary.json (indented, newline-terminated), and may write there again."""
    res = _hand_result()
    out = tmp_path / "a" / "b"
    assert res.write(out, figures=False, animation=False) == out
    assert res.write(str(out), figures=False, animation=False) == out
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "timeseries.csv"]
    lines = (out / "timeseries.csv").read_text(encoding="utf-8").splitlines()
    assert lines[0].startswith("t,step,support,xs_x,xs_y,xs_theta,phi_1,")
    assert len(lines) == 1 + len(res.series)
    assert [float(line.split(",")[0]) for line in lines[1:]] == [0.0, 0.5, 1.0, 1.5]
    text = (out / "summary.json").read_text(encoding="utf-8")
    assert text == json.dumps(json.loads(text), indent=2) + "\n"
    loaded = json.loads(text)
    assert loaded["run"] == 7 and loaded["steps_planned"] == 6 and loaded["config"] == json.loads(
        json.dumps(to_dict(HAND_CFG)))
    assert loaded["steps"][2]["outcome"] == "target_not_reached" and loaded["steps"][2]["target"] == [0.04, 0.0, 0.0]


def test_write_draws_figures_and_animation_on_request(tmp_path, monkeypatch):
    """By default ``write`` draws the figures into the folder and the animation as walk.gif; each can be left out."""
    from reactionless import plotting

    calls = []
    monkeypatch.setattr(plotting, "walk_figures", lambda result, out: calls.append(("figures", result, out)))
    monkeypatch.setattr(plotting, "walk_animation", lambda result, path: calls.append(("animation", result, path)))
    res = _hand_result()
    out = tmp_path / "w"
    res.write(out)
    assert calls == [("figures", res, out), ("animation", res, out / "walk.gif")]
    calls.clear()
    res.write(out, figures=False)
    assert calls == [("animation", res, out / "walk.gif")]
    calls.clear()
    res.write(out, animation=False)
    assert calls == [("figures", res, out)]
    calls.clear()
    res.write(out, figures=False, animation=False)
    assert calls == []


def test_axis_name():
    """A named axis stays its name; a list of names or numbers becomes its JSON text."""
    assert gait._axis_name("normal") == "normal"
    assert gait._axis_name(["tangential", "moment"]) == '["tangential", "moment"]'
    assert gait._axis_name([0.0, 1.0, 0.5]) == "[0.0, 1.0, 0.5]"


@pytest.mark.parametrize("angle, ref, expect", [
    (0.3, 0.0, 0.3),
    (0.3 + 2 * math.pi, 0.0, 0.3),
    (0.3 - 4 * math.pi, 0.0, 0.3),
    (1.5 * math.pi, 0.0, -0.5 * math.pi),
    (-0.5 * math.pi, 4.8, 1.5 * math.pi),
    (1.0, 10.0, 1.0 + 2 * math.pi),
    (-3.0, 3.0, -3.0 + 2 * math.pi),
    (2.0, -1.0, 2.0),
])
def test_wrap_near_worked_numbers(angle, ref, expect):
    """``_wrap_near`` shifts the angle by whole turns to within pi of the reference (worked by hand)."""
    got = gait._wrap_near(angle, ref)
    assert got == pytest.approx(expect, abs=1e-12)
    assert abs(got - ref) <= math.pi + 1e-12


# 9 mm lines joined by 1 mm connectors, as on the generated terrain
LINES = PolylineSurface(np.array([0.0, 0.009, 0.010, 0.019, 0.020, 0.029]), np.array([0.0, 0.002, 0.0, 0.003, 0.001, 0.0]))


@pytest.mark.parametrize("x, expect", [
    (0.005, 0.005),  # inside a line: unchanged
    (0.0093, 0.008),  # on a connector, nearer the line before
    (0.0098, 0.011),  # on a connector, nearer the line after
    (0.0105, 0.011),  # within the margin of a line's start
    (0.0185, 0.018),  # within the margin of a line's end
    (-0.05, 0.001),  # before the terrain: the first line, 1 mm in
    (0.1, 0.028),  # after it: the last line, 1 mm before its end
])
def test_grip_x_on_hand_made_lines(x, expect):
    """Grip points on a hand-made terrain: moved onto the nearest line at least 2 mm long, 1 mm from its ends."""
    assert gait.grip_x(LINES, x) == pytest.approx(expect, abs=1e-15)


def test_grip_x_length_and_margin_settings():
    """A segment exactly ``min_length`` long counts as a line; the margin is adjustable; with no line long enough
    (or a single one) the rule still holds."""
    two_mm = PolylineSurface(np.array([0.0, 0.002, 0.003, 0.013]), np.zeros(4))
    assert gait.grip_x(two_mm, 0.001) == pytest.approx(0.001, abs=1e-15)  # the 2 mm segment is grippable
    assert gait.grip_x(LINES, 0.0095, min_length=0.0005, margin=0.0002) == pytest.approx(0.0095, abs=1e-15)
    assert gait.grip_x(LINES, 0.0001, margin=0.0002) == pytest.approx(0.0002, abs=1e-15)
    assert gait.grip_x(LINES, 0.0015, margin=0.002) == pytest.approx(0.002, abs=1e-15)
    assert gait.grip_x(LINES, 0.0093, min_length=0.0095) == pytest.approx(0.0093)  # no line that long: unchanged
    got = gait.grip_x(LINES, 1, min_length=0.05)
    assert got == 1.0 and type(got) is float
    one_line = PolylineSurface(np.array([0.0, 0.001, 0.011]), np.zeros(3))
    assert gait.grip_x(one_line, 0.0005) == pytest.approx(0.002, abs=1e-15)
    assert gait.grip_x(one_line, 0.02) == pytest.approx(0.010, abs=1e-15)
    assert type(gait.grip_x(LINES, 0.005)) is float


def test_target_offsets_nearest_first():
    """Offsets 0, -2, +2, -4, +4, ... mm up to the search distance (which is included), nearest first."""
    assert gait._target_offsets(0.006) == pytest.approx([0.0, -0.002, 0.002, -0.004, 0.004, -0.006, 0.006], abs=1e-15)
    assert len(gait._target_offsets(0.006)) == 7
    assert gait._target_offsets(0.005) == pytest.approx([0.0, -0.002, 0.002, -0.004, 0.004], abs=1e-15)
    assert gait._target_offsets(0.0) == [0.0]
    assert gait._target_offsets(0.001) == [0.0]
    assert gait._target_offsets(0.006, step=0.003) == pytest.approx([0.0, -0.003, 0.003, -0.006, 0.006], abs=1e-15)
    # a search short of a multiple of the step by rounding only (1e-12 m) still reaches that multiple
    assert gait._target_offsets(0.004 - 1e-12) == pytest.approx([0.0, -0.002, 0.002, -0.004, 0.004], abs=1e-15)


# A straight slope (y = 0.05 x + 0.01) whose stretch 0.136..0.142 is cut into 1.5 mm pieces: no grip there;
# flat beyond x = 0.5 (so that the last segment's slope is not the targets').
SLOPE_XS = np.array([-1.0, 0.136, 0.1375, 0.139, 0.1405, 0.142, 0.5, 1.0])
SLOPE = PolylineSurface(SLOPE_XS, np.minimum(0.05 * SLOPE_XS + 0.01, 0.035))
# targets tried per tolerance level, from a start at x = 0.1 with a 40 mm stride (nominal 0.14, blocked):
# offsets 0, -2, +2, -4, +4, -6, +6, -8, +8 mm move to 0.143, 0.135, (0.143), (0.135), 0.144, 0.134, 0.146,
# 0.132, 0.148 -- the two in brackets repeat an earlier point and are skipped.
SLOPE_TARGETS = [0.143, 0.135, 0.144, 0.134, 0.146, 0.132, 0.148]
PLAN_CFG = WalkConfig(stride=0.04, step_time=2.0, trajectory=TrajectoryConfig(
    eps0_deg=6.0, epsd_deg=3.0, relax_deg=(5.0, 10.0), clearance=0.003, target_search=0.008))
PLAN_START = np.array([0.1, 0.015, 4.8])


def _recording_planner(monkeypatch, fail_first):
    """Replace ``plan_swing`` by a recorder that raises TrajectoryError('fail N') on its first ``fail_first`` calls."""
    calls = []

    def fake(**kwargs):
        calls.append(kwargs)
        if len(calls) <= fail_first:
            raise TrajectoryError(f"fail {len(calls) - 1}")
        return "TRAJ"

    monkeypatch.setattr(gait, "plan_swing", fake)
    return calls


def _expected_target(x):
    angle = math.atan(0.05) + 0.5 * math.pi - math.pi + 2 * math.pi  # inward normal, within pi of start[2] = 4.8
    return [x, 0.05 * x + 0.01, angle]


def test_plan_step_tries_targets_nearest_first_then_relaxed_tolerances(monkeypatch):
    """When no ellipse reaches any target, every distinct grip point within the search is tried, nearest first,
    at each tolerance level (eps0, epsd), (max(e, eps0), max(e, epsd)) for e in relax_deg; then the first error
    is raised with the search distance and the largest tolerance."""
    calls = _recording_planner(monkeypatch, fail_first=10**6)
    with pytest.raises(TrajectoryError) as info:
        gait.plan_step(PLAN_CFG, SLOPE, PLAN_START, 3.5)
    assert str(info.value) == "fail 0 (also at every target within 8 mm, with tolerances up to 10 deg)"
    assert len(calls) == 3 * len(SLOPE_TARGETS)
    assert [c["target_pose"][0] for c in calls] == pytest.approx(SLOPE_TARGETS * 3, abs=1e-12)
    ladder = [(6.0, 3.0)] * 7 + [(6.0, 5.0)] * 7 + [(10.0, 10.0)] * 7
    got = [x for c in calls for x in (c["eps0"], c["epsd"])]
    assert got == pytest.approx([math.radians(x) for p in ladder for x in p], rel=1e-15)
    for c in calls:
        np.testing.assert_allclose(c["target_pose"], _expected_target(c["target_pose"][0]), rtol=0, atol=1e-12)
        assert c["arrive_angle"] == c["target_pose"][2]
        np.testing.assert_array_equal(c["start_pose"], PLAN_START)
        assert c["depart_angle"] == pytest.approx(4.8 + math.pi, abs=1e-15)
        assert c["duration"] == 2.0 and c["surface"] is SLOPE and c["t0"] == 3.5 and c["clearance"] == 0.003


def test_plan_step_tries_a_grip_point_only_once_to_the_nanometre(monkeypatch):
    """A grip point within 1 nm of one already tried counts as the same point and is not tried again.

    Here the blocked stretch ends 0.3 nm before 0.143, so the nominal target
    moves to 0.1439999997, and the +4 mm offset's point (0.144, inside the
    line) is the same to the nanometre.
    """
    end = 0.143 - 3e-10
    xs = np.array([-1.0, 0.136, 0.1375, 0.139, 0.1405, 0.142, end, 1.0])
    terrain = PolylineSurface(xs, np.zeros(xs.size))
    calls = _recording_planner(monkeypatch, fail_first=10**6)
    cfg = PLAN_CFG.replace(trajectory=TrajectoryConfig(relax_deg=(), target_search=0.008))
    with pytest.raises(TrajectoryError):
        gait.plan_step(cfg, terrain, PLAN_START, 0.0)
    assert [c["target_pose"][0] for c in calls] == pytest.approx([end + 0.001, 0.135, 0.134, 0.146, 0.132, 0.148],
                                                                 abs=1e-13)


def test_plan_step_returns_the_first_target_an_ellipse_reaches(monkeypatch):
    """After eight failures the ninth try (second target of the second level) succeeds: its swing and target."""
    calls = _recording_planner(monkeypatch, fail_first=8)
    traj, target = gait.plan_step(PLAN_CFG, SLOPE, PLAN_START, 0.0)
    assert traj == "TRAJ" and len(calls) == 9
    np.testing.assert_allclose(target, _expected_target(0.135), rtol=0, atol=1e-12)
    assert (calls[-1]["eps0"], calls[-1]["epsd"]) == pytest.approx((math.radians(6.0), math.radians(5.0)))


def test_plan_step_nominal_target_first_and_error_wording(monkeypatch):
    """On a clear terrain the first try is the nominal target a stride ahead with the configured tolerances; the
    error names the search in mm and the largest of eps0 and relax_deg."""
    calls = _recording_planner(monkeypatch, fail_first=0)
    traj, target = gait.plan_step(SHORT, FLAT, np.array([0.2, 0.0, -0.5 * math.pi]), 1.0)
    assert traj == "TRAJ" and len(calls) == 1
    np.testing.assert_allclose(target, [0.24, 0.0, -0.5 * math.pi], rtol=0, atol=1e-12)
    assert (calls[0]["eps0"], calls[0]["epsd"]) == pytest.approx((math.radians(2.0), math.radians(2.0)))
    calls = _recording_planner(monkeypatch, fail_first=10**6)
    cfg = SHORT.replace(trajectory=TrajectoryConfig(eps0_deg=30.0, relax_deg=(5.0,), target_search=0.0025))
    with pytest.raises(TrajectoryError, match=r"^fail 0 \(also at every target within 2\.5 mm, with tolerances up "
                                              r"to 30 deg\)$"):
        gait.plan_step(cfg, FLAT, np.array([0.2, 0.0, -0.5 * math.pi]), 1.0)
    assert [c["target_pose"][0] for c in calls] == pytest.approx([0.24, 0.238, 0.242] * 2, abs=1e-12)


def test_step_record_from_a_hand_made_log():
    """A step's record: index, the idle arm of the chain, outcome value, times, poses as floats, the final position
    and (wrapped) posture errors, the base's X displacement and largest backward excursion over its samples."""
    s = TimeSeries.empty(4, 6)
    s.p_base[:] = [[0.010, 0.5], [0.008, 0.4], [0.011, 0.45], [0.015, 0.3]]
    target = np.array([0.1, 0.2, 0.3])
    x_end = np.array([0.103, 0.196, 0.25 + 2 * math.pi])
    st = gait._step_record(3, SimpleNamespace(idle="a"), Outcome.COMPLETED, "why", 1.25, 3.5, np.array([0.0, 0.1, 0.2]),
                           target, x_end, s)
    assert st == StepRecord(index=3, arm="a", outcome="completed", reason="why", t_start=1.25, t_end=3.5,
                            start=(0.0, 0.1, 0.2), target=(0.1, 0.2, 0.3), final_tip_error_m=pytest.approx(0.005),
                            final_posture_error_rad=pytest.approx(0.05), base_dx=pytest.approx(0.005),
                            base_backward_m=pytest.approx(0.002))
    assert all(type(v) is float for v in (*st.start, *st.target, st.t_start, st.t_end))
    s.p_base[:, 0] = [0.010, 0.011, 0.013, 0.012]  # never behind its start
    st = gait._step_record(0, SimpleNamespace(idle="b"), Outcome.DIVERGED, "", 0, 1, target, target, x_end, s)
    assert (st.arm, st.outcome, st.base_dx, st.base_backward_m) == ("b", "diverged", pytest.approx(0.002), 0.0)
    for empty in (None, TimeSeries.empty(0, 6)):
        st = gait._step_record(1, SimpleNamespace(idle="b"), Outcome.TARGET_NOT_REACHED, "r", 2.0, 2.0, target, target,
                               target, empty)
        assert (st.base_dx, st.base_backward_m, st.final_tip_error_m, st.final_posture_error_rad) == (0.0, 0.0, 0.0, 0.0)


def _flat_tip_and_phi0():
    robot = preset("planar-6dof")
    chain = dyn.build_chain(robot, root="a")
    phi0 = np.array(robot.initial_joints)
    flat_tip = dyn.tip_pose(chain, chain.create_data(), np.concatenate([[0.0, 0.0, 0.5 * math.pi], phi0]))
    return robot, phi0, flat_tip


def test_place_robot_refuses_a_terrain_arm_b_cannot_reach():
    """A floor 0.5 m below arm a's (beyond a 1 mm step) is out of reach: SimulationError naming arm b's X (where
    the initial posture puts it on a flat floor) and a residual of many millimetres."""
    robot, phi0, flat_tip = _flat_tip_and_phi0()
    cliff = PolylineSurface(np.array([-1.0, 0.15, 0.151, 1.0]), np.array([0.0, 0.0, -0.5, -0.5]))
    with pytest.raises(SimulationError) as info:
        place_robot(robot, cliff, start_x=0.0, phi0=phi0)
    m = re.fullmatch(r"initial placement: cannot put arm b's gripper on the terrain at x = (-?\d+\.\d{3}) m "
                     r"\(residual (\d+\.\d\d) mm, (-?\d+\.\d\d) deg\)", str(info.value))
    assert m, str(info.value)
    assert m.group(1) == f"{flat_tip[0]:.3f}" and float(m.group(2)) > 50.0


@pytest.mark.parametrize("drop, slope_deg, expect_mm, expect_deg", [
    (0.01234, 0.05, "12.34", "0.05"),  # position beyond 0.1 mm, posture within 0.1 deg
    (0.00005, 0.5, "0.05", "0.50"),  # position within 0.1 mm, posture beyond 0.1 deg
])
def test_place_robot_checks_position_and_posture_separately(monkeypatch, drop, slope_deg, expect_mm, expect_deg):
    """With the least-squares step left out (joints kept at phi0), arm b's tip stays where it is on a flat floor;
    a terrain ``drop`` lower there, tilted by ``slope_deg``, leaves exactly that residual, and either part alone
    beyond its limit (0.1 mm, 0.1 deg) is refused, with both numbers in the message."""
    robot, phi0, flat_tip = _flat_tip_and_phi0()
    monkeypatch.setattr(gait, "least_squares", lambda fun, x0, **kw: SimpleNamespace(x=np.array(x0, dtype=float)))
    x_b = float(flat_tip[0])
    s = math.tan(math.radians(slope_deg))
    xs = np.array([-1.0, 0.1, 0.101, 1.0])
    ys = np.array([0.0, 0.0, -drop + s * (0.101 - x_b), -drop + s * (1.0 - x_b)])
    with pytest.raises(SimulationError) as info:
        place_robot(robot, PolylineSurface(xs, ys), start_x=0.0, phi0=phi0)
    assert str(info.value) == (f"initial placement: cannot put arm b's gripper on the terrain at x = {x_b:.3f} m "
                               f"(residual {expect_mm} mm, {expect_deg} deg)")
    assert f"{1000 * math.hypot(0.0, -drop - flat_tip[1]):.2f}" == expect_mm  # the worked residual


def test_place_robot_checks_each_coordinate_of_the_position(monkeypatch):
    """With the joints kept at phi0, an X-only residual (arm b's X moved off a 1 mm connector by 1.3 mm) and a
    Y-only one (a level floor 0.5 mm lower) are each refused, with the residual in mm."""
    robot, phi0, flat_tip = _flat_tip_and_phi0()
    monkeypatch.setattr(gait, "least_squares", lambda fun, x0, **kw: SimpleNamespace(x=np.array(x0, dtype=float)))
    x_f = float(flat_tip[0])
    # a level floor with a 1 mm connector from x_f - 0.3 mm to x_f + 0.7 mm: the grip moves to x_f - 1.3 mm
    connector = PolylineSurface(np.array([-1.0, x_f - 0.0003, x_f + 0.0007, 1.0]), np.zeros(4))
    lower = PolylineSurface(np.array([-1.0, 0.1, 0.101, 1.0]), np.array([0.0, 0.0, -0.0005, -0.0005]))
    for terrain, x_b, mm in ((connector, x_f - 0.0013, "1.30"), (lower, x_f, "0.50")):
        with pytest.raises(SimulationError) as info:
            place_robot(robot, terrain, start_x=0.0, phi0=phi0)
        assert re.fullmatch(re.escape(f"initial placement: cannot put arm b's gripper on the terrain at x = {x_b:.3f} m "
                                      f"(residual {mm} mm, ") + r"-?0\.00 deg\)", str(info.value)), str(info.value)


def test_place_robot_keeps_the_joints_nearest_phi0():
    """Of the postures that put arm b's gripper on its target, placement picks (to 2e-7 rad) the one nearest phi0:
    checked against an independent constrained minimisation (SLSQP) of |phi - phi0|."""
    from scipy.optimize import minimize

    robot, phi0, _ = _flat_tip_and_phi0()
    chain = dyn.build_chain(robot, root="a")
    data = chain.create_data()
    terrain = generate_terrain(TerrainParams(), terrain_rng(0, 0))
    q = place_robot(robot, terrain, start_x=0.0, phi0=phi0)
    root = q[:3]
    x_b = dyn.tip_pose(chain, data, q)[0]  # on the terrain (tested above); its X is the target's
    target = np.array([x_b, terrain.height(x_b), terrain.normal_angle(x_b) - math.pi])

    def gap(phi):
        tip = dyn.tip_pose(chain, data, np.concatenate([root, phi]))
        return np.array([tip[0] - target[0], tip[1] - target[1], _wrapped(tip[2] - target[2])])

    best = minimize(lambda phi: 0.5 * np.sum((phi - phi0) ** 2), phi0, jac=lambda phi: phi - phi0, method="SLSQP",
                    constraints=[{"type": "eq", "fun": gap}], options={"ftol": 1e-15, "maxiter": 500})
    assert best.success and np.max(np.abs(gap(best.x))) < 1e-10
    np.testing.assert_allclose(q[3:], best.x, rtol=0, atol=2e-7)


def test_walk_starts_from_the_configured_joints(monkeypatch):
    """``joints_deg`` is the posture the placement starts from: on a flat floor arm b's tip (the first swing's start)
    lands where that posture puts it, not where the robot's own initial posture would."""
    _recording_planner(monkeypatch, fail_first=10**6)
    robot = preset("planar-6dof")
    joints = (-20.0, -105.0, 30.0, 30.0, -105.0, -15.0)
    chain = dyn.build_chain(robot, root="a")
    tip = dyn.tip_pose(chain, chain.create_data(), np.concatenate([[0.0, 0.0, 0.5 * math.pi], np.radians(joints)]))
    _, _, own_tip = _flat_tip_and_phi0()
    assert abs(tip[0] - own_tip[0]) > 0.005  # the two postures put the tip 5 mm apart
    res = walk(SHORT.replace(joints_deg=joints), terrain=FLAT)
    assert res.steps[0].start[0] == pytest.approx(tip[0], abs=2e-9)
    assert res.steps[0].start[1] == pytest.approx(0.0, abs=2e-9)


def test_walk_simulates_each_step_with_the_documented_inputs(fast_walk, monkeypatch):
    """Each swing is simulated (``simulate_planar``, on the general core) on the chain rooted at the supporting
    gripper, from the logged start state at rest, with the surface tangent at that gripper, the configured axis and
    engine, for swing + settle time from the step's start, reaching the step's target within the tolerances from the
    end of the swing on, logged as step k."""
    from reactionless.sim.planar import simulate_planar as real

    calls, engines = [], []

    def recorder(models, chain, **kwargs):
        calls.append((chain, kwargs))
        phase, used = real(models, chain, **kwargs)
        engines.append(used)
        return phase, used

    monkeypatch.setattr(gait, "simulate_planar", recorder)
    cfg = SHORT.with_engine("fast")
    res = walk(cfg, seed=0, run=2)
    assert res.record() == fast_walk.record()
    s = res.series
    assert len(calls) == 2 and engines == ["fast", "fast"]
    for k, (chain, kw) in enumerate(calls):
        assert kw["engine"] == "fast" and kw["step_index"] == k
        st = res.steps[k]
        first = int(np.flatnonzero(s.step == k)[0])
        assert chain is res.chains["ab"[k]] and chain.root == "ab"[k]
        np.testing.assert_array_equal(kw["q0"], s.q[first])
        np.testing.assert_array_equal(kw["v0"], np.zeros(chain.nv))
        assert np.all(s.step[s.support == k] == k)
        assert kw["tangent_angle"] == res.terrain.slope_angle(s.q[first, 0])
        assert kw["axis"] == "normal"
        assert kw["t0"] == st.t_start and kw["duration"] == cfg.step_time + cfg.settle_time
        assert kw["settings"].dt == cfg.simulation.dt
        reach = kw["reach"]
        np.testing.assert_array_equal(reach.target, st.target)
        assert (reach.pos_tol, reach.ang_tol) == (cfg.pos_tol, pytest.approx(math.radians(cfg.ang_tol_deg)))
        assert reach.t_from == pytest.approx(st.t_start + cfg.step_time, abs=1e-12)


def test_place_robot_solves_the_placement_exactly():
    """The least-squares placement puts arm b's tip on the terrain to 1e-9 m and its posture on the inward normal to
    1e-8 rad (far inside the 0.1 mm / 0.1 deg acceptance), with the joints within 0.5 rad of phi0."""
    robot, phi0, _ = _flat_tip_and_phi0()
    chain = dyn.build_chain(robot, root="a")
    data = chain.create_data()
    for run in range(4):
        terrain = generate_terrain(TerrainParams(), terrain_rng(0, run))
        q = place_robot(robot, terrain, start_x=0.0, phi0=phi0)
        tip = dyn.tip_pose(chain, data, q)
        assert abs(tip[1] - terrain.height(tip[0])) < 1e-9
        assert abs(_wrapped(tip[2] - (terrain.normal_angle(tip[0]) - math.pi))) < 1e-8
        assert np.max(np.abs(q[3:] - phi0)) < 0.5


def test_walk_ends_when_no_swing_can_be_planned(monkeypatch):
    """No ellipse for step 0: the walk ends ``target_not_reached`` at t = 0 with one step record and no samples.

    The reason is ``step 0: no swing trajectory: `` and the planner's error;
    the step aims a stride ahead on the terrain at the start posture, its
    error is that distance; the record shows step 0 ended, none completed.
    """
    calls = _recording_planner(monkeypatch, fail_first=10**6)
    robot, phi0, flat_tip = _flat_tip_and_phi0()
    res = walk(SHORT, terrain=FLAT)
    assert res.terrain is FLAT and res.outcome == Outcome.TARGET_NOT_REACHED
    assert res.reason == ("step 0: no swing trajectory: fail 0 (also at every target within 8 mm, with tolerances "
                          "up to 20 deg)")
    assert len(calls) == 4 * 9  # 4 tolerance levels, 9 distinct targets each on a flat floor
    assert len(res.series) == 0 and res.series.q.shape == (0, 9)
    [st] = res.steps
    assert (st.index, st.arm, st.outcome, st.reason, st.t_start, st.t_end) == (
        0, "b", "target_not_reached", res.reason, 0.0, 0.0)
    np.testing.assert_allclose(st.start, np.round(flat_tip, 9), rtol=0, atol=2e-9)
    np.testing.assert_array_equal(calls[0]["start_pose"], st.start)
    assert st.target == pytest.approx((st.start[0] + SHORT.stride, 0.0, st.start[2]), abs=1e-15)
    assert st.final_tip_error_m == pytest.approx(math.hypot(SHORT.stride, st.start[1]), rel=1e-12)
    assert (st.final_posture_error_rad, st.base_dx, st.base_backward_m) == (0.0, 0.0, 0.0)
    rec = res.record()
    assert (rec["outcome"], rec["steps_completed"], rec["end_step"], rec["t_end_s"]) == ("target_not_reached", 0, 0, 0.0)
    assert (rec["max_final_tip_error_m"], rec["mean_base_dx_m"], rec["max_base_backward_m"]) == (0.0, 0.0, 0.0)
    assert math.isnan(rec["min_u"])


def test_walk_ends_when_the_second_swing_cannot_be_planned(fast_walk, monkeypatch):
    """Step 0 as usual, no ellipse for step 1: the walk keeps step 0's log and adds step 1 at the re-rooted start.

    Step 1 (arm a) begins and ends one sample after step 0 ended, at the old
    grip point, aiming a stride ahead on the terrain; the record counts one
    completed step and averages the base motion over both steps.
    """
    real = gait.plan_swing

    def planner(**kwargs):
        if kwargs["t0"] > 0.0:
            raise TrajectoryError("blocked")
        return real(**kwargs)

    monkeypatch.setattr(gait, "plan_swing", planner)
    res = walk(SHORT.with_engine("fast"), seed=0, run=2)
    s, ref = res.series, fast_walk
    assert res.outcome == Outcome.TARGET_NOT_REACHED and res.reason.startswith("step 1: no swing trajectory: blocked (")
    assert len(res.steps) == 2 and res.steps[0] == ref.steps[0]
    assert np.all(s.step == 0) and np.array_equal(s.q, ref.series.q[ref.series.step == 0])
    st = res.steps[1]
    assert (st.index, st.arm, st.outcome) == (1, "a", "target_not_reached")
    assert st.t_start == st.t_end == pytest.approx(res.steps[0].t_end + 0.001, abs=1e-12)
    np.testing.assert_allclose(st.start[:2], s.q[-1, :2], rtol=0, atol=1e-9)
    x_t = st.start[0] + SHORT.stride
    assert st.target == pytest.approx((x_t, res.terrain.height(x_t), st.start[2]), abs=1e-15)
    rec = res.record()
    assert (rec["steps_completed"], rec["end_step"], rec["t_end_s"]) == (1, 1, res.steps[0].t_end)
    assert rec["max_final_tip_error_m"] == res.steps[0].final_tip_error_m
    assert rec["mean_base_dx_m"] == pytest.approx(res.steps[0].base_dx / 2, rel=1e-12)
    assert rec["max_base_backward_m"] == res.steps[0].base_backward_m


def test_walk_ends_when_a_swing_misses_its_target(fast_walk):
    """A tolerance no swing meets: step 0 runs for swing + settle time and the walk ends ``target_not_reached``,
    the reason giving the tip's distance (mm) and posture error (deg) from the target at the end, and the settle time."""
    cfg = SHORT.replace(step_time=0.3, settle_time=0.05, pos_tol=1e-6).with_engine("fast")
    res = walk(cfg, seed=0, run=2)
    s = res.series
    assert res.outcome == Outcome.TARGET_NOT_REACHED
    [st] = res.steps
    assert st.outcome == "target_not_reached" and st.reason == res.reason
    assert st.t_end == pytest.approx(0.35, abs=1e-9) and len(s) == 351 and s.t[-1] == st.t_end
    e = np.array(st.target) - s.x_h[-1]
    dist, ang = math.hypot(e[0], e[1]), abs(_wrapped(e[2]))
    assert dist > 5e-3  # large enough for the reason's two decimals to show a 0.1 % error
    assert res.reason == f"step 0: tip {1000 * dist:.2f} mm / {math.degrees(ang):.2f} deg from the target 0.05 s after the swing"
    assert st.final_tip_error_m == pytest.approx(dist, rel=1e-12)
    assert st.final_posture_error_rad == pytest.approx(ang, rel=1e-9)
    assert res.record()["max_final_tip_error_m"] == 0.0  # no step completed


def test_walk_ends_when_a_swing_diverges():
    """A joint-rate limit the first swing exceeds: the walk ends with the phase's outcome, its reason prefixed by
    the step, and the step's record at the last logged sample."""
    cfg = SHORT.replace(simulation=SimulationConfig(max_joint_rate=0.05))
    res = walk(cfg, seed=0, run=2)
    s = res.series
    assert res.outcome == Outcome.DIVERGED and res.record()["outcome"] == "diverged"
    assert re.fullmatch(r"step 0: (commanded )?joint rate \S+ rad/s beyond the limit 0\.05 at t = "
                        + re.escape(f"{s.t[-1]:.3f}") + r" s \(w = \S+\)", res.reason), res.reason
    [st] = res.steps
    assert st.outcome == "diverged" and st.reason == res.reason and st.t_end == s.t[-1]
    e = np.array(st.target) - s.x_h[-1]
    assert st.final_tip_error_m == pytest.approx(math.hypot(e[0], e[1]), rel=1e-12)
    bx = s.p_base[:, 0]
    assert st.base_dx == pytest.approx(bx[-1] - bx[0], rel=1e-12, abs=1e-18)


def test_a_phase_that_logs_nothing_ends_the_walk_at_its_start(monkeypatch):
    """A phase that stops before its first sample (a control not finite at once): the walk ends with that
    phase's outcome, and the step's final tip error is measured from where the step started (no sample to
    take it from), not an index error."""
    real = gait.simulate_planar
    calls = []

    def first_phase_empty(models, chain, **phase):
        calls.append(phase["t0"])
        res, used = real(models, chain, **phase)
        empty = dataclasses.replace(res, outcome=Outcome.DIVERGED, reason="control not finite at t = 0.000 s",
                                    series=TimeSeries.empty(0, chain.n), reached=False)
        return empty, used

    monkeypatch.setattr(gait, "simulate_planar", first_phase_empty)
    cfg = WalkConfig(cycles=1, step_time=0.5, settle_time=0.1)
    res = walk(cfg, seed=0)
    assert len(calls) == 1 and res.outcome == Outcome.DIVERGED
    assert res.reason == "step 0: control not finite at t = 0.000 s"
    (step,) = res.steps
    start, target = np.array(step.start), np.array(step.target)
    assert step.final_tip_error_m == pytest.approx(float(np.hypot(*(target - start)[:2])), rel=1e-12)
    assert step.final_tip_error_m > 0.01  # the stride: the tip never left
    assert step.base_dx == 0.0 and step.base_backward_m == 0.0


def test_the_walk_gif_has_a_frame_per_interval_and_the_robot_leaves_no_trail(tmp_path):
    """walk.gif: one frame each ``speed / fps`` seconds of the walk (8 / 15 s), shown 1000 / 15 ms each (60 ms in
    the file: GIF counts in 10 ms), looping.
    The frames are drawn on one background (blitting): in each the robot's blue covers about the same area (a
    background not restored would keep every earlier pose), and it moves; the title is redrawn with the time."""
    from PIL import Image

    from reactionless import plotting

    res = walk(SHORT)
    s = res.series
    path = plotting.walk_animation(res, tmp_path / "walk.gif")
    blue = np.array([31, 119, 180])  # matplotlib's C0
    areas, centres, titles = [], [], []
    with Image.open(path) as gif:
        assert gif.n_frames == len(np.arange(s.t[0], s.t[-1], 8.0 / 15)) > 5
        assert gif.info["duration"] == 60 and gif.info["loop"] == 0  # 67 ms, kept by GIF in whole 10 ms
        for j in range(gif.n_frames):
            gif.seek(j)
            rgb = np.asarray(gif.convert("RGB"), dtype=float)
            mask = np.linalg.norm(rgb - blue, axis=2) < 40
            areas.append(int(mask.sum()))
            centres.append(np.argwhere(mask).mean(axis=0))
            if j in (0, gif.n_frames - 1):
                titles.append(rgb[:40])  # the rows above the axes: the title, redrawn with each frame's time
    assert min(areas) > 100 and max(areas) < 1.5 * min(areas)
    assert np.linalg.norm(centres[-1] - centres[0]) > 5  # pixels: the robot moved
    assert titles[0].min() < 100 and np.abs(titles[0] - titles[1]).max() > 100  # dark text, and it changed
