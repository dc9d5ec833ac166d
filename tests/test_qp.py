"""The reaction-bounded law ``qp`` (:mod:`reactionless.qp`).

Checked against what does not come from the law: the QP's answer against the closed form of its KKT
system (numpy) and against a second solver; eq. 13 where no limit is active; every constraint on the
simulated run's own log, sample by sample; the grip-wrench prediction against the wrench the simulation
logs; the spring's force gain against a simulated worst-case input; an infeasible QP's outcome.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.util

import numpy as np
import pytest

from reactionless import dynamics as dyn
from reactionless import laws
from reactionless.config import ControlConfig, initial_joints
from reactionless.control import ComputedTorqueServo, TaskPriorityRNS
from reactionless.errors import ConfigError
from reactionless.gait import WalkConfig, place_robot, plan_step, terrain_rng
from reactionless.qp import SOLVERS, GripQP, QPProblem, grip_bounds, predicted_grip_wrench, spring_force_gain
from reactionless.reaction import GripLimits, RigidGrip, SpringDamperGrip
from reactionless.records import Outcome
from reactionless.robot import resolve_robot
from reactionless.sim import simulate
from reactionless.sim.phase import simulate_spatial_phase
from reactionless.sim.planar import PlanarModels, planar_phase
from reactionless.simulation import SimSettings
from reactionless.surface import generate_terrain


_ENGINE_BUILT = importlib.util.find_spec("reactionless._engine") is not None


@functools.lru_cache(maxsize=2)
def _first_step(run: int = 0):
    """planar-6dof on seed 0's terrain ``run``: the models, the chain rooted at a, the start state and the first swing.

    Planned single-threaded, as the walk plans (the planner's SLSQP can pick another hold when BLAS's threads
    round otherwise: run 11's first target is 0.321 m single-threaded, 0.317 m with threads)."""
    from reactionless._threads import single_threaded

    with single_threaded():
        return _plan_first_step(run)


def _plan_first_step(run: int):
    cfg = WalkConfig()
    robot = resolve_robot(cfg.robot)
    terrain = generate_terrain(cfg.terrain, terrain_rng(0, run))
    chain = dyn.build_chain(robot, root="a")
    q = place_robot(robot, terrain, start_x=cfg.start_x, phi0=initial_joints(robot, cfg.joints_deg))
    start = np.round(dyn.tip_pose(chain, chain.create_data(), q), 9)
    traj, _ = plan_step(cfg, terrain, start, 0.0)
    return PlanarModels(robot), chain, q, traj, float(terrain.slope_angle(q[0]))


def _phase(controller, *, grip=None, limits=GripLimits(), duration=0.4, axis="normal", v0=None, run=0,
           max_joint_rate=SimSettings.max_joint_rate):
    models, chain, q, traj, tangent = _first_step(run)
    return planar_phase(models, chain, q0=q, v0=np.zeros(chain.nv) if v0 is None else v0, trajectory=traj,
                        controller=controller, servo=ComputedTorqueServo(), grip=grip or RigidGrip(), axis=axis,
                        tangent_angle=tangent, duration=duration,
                        settings=SimSettings(grip_limits=limits, max_joint_rate=max_joint_rate))


class Recording:
    """A law that runs ``law`` and keeps what it saw and gave at every sample (the loop calls it once per sample)."""

    def __init__(self, law):
        self.law, self.name, self.reactionless, self.calls = law, law.name, law.reactionless, []

    def __call__(self, inp):
        out = self.law(inp)
        self.calls.append((inp, out))
        return out


def _kkt(P, q, A_eq, b_eq):
    """The minimiser of 1/2 a^T P a + q^T a subject to A_eq a = b_eq, from its KKT system (numpy's solve)."""
    n, k = P.shape[0], A_eq.shape[0]
    K = np.block([[P, A_eq.T], [A_eq, np.zeros((k, k))]])
    return np.linalg.solve(K, np.concatenate([-q, b_eq]))[:n]


# --- the QP and its solvers -----------------------------------------------------------------------------------

@pytest.mark.parametrize("solver", SOLVERS)
def test_a_small_qp_against_its_worked_solution(solver):
    """min (x - 2)^2 + (y - 1)^2 s.t. x + y <= 1, y >= 0.25: the projection of (2, 1) on the half-plane is
    (1, 0), below y's bound, so the answer is the corner (0.75, 0.25); with x = 3 as an equality it is infeasible."""
    P, q = 2.0 * np.eye(2), np.array([-4.0, -2.0])
    A, lo, hi = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([-np.inf, 0.25]), np.array([1.0, np.inf])
    p = QPProblem(P=P, q=q, A_eq=np.zeros((0, 2)), b_eq=np.zeros(0), A=A, lo=lo, hi=hi)
    x, why = p.solve(solver)
    assert why == ""
    np.testing.assert_allclose(x, [0.75, 0.25], atol=1e-9)
    assert p.violation(x) <= 1e-9
    bad = dataclasses.replace(p, A_eq=np.array([[1.0, 0.0]]), b_eq=np.array([3.0]))
    x, why = bad.solve(solver)
    assert x is None and "infeasible" in why


def test_an_unknown_solver_is_refused():
    with pytest.raises(ConfigError, match="qp.solver"):
        QPProblem(P=np.eye(1), q=np.zeros(1), A_eq=np.zeros((0, 1)), b_eq=np.zeros(0), A=np.zeros((0, 1)),
                  lo=np.zeros(0), hi=np.zeros(0)).solve("cvx")


def test_grip_bounds_are_the_holding_box_scaled():
    lim = GripLimits(tangential=0.015, pull_out=0.02, moment=0.5)
    D, lo, hi = grip_bounds(lim, 3, 0.5)
    np.testing.assert_array_equal(D, np.eye(3))
    np.testing.assert_array_equal(lo, [-0.0075, -0.01, -0.25])
    np.testing.assert_array_equal(hi, [0.0075, np.inf, 0.25])  # a rigid grip's push is never bounded
    _, lo, hi = grip_bounds(lim, 3, 0.5, spring=True)
    np.testing.assert_array_equal(hi, [0.0075, 0.01, 0.25])  # a spring's push rebounds into a pull: bounded
    with pytest.raises(ConfigError, match="3 .* or 6"):
        grip_bounds(lim, 4, 1.0)


def test_spatial_grip_rows_in_worked_numbers():
    """In space: the octagon's four tangential rows (0, 45, 90, 135 degrees) bounded by the apothem cos(22.5 deg)
    of margin x T, the normal's row, the moment's cube of half-side margin x M / sqrt(3)."""
    D, lo, hi = grip_bounds(GripLimits(tangential=2.0, pull_out=1.0, moment=3.0), 6, 0.5)
    r = np.sqrt(0.5)
    np.testing.assert_allclose(D[:4, :2], [[1, 0], [0, 1], [r, r], [r, -r]], rtol=0, atol=1e-15)
    assert not D[:4, 2:].any() and not D[4:, :2].any()
    np.testing.assert_array_equal(D[4], [0, 0, 1, 0, 0, 0])
    np.testing.assert_array_equal(D[5:, 3:], np.eye(3))
    np.testing.assert_allclose(hi[:4], 0.9238795325112867, rtol=1e-15)  # cos(pi/8) x 0.5 x 2
    np.testing.assert_allclose(lo[:4], -0.9238795325112867, rtol=1e-15)
    assert lo[4] == -0.5 and hi[4] == np.inf
    np.testing.assert_allclose(hi[5:], 1.5 / np.sqrt(3.0), rtol=1e-15)
    _, lo, hi = grip_bounds(GripLimits(tangential=1.0), 6, 1.0, spring=True)
    assert np.all(np.isinf(lo[4:])) and np.all(np.isinf(hi[4:]))  # no pull-out, no moment limit: free rows


def test_spatial_grip_rows_lie_inside_the_round_limits(rng):
    """Every wrench that meets the rows meets the limits (GripLimits' norms) scaled by the margin, and the rows
    give up no more than the octagon's and the cube's shapes: a force of norm up to the apothem, a moment of
    norm up to the cube's half-side, always pass."""
    lim = GripLimits(tangential=0.015, pull_out=0.02, moment=0.004)
    margin = 0.9
    D, lo, hi = grip_bounds(lim, 6, margin)
    w = rng.uniform(-1, 1, (20000, 6)) * [0.016, 0.016, 0.03, 0.004, 0.004, 0.004]
    inside = np.all((w @ D.T >= lo) & (w @ D.T <= hi), axis=1)
    assert 1000 < inside.sum() < len(w)  # both kinds drawn
    loads = np.array([lim.loads(x) for x in w[inside]])
    assert loads.max() <= margin * (1 + 1e-12)
    # the vertices of the octagon reach the circle: nothing is lost there
    ang = np.pi / 8 + np.arange(8) * np.pi / 4
    for a in ang:
        v = np.zeros(6)
        v[:2] = margin * 0.015 * np.array([np.cos(a), np.sin(a)]) * (1 - 1e-12)
        assert np.all(D @ v <= hi) and np.all(D @ v >= lo)
    small = rng.normal(size=(2000, 6))
    small[:, :2] *= np.cos(np.pi / 8) * margin * 0.015 * (1 - 1e-9) / np.linalg.norm(small[:, :2], axis=1)[:, None]
    small[:, 2] = 0.0
    small[:, 3:] *= margin * 0.004 / np.sqrt(3) * (1 - 1e-9) / np.linalg.norm(small[:, 3:], axis=1)[:, None]
    assert np.all((small @ D.T >= lo) & (small @ D.T <= hi))


def test_spatial_grip_limits_are_round_in_worked_numbers():
    """A spatial surface wrench (t1, t2, n, m1, m2, mn): the tangential force (3, 4) mN has norm 5 mN, the
    moment (2, 3, 6) mN m norm 7 mN m; a push never counts; the first limit exceeded is named."""
    lim = GripLimits(tangential=0.010, pull_out=0.004, moment=0.014)
    F = np.array([0.003, 0.004, -0.002, 0.002, 0.003, 0.006])
    np.testing.assert_allclose(lim.loads(F), [0.5, 0.5, 0.5], rtol=1e-12)
    assert lim.margin(F) == pytest.approx(0.5, rel=1e-12)
    assert lim.exceeded(F) is None
    assert lim.loads(F * [1, 1, -1, 1, 1, 1])[1] == 0.0  # pushing into the rock
    over = F * [2.2, 2.2, 1, 1, 1, 1]  # 11 mN tangential: each component alone (6.6, 8.8) is within 10 mN
    assert lim.exceeded(over) == "tangential reaction 0.011 N beyond the grip's 0.01 N"
    assert lim.exceeded(F * [1, 1, 1, 2.2, 2.2, 2.2]) == "moment 0.0154 N m beyond the grip's 0.014 N m"
    assert lim.exceeded(F * [1, 1, 2.5, 1, 1, 1]) == "pull-out force 0.005 N beyond the grip's 0.004 N"
    with pytest.raises(ConfigError, match="3 .*planar.* or 6"):
        lim.loads(np.zeros(4))


# --- the law ----------------------------------------------------------------------------------------------------

def test_qp_with_no_active_limit_is_eq13_and_its_kkt_solution(rng):
    """With the axis held and no limit, every sample's answer is eq. 13's acceleration (through the servo): 1e-9
    relative. And the solvers against the closed form of the QP's KKT system (numpy), on the same steps' QPs
    centred off the held axis (so that the shortcut cannot answer and each solver runs)."""
    rec = Recording(GripQP(K=[2.0, 2.0, 2.0], hold_axis=True))
    res = simulate_spatial_phase(_phase(rec, duration=0.05))
    assert res.outcome == Outcome.COMPLETED
    paper, servo = TaskPriorityRNS(K=[2.0, 2.0, 2.0]), ComputedTorqueServo()
    for inp, out in rec.calls[::10]:
        a13 = servo.acceleration(inp, paper(inp), reactionless=True)
        scale = np.abs(a13).max()
        np.testing.assert_allclose(out.phidd, a13, atol=1e-9 * scale)
        off = a13 + rng.normal(size=a13.shape) * scale
        p = rec.law.problem(inp, paper(inp), off)
        assert not p.feasible(off)  # off the held axis: the solver must run
        kkt = _kkt(p.P, p.q, p.A_eq, p.b_eq)
        assert p.feasible(kkt) or p.violation(kkt) < 1e-12  # no inequality is active at the KKT point
        # DAQP (exact active set) to rounding; ProxQP to its tolerance: eps_abs = 1e-10 is on the residuals, and the
        # Hessian's smallest eigenvalue (2 mu = 2e-3 in J_m's null space) magnifies it (measured 5e-7 relative)
        for solver, atol in (("daqp", 1e-10 * np.abs(kkt).max()), ("proxqp", 1e-9 + 2e-6 * np.abs(kkt).max())):
            x, why = p.solve(solver)
            np.testing.assert_allclose(x, kkt, rtol=0, atol=atol, err_msg=solver)


def test_qp_with_no_active_limit_runs_as_eq13():
    """A whole phase: qp holding the axis, with no limit, against the paper's law (the same state to 1e-9)."""
    a = simulate_spatial_phase(_phase(GripQP(K=[2.0, 2.0, 2.0], hold_axis=True), duration=0.2)).series
    b = simulate_spatial_phase(_phase(TaskPriorityRNS(K=[2.0, 2.0, 2.0]), duration=0.2)).series
    np.testing.assert_allclose(a.phi, b.phi, atol=1e-9)
    np.testing.assert_allclose(a.reaction, b.reaction, atol=1e-9 * np.abs(b.reaction).max())
    # the normal axis held: its reaction is the zero-order hold's, 1e-6 of the tangential one (eq. 13's too)
    assert np.abs(a.reaction[:, 1]).max() < 1e-6 * np.abs(a.reaction[:, 0]).max()


def test_qp_without_the_axis_is_the_baseline_where_no_limit_is_active():
    from reactionless.control import NoReactionless

    a = simulate_spatial_phase(_phase(GripQP(K=[2.0, 2.0, 2.0]), duration=0.2)).series
    b = simulate_spatial_phase(_phase(NoReactionless(K=[2.0, 2.0, 2.0]), duration=0.2)).series
    np.testing.assert_allclose(a.phi, b.phi, atol=1e-9)


def test_every_constraint_holds_at_every_sample_rigid():
    """Tight limits (4 mN), rigid grip: the logged reaction is within margin x limit at every sample, to the
    solver's tolerance (ProxQP's eps_abs, 1e-10 on each constraint; measured 1.1e-11 N), and the limits are
    active (within 1 nN) at most samples (the test exercises them); the joint rates stay within their bound."""
    lim = GripLimits(tangential=0.004, pull_out=0.004)
    law = GripQP(K=[2.0, 2.0, 2.0])
    res = simulate_spatial_phase(_phase(law, limits=lim, duration=0.6))
    assert res.outcome == Outcome.COMPLETED, res.reason
    F = res.series.reaction
    bound = law.margin * 0.004
    tol = 1e-10
    assert np.abs(F[:, 0]).max() <= bound + tol
    assert F[:, 1].min() >= -bound - tol
    assert np.mean(np.abs(np.abs(F[:, 0]) - bound) < 1e-9) > 0.5  # active on most samples
    assert np.abs(res.series.phid).max() <= law.rate_fraction * SimSettings().max_joint_rate


def test_the_baseline_breaks_the_same_limits():
    """The same phase under the baseline: the reaction goes past the limit (so the bound above is the law's doing)."""
    from reactionless.control import NoReactionless

    res = simulate_spatial_phase(_phase(NoReactionless(K=[2.0, 2.0, 2.0]), limits=GripLimits(tangential=0.004,
                                                                                               pull_out=0.004),
                                        duration=0.6))
    assert res.outcome == Outcome.DETACHED


def test_the_spring_grip_stays_within_its_limits():
    """Spring-damper grip (eq. 24), tight limits: the spring's own logged force stays within margin x limit at
    every sample, the driving force within margin x limit / the spring's gain."""
    from reactionless.sim.phase import grip_constants, root_jacobian

    lim = GripLimits(tangential=0.004, pull_out=0.004)
    law = GripQP(K=[2.0, 2.0, 2.0])
    phase = _phase(law, grip=SpringDamperGrip(), limits=lim, duration=1.0)
    res = simulate_spatial_phase(phase)
    assert res.outcome == Outcome.COMPLETED, res.reason
    Fs = res.series.reaction_spring
    assert np.abs(Fs[:, 0]).max() <= law.margin * 0.004 and Fs[:, 1].min() >= -law.margin * 0.004
    rm = phase.model
    _, gain, _ = grip_constants(phase, root_jacobian(rm, rm.create_data(), np.concatenate([phase.x_s, np.zeros(rm.n)])))
    assert gain == pytest.approx(spring_force_gain(1004.0, 3000.0, 3000.0), rel=1e-3)  # the robot's ~4 kg on 1000 kg
    D = res.series.reaction[:, 0]
    assert np.abs(D).max() <= law.margin * 0.004 / gain + 1e-10  # the driving force within margin x limit / gain
    assert np.abs(D).max() >= 0.999 * law.margin * 0.004 / gain  # and at that bound (not over-conservative)


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_a_push_on_the_spring_does_not_rebound_into_pull_out(engine):
    """Seed 0, run 11's first step: the baseline pushes the spring grip with 1.1 N in its first second, and a
    law that bounded pull-out alone detached on the rebound (20.03 mN at t = 1.38 s, the 50-terrain study).
    Bounding the push too keeps the spring's normal force within the margin."""
    from reactionless.sim import simulate

    law = GripQP(K=WalkConfig().control.gains)
    phase = _phase(law, grip=SpringDamperGrip(), limits=GripLimits(tangential=0.015, pull_out=0.02), duration=2.0,
                   axis="tangential", run=11)
    if engine == "fast" and not _ENGINE_BUILT:
        pytest.skip("compiled engine not built")
    res, _ = simulate(phase, engine)
    assert res.outcome == Outcome.COMPLETED, res.reason
    assert res.series.reaction_spring[:, 1].min() >= -law.margin * 0.02
    assert res.series.reaction[:, 1].max() <= law.margin * 0.02 / 1.32  # the push bounded as a pull is


def test_joint_position_limits_bound_the_rate_towards_them():
    """A joint 0.01 rad below its upper limit moving up at 1 rad/s: the QP's next rate is at most 0.01 / horizon."""
    rec = Recording(GripQP(K=[2.0, 2.0, 2.0]))
    simulate_spatial_phase(_phase(rec, duration=0.0))
    inp, out = rec.calls[0]
    ctx = inp.grip
    n = len(ctx.phi)
    jl = np.tile([-np.inf, np.inf], (n, 1))
    jl[2] = (-np.inf, ctx.phi[2] + 0.01)
    phid = np.zeros(n)
    phid[2] = 1.0
    inp2 = dataclasses.replace(inp, phid=phid, grip=dataclasses.replace(ctx, joint_limits=jl))
    out2 = rec.law(inp2)
    c = rec.law.joint_clearance
    assert c == 1e-3
    # the damper aims the clearance inside the limit: at most (0.01 - 1e-3) / 0.2 = 0.045 rad/s
    assert phid[2] + ctx.dt * out2.phidd[2] <= (0.01 - c) / rec.law.horizon + 1e-12
    assert phid[2] + ctx.dt * out2.phidd[2] >= (0.01 - c) / rec.law.horizon - 1e-6  # and the bound is active
    assert out2.failure is None
    # a joint at rest on its limit (inside the clearance) may stay: not driven out, the QP stays feasible
    jl[2] = (-np.inf, ctx.phi[2])
    inp3 = dataclasses.replace(inp, phid=np.zeros(n), grip=dataclasses.replace(ctx, joint_limits=jl))
    out3 = rec.law(inp3)
    assert out3.failure is None and ctx.dt * out3.phidd[2] <= 1e-12
    law = rec.law
    out_nom = law.nominal(inp3)
    problem = law.problem(inp3, out_nom, ctx.servo.acceleration(inp3, out_nom, reactionless=False))
    rate_hi = problem.hi[-n:]  # the rate rows come last: the next rate's upper bound, less phid (0 here)
    assert rate_hi[2] == 0.0  # may stay: 0, not -joint_clearance / horizon (which would drive it out)


def test_damped_limits_in_worked_numbers():
    """Each limit moved the clearance inwards; a range narrower than twice the clearance aims at its middle;
    a joint without limits keeps infinite ones; no limits at all stays None."""
    law = GripQP(joint_clearance=0.1)
    jl = np.array([[-1.0, 2.0], [0.0, 0.15], [-np.inf, 0.5], [-np.inf, np.inf]])
    np.testing.assert_allclose(law.damped_limits(jl), [[-0.9, 1.9], [0.075, 0.075], [-np.inf, 0.4],
                                                       [-np.inf, np.inf]], rtol=1e-15)
    assert law.damped_limits(None) is None
    with pytest.raises(ConfigError, match="control.joint_clearance"):
        GripQP(joint_clearance=-1.0)


# --- the prediction ---------------------------------------------------------------------------------------------

def test_predicted_rigid_reaction_is_the_logged_one():
    rec = Recording(GripQP(K=[2.0, 2.0, 2.0]))
    res = simulate_spatial_phase(_phase(rec, limits=GripLimits(tangential=0.004), duration=0.1))
    for k, (inp, out) in enumerate(rec.calls):
        pred = predicted_grip_wrench(inp.grip, inp.terms, out.phidd)
        np.testing.assert_allclose(pred, res.series.reaction[k], atol=1e-12)


def test_predicted_spring_wrench_is_the_next_logged_one():
    """Spring grip: the wrench predicted one step ahead against the one the run logs at the next sample. The
    prediction holds the gripper's acceleration over the step, while the damper (k_c / m = 3 1/s) changes it
    within the step: so the prediction's error is about (k_c / m) dt / 2 = 1.5e-3 of the step's change
    (measured 1.5e-3 at every sample), bounded here by twice that; at the first sample, from rest, 1e-12."""
    rec = Recording(GripQP(K=[2.0, 2.0, 2.0]))
    res = simulate_spatial_phase(_phase(rec, grip=SpringDamperGrip(), limits=GripLimits(tangential=0.004),
                                        duration=0.3))
    Fs = res.series.reaction_spring
    bound = 2.0 * (3000.0 / 1000.0) * 1e-3 / 2.0
    for k, (inp, out) in enumerate(rec.calls[:-1]):
        pred = predicted_grip_wrench(inp.grip, inp.terms, out.phidd)
        err = np.abs(pred[:2] - Fs[k + 1, :2]).max()
        change = np.abs(Fs[k + 1, :2] - Fs[k, :2]).max()
        assert err <= bound * change + 1e-12, (k, err, change)
    assert np.abs(Fs[-1, :2]).max() > 100 * np.abs(Fs[1, :2]).max()  # the force grew: the check is not of zeros


def test_spring_force_gain_is_reached_by_the_worst_input():
    """The gain (the impulse response's L1 norm) against a simulation of the 1-DOF grip under the input that
    attains it, u(t) = sign g(T - t): its spring force at T (RK4, 1 ms). And a constant force passes unchanged."""
    from scipy import signal

    m, kp, kc = 1000.0, 3000.0, 3000.0
    gain = spring_force_gain(m, kp, kc)
    T, dt = 30.0, 1e-3
    t = np.arange(0.0, T + dt / 2, dt)
    _, g = signal.impulse(signal.lti([kc, kp], [m, kc, kp]), T=t)
    u = np.sign(g[::-1])

    def f(y, uk):
        x, xd = y
        return np.array([xd, (-kp * x - kc * xd - uk) / m])

    y = np.zeros(2)
    for k in range(len(t) - 1):
        uk = u[k]
        k1 = f(y, uk)
        k2 = f(y + dt / 2 * k1, uk)
        k3 = f(y + dt / 2 * k2, uk)
        k4 = f(y + dt * k3, uk)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    F_end = -(kp * y[0] + kc * y[1])
    assert abs(abs(F_end) - gain) < 2e-3 * gain
    assert 1.3 < gain < 1.36  # the paper's grip: 16 % overshoot on a step, 1.33 at worst
    assert spring_force_gain(m, kp, 1e6) == pytest.approx(1.0, abs=2e-3)  # a stiff damper: no overshoot
    with pytest.raises(ConfigError, match="mass > 0"):
        spring_force_gain(0.0, kp, kc)


# --- the outcome of an infeasible QP -------------------------------------------------------------------------

@pytest.mark.parametrize("solver", SOLVERS)
def test_an_infeasible_qp_ends_the_run_infeasible(solver):
    """The normal axis held strictly while the arm already carries normal momentum: the equality asks for a
    normal reaction of -km (S H_sm phid) to pull it back, beyond a 1 uN pull-out limit. The run ends
    ``infeasible`` at once, with the reason, no sample logged and nothing non-finite."""
    models, chain, q, traj, tangent = _first_step()
    v0 = np.zeros(chain.nv)
    v0[3:] = 0.2  # every joint turning: momentum along the normal too
    law = GripQP(K=[2.0, 2.0, 2.0], hold_axis=True, solver=solver)
    res = simulate_spatial_phase(_phase(law, limits=GripLimits(pull_out=1e-6, tangential=1e-6), v0=v0, duration=0.1))
    assert res.outcome == Outcome.INFEASIBLE
    assert "infeasible" in res.reason and "t = 0.000 s" in res.reason
    assert all(np.all(np.isfinite(getattr(res.series, f.name))) for f in dataclasses.fields(res.series)
               if isinstance(getattr(res.series, f.name), np.ndarray))


# --- the registry, the configuration, the engine ----------------------------------------------------------------

def test_qp_is_registered_with_its_settings_and_runs_on_the_reference_loop():
    law = laws.make("qp", K=[2.0, 2.0, 2.0], margin=0.5, sigma0=0.1)  # another law's setting is ignored
    assert isinstance(law, GripQP) and law.margin == 0.5
    assert laws.runs_compiled(law) and not laws.runs_compiled(GripQP(solver="daqp"))
    assert "qp" not in __import__("reactionless.compare", fromlist=["LAWS"]).LAWS  # not a singularity law
    _, used = simulate(_phase(GripQP(solver="daqp"), duration=0.01), "fast")
    assert used == "reference"  # DAQP runs on the reference loop only
    assert GripQP(hold_axis=True).reactionless and not GripQP().reactionless


@pytest.mark.parametrize("field,value,message", [
    ("margin", 0.0, "control.margin"), ("margin", 1.5, "control.margin"), ("mu", -1.0, "control.mu"),
    ("horizon", 0.0, "control.horizon"), ("rate_fraction", 2.0, "control.rate_fraction"),
    ("solver", "cvx", "control.solver"), ("hold_axis", 1, "control.hold_axis"),
    ("joint_clearance", float("nan"), "control.joint_clearance"), ("joint_clearance", True, "control.joint_clearance"),
])
def test_qp_settings_are_checked_by_name(field, value, message):
    with pytest.raises(ConfigError, match=message):
        ControlConfig(controller="qp", **{field: value})


def test_qp_needs_the_grip_context():
    """The planar chain's own loop gives no grip context: a clear error, not a crash inside the law."""
    from reactionless.simulation import simulate_phase

    models, chain, q, traj, tangent = _first_step()
    with pytest.raises(ConfigError, match="grip context"):
        simulate_phase(chain, q0=q, v0=np.zeros(chain.nv), trajectory=traj, controller=GripQP(K=[2.0, 2.0, 2.0]),
                       servo=ComputedTorqueServo(), grip=RigidGrip(), axis="normal", tangent_angle=tangent,
                       duration=0.01, settings=SimSettings())


# --- the compiled engine ----------------------------------------------------------------------------------------

needs_engine = pytest.mark.skipif(not _ENGINE_BUILT, reason="compiled engine not built")


def _assert_engines_agree(ref, fast, names=("phi", "phid", "tau", "reaction", "reaction_spring")):
    """Each series of the compiled run equals the reference run's to 1e-8 of its largest magnitude."""
    for name in names:
        a, b = getattr(fast.series, name), getattr(ref.series, name)
        np.testing.assert_allclose(a, b, atol=1e-8 * max(np.abs(b).max(), 1e-300), err_msg=name)


@needs_engine
@pytest.mark.parametrize("grip,hold", [(RigidGrip(), False), (SpringDamperGrip(), False), (RigidGrip(), True)])
def test_compiled_qp_equals_the_reference_one(grip, hold):
    """The compiled engine's qp (cpp: qp_filter, ProxQP from the same library's C++ headers) against the reference
    loop, with the limits active at most samples: the same series to 1e-8 of their scale."""
    from reactionless.sim.compiled import simulate_compiled

    law = GripQP(K=[2.0, 2.0, 2.0], hold_axis=hold)
    lim = GripLimits(tangential=0.004, pull_out=0.004)
    phase = _phase(law, grip=grip, limits=lim, duration=0.5, axis="normal")
    ref, fast = simulate_spatial_phase(phase), simulate_compiled(phase)
    assert fast.outcome == ref.outcome == Outcome.COMPLETED, (fast.reason, ref.reason)
    assert len(fast.series) == len(ref.series)
    _assert_engines_agree(ref, fast)
    F = ref.series.reaction
    bound = 0.99 * law.margin * 0.004 / (1.0 if isinstance(grip, RigidGrip) else 1.33)
    active = (np.abs(F[:, 0]) > bound) | (F[:, 1] < -bound)  # the tangential or the pull-out limit
    assert np.mean(active) > 0.3


@needs_engine
def test_compiled_qp_equals_the_reference_one_with_the_rates_bound():
    """The joints' rate rows active: a rate bound of 0.006 rad/s (max_joint_rate 0.012), below what the swing asks
    (0.018); both engines hold every joint within it (no rate check fires: the law's command is within it too)
    and agree to 1e-8."""
    from reactionless.sim.compiled import simulate_compiled

    law = GripQP(K=[2.0, 2.0, 2.0])
    phase = _phase(law, duration=0.5, max_joint_rate=0.012)
    ref, fast = simulate_spatial_phase(phase), simulate_compiled(phase)
    assert fast.outcome == ref.outcome == Outcome.COMPLETED, (fast.reason, ref.reason)
    free = simulate_spatial_phase(_phase(law, duration=0.5))
    assert np.abs(free.series.phid).max() > 0.012  # unbounded, the swing goes faster
    assert np.abs(ref.series.phid).max() <= 0.006 * (1 + 1e-6)
    assert np.abs(ref.series.phid_d).max() <= 0.006 + 1e-9  # within ProxQP's tolerance (measured 2e-10 over)
    np.testing.assert_allclose(fast.series.phid, ref.series.phid, atol=1e-8 * 0.006)
    np.testing.assert_allclose(fast.series.phid_d, ref.series.phid_d, atol=1e-8 * 0.006)
    np.testing.assert_allclose(fast.series.phi, ref.series.phi, atol=1e-8)


@pytest.mark.parametrize("engine", ["reference", pytest.param("fast", marks=needs_engine)])
def test_qp_stops_a_joint_before_its_limit(engine):
    """The air-floating robot's swing carries joint 3 from -35 deg past an upper limit of 0 deg (the paper's law
    ends diverged there, tests/test_paths.py); qp (the axis held) stops it before the limit, by the velocity
    damper, and the run completes with the joint within it. Both engines, the same angles to 1e-8."""
    import math

    from reactionless.sim.planar import simulate_planar
    from planar_engines import _models
    from test_paths import DURATION, PHI0_DEG, SUPPORT, WIDE, _robot, _swing

    lims = [list(WIDE)] * 4
    lims[2] = [-90.0, 0.0]
    robot = _robot(lims)
    chain = dyn.build_chain(robot, root="a")
    q0 = np.concatenate([SUPPORT, np.radians(PHI0_DEG)])
    kw = dict(q0=q0, v0=np.zeros(chain.nv), trajectory=_swing(), servo=ComputedTorqueServo(), grip=RigidGrip(),
              axis="tangential", tangent_angle=math.radians(90.0), duration=DURATION, settings=SimSettings())
    res, used = simulate_planar(_models(robot), chain, engine=engine,
                                controller=GripQP(K=[2.0, 2.0, 2.0], hold_axis=True), **kw)
    assert used == engine
    assert res.outcome == Outcome.COMPLETED, res.reason
    phi3 = res.series.q[:, 3 + 2]
    # it closes on the limit (the damper slows it) and stays the clearance (1e-3 rad) within
    assert phi3.max() <= -1e-3 + 1e-9 and phi3.max() > -0.05
    paper, _ = simulate_planar(_models(robot), chain, engine=engine, controller=TaskPriorityRNS(K=[2.0, 2.0, 2.0]),
                               **kw)
    assert paper.outcome == Outcome.DIVERGED and "joint 3" in paper.reason


@needs_engine
def test_compiled_qp_infeasible_outcome_is_the_reference_one():
    from reactionless.sim.compiled import simulate_compiled

    models, chain, q, traj, tangent = _first_step()
    v0 = np.zeros(chain.nv)
    v0[3:] = 0.2
    phase = _phase(GripQP(K=[2.0, 2.0, 2.0], hold_axis=True), limits=GripLimits(pull_out=1e-6, tangential=1e-6),
                   v0=v0, duration=0.1)
    ref, fast = simulate_spatial_phase(phase), simulate_compiled(phase)
    assert fast.outcome == ref.outcome == Outcome.INFEASIBLE
    assert fast.reason == ref.reason and len(fast.series) == len(ref.series) == 0


# --- in space: round limits, the octagon's rows, both engines ---------------------------------------------------

@functools.lru_cache(maxsize=1)
def _spatial_start():
    """spatial-dual-arm's walk on seed 0, run 0: its configuration and start (gripper a holding, b on the terrain)."""
    from reactionless.spatial_walk import SpatialWalkConfig, walk_start

    cfg = SpatialWalkConfig()
    return cfg, walk_start(cfg, 0, 0)


def _spatial_phase(controller, *, grip=None, limits=GripLimits(), duration=0.5):
    """The walk's first swing (its first second carries the largest reaction: 57 mN tangential, 4.2 mN m)."""
    from reactionless.config import build_runtime
    from reactionless.spatial_walk import step_phase

    cfg, (tree, terrain, origin, phi) = _spatial_start()
    phase, *_ = step_phase(cfg, build_runtime(cfg), tree, terrain, "a", "b", origin, phi, np.zeros(tree.n_joints), 0.0)
    return dataclasses.replace(phase, controller=controller, grip=grip or RigidGrip(), duration=duration,
                               settings=dataclasses.replace(phase.settings, grip_limits=limits))


_SPATIAL_K = (12.0,) * 6  # the spatial walk's pose gains
_SPATIAL_CASES = [(RigidGrip(), GripLimits(tangential=0.02, pull_out=0.002, moment=0.002)),
                  (SpringDamperGrip(), GripLimits(tangential=0.006, pull_out=0.002))]


@pytest.mark.parametrize("grip,lim", _SPATIAL_CASES, ids=["rigid", "spring"])
def test_spatial_qp_holds_the_round_limits_at_every_sample(grip, lim):
    """On spatial-dual-arm, the force the grip transmits (the rigid reaction, or the spring's force) stays
    within margin x each round limit at every sample, recomputed here from the logged surface components
    (norms of the tangential force and of the moment), and the tangential limit is active (within 5 % of the
    octagon's apothem) on many samples; the baseline under the same limits detaches."""
    from reactionless.control import NoReactionless

    law = GripQP(K=_SPATIAL_K)
    res = simulate_spatial_phase(_spatial_phase(law, grip=grip, limits=lim))
    assert res.outcome == Outcome.COMPLETED, res.reason
    F = res.series.reaction if isinstance(grip, RigidGrip) else res.series.reaction_spring
    m, tol = law.margin, 1e-10
    tangential = np.hypot(F[:, 0], F[:, 1])
    assert tangential.max() <= m * lim.tangential + tol
    assert (-F[:, 2]).max() <= m * lim.pull_out + tol
    assert np.linalg.norm(F[:, 3:], axis=1).max() <= m * lim.moment + tol
    if isinstance(grip, RigidGrip):  # the rows bound the rigid reaction itself: the octagon is reached
        assert np.mean(tangential > 0.95 * np.cos(np.pi / 8) * m * lim.tangential) > 0.2
        assert np.linalg.norm(F[:, 3:], axis=1).max() > 0.9 * m * lim.moment / np.sqrt(3)  # the cube too
    base = simulate_spatial_phase(_spatial_phase(NoReactionless(K=_SPATIAL_K), grip=grip, limits=lim))
    assert base.outcome == Outcome.DETACHED


@needs_engine
@pytest.mark.parametrize("grip,lim", _SPATIAL_CASES, ids=["rigid", "spring"])
def test_compiled_qp_equals_the_reference_one_in_space(grip, lim):
    """The compiled qp in space (the octagon's and the cube's rows, ProxQP's settings handed over) against the
    reference loop: the same series to 1e-8 of their scale. With ProxQP's default infeasibility tolerance on one
    engine only, the runs would differ from the first second (qp.EPS_PRIMAL_INF)."""
    from reactionless.sim.compiled import simulate_compiled

    phase = _spatial_phase(GripQP(K=_SPATIAL_K), grip=grip, limits=lim, duration=0.3)
    ref, fast = simulate_spatial_phase(phase), simulate_compiled(phase)
    assert fast.outcome == ref.outcome == Outcome.COMPLETED, (fast.reason, ref.reason)
    assert len(fast.series) == len(ref.series)
    _assert_engines_agree(ref, fast)


@pytest.mark.parametrize("engine", ["reference", pytest.param("fast", marks=needs_engine)])
@pytest.mark.parametrize("which", ["tangential", "moment"])
def test_a_round_limit_detaches_where_its_norm_crosses(engine, which):
    """The baseline's rigid reaction on spatial-dual-arm, first without limits; then a limit at 90 % of its
    peak norm: the run ends detached at the first sample whose norm (np.hypot, np.linalg.norm here) passes
    it, where no single component does (so a check on components would not fire), worded by the limit."""
    from reactionless.control import NoReactionless

    free, _ = simulate(_spatial_phase(NoReactionless(K=_SPATIAL_K), duration=0.3), engine)
    F = free.series.reaction
    parts = F[:, :2] if which == "tangential" else F[:, 3:]
    norm = np.linalg.norm(parts, axis=1)
    limit = 0.9 * norm.max()
    k = int(np.argmax(norm > limit))
    assert np.abs(parts[k]).max() < limit  # each component within: only the norm is over
    res, used = simulate(_spatial_phase(NoReactionless(K=_SPATIAL_K), duration=0.3,
                                        limits=GripLimits(**{which: limit})), engine)
    assert used == engine
    assert res.outcome == Outcome.DETACHED
    assert len(res.series) == k + 1
    word = "tangential reaction" if which == "tangential" else "moment"
    assert res.reason == f"{word} {norm[k]:.4g} N{'' if which == 'tangential' else ' m'} beyond the grip's " \
                         f"{limit:.4g} N{'' if which == 'tangential' else ' m'} at t = {res.series.t[-1]:.3f} s"


@needs_engine
def test_compiled_qp_equals_the_reference_one_with_a_joint_starting_inside_the_clearance():
    """spatial-dual-arm's first swing with the elbow started 0.5 mrad below its 120 deg limit (inside the
    damper's 1 mrad clearance): on both engines it is not driven out at once (the rate bound is 0, not
    negative), never passes its limit, and the engines agree to 1e-8."""
    from reactionless.sim.compiled import simulate_compiled

    base = _spatial_phase(GripQP(K=_SPATIAL_K), duration=0.3)
    lim = base.model.tree.joint_limits()
    j = 3  # the first arm's elbow (limit 120 deg)
    assert np.degrees(lim[j, 1]) == pytest.approx(120.0)
    phi0 = np.array(base.phi0)
    phi0[j] = lim[j, 1] - 5e-4
    phase = dataclasses.replace(base, phi0=phi0)
    ref, fast = simulate_spatial_phase(phase), simulate_compiled(phase)
    assert fast.outcome == ref.outcome == Outcome.COMPLETED, (fast.reason, ref.reason)
    assert ref.series.phi[:, j].max() <= lim[j, 1]
    _assert_engines_agree(ref, fast, names=("phi", "phid", "tau"))
