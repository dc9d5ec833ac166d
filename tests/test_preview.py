"""The swing preview (reactionless.plan.preview) and the hold choice it drives (gait.plan_step's check).

The preview integrates the law on the kinematics; its references here are
independent of it: the dynamic simulation of the same swing (both engines),
and, on the terrain of seed 0, run 38, the walk that diverges where the
preview says the law will.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
from hypothesis import given, settings, strategies as st
import pytest

from reactionless import dynamics as dyn
from reactionless import gait
from reactionless.config import TrajectoryConfig, build_runtime
from reactionless.errors import ConfigError, TrajectoryError
from reactionless.laws import make
from reactionless.plan.preview import SwingPreview, preview_swing
from reactionless.surface import PolylineSurface

from planar_engines import needs_engine

FLAT = PolylineSurface.flat(0.0, x_range=(-1.0, 1.0))
SWING = gait.WalkConfig(cycles=1, step_time=4.0, settle_time=1.0).with_control(axis="normal")
LIMITS = dict(w_min=1e-3, max_rate=2 * math.pi, pos_tol=1e-3, ang_tol=math.radians(1.0))


def _first_swing(cfg, terrain):
    """The walk's first swing: its chain, start configuration, plan, and the walk itself."""
    result = gait.walk(cfg, terrain=terrain)
    s = result.series
    rows = np.flatnonzero(s.step == 0)
    chain = result.chains["a"]
    q0 = s.q[rows[0]]
    start = np.round(dyn.tip_pose(chain, chain.create_data(), q0), 9)
    traj, target = gait.plan_step(cfg, terrain, start, 0.0)
    return chain, q0, traj, target, result, rows


@pytest.fixture(scope="module")
def flat_swing():
    return _first_swing(SWING, FLAT)


@pytest.mark.parametrize("engine", ["reference", pytest.param("fast", marks=needs_engine)])
def test_preview_ends_where_the_dynamic_swing_ends(engine, flat_swing):
    """On flat ground the kinematic preview (perfect servo, Euler at 20 ms) ends within 3e-4 rad of the
    simulated robot (RK4 at 1 ms, the servo's lag, the spring grip), after the same 4 s, with the same w."""
    cfg = SWING.with_engine(engine)
    chain, q0, traj, target, result, rows = _first_swing(cfg, FLAT) if engine == "reference" else flat_swing
    rt = build_runtime(cfg)
    seen = preview_swing(chain, rt.controller, q0, traj, axis="normal", tangent_angle=0.0, swing_time=4.0,
                         settle_time=1.0, **LIMITS)
    s = result.series
    assert seen.passed
    assert seen.duration == pytest.approx(s.t[rows[-1]] - s.t[rows[0]], abs=0.02)
    np.testing.assert_allclose(seen.q_end[3:], s.q[rows[-1], 3:], rtol=0, atol=3e-4)
    np.testing.assert_array_equal(seen.q_end[:3], q0[:3])  # the supporting gripper is held still
    assert seen.w_min == pytest.approx(s.w[rows].min(), rel=1e-3)
    assert seen.position_error <= 1e-3 and seen.posture_error <= math.radians(1.0)


def test_preview_keeps_the_held_axis_reactionless(flat_swing):
    """The previewed law is the walk's: along its swing the centre of mass of the moving bodies keeps its height
    along the supporting surface's normal (the normal axis held), up to explicit Euler's first-order drift:
    about 7 um at 20 ms, a quarter of it at 5 ms, against more than 0.1 mm moved by the law without it."""
    chain, q0, traj, _, _, _ = flat_swing
    rt = build_runtime(SWING)

    def com_height(q):
        return dyn.moving_com(chain, chain.create_data(), q)[1]

    def drift(law, dt):
        seen = preview_swing(chain, law, q0, traj, axis="normal", tangent_angle=0.0, swing_time=4.0,
                             settle_time=1.0, **LIMITS, dt=dt)
        return abs(com_height(seen.q_end) - com_height(q0))

    coarse, fine = drift(rt.controller, 0.02), drift(rt.controller, 0.005)
    assert coarse < 2e-5 and fine < coarse / 3
    assert drift(make("no-rns", K=(12.0, 12.0, 12.0)), 0.02) > 1e-4  # the check sees a moving centre of mass


