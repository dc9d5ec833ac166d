"""Tests of the swing-phase simulation (:mod:`reactionless.simulation`), on both engines.

Set-up: the paper's 6-DOF robot rooted at gripper ``a`` in its initial posture
(``q0 = [0, 0, pi/2, -15, -105, 30, 30, -105, -15 deg]``), a tip target moving
3 cm along +x in 1 s at constant speed, then held, the paper's gain
K = diag(12, 12, 12), a flat surface (tangent angle 0), 1 s of simulation at
dt = 1 ms.

The target path comes in two forms. The physics tests run it as a swing
ellipse (:class:`SwingTrajectory`, the only trajectory type the compiled
engine takes, see :func:`arc_path`), on both engines (``engine`` is
parametrised over ``reference`` and ``fast``): a circle arc of 3 m radius whose
chord is the 3 cm stroke, i.e. the ramp to within 0.04 mm. The reference engine
also takes any Python object with ``desired``/``desired_velocity``;
:class:`LinearTipPath` (the exact ramp) and :class:`BrokenPath` (a target that
turns NaN) exercise that.

What is checked:

* reactionless motion: with :class:`TaskPriorityRNS` the rigid-grip reaction
  along the chosen axis (``normal`` or ``tangential``) and the supporting
  gripper's momentum along it stay at zero up to the zero-order hold of the
  torque, i.e. four or more orders of magnitude below the reaction across the
  axis and below the same run without reactionless control; the residual is
  first order in dt (halves when dt halves), so it is the hold, not the law;
  at every sample the logged axis reaction is exactly the servo's momentum
  feedback ``km |S H_sm phid|`` with the documented km = 10 1/s; the same holds
  with the spring-damper grip, for the rigid-grip reaction and for the spring
  force itself;
* the baseline :class:`NoReactionless` follows the same tip path but lets
  >100 times more reaction through along the axis;
* the tip follows the ramp with the lag v / K of a type-1 loop;
* the servo's gains: a joint-rate error decays by ``1 - kv dt`` a step
  (``exp(-kv t)`` sampled under the zero-order hold) and a momentum along the
  reactionless axis by ``1 - km dt`` a step, with the documented kv = 50 and
  km = 10 1/s (``docs/inferences.md``) and with other gains;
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
from reactionless import fast
from reactionless.control import ComputedTorqueServo, NoReactionless, TaskPriorityRNS, selection_matrix
from reactionless.errors import SimulationError
from reactionless.reaction import RigidGrip, SpringDamperGrip
from reactionless.robot import preset
from reactionless.simulation import Outcome, SimSettings, rk4_step, simulate_phase
from reactionless.trajectory import Ellipse, SwingTrajectory

NX = 3
Q0 = np.concatenate([[0.0, 0.0, np.pi / 2], np.radians([-15.0, -105.0, 30.0, 30.0, -105.0, -15.0])])
STRIDE = np.array([0.03, 0.0, 0.0])  # tip displacement over the ramp [m, m, rad]
RAMP = 1.0  # s
K = 12.0
AXIS_INDEX = {"tangential": 0, "normal": 1}
# The servo's default gains as documented (docs/inferences.md, "Joint servo"),
# written out here so that a change of ComputedTorqueServo's defaults, or of
# either engine's use of them, fails the physics below.
KV, KM = 50.0, 10.0  # 1/s
R_ARC = 3.0  # radius of the arc that stands for the ramp on both engines [m]

ENGINES = ("reference", pytest.param("fast", marks=pytest.mark.skipif(not fast.available(),
                                                                     reason="compiled engine not built")))
engines = pytest.mark.parametrize("engine", ENGINES)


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


def arc_path(start, *, t0: float = 0.0) -> SwingTrajectory:
    """The ramp as a swing ellipse (what the fast engine runs): a circle arc over the stroke.

    A circle of radius ``R_ARC`` whose chord is the stroke ``STRIDE`` from
    ``start``, run clockwise over its top at a constant angular rate over
    ``RAMP`` (from ``t0`` on; the start pose is held before), the posture held:
    half-angle ``d = asin(0.015 / 3) = 5 mrad``, so the path bulges
    ``R (1 - cos d) = 0.04 mm`` above the straight ramp, its direction stays
    within 5 mrad of +x and its speed is ``2 R d / RAMP = 0.0300001 m/s``.
    """
    d = math.asin(STRIDE[0] / (2.0 * R_ARC))
    centre = (start[0] + STRIDE[0] / 2.0, start[1] - R_ARC * math.cos(d))
    circle = Ellipse(a=R_ARC, b=R_ARC, psi=0.0, rx=centre[0], ry=centre[1], theta1=math.pi / 2 + d,
                     theta2=math.pi / 2 - d)
    return SwingTrajectory(circle, float(start[2]), float(start[2]), RAMP, t0)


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
             settings=None, trajectory=None, q0=None, v0=None, engine="reference", path="arc", servo=None):
    """One phase of the set-up; ``path`` "arc" (:func:`arc_path`) or "ramp" (:class:`LinearTipPath`)."""
    chain, data = chain_for(root)
    q_init, v_init = initial_state(root)
    q0 = q_init if q0 is None else q0
    v0 = v_init if v0 is None else v0
    if trajectory is None:
        start = dyn.tip_pose(chain, data, q_init)
        trajectory = arc_path(start) if path == "arc" else LinearTipPath(start, STRIDE, RAMP)
    law = make_controller(controller)
    if engine == "fast":
        # simulate_phase quietly runs what the compiled engine cannot take on the
        # reference engine: make sure a "fast" test does run the compiled loop
        assert fast.available() and fast.supports(law, trajectory, None)
    return simulate_phase(
        chain, q0=q0, v0=v0, trajectory=trajectory, controller=law,
        servo=servo or ComputedTorqueServo(), grip=make_grip(grip), axis=axis, tangent_angle=0.0,
        duration=duration, settings=settings or SimSettings(dt=dt), engine=engine,
    )


@lru_cache(maxsize=None)
def cached_run(grip="rigid", axis="normal", controller="rns", dt=1e-3, root="a", engine="reference", path="arc"):
    """Runs shared between tests (each costs ~0.3 s on the reference engine, ~0.03 s on the fast one)."""
    return simulate(grip, axis, controller, dt=dt, root=root, engine=engine, path=path)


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


# ---------------------------------------------------------------------------- the test path itself


def test_arc_path_is_the_ramp_to_a_few_hundredths_of_a_millimetre():
    """The arc the fast engine runs is the 3 cm ramp: same ends, speed, direction, to the sagitta.

    Expected numbers from the circle's geometry: sagitta ``R (1 - cos d)``
    with ``sin d = 0.015 / R``; speed ``2 R d / T``.
    """
    start = np.array([0.28, 0.0, -np.pi / 2])
    arc, ramp = arc_path(start), LinearTipPath(start, STRIDE, RAMP)
    t = np.linspace(0.0, RAMP, 1001)
    d = math.asin(0.015 / R_ARC)
    pts = np.array([arc.desired(ti) for ti in t])
    lin = np.array([ramp.desired(ti) for ti in t])
    np.testing.assert_allclose(pts[0], start, atol=1e-15)
    np.testing.assert_allclose(pts[-1], start + STRIDE, atol=1e-15)
    sag = R_ARC * (1 - math.cos(d))
    assert np.max(np.abs(pts - lin)[:, 1]) == pytest.approx(sag, rel=1e-6)  # 0.0375 mm, at mid-stroke
    assert np.max(np.abs(pts - lin)[:, 0]) < 1e-7
    speed = np.hypot(*np.array([arc.desired_velocity(ti) for ti in t[:-1]])[:, :2].T)
    np.testing.assert_allclose(speed, 2 * R_ARC * d / RAMP, rtol=1e-12)
    assert abs(2 * R_ARC * d / RAMP - 0.03) < 1e-6
    np.testing.assert_array_equal(pts[:, 2], start[2])  # posture held


# ---------------------------------------------------------------------------- reactionless motion

axes = pytest.mark.parametrize("axis", ["normal", "tangential"])


@engines
@axes
def test_rigid_grip_rns_keeps_axis_reaction_at_zero(axis, engine):
    """The rigid-grip reaction along the axis stays below 1e-4 of the cross reaction and of the baseline's."""
    rns = cached_run("rigid", axis, "rns", engine=engine)
    base = cached_run("rigid", axis, "no-rns", engine=engine)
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


