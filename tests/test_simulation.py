"""Tests of the swing-phase simulation (:mod:`reactionless.simulation`).

Set-up: the paper's 6-DOF robot rooted at gripper ``a`` in its initial posture
(``q0 = [0, 0, pi/2, -15, -105, 30, 30, -105, -15 deg]``), a tip target moving
3 cm along +x in 1 s (a ramp, then held), the paper's gain K = diag(12, 12, 12),
a flat surface (tangent angle 0), 1 s of simulation at dt = 1 ms.

What is checked:

* reactionless motion: with :class:`TaskPriorityRNS` the rigid-grip reaction
  along the chosen axis (``normal`` or ``tangential``) and the supporting
  gripper's momentum along it stay at zero up to the zero-order hold of the
  torque, i.e. four or more orders of magnitude below the reaction across the
  axis and below the same run without reactionless control; the residual is
  first order in dt (halves when dt halves), so it is the hold, not the law;
  at every sample the logged axis reaction is exactly the servo's momentum
  feedback ``km |S H_sm phid|``; the same holds with the spring-damper grip,
  for the rigid-grip reaction and for the spring force itself;
* the baseline :class:`NoReactionless` follows the same tip path but lets
  >100 times more reaction through along the axis;
* the tip follows the ramp with the lag v / K of a type-1 loop;
* determinism: two identical runs give bit-identical logs;
* outcomes: a joint-rate limit or a ``w`` floor ends the run ``DIVERGED`` with
  a reason, a non-finite command too, and only finite rows are ever logged; a
  non-finite or ill-shaped initial state raises :class:`SimulationError`;
* :func:`rk4_step` is fourth order (``y' = -y`` over 1 s to 1e-12 at dt = 1e-3).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest

from reactionless import dynamics as dyn
from reactionless.control import ComputedTorqueServo, NoReactionless, TaskPriorityRNS, selection_matrix
from reactionless.errors import SimulationError
from reactionless.reaction import RigidGrip, SpringDamperGrip
from reactionless.robot import preset
from reactionless.simulation import Outcome, SimSettings, rk4_step, simulate_phase

NX = 3
Q0 = np.concatenate([[0.0, 0.0, np.pi / 2], np.radians([-15.0, -105.0, 30.0, 30.0, -105.0, -15.0])])
STRIDE = np.array([0.03, 0.0, 0.0])  # tip displacement over the ramp [m, m, rad]
RAMP = 1.0  # s
K = 12.0
AXIS_INDEX = {"tangential": 0, "normal": 1}


class LinearTipPath:
    """Desired tip pose moving linearly from ``start`` by ``delta`` over ``duration``, then held."""

    def __init__(self, start, delta, duration):
        self.start = np.asarray(start, dtype=float)
        self.delta = np.asarray(delta, dtype=float)
        self.duration = float(duration)

    def desired(self, t):
        return self.start + np.clip(t / self.duration, 0.0, 1.0) * self.delta

    def desired_velocity(self, t):
        return self.delta / self.duration if 0.0 <= t < self.duration else np.zeros(3)


@lru_cache(maxsize=None)
def chain_for(root: str = "a"):
    chain = dyn.build_chain(preset("planar-6dof"), root=root, gripping=True)
    return chain, chain.create_data()


def initial_state(root: str = "a"):
    if root == "a":
        return Q0.copy(), np.zeros(Q0.size)
    # the same pose of the robot seen from gripper b
    chain_a, data_a = chain_for("a")
    return dyn.reroot_configuration(chain_a, data_a, Q0), np.zeros(Q0.size)


def make_grip(kind: str):
    return RigidGrip() if kind == "rigid" else SpringDamperGrip(kp=3000.0, kc=3000.0)


def make_controller(kind: str):
    return TaskPriorityRNS(K=[K, K, K]) if kind == "rns" else NoReactionless(K=[K, K, K])


def simulate(grip="rigid", axis="normal", controller="rns", *, dt=1e-3, duration=1.0, root="a",
             settings=None, trajectory=None, q0=None, v0=None):
    chain, data = chain_for(root)
    q_init, v_init = initial_state(root)
    q0 = q_init if q0 is None else q0
    v0 = v_init if v0 is None else v0
    if trajectory is None:
        trajectory = LinearTipPath(dyn.tip_pose(chain, data, q_init), STRIDE, RAMP)
    return simulate_phase(
        chain, q0=q0, v0=v0, trajectory=trajectory, controller=make_controller(controller),
        servo=ComputedTorqueServo(), grip=make_grip(grip), axis=axis, tangent_angle=0.0,
        duration=duration, settings=settings or SimSettings(dt=dt),
    )


@lru_cache(maxsize=None)
def cached_run(grip="rigid", axis="normal", controller="rns", dt=1e-3, root="a"):
    """Runs shared between tests (each costs ~0.3 s)."""
    return simulate(grip, axis, controller, dt=dt, root=root)


def selected_momentum(result, axis, *, joints_only: bool):
    """``S p`` at every logged sample; ``joints_only`` drops the root's own rate (``S H_sm phid``)."""
    chain, data = chain_for("a")
    S = selection_matrix(axis, 0.0)
    out = []
    for q, v in zip(result.series.q, result.series.v):
        if joints_only:
            v = np.concatenate([np.zeros(NX), v[NX:]])
        out.append(S @ dyn.root_momentum(chain, data, q, v))
    return np.array(out)