def test_preview_of_qp_is_its_nominal_law(flat_swing):
    """``qp`` holding the axis previews as eq. 13 (its nominal law), number for number."""
    chain, q0, traj, _, _, _ = flat_swing
    kw = dict(axis="normal", tangent_angle=0.0, swing_time=4.0, settle_time=1.0, **LIMITS)
    K = (12.0, 12.0, 12.0)
    a = preview_swing(chain, make("qp", K=K, hold_axis=True), q0, traj, **kw)
    b = preview_swing(chain, make("paper", K=K), q0, traj, **kw)
    np.testing.assert_array_equal(a.q_end, b.q_end)
    assert (a.w_min, a.max_rate, a.duration) == (b.w_min, b.max_rate, b.duration)


def test_each_pass_limit_alone_fails_the_flat_swing(flat_swing):
    """The flat swing passes with no settle time (w >= 6.7e-3, rates <= 0.13 rad/s, the tip within 0.2 mm at the
    swing's end); each limit set just inside what it reached fails it on its own, the others unchanged."""
    chain, q0, traj, _, _, _ = flat_swing
    rt = build_runtime(SWING)
    kw = dict(axis="normal", tangent_angle=0.0, swing_time=4.0, settle_time=0.0)
    ok = preview_swing(chain, rt.controller, q0, traj, **kw, **LIMITS)
    assert ok.passed and ok.duration == pytest.approx(4.0, abs=1e-9)
    for name, value in [("w_min", 1.01 * ok.w_min), ("max_rate", 0.99 * ok.max_rate),
                        ("pos_tol", 0.99 * ok.position_error), ("ang_tol", 0.99 * ok.posture_error)]:
        seen = preview_swing(chain, rt.controller, q0, traj, **kw, **{**LIMITS, name: value})
        assert not seen.passed, name
        if name != "max_rate":  # the others run the whole swing: the same numbers
            assert (seen.w_min, seen.position_error) == (ok.w_min, ok.position_error)


def test_preview_fails_a_swing_it_cannot_finish(flat_swing):
    """Too short a settle time for a 1 s swing with gains 0.5: the tip is still far off at the end, so the
    preview does not pass and says how far; its duration is the swing and the whole settle time."""
    chain, q0, traj, _, _, _ = flat_swing
    slow = make("paper", K=(0.5, 0.5, 0.5))
    seen = preview_swing(chain, slow, q0, dataclasses.replace(traj, duration=1.0), axis="normal", tangent_angle=0.0,
                         swing_time=1.0, settle_time=0.1, **LIMITS)
    assert not seen.passed
    assert seen.position_error > 1e-3
    assert seen.duration == pytest.approx(1.1, abs=1e-9)


# ------------------------------------------------------------ seed 0, run 38: where eq. 13 diverges
NORMAL = gait.WalkConfig(cycles=2).with_control(axis="normal")
RUN = 38


@pytest.fixture(scope="module")
def run38():
    return {preview: gait.walk(NORMAL.replace(trajectory=TrajectoryConfig(preview=preview)), seed=0, run=RUN)
            for preview in (False, True)}


@needs_engine
def test_the_nominal_hold_of_step_2_diverges_and_its_preview_says_so(run38):
    """Without the preview, the walk on run 38 diverges in step 2 (w -> 3e-4). The preview of that same swing,
    from the same configuration, falls below w = 1e-3: it would have refused the hold."""
    plain = run38[False]
    assert plain.outcome.value == "diverged" and plain.steps[-1].index == 2
    s = plain.series
    rows = np.flatnonzero(s.step == 2)
    chain = plain.chains["a"]
    q0 = s.q[rows[0]]
    start = np.round(dyn.tip_pose(chain, chain.create_data(), q0), 9)
    traj, target = gait.plan_step(NORMAL, plain.terrain, start, float(s.t[rows[0]]))
    np.testing.assert_allclose(target, plain.steps[2].target, rtol=0, atol=1e-12)  # the hold the walk took
    rt = build_runtime(NORMAL)
    seen = preview_swing(chain, rt.controller, np.round(q0, 9), traj, axis="normal",
                         tangent_angle=float(plain.terrain.slope_angle(q0[0])), swing_time=8.0, settle_time=2.0,
                         **LIMITS, dt=0.02)
    assert not seen.passed and seen.w_min < 1e-3


@needs_engine
def test_with_the_preview_the_walk_completes_within_the_search(run38):
    """With ``trajectory.preview`` the same walk completes its 4 steps, ``w`` never below the preview's 1e-3, each
    hold within ``target_search`` (8 mm, plus ``grip_x``'s 1 mm margin) of the nominal one a stride ahead."""
    seen = run38[True]
    assert seen.outcome.value == "completed" and len(seen.steps) == 4
    assert min(seen.series.w) > 1e-3
    for step in seen.steps:
        assert abs(step.target[0] - (step.start[0] + NORMAL.stride)) <= 0.009 + 1e-12