@engines
@axes
def test_rigid_grip_rns_keeps_selected_momentum_at_zero(axis, engine):
    """``S H_sm phid`` (the gripper's momentum along the axis, root held still) stays at zero."""
    rns = cached_run("rigid", axis, "rns", engine=engine)
    s = rns.series
    # the rigid plant never moves the root
    np.testing.assert_array_equal(s.q[:, :NX], np.broadcast_to(Q0[:NX], (len(s), NX)))
    np.testing.assert_array_equal(s.v[:, :NX], 0.0)
    p_axis = selected_momentum(rns, axis, joints_only=True)[:, 0]
    scale = np.max(joint_momentum_norm(rns))
    assert scale > 1e-2  # the arm carries real momentum (~0.03-0.06 kg m/s)
    assert np.max(np.abs(p_axis)) < 1e-4 * scale
    # the baseline's momentum along the axis is of the order of the whole momentum
    p_base = selected_momentum(cached_run("rigid", axis, "no-rns", engine=engine), axis, joints_only=True)[:, 0]
    assert np.max(np.abs(p_base)) > 1e3 * np.max(np.abs(p_axis))
    # At every sample the logged axis reaction is exactly the servo's momentum feedback:
    # S (H_sm phidd + c_s) = -km S H_sm phid, with the documented km.
    np.testing.assert_allclose(s.reaction_axis, KM * np.abs(p_axis), rtol=1e-6, atol=1e-12 * np.max(np.abs(s.reaction_rigid)))