def joint_momentum_norm(result):
    """``|H_sm phid|`` at every sample: the scale of the momentum the robot's motion carries."""
    chain, data = chain_for("a")
    return np.array([np.linalg.norm(dyn.root_momentum(chain, data, q, np.concatenate([np.zeros(NX), v[NX:]])))
                     for q, v in zip(result.series.q, result.series.v)])


# ---------------------------------------------------------------------------- reactionless motion

axes = pytest.mark.parametrize("axis", ["normal", "tangential"])


@axes
def test_rigid_grip_rns_keeps_axis_reaction_at_zero(axis):
    rns = cached_run("rigid", axis, "rns")
    base = cached_run("rigid", axis, "no-rns")
    s = rns.series
    assert rns.outcome is Outcome.COMPLETED, rns.reason
    assert len(s) == 1001 and s.t[-1] == pytest.approx(1.0)
    i, j = AXIS_INDEX[axis], 1 - AXIS_INDEX[axis]
    # the logged axis reaction is the reaction component along the axis (flat surface: T = I)
    np.testing.assert_allclose(s.reaction_axis, np.abs(s.reaction_rigid[:, i]), rtol=0, atol=1e-15)
    peak_axis = np.max(s.reaction_axis)
    peak_cross = np.max(np.abs(s.reaction_rigid[:, j]))
    peak_base = np.max(base.series.reaction_axis)
    assert peak_cross > 0.05  # the motion really loads the gripper (~0.1-0.6 N)
    # Zero along the axis, up to the zero-order hold of the torque (see the dt test below).
    assert peak_axis < 1e-4 * peak_cross
    assert peak_axis < 1e-4 * peak_base
    # The baseline lets the reaction through along the axis.
    assert peak_base > 100 * peak_axis
    assert peak_base > 0.05


@axes
def test_rigid_grip_rns_keeps_selected_momentum_at_zero(axis):
    """``S H_sm phid`` (the gripper's momentum along the axis, root held still) stays at zero."""
    rns = cached_run("rigid", axis, "rns")
    s = rns.series
    # the rigid plant never moves the root
    np.testing.assert_array_equal(s.q[:, :NX], np.broadcast_to(Q0[:NX], (len(s), NX)))
    np.testing.assert_array_equal(s.v[:, :NX], 0.0)
    p_axis = selected_momentum(rns, axis, joints_only=True)[:, 0]
    scale = np.max(joint_momentum_norm(rns))
    assert scale > 1e-2  # the arm carries real momentum (~0.03-0.06 kg m/s)
    assert np.max(np.abs(p_axis)) < 1e-4 * scale
    # the baseline's momentum along the axis is of the order of the whole momentum
    p_base = selected_momentum(cached_run("rigid", axis, "no-rns"), axis, joints_only=True)[:, 0]
    assert np.max(np.abs(p_base)) > 1e3 * np.max(np.abs(p_axis))
    # At every sample the logged axis reaction is exactly the servo's momentum feedback:
    # S (H_sm phidd + c_s) = -km S H_sm phid.
    km = ComputedTorqueServo().km
    np.testing.assert_allclose(s.reaction_axis, km * np.abs(p_axis), rtol=1e-6, atol=1e-12 * np.max(np.abs(s.reaction_rigid)))