# ------------------------------------------------------------ plan_step with a check
SLOPE = PolylineSurface.flat(0.0, x_range=(-1.0, 1.0))
START = np.array([0.2, 0.0, -0.5 * math.pi])


def _fake(monkeypatch, fail_ellipse=()):
    calls = []

    def fake(**kwargs):
        calls.append(kwargs)
        if len(calls) - 1 in fail_ellipse:
            raise TrajectoryError(f"fail {len(calls) - 1}")
        return f"TRAJ{len(calls) - 1}"

    monkeypatch.setattr(gait, "plan_swing", fake)
    return calls


def _preview(w, passed):
    return SwingPreview(w_min=w, max_rate=0.1, position_error=0.0, posture_error=0.0, duration=1.0,
                        q_end=np.zeros(9), passed=passed)


def test_plan_step_takes_the_first_hold_whose_check_passes(monkeypatch):
    """Holds are checked in the planner's order (nominal, then nearest first); the first that passes is taken."""
    calls = _fake(monkeypatch)
    seen = []

    def check(traj, target):
        seen.append((traj, target[0]))
        return _preview(5e-3, passed=len(seen) == 3)

    traj, target = gait.plan_step(SWING, SLOPE, START, 0.0, check=check)
    assert traj == "TRAJ2" and len(calls) == 3
    assert [x for _, x in seen] == pytest.approx([0.24, 0.238, 0.242], abs=1e-12)
    assert target[0] == pytest.approx(0.242, abs=1e-12)


def test_plan_step_without_a_passing_hold_takes_the_one_with_the_highest_w(monkeypatch):
    """No hold passes: the one whose preview kept w highest is walked (the walk then says whether it holds);
    a hold an ellipse reached at the first tolerances is not planned again at the relaxed ones."""
    calls = _fake(monkeypatch, fail_ellipse={1})
    ws = iter([2e-4, 7e-4, 3e-4, 1e-4, 5e-4, 6e-4, 1e-5, 2e-5, 3e-5, 4e-5, 5e-5])

    def check(traj, target):
        return _preview(next(ws), passed=False)

    cfg = SWING.replace(trajectory=TrajectoryConfig(relax_deg=(5.0,), target_search=0.008))
    traj, target = gait.plan_step(cfg, SLOPE, START, 0.0, check=check)
    xs = [c["target_pose"][0] for c in calls]
    # nine holds at 2 deg (the second has no ellipse), then only that one again at 5 deg
    assert xs == pytest.approx([0.24, 0.238, 0.242, 0.236, 0.244, 0.234, 0.246, 0.232, 0.248, 0.238], abs=1e-12)
    assert traj == "TRAJ2"  # w 7e-4: the second checked, the third planned


def test_plan_step_with_a_check_still_raises_when_no_ellipse_reaches(monkeypatch):
    _fake(monkeypatch, fail_ellipse=set(range(100)))
    with pytest.raises(TrajectoryError, match=r"^fail 0 \(also at every target within 8 mm"):
        gait.plan_step(SWING, SLOPE, START, 0.0, check=lambda traj, target: _preview(1.0, True))


# ------------------------------------------------------------ configuration
@pytest.mark.parametrize("field, value, message", [
    ("preview", 1, "trajectory.preview: expected true or false"),
    ("preview_w_min", -1e-3, "trajectory.preview_w_min: must be >= 0"),
    ("preview_dt", 0.0, "trajectory.preview_dt: must be > 0"),
    ("preview_dt", float("nan"), "trajectory.preview_dt: expected a finite number"),
])
def test_preview_settings_are_checked(field, value, message):
    with pytest.raises(ConfigError, match=f"^{message}"):
        TrajectoryConfig(**{field: value})


def test_preview_is_off_by_default_and_read_from_toml(tmp_path):
    assert gait.WalkConfig().trajectory.preview is False
    path = tmp_path / "c.toml"
    path.write_text("[trajectory]\npreview = true\npreview_w_min = 2e-3\n")
    cfg = gait.load_walk_config(path)
    assert cfg.trajectory.preview is True and cfg.trajectory.preview_w_min == 2e-3
    assert cfg.trajectory.preview_dt == 0.02 and cfg.trajectory.target_search == 0.008