@engines
@axes
def test_axis_residual_is_first_order_in_dt(axis, engine):
    """The residual reaction comes from holding the torque over a step: it halves with dt."""
    coarse = cached_run("rigid", axis, "rns", dt=1e-3, engine=engine)
    fine = cached_run("rigid", axis, "rns", dt=5e-4, engine=engine)
    ratio = np.max(coarse.series.reaction_axis) / np.max(fine.series.reaction_axis)
    assert 1.8 < ratio < 2.2
    # the motion itself is converged: the two tip paths agree far below the stride
    assert np.max(np.abs(coarse.series.x_h[-1] - fine.series.x_h[-1])) < 1e-6


@engines
@axes
def test_spring_grip_rns_keeps_axis_reaction_at_zero(axis, engine):
    """On the spring-damper grip, the rigid-grip reaction and the spring force along the axis stay at zero."""
    rns = cached_run("spring", axis, "rns", engine=engine)
    base = cached_run("spring", axis, "no-rns", engine=engine)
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
    # the logged spring force is eq. 24 on the logged state, written out: k_p = k_c = 3000,
    # anchored at the initial grip pose (flat surface: surface frame = world)
    F = -3000.0 * (s.q[:, :NX] - Q0[:NX]) - 3000.0 * s.v[:, :NX]
    np.testing.assert_allclose(s.reaction_spring, F, rtol=1e-12, atol=1e-15)
    # the servo's momentum feedback, as in the rigid case (joint part of the momentum)
    p_axis = selected_momentum(rns, axis, joints_only=True)[:, 0]
    np.testing.assert_allclose(s.reaction_axis, KM * np.abs(p_axis), rtol=1e-6, atol=1e-12 * np.max(np.abs(s.reaction_rigid)))


@engines
def test_rns_holds_when_rooted_at_b(engine):
    """The same pose walked from gripper b: still reactionless along the normal."""
    rns = cached_run("rigid", "normal", "rns", root="b", engine=engine)
    base = cached_run("rigid", "normal", "no-rns", root="b", engine=engine)
    assert rns.outcome is Outcome.COMPLETED, rns.reason
    assert np.max(rns.series.reaction_axis) < 1e-4 * np.max(np.abs(rns.series.reaction_rigid[:, 0]))
    assert np.max(base.series.reaction_axis) > 100 * np.max(rns.series.reaction_axis)


@pytest.mark.parametrize("engine, path", [("reference", "ramp"), ("reference", "arc"),
                                          pytest.param("fast", "arc", marks=pytest.mark.skipif(not fast.available(),
                                                                                              reason="not built"))])