@axes
def test_axis_residual_is_first_order_in_dt(axis):
    """The residual reaction comes from holding the torque over a step: it halves with dt."""
    coarse = cached_run("rigid", axis, "rns", dt=1e-3)
    fine = cached_run("rigid", axis, "rns", dt=5e-4)
    ratio = np.max(coarse.series.reaction_axis) / np.max(fine.series.reaction_axis)
    assert 1.8 < ratio < 2.2
    # the motion itself is converged: the two tip paths agree far below the stride
    assert np.max(np.abs(coarse.series.x_h[-1] - fine.series.x_h[-1])) < 1e-6


@axes
def test_spring_grip_rns_keeps_axis_reaction_at_zero(axis):
    rns = cached_run("spring", axis, "rns")
    base = cached_run("spring", axis, "no-rns")
    s, sb = rns.series, base.series
    assert rns.outcome is Outcome.COMPLETED, rns.reason
    i, j = AXIS_INDEX[axis], 1 - AXIS_INDEX[axis]
    # the gripper floats on the spring, but barely (1000 kg, 1e9 kg m^2 on 3000 N/m)
    assert np.max(np.abs(s.q[:, :2] - Q0[:2])) < 1e-3
    assert np.max(np.abs(s.v[:, :NX])) > 0.0
    # the rigid-grip reaction along the axis
    peak_axis = np.max(s.reaction_axis)
    assert peak_axis < 1e-4 * np.max(np.abs(s.reaction_rigid[:, j]))
    assert np.max(sb.reaction_axis) > 100 * peak_axis
    # the spring force along the axis (what the paper plots)
    spring_axis = np.max(np.abs(s.reaction_spring[:, i]))
    spring_cross = np.max(np.abs(s.reaction_spring[:, j]))
    spring_base = np.max(np.abs(sb.reaction_spring[:, i]))
    assert spring_cross > 1e-2
    assert spring_axis < 1e-4 * spring_cross
    assert spring_base > 100 * spring_axis
    # the logged spring force is eq. 24 on the logged state
    grip = make_grip("spring")
    F = np.array([grip.force(q[:NX], v[:NX], Q0[:NX]) for q, v in zip(s.q, s.v)])
    np.testing.assert_allclose(s.reaction_spring, F, rtol=1e-12, atol=1e-15)
    # the servo's momentum feedback, as in the rigid case (joint part of the momentum)
    km = ComputedTorqueServo().km
    p_axis = selected_momentum(rns, axis, joints_only=True)[:, 0]
    np.testing.assert_allclose(s.reaction_axis, km * np.abs(p_axis), rtol=1e-6, atol=1e-12 * np.max(np.abs(s.reaction_rigid)))


def test_rns_holds_when_rooted_at_b():
    """The same pose walked from gripper b: still reactionless along the normal."""
    rns = cached_run("rigid", "normal", "rns", root="b")
    base = cached_run("rigid", "normal", "no-rns", root="b")
    assert rns.outcome is Outcome.COMPLETED, rns.reason
    assert np.max(rns.series.reaction_axis) < 1e-4 * np.max(np.abs(rns.series.reaction_rigid[:, 0]))
    assert np.max(base.series.reaction_axis) > 100 * np.max(rns.series.reaction_axis)


@pytest.mark.parametrize("controller", ["rns", "no-rns"])
def test_tip_follows_the_ramp_with_type_1_lag(controller):
    """A ramp of rate v followed by a loop of gain K lags by v / K once the transient (e^{-K t}) is gone."""
    res = cached_run("rigid", "normal", controller)
    s = res.series
    lag = STRIDE[0] / RAMP / K  # 2.5 mm
    np.testing.assert_allclose(s.x_d[-1], res.series.x_d[0] + STRIDE, atol=1e-15)
    err = s.x_d[-1] - s.x_h[-1]
    assert err[0] == pytest.approx(lag, rel=2e-2)
    assert abs(err[1]) < 0.05 * lag and abs(err[2]) < 1e-3
    # the tip starts where the robot is: no initial error
    np.testing.assert_allclose(s.x_h[0], s.x_d[0], atol=1e-15)