def test_a_spatial_walk_refuses_the_preview():
    from reactionless.spatial_walk import SpatialWalkConfig

    with pytest.raises(ConfigError, match="^trajectory.preview: the swing preview is for planar walks only"):
        SpatialWalkConfig(trajectory=TrajectoryConfig(preview=True))


def test_a_hold_passes_only_if_the_next_step_then_has_one(monkeypatch):
    """The walk's check looks one step ahead: a hold whose own preview passes is taken only if, from where its
    preview ends (re-rooted at the new grip), one of the next step's candidate holds passes too; every one of
    them is tried before the hold is refused, and the last step of a walk has no look-ahead."""
    from types import SimpleNamespace

    from reactionless.config import initial_joints
    from reactionless.robot import resolve_robot

    cfg = NORMAL.replace(trajectory=TrajectoryConfig(preview=True))
    robot = resolve_robot(cfg.robot)
    chains = {root: dyn.build_chain(robot, root=root) for root in ("a", "b")}
    q = gait.place_robot(robot, FLAT, start_x=0.0, phi0=initial_joints(robot, None))
    calls, next_passes = [], {"at": None}

    def fake_preview(chain, controller, q0, traj, **kw):
        calls.append((chain.root, traj.t0))
        k = sum(1 for root, _ in calls if root == "b")
        passed = chain.root == "a" or k == next_passes["at"]
        return SwingPreview(w_min=5e-3, max_rate=0.1, position_error=0.0, posture_error=0.0, duration=8.5,
                            q_end=q.copy(), passed=passed)

    monkeypatch.setattr(gait, "preview_swing", fake_preview)
    monkeypatch.setattr(gait, "plan_swing", lambda **kw: SimpleNamespace(t0=kw["t0"]))
    check = gait._preview_check(cfg, build_runtime(cfg), FLAT, chains)
    this = SimpleNamespace(t0=2.0)

    assert not check(chains["a"], q, False)(this, None).passed  # no hold of the next step passes
    assert [root for root, _ in calls] == ["a"] + ["b"] * 9  # the 9 holds within 8 mm
    assert {t for root, t in calls if root == "b"} == {2.0 + 8.5 + 1e-3}  # the next step starts after this one

    calls.clear()
    next_passes["at"] = 3
    assert check(chains["a"], q, False)(this, None).passed
    assert [root for root, _ in calls] == ["a", "b", "b", "b"]

    calls.clear()
    next_passes["at"] = None
    assert check(chains["a"], q, True)(this, None).passed  # the walk's last step
    assert calls == [("a", 2.0)]


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0), min_size=9, max_size=9))
def test_moving_com_is_the_whole_robots_without_the_root_body(q):
    """Pinocchio's centre of mass of the free-floating chain (the supporting gripper at its real mass) equals the
    mass-weighted mean of the gripper's own centre and ``moving_com``."""
    from reactionless.robot import resolve_robot

    chain = dyn.build_chain(resolve_robot("planar-6dof"), root="a", gripping=False)
    q = np.array(q)
    data = chain.create_data()
    whole = pin.centerOfMass(chain.model, data, q)[:2]
    root = chain.model.inertias[dyn.NX]
    grip_centre = data.oMi[dyn.NX].act(root.lever)[:2]
    total = pin.computeTotalMass(chain.model)
    moving = dyn.moving_com(chain, chain.create_data(), q)
    np.testing.assert_allclose(whole * total, root.mass * grip_centre + (total - root.mass) * moving, rtol=0,
                               atol=1e-12)


def test_height_rank_in_worked_numbers():
    """The hold's rank: |h + stride/2 (tan a_S + tan a_T) - (y_T - y_P)/2 - height|. On a terrain inclined by
    10 deg at the support and at the hold, a stride of 40 mm: each swing raises the centre of mass by
    20 mm tan(10 deg) = 3.527 mm."""
    from reactionless.config import initial_joints
    from reactionless.robot import resolve_robot

    robot = resolve_robot("planar-6dof")
    chain = dyn.build_chain(robot, root="a")
    data = chain.create_data()
    q = gait.place_robot(robot, FLAT, start_x=0.0, phi0=initial_joints(robot, None))
    tip = dyn.tip_pose(chain, data, q)
    h = gait.com_height(chain, data, q, float(tip[1]))
    assert h == pytest.approx(dyn.moving_com(chain, data, q)[1], abs=1e-15)  # both grips at y = 0
    slope = PolylineSurface(np.array([-1.0, 1.0]), np.array([-1.0, 1.0]) * math.tan(math.radians(10.0)))
    rank = gait._height_rank(NORMAL, slope, chain, data, q, height=0.05)
    rise = 0.02 * math.tan(math.radians(10.0))
    target = np.array([0.3, 0.004, 0.0])
    assert rank(target) == pytest.approx(abs(h + 2 * rise - 0.5 * (0.004 - tip[1]) - 0.05), abs=1e-15)
    flat_rank = gait._height_rank(NORMAL, FLAT, chain, data, q, height=h)
    assert flat_rank(np.array([0.3, 0.0, 0.0])) == pytest.approx(0.0, abs=1e-15)
    assert flat_rank(np.array([0.3, 0.01, 0.0])) == pytest.approx(0.005, abs=1e-15)  # a higher hold: 5 mm lower