@pytest.mark.parametrize("controller", ["rns", "no-rns"])
def test_tip_follows_the_ramp_with_type_1_lag(controller, engine, path):
    """A ramp of rate v followed by a loop of gain K lags by v / K once the transient is gone.

    In tip space the law asks the tip rate ``K e`` (``J J^+ = I``) and the
    servo gets there with gain kv: ``e'' + kv e' + kv K e = kv v``. Its steady
    state is ``e = v / K`` (kv does not enter); its transient decays at 20 and
    30 1/s (kv = 50, K = 12), e^-20 = 2e-9 by the end of the stroke. On the
    arc the final velocity is 5 mrad off +x, so ``e_y = 0.005 v / K``, inside
    the same bound.
    """
    res = cached_run("rigid", "normal", controller, engine=engine, path=path)
    s = res.series
    lag = STRIDE[0] / RAMP / K  # 2.5 mm
    np.testing.assert_allclose(s.x_d[-1], res.series.x_d[0] + STRIDE, atol=1e-15)
    err = s.x_d[-1] - s.x_h[-1]
    assert err[0] == pytest.approx(lag, rel=2e-2)
    assert abs(err[1]) < 0.05 * lag and abs(err[2]) < 1e-3
    # the tip starts where the robot is: no initial error
    np.testing.assert_allclose(s.x_h[0], s.x_d[0], atol=1e-15)


# ---------------------------------------------------------------------------- servo gains


def _hold_still():
    """The target held at the initial tip pose over the whole run (the arc starts only at t = 10 s)."""
    chain, data = chain_for("a")
    return arc_path(dyn.tip_pose(chain, data, Q0), t0=10.0)


def _null_rates(axis, *, along_axis: bool):
    """Joint rates (max 0.05 rad/s) at Q0 that do not move the tip (null space of J_m).

    ``along_axis`` False: also no momentum along the reactionless axis (null
    space of ``S H_sm`` too); True: the tip-null direction with the most.
    """
    chain, data = chain_for("a")
    terms = dyn.compute_terms(chain, data, Q0, np.zeros(chain.nv))
    h = (selection_matrix(axis, 0.0) @ terms.H_sm)[0]
    if along_axis:
        N = np.linalg.svd(terms.J_m)[2][3:].T  # orthonormal basis of null(J_m)
        v = N @ (N.T @ h)
    else:
        v = np.linalg.svd(np.vstack([terms.J_m, h]))[2][-1]
    return np.concatenate([np.zeros(NX), 0.05 * v / np.max(np.abs(v))])


SERVOS = pytest.mark.parametrize("servo, kv, km", [(ComputedTorqueServo(), KV, KM),
                                                   (ComputedTorqueServo(kv=20.0, km=4.0), 20.0, 4.0)],
                                 ids=["default", "kv20-km4"])


@engines
@SERVOS
@pytest.mark.parametrize("grip", ["rigid", "spring"])
@pytest.mark.parametrize("controller", ["rns", "no-rns"])
def test_joint_rate_error_decays_by_one_minus_kv_dt_per_step(controller, grip, servo, kv, km, engine):
    """After a step in the rate command the error ``phid - phid_d`` decays as ``(1 - kv dt)^k``.

    The joints start at up to 0.05 rad/s in a direction that moves neither
    the tip nor the momentum along the axis, the target held: the law
    commands ~0, so the rate error steps to ``phid(0)``. The servo asks
    ``phidd = kv (phid_d - phid)`` (with RNS the projection keeps this
    direction), the computed torque realises it and holds it over the step,
    so ``e_{k+1} = (1 - kv dt) e_k``: ``exp(-kv t)`` sampled under the
    zero-order hold (rate ``-ln(1 - kv dt) / dt`` = 51.3 1/s for kv = 50). A
    gain off by 1 % moves the error by up to 0.4 % of its start, four times
    the tolerance; the continuous ``exp(-kv t)`` is off by up to
    ``kv dt / 2e`` of it (0.9 % for kv = 50, 0.4 % for 20).
    """
    dt = 1e-3
    v0 = _null_rates("normal", along_axis=False)
    res = simulate(grip, "normal", controller, v0=v0, duration=0.1, trajectory=_hold_still(), engine=engine,
                   servo=servo)
    s = res.series
    assert res.outcome is Outcome.COMPLETED, res.reason
    e = s.v[:, NX:] - s.phid_d
    e0 = np.max(np.abs(e[0]))
    assert e0 == pytest.approx(0.05, rel=1e-3)  # the step: the joints move, the command is ~0
    assert np.max(np.abs(s.phid_d)) < 1e-3 * e0
    k = np.arange(len(s))[:, None]
    expected = e[0] * (1.0 - kv * dt) ** k
    np.testing.assert_allclose(e, expected, rtol=0, atol=1e-3 * e0)
    # the tolerance resolves the hold: the continuous exp(-kv t) is outside it
    assert np.max(np.abs(e - e[0] * np.exp(-kv * s.t[:, None]))) > 2e-3 * e0