# ---------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("grip", ["rigid", "spring"])
def test_identical_runs_are_bit_identical(grip):
    a = simulate(grip, "normal", "rns", duration=0.3)
    b = simulate(grip, "normal", "rns", duration=0.3)
    assert a.outcome is b.outcome and a.reason == b.reason
    for name in a.series.__dataclass_fields__:
        assert np.array_equal(getattr(a.series, name), getattr(b.series, name)), name
    assert np.array_equal(a.q, b.q) and np.array_equal(a.v, b.v)


# ---------------------------------------------------------------------------- outcomes


def assert_finite_log(result):
    for name in result.series.__dataclass_fields__:
        assert np.all(np.isfinite(getattr(result.series, name))), name


def test_joint_rate_limit_ends_run_diverged():
    res = simulate(settings=SimSettings(max_joint_rate=1e-3), duration=1.0)
    assert res.outcome is Outcome.DIVERGED
    assert "joint rate" in res.reason
    assert 0 < len(res.series) < 1001
    assert res.t_end < 1.0
    assert_finite_log(res)
    # the run stopped at the first sample whose (measured or commanded) rate broke the limit
    rates = np.maximum(np.max(np.abs(res.series.v[:, NX:]), axis=1), np.max(np.abs(res.series.phid_d), axis=1))
    assert rates[-1] > 1e-3 and np.all(rates[:-1] <= 1e-3)


def test_w_floor_ends_run_diverged():
    res = simulate(settings=SimSettings(min_w=1.0), duration=0.2)
    assert res.outcome is Outcome.DIVERGED
    assert "w =" in res.reason
    assert len(res.series) == 1 and res.series.w[0] < 1.0
    assert_finite_log(res)


class BrokenPath(LinearTipPath):
    """A trajectory whose target turns NaN at t = 0.1 s."""

    def desired(self, t):
        return np.full(3, np.nan) if t >= 0.1 - 1e-12 else super().desired(t)


def test_non_finite_command_ends_run_diverged_without_logging_it():
    chain, data = chain_for("a")
    path = BrokenPath(dyn.tip_pose(chain, data, Q0), STRIDE, RAMP)
    res = simulate(trajectory=path, duration=0.3)
    assert res.outcome is Outcome.DIVERGED
    assert "non-finite" in res.reason
    assert len(res.series) == 100  # samples 0 .. 0.099 s
    assert_finite_log(res)
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.v))


@pytest.mark.parametrize("bad", ["nan_q", "inf_v", "short_q"])
def test_bad_initial_state_raises(bad):
    q0, v0 = Q0.copy(), np.zeros(Q0.size)
    if bad == "nan_q":
        q0[4] = np.nan
    elif bad == "inf_v":
        v0[5] = np.inf
    else:
        q0 = q0[:-1]
    for grip in ("rigid", "spring"):
        with pytest.raises(SimulationError, match="initial state"):
            simulate(grip, q0=q0, v0=v0, duration=0.01)


def test_rigid_grip_with_moving_root_raises():
    v0 = np.zeros(Q0.size)
    v0[0] = 1e-3
    with pytest.raises(SimulationError, match="initial state"):
        simulate("rigid", v0=v0, duration=0.01)


# ---------------------------------------------------------------------------- integrator


def integrate(f, y0, dt, t_end):
    y = np.asarray(y0, dtype=float)
    for _ in range(int(round(t_end / dt))):
        y = rk4_step(f, y, dt)
    return y


def test_rk4_exponential_decay():
    y = integrate(lambda y: -y, np.array([1.0]), 1e-3, 1.0)
    assert abs(y[0] - math.exp(-1.0)) < 1e-12


def test_rk4_is_fourth_order():
    errors = [abs(integrate(lambda y: -y, np.array([1.0]), dt, 1.0)[0] - math.exp(-1.0)) for dt in (0.1, 0.05, 0.025)]
    for coarse, fine in zip(errors, errors[1:]):
        assert 14.0 < coarse / fine < 18.0  # 2^4 = 16
    # a vector system: the harmonic oscillator over one period
    y = integrate(lambda y: np.array([y[1], -y[0]]), np.array([1.0, 0.0]), 2 * math.pi / 1000, 2 * math.pi)
    np.testing.assert_allclose(y, [1.0, 0.0], rtol=0, atol=2e-10)  # ~ T h^4 / 120 = 8e-11