def test_plan_step_checks_the_holds_in_the_order_of_their_rank(monkeypatch):
    """With a rank, every candidate is planned first, then checked from the lowest rank; ties keep the planner's
    order."""
    calls = _fake(monkeypatch)
    seen = []

    def check(traj, target):
        seen.append(round(float(target[0]), 6))
        return _preview(5e-3, passed=len(seen) == 3)

    check.rank = lambda target: round(abs(float(target[0]) - 0.245), 6) // 0.002  # 0.244 / 0.246 tie, then 0.242 / 0.248
    traj, target = gait.plan_step(SWING, SLOPE, START, 0.0, check=check)
    assert len(calls) == 9  # all planned before any check
    assert seen == [0.244, 0.246, 0.242]
    assert target[0] == pytest.approx(0.242, abs=1e-12)


@needs_engine
def test_the_walk_ranks_holds_by_its_start_height_and_looks_ahead_except_on_its_last_step(monkeypatch):
    """What the walk hands its preview: the centre of mass's height above the two grips at the start (here both on
    the floor at y = 0, so Pinocchio's centre of mass of the moving bodies), a rank that makes the hold differ
    from the nominal one, and ``last`` on the walk's last step only. The nominal hold of step 0 is on a 5 mm ledge;
    the holds below it leave the centre of mass at its start height, the ledge 2.5 mm lower, so the ranked walk
    grips below the ledge. Every preview passes here, so the choice is the rank's alone."""
    from reactionless.config import initial_joints
    from reactionless.robot import resolve_robot

    ledge = PolylineSurface(np.array([-1.0, 0.317, 0.3171, 1.0]), np.array([0.0, 0.0, 0.005, 0.005]))
    cfg = gait.WalkConfig(cycles=1).with_control(axis="normal").replace(trajectory=TrajectoryConfig(preview=True))
    robot = resolve_robot(cfg.robot)
    q = gait.place_robot(robot, ledge, start_x=0.0, phi0=initial_joints(robot, None))
    free = dyn.build_chain(robot, root="a", gripping=False)
    data = free.create_data()
    whole, total = pin.centerOfMass(free.model, data, q)[1], pin.computeTotalMass(free.model)
    root = free.model.inertias[dyn.NX]
    expected = (whole * total - root.mass * data.oMi[dyn.NX].act(root.lever)[1]) / (total - root.mass)

    seen = {"height": [], "last": []}
    real_check = gait._preview_check

    def spy(cfg_, rt, terrain, chains, height=None):
        seen["height"].append(height)
        inner = real_check(cfg_, rt, terrain, chains, height)

        def check(chain, q_, last):
            seen["last"].append(last)
            return inner(chain, q_, last)
        return check

    def passes(chain, controller, q0, traj, **kw):
        return SwingPreview(w_min=5e-3, max_rate=0.1, position_error=0.0, posture_error=0.0, duration=5.0,
                            q_end=np.array(q0, dtype=float), passed=True)

    monkeypatch.setattr(gait, "_preview_check", spy)
    monkeypatch.setattr(gait, "preview_swing", passes)
    result = gait.walk(cfg, terrain=ledge)

    assert seen["height"] == [pytest.approx(expected, abs=1e-12)]
    assert seen["last"] == [False, True][:len(result.steps)] and len(result.steps) == 2
    start = np.array(result.steps[0].start)
    nominal = gait.plan_step(cfg, ledge, start, 0.0)[1]
    assert nominal[0] == pytest.approx(start[0] + cfg.stride, abs=1e-12)
    assert nominal[1] == pytest.approx(0.005, abs=1e-12)
    target = result.steps[0].target
    assert target[0] < 0.317 and target[1] == pytest.approx(0.0, abs=1e-12)  # below the ledge