@engines
@SERVOS
@pytest.mark.parametrize("grip", ["rigid", "spring"])
@axes
def test_axis_momentum_drift_decays_by_one_minus_km_dt_per_step(axis, grip, servo, kv, km, engine):
    """A momentum ``m = S H_sm phid`` along the axis decays as ``(1 - km dt)^k``; the reaction is ``-km m``.

    The joints start with 0.05 rad/s that do not move the tip but carry
    momentum along the axis; the RNS servo asks for ``S (H_sm phidd + c_s) =
    -km m``, and the reaction is the rate of change of that momentum (root
    held: ``c_s = dH_sm/dt phid``; the spring lets the root move by
    micrometres), so under the zero-order hold ``m_{k+1} = (1 - km dt) m_k``,
    not ``exp(-km t)`` (0.2 % off for km = 10). A gain off by 1 % moves ``m``
    by up to 0.4 % of ``m_0``, 180 times the tolerance. ``m`` comes from the
    logged state and Pinocchio's mass matrix
    (:func:`reactionless.dynamics.root_momentum`), not from the engine.
    """
    dt = 1e-3
    v0 = _null_rates(axis, along_axis=True)
    res = simulate(grip, axis, "rns", v0=v0, duration=0.3, trajectory=_hold_still(), engine=engine, servo=servo)
    s = res.series
    assert res.outcome is Outcome.COMPLETED, res.reason
    m = selected_momentum(res, axis, joints_only=True)[:, 0]
    assert abs(m[0]) > 5e-3  # kg m/s: a real drift to pull back
    expected = m[0] * (1.0 - km * dt) ** np.arange(len(s))
    np.testing.assert_allclose(m, expected, rtol=0, atol=2e-5 * abs(m[0]))
    # the logged axis reaction is that pull-back, km |m|
    np.testing.assert_allclose(s.reaction_axis, km * np.abs(m), rtol=1e-6,
                               atol=1e-12 * np.max(np.abs(s.reaction_rigid)))


# ---------------------------------------------------------------------------- determinism


@engines
@pytest.mark.parametrize("grip", ["rigid", "spring"])
def test_identical_runs_are_bit_identical(grip, engine):
    """Two runs of the same phase give the same outcome and bit-identical logs and final state."""
    a = simulate(grip, "normal", "rns", duration=0.3, engine=engine)
    b = simulate(grip, "normal", "rns", duration=0.3, engine=engine)
    assert a.outcome is b.outcome and a.reason == b.reason
    for name in a.series.__dataclass_fields__:
        assert np.array_equal(getattr(a.series, name), getattr(b.series, name)), name
    assert np.array_equal(a.q, b.q) and np.array_equal(a.v, b.v)


# ---------------------------------------------------------------------------- outcomes


def assert_finite_log(result):
    for name in result.series.__dataclass_fields__:
        assert np.all(np.isfinite(getattr(result.series, name))), name


@engines
def test_joint_rate_limit_ends_run_diverged(engine):
    """A 1 mrad/s rate limit ends the run diverged at the first sample beyond it, logging only finite rows."""
    res = simulate(settings=SimSettings(max_joint_rate=1e-3), duration=1.0, engine=engine)
    assert res.outcome is Outcome.DIVERGED
    assert "joint rate" in res.reason
    assert 0 < len(res.series) < 1001
    assert res.t_end < 1.0
    assert_finite_log(res)
    # the run stopped at the first sample whose (measured or commanded) rate broke the limit
    rates = np.maximum(np.max(np.abs(res.series.v[:, NX:]), axis=1), np.max(np.abs(res.series.phid_d), axis=1))
    assert rates[-1] > 1e-3 and np.all(rates[:-1] <= 1e-3)


@engines
def test_w_floor_ends_run_diverged(engine):
    """A floor on w above the posture's w ends the run diverged at the first sample."""
    res = simulate(settings=SimSettings(min_w=1.0), duration=0.2, engine=engine)
    assert res.outcome is Outcome.DIVERGED
    assert "w =" in res.reason
    assert len(res.series) == 1 and res.series.w[0] < 1.0
    assert_finite_log(res)


class BrokenPath(LinearTipPath):
    """A trajectory whose target turns NaN at t = 0.1 s."""

    def desired(self, t):
        return np.full(3, np.nan) if t >= 0.1 - 1e-12 else super().desired(t)


def test_non_finite_command_ends_run_diverged_without_logging_it():
    """A target turning NaN ends the run diverged before the NaN sample is logged.

    Reference engine only: the fast engine takes only a swing ellipse, whose
    parameters are checked finite when it is built, so no run of it can be fed
    a NaN target (a Python trajectory sends the default engine to the reference).
    """
    chain, data = chain_for("a")
    path = BrokenPath(dyn.tip_pose(chain, data, Q0), STRIDE, RAMP)
    res = simulate(trajectory=path, duration=0.3)
    assert res.outcome is Outcome.DIVERGED
    assert "non-finite" in res.reason
    assert len(res.series) == 100  # samples 0 .. 0.099 s
    assert_finite_log(res)
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.v))


@engines
@pytest.mark.parametrize("bad", ["nan_q", "inf_v", "short_q"])
def test_bad_initial_state_raises(bad, engine):
    """A non-finite or ill-shaped initial state raises SimulationError naming the initial state."""
    q0, v0 = Q0.copy(), np.zeros(Q0.size)
    if bad == "nan_q":
        q0[4] = np.nan
    elif bad == "inf_v":
        v0[5] = np.inf
    else:
        q0 = q0[:-1]
    for grip in ("rigid", "spring"):
        with pytest.raises(SimulationError, match="initial state"):
            simulate(grip, q0=q0, v0=v0, duration=0.01, engine=engine)


@engines
def test_rigid_grip_with_moving_root_raises(engine):
    """A rigidly held gripper cannot start moving: v0[:3] != 0 raises."""
    v0 = np.zeros(Q0.size)
    v0[0] = 1e-3
    with pytest.raises(SimulationError, match="initial state"):
        simulate("rigid", v0=v0, duration=0.01, engine=engine)


# ---------------------------------------------------------------------------- integrator


def integrate(f, y0, dt, t_end):
    y = np.asarray(y0, dtype=float)
    for _ in range(int(round(t_end / dt))):
        y = rk4_step(f, y, dt)
    return y


def test_rk4_exponential_decay():
    """``y' = -y`` from 1 over 1 s at dt = 1 ms ends at exp(-1) to 1e-12 (RK4's error ~ dt^4 / 120)."""
    y = integrate(lambda y: -y, np.array([1.0]), 1e-3, 1.0)
    assert abs(y[0] - math.exp(-1.0)) < 1e-12


def test_rk4_is_fourth_order():
    """Halving dt divides the error by 2^4; the harmonic oscillator closes its period to 2e-10."""
    errors = [abs(integrate(lambda y: -y, np.array([1.0]), dt, 1.0)[0] - math.exp(-1.0)) for dt in (0.1, 0.05, 0.025)]
    for coarse, fine in zip(errors, errors[1:]):
        assert 14.0 < coarse / fine < 18.0  # 2^4 = 16
    # a vector system: the harmonic oscillator over one period
    y = integrate(lambda y: np.array([y[1], -y[0]]), np.array([1.0, 0.0]), 2 * math.pi / 1000, 2 * math.pi)
    np.testing.assert_allclose(y, [1.0, 0.0], rtol=0, atol=2e-10)  # ~ T h^4 / 120 = 8e-11
