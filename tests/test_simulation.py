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
from planar_engines import ENGINES, built, planar_run

from reactionless import dynamics as dyn
from reactionless.control import (
    ComputedTorqueServo,
    NoReactionless,
    TaskPriorityRNS,
    selection_matrix,
)
from reactionless.errors import SimulationError
from reactionless.reaction import RigidGrip, SpringDamperGrip
from reactionless.robot import preset
from reactionless.simulation import Outcome, SimSettings, rk4_step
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
    return planar_run(
        chain, engine, q0=q0, v0=v0, trajectory=trajectory, controller=law,
        servo=servo or ComputedTorqueServo(), grip=make_grip(grip), axis=axis, tangent_angle=0.0,
        duration=duration, settings=settings or SimSettings(dt=dt),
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
                                          pytest.param("fast", "arc", marks=pytest.mark.skipif(not built(),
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


# ============================================================================ the small pieces, pinned
#
# Unit tests of the pieces around the physics: the settings' validation and
# defaults, the reach test, the time series' layout and CSV form, one RK4 step
# against hand-worked numbers, and simulate_phase's argument handling, flags,
# final state and reason strings. Every expected value is a literal, a worked
# number or the documented contract, never the code under test run again.
# The runs are tiny (0 to 0.02 s, mostly on the reference engine) and most use
# a scripted law (:class:`ScriptedLaw`) whose commanded rates and ``u, v, w``
# are set by the test, so the numbers in the reasons are known beforehand.

import csv  # noqa: E402
import dataclasses  # noqa: E402
import re  # noqa: E402

from reactionless import simulation  # noqa: E402
from reactionless.control import ControlOutput  # noqa: E402
from reactionless.errors import ConfigError  # noqa: E402
from reactionless.reaction import GripLimits  # noqa: E402
from reactionless.simulation import Reach, TimeSeries  # noqa: E402


def exact(message: str) -> str:
    """A regex matching ``message`` and nothing else (for ``pytest.raises(match=...)``)."""
    return "^" + re.escape(message) + "$"


# ---------------------------------------------------------------------------- Outcome


def test_outcome_values_are_the_documented_strings():
    """The outcomes are str enums with the values written in result files."""
    assert [o.value for o in Outcome] == ["completed", "diverged", "target_not_reached", "detached", "infeasible"]
    assert Outcome("infeasible") is Outcome.INFEASIBLE
    assert Outcome("detached") is Outcome.DETACHED
    assert Outcome.DIVERGED == "diverged" and isinstance(Outcome.COMPLETED, str)


# ---------------------------------------------------------------------------- SimSettings


def test_sim_settings_defaults():
    """Defaults: dt 1 ms, a 2 pi rad/s rate limit, no w floor, joint limits checked, no grip limits."""
    s = SimSettings()
    assert s.dt == 0.001
    assert s.max_joint_rate == 6.283185307179586
    assert s.min_w == 0.0
    assert s.check_joint_limits is True
    assert s.grip_limits == GripLimits(tangential=math.inf, pull_out=math.inf, moment=math.inf)
    assert s.grip_limits.limited is False


@pytest.mark.parametrize("dt", [1e-3, 0.1, 5e-324, 0.05, np.float64(0.002), 1e-9])
def test_sim_settings_accepts_dt_in_its_range(dt):
    """Any finite step in (0, 0.1] s is accepted, the upper end included."""
    assert SimSettings(dt=dt).dt == dt


@pytest.mark.parametrize("dt, shown", [
    (0, "0"), (0.0, "0.0"), (-1e-3, "-0.001"), (0.1000000001, "0.1000000001"), (0.2, "0.2"), (1, "1"),
    (math.inf, "inf"), (-math.inf, "-inf"), (math.nan, "nan"), ("0.001", "'0.001'"), (None, "None"),
    (True, "True"), ([1e-3], "[0.001]"),
])
def test_sim_settings_rejects_dt_outside_its_range(dt, shown):
    """dt outside (0, 0.1], not finite or not a number raises ConfigError with the documented message."""
    with pytest.raises(ConfigError, match=exact(f"simulation.dt: expected a step in (0, 0.1] s, got {shown}")):
        SimSettings(dt=dt)


@pytest.mark.parametrize("rate", [1e-300, 0.5, 1, 2 * math.pi, 1e6])
def test_sim_settings_accepts_positive_max_joint_rate(rate):
    """Any number > 0 is a valid rate limit."""
    assert SimSettings(max_joint_rate=rate).max_joint_rate == rate


@pytest.mark.parametrize("rate, shown", [
    (0, "0"), (0.0, "0.0"), (-1.0, "-1.0"), (-1e-300, "-1e-300"), (-math.inf, "-inf"), (math.nan, "nan"),
    ("1", "'1'"), (None, "None"),
])
def test_sim_settings_rejects_non_positive_max_joint_rate(rate, shown):
    """A rate limit <= 0, NaN or not a number raises ConfigError with the documented message."""
    with pytest.raises(ConfigError, match=exact(f"simulation.max_joint_rate: expected a number > 0, got {shown}")):
        SimSettings(max_joint_rate=rate)


@pytest.mark.parametrize("floor", [0, 0.0, 1e-300, 0.5, 1, 3.0])
def test_sim_settings_accepts_non_negative_min_w(floor):
    """Any number >= 0 is a valid w floor, 0 included."""
    assert SimSettings(min_w=floor).min_w == floor


@pytest.mark.parametrize("floor, shown", [
    (-1e-300, "-1e-300"), (-0.001, "-0.001"), (-1, "-1"), (-math.inf, "-inf"), (math.nan, "nan"), ("0", "'0'"),
    (None, "None"),
])
def test_sim_settings_rejects_negative_min_w(floor, shown):
    """A w floor < 0, NaN or not a number raises ConfigError with the documented message."""
    with pytest.raises(ConfigError, match=exact(f"simulation.min_w: expected a number >= 0, got {shown}")):
        SimSettings(min_w=floor)


# ---------------------------------------------------------------------------- Reach

# x_d - x_h = (0.375, -0.5, 0.25): position error hypot = 0.625, posture error 0.25, all exact in binary
REACH_TARGET = np.array([0.0, 0.0, 0.5])
REACH_TIP = np.array([-0.375, 0.5, 0.25])


def test_reach_tolerances_are_inclusive_and_position_is_the_hypot():
    """At exactly pos_tol = |(0.375, -0.5)| = 0.625 and ang_tol = 0.25 the tip has reached; a hair less, not."""
    assert Reach(REACH_TARGET, 0.625, 0.25, 0.0)(1.0, REACH_TIP) is True
    # position alone failing: just under the hypot, though above each component
    assert Reach(REACH_TARGET, np.nextafter(0.625, 0.0), 0.25, 0.0)(1.0, REACH_TIP) is False
    assert Reach(REACH_TARGET, 0.55, 1.0, 0.0)(1.0, REACH_TIP) is False
    # posture alone failing
    assert Reach(REACH_TARGET, 0.625, np.nextafter(0.25, 0.0), 0.0)(1.0, REACH_TIP) is False
    assert Reach(REACH_TARGET, 1.0, 0.2, 0.0)(1.0, REACH_TIP) is False
    # both generous
    assert Reach(REACH_TARGET, 1.0, 1.0, 0.0)(1.0, REACH_TIP) is True


def test_reach_posture_error_counts_its_magnitude():
    """A negative posture error (tip past the target) counts by its size: -0.25 is within 0.25, not within 0.2."""
    tip = np.array([0.0, 0.0, 0.75])
    assert Reach(REACH_TARGET, 0.0, 0.25, 0.0)(0.0, tip) is True
    assert Reach(REACH_TARGET, 0.0, 0.2, 0.0)(0.0, tip) is False


def test_reach_posture_error_is_wrapped():
    """A target at pi and a tip at -pi + 0.125 are 0.125 apart, not 2 pi - 0.125."""
    target = np.array([0.1, 0.2, math.pi])
    tip = np.array([0.1, 0.2, -math.pi + 0.125])
    assert Reach(target, 0.0, 0.125 + 1e-9, 0.0)(0.0, tip) is True
    assert Reach(target, 0.0, 0.125 - 1e-9, 0.0)(0.0, tip) is False
    assert Reach(tip, 0.0, 0.125 + 1e-9, 0.0)(0.0, target) is True


def test_reach_waits_for_t_from_with_a_1e_12_slack():
    """Before ``t_from - 1e-12`` the tip never counts as arrived, even on target; from there on it does."""
    on = Reach(REACH_TARGET, 0.0, 0.0, 0.5)
    assert on(0.5, REACH_TARGET) is True
    assert on(0.75, REACH_TARGET) is True
    assert on(0.5 - 1e-12, REACH_TARGET) is True  # the boundary itself
    assert on(0.5 - 0.5e-12, REACH_TARGET) is True
    assert on(0.5 - 2e-12, REACH_TARGET) is False
    assert on(0.25, REACH_TARGET) is False
    assert on(0.0, REACH_TARGET) is False
    assert on(-1.0, REACH_TARGET) is False
    # and after t_from it is the tolerance that decides
    assert on(1.0, REACH_TIP) is False


# ---------------------------------------------------------------------------- TimeSeries

TS_FIELDS = ("t", "q", "v", "tau", "phid_d", "reaction_rigid", "reaction_spring", "reaction_axis", "x_h", "x_d",
             "p_base", "u", "v_m", "w", "support", "step")


def coded_series(N: int, n: int) -> TimeSeries:
    """A series whose every entry tells where it is: field f (1-based), row r, column c hold ``1000 f + 10 r + c``.

    ``root`` and ``step`` (int fields) hold ``r % 2`` and ``100 + r``.
    """
    widths = {"t": None, "q": 3 + n, "v": 3 + n, "tau": n, "phid_d": n, "reaction_rigid": 3, "reaction_spring": 3,
              "reaction_axis": None, "x_h": 3, "x_d": 3, "p_base": 2, "u": None, "v_m": None, "w": None}
    arrays = {}
    for f, name in enumerate(TS_FIELDS[:14], start=1):
        r = np.arange(N, dtype=float)
        if widths[name] is None:
            arrays[name] = 1000.0 * f + 10.0 * r
        else:
            arrays[name] = 1000.0 * f + 10.0 * r[:, None] + np.arange(widths[name])[None, :]
    arrays["support"] = np.arange(N) % 2
    arrays["step"] = 100 + np.arange(N)
    return TimeSeries(**arrays)


def column_names(n: int) -> list[str]:
    """The documented column order of timeseries.csv, for ``n`` joints, written out."""
    j = range(1, n + 1)
    return (["t", "step", "support", "xs_x", "xs_y", "xs_theta"] + [f"phi_{i}" for i in j] + [f"phid_{i}" for i in j]
            + [f"phid_d_{i}" for i in j] + [f"tau_{i}" for i in j]
            + ["reaction_tangential", "reaction_normal", "reaction_moment", "spring_tangential", "spring_normal",
               "spring_moment", "reaction_axis", "tip_x", "tip_y", "tip_gamma", "des_x", "des_y", "des_gamma",
               "base_x", "base_y", "u", "v", "w"])


def test_column_names_written_out():
    """The names for 6 joints, spelled in full (the helper above is checked against this literal)."""
    assert column_names(6) == [
        "t", "step", "support", "xs_x", "xs_y", "xs_theta",
        "phi_1", "phi_2", "phi_3", "phi_4", "phi_5", "phi_6",
        "phid_1", "phid_2", "phid_3", "phid_4", "phid_5", "phid_6",
        "phid_d_1", "phid_d_2", "phid_d_3", "phid_d_4", "phid_d_5", "phid_d_6",
        "tau_1", "tau_2", "tau_3", "tau_4", "tau_5", "tau_6",
        "reaction_tangential", "reaction_normal", "reaction_moment",
        "spring_tangential", "spring_normal", "spring_moment", "reaction_axis",
        "tip_x", "tip_y", "tip_gamma", "des_x", "des_y", "des_gamma", "base_x", "base_y", "u", "v", "w"]
    assert len(column_names(6)) == 48 and len(column_names(4)) == 40


@pytest.mark.parametrize("N, n", [(5, 6), (3, 4), (0, 2), (1, 1)])
def test_empty_series_shapes_and_dtypes(N, n):
    """``empty(N, n)``: every array zero with N rows; states 3 + n wide, joints n, poses 3, base 2; support/step int."""
    s = TimeSeries.empty(N, n)
    shapes = {"t": (N,), "q": (N, 3 + n), "v": (N, 3 + n), "tau": (N, n), "phid_d": (N, n), "reaction_rigid": (N, 3),
              "reaction_spring": (N, 3), "reaction_axis": (N,), "x_h": (N, 3), "x_d": (N, 3), "p_base": (N, 2),
              "u": (N,), "v_m": (N,), "w": (N,), "support": (N,), "step": (N,)}
    assert set(s.__dataclass_fields__) == set(shapes)
    for name, shape in shapes.items():
        a = getattr(s, name)
        assert a.shape == shape, name
        assert np.all(a == 0), name
        kind = "i" if name in ("support", "step") else "f"
        assert a.dtype.kind == kind, name
    assert len(s) == N


def test_len_is_the_sample_count():
    """``len`` of a series is its number of samples N (rows), whatever n."""
    assert len(coded_series(7, 4)) == 7
    assert len(coded_series(0, 6)) == 0


def test_truncated_keeps_the_first_rows_as_copies():
    """``truncated(k)``: the first k rows of every array, copies (the original is left alone)."""
    s = coded_series(5, 4)
    t = s.truncated(2)
    assert len(t) == 2
    for f, name in enumerate(TS_FIELDS[:14], start=1):
        a = getattr(t, name)
        assert a.shape[0] == 2, name
        col0 = a if a.ndim == 1 else a[:, 0]
        np.testing.assert_array_equal(col0, [1000.0 * f, 1000.0 * f + 10.0], err_msg=name)
    np.testing.assert_array_equal(t.support, [0, 1])
    np.testing.assert_array_equal(t.step, [100, 101])
    np.testing.assert_array_equal(t.q[1], 2000.0 + 10.0 + np.arange(7))
    # copies: writing into the truncated series does not touch the original
    for name in TS_FIELDS:
        getattr(t, name)[...] = -1
    np.testing.assert_array_equal(s.t, 1000.0 + 10.0 * np.arange(5))
    np.testing.assert_array_equal(s.q[0], 2000.0 + np.arange(7))
    np.testing.assert_array_equal(s.step, [100, 101, 102, 103, 104])
    assert len(s.truncated(0)) == 0 and len(s.truncated(5)) == 5


def test_concatenate_stacks_every_array_in_order():
    """``concatenate([a, b])``: the rows of a, then those of b, in every array."""
    a, b = coded_series(2, 4), coded_series(3, 4)
    b.step = b.step + 50
    c = TimeSeries.concatenate([a, b])
    assert len(c) == 5
    for f, name in enumerate(TS_FIELDS[:14], start=1):
        col0 = getattr(c, name) if getattr(c, name).ndim == 1 else getattr(c, name)[:, 0]
        np.testing.assert_array_equal(col0, 1000.0 * f + 10.0 * np.array([0, 1, 0, 1, 2]), err_msg=name)
    np.testing.assert_array_equal(c.step, [100, 101, 150, 151, 152])
    np.testing.assert_array_equal(c.support, [0, 1, 0, 1, 0])
    assert c.q.shape == (5, 7) and c.tau.shape == (5, 4)


def expected_sources(n: int) -> dict[str, tuple[str, int | None]]:
    """Where each named column comes from: (field, column index or None), written out by hand."""
    src: dict[str, tuple[str, int | None]] = {"t": ("t", None), "step": ("step", None), "support": ("support", None),
                                              "xs_x": ("q", 0), "xs_y": ("q", 1), "xs_theta": ("q", 2)}
    for i in range(n):
        src[f"phi_{i + 1}"] = ("q", 3 + i)
    for i in range(n):
        src[f"phid_{i + 1}"] = ("v", 3 + i)
    for i in range(n):
        src[f"phid_d_{i + 1}"] = ("phid_d", i)
    for i in range(n):
        src[f"tau_{i + 1}"] = ("tau", i)
    src.update({
        "reaction_tangential": ("reaction_rigid", 0), "reaction_normal": ("reaction_rigid", 1),
        "reaction_moment": ("reaction_rigid", 2), "spring_tangential": ("reaction_spring", 0),
        "spring_normal": ("reaction_spring", 1), "spring_moment": ("reaction_spring", 2),
        "reaction_axis": ("reaction_axis", None), "tip_x": ("x_h", 0), "tip_y": ("x_h", 1), "tip_gamma": ("x_h", 2),
        "des_x": ("x_d", 0), "des_y": ("x_d", 1), "des_gamma": ("x_d", 2), "base_x": ("p_base", 0),
        "base_y": ("p_base", 1), "u": ("u", None), "v": ("v_m", None), "w": ("w", None)})
    return src


def coded_value(name: str, col: int | None, rows: np.ndarray) -> np.ndarray:
    """The numbers :func:`coded_series` puts in field ``name``, column ``col``, at ``rows``."""
    if name == "support":
        return rows % 2
    if name == "step":
        return 100 + rows
    f = TS_FIELDS.index(name) + 1
    return 1000.0 * f + 10.0 * rows + (0 if col is None else col)


@pytest.mark.parametrize("n", [6, 4])
def test_columns_names_order_and_contents(n):
    """``columns()``: the documented names in order, each holding its own slice of the series."""
    N = 3  # N != n, so that the joint count cannot be mistaken for the sample count
    s = coded_series(N, n)
    cols = s.columns()
    assert list(cols) == column_names(n)
    rows = np.arange(N)
    for name, (field_name, col) in expected_sources(n).items():
        np.testing.assert_array_equal(cols[name], coded_value(field_name, col, rows), err_msg=name)
    assert cols["step"].dtype.kind == "i" and cols["support"].dtype.kind == "i"


def test_write_csv_header_and_ten_significant_digits(tmp_path):
    """``write_csv``: a bare header line (no comment mark), then one comma-separated row per sample, ``%.10g``."""
    s = coded_series(2, 4)
    s.t[:] = [math.pi, 1.5e-20]
    s.q[0, 3] = -2.5  # phi_1
    s.q[1, 3] = 123456789012.0
    s.w[:] = [1.0 / 3.0, 2.0]
    s.step[:] = [7, 8]
    path = tmp_path / "ts.csv"
    s.write_csv(path)
    text = path.read_text()
    lines = text.splitlines()
    assert lines[0] == ",".join(column_names(4))
    assert len(lines) == 3 and text.endswith("\n")
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, r0, r1 = rows
    assert len(r0) == len(header) == 40
    got0, got1 = dict(zip(header, r0)), dict(zip(header, r1))
    assert got0["t"] == "3.141592654" and got1["t"] == "1.5e-20"
    assert got0["phi_1"] == "-2.5" and got1["phi_1"] == "1.23456789e+11"
    assert got0["w"] == "0.3333333333" and got1["w"] == "2"
    assert got0["step"] == "7" and got1["step"] == "8"
    assert got0["support"] == "0" and got1["support"] == "1"
    assert got1["tau_4"] == "4013"  # field 4, row 1, column 3
    assert got0["base_y"] == "11001"


def test_write_csv_of_an_empty_series_is_the_header_alone(tmp_path):
    """An empty series writes the header line and nothing else."""
    path = tmp_path / "empty.csv"
    TimeSeries.empty(0, 6).write_csv(path)
    assert path.read_text() == ",".join(column_names(6)) + "\n"


# ---------------------------------------------------------------------------- rk4_step


def test_rk4_step_on_a_linear_ode_is_the_fourth_order_taylor_polynomial():
    """For ``y' = a y`` one step is ``y (1 + z + z^2/2 + z^3/6 + z^4/24)``, z = h a: 3 * 0.81873333... = 2.4562."""
    y = rk4_step(lambda y: -2.0 * y, np.array([3.0]), 0.1)  # z = -0.2
    # 1 - 0.2 + 0.02 - 0.008/6 + 0.0016/24 = 0.8187333333...
    assert y.shape == (1,)
    assert y[0] == pytest.approx(2.4562, rel=1e-14)
    # a system: y' = A y, A = [[0, 1], [-1, 0]] (A^2 = -I): (1 - h^2/2 + h^4/24) I + (h - h^3/6) A, h = 0.5
    y = rk4_step(lambda y: np.array([y[1], -y[0]]), np.array([1.0, 0.0]), 0.5)
    np.testing.assert_allclose(y, [0.8776041666666666, -0.4791666666666667], rtol=1e-14)


def test_rk4_step_nonlinear_by_hand():
    """``y' = y^2`` from 1, h = 0.1: the four stages and the step, worked by hand in fractions.

    k1 = 1; k2 = 1.05^2 = 1.1025; k3 = (1 + 0.05 k2)^2 = 1.055125^2 = 1.113288765625;
    k4 = (1 + 0.1 k3)^2 = 1.1113288765625^2 = 1.23505187188166...;
    y1 = 1 + 0.1/6 (k1 + 2 k2 + 2 k3 + k4) = 1.11111049005219...
    """
    seen = []

    def f(y):
        seen.append(np.array(y))
        return y * y

    y1 = rk4_step(f, np.array([1.0]), 0.1)
    # f is evaluated at y, y + h/2 k1, y + h/2 k2, y + h k3
    np.testing.assert_allclose(np.concatenate(seen), [1.0, 1.05, 1.055125, 1.1113288765625], rtol=1e-15)
    assert y1[0] == pytest.approx(1.1111104900521944, rel=1e-15)
    # a 2-D nonlinear system: f(x, y) = (x y, -x^2) from (1, 2), h = 0.2, stages by hand:
    # k1 = (2, -1); at (1, 2) + 0.1 k1 = (1.2, 1.9): k2 = (2.28, -1.44);
    # at (1, 2) + 0.1 k2 = (1.228, 1.856): k3 = (2.279168, -1.507984);
    # at (1, 2) + 0.2 k3 = (1.4558336, 1.6984032): k4 = (2.47259244490752, -2.11945147088896);
    # y1 = (1, 2) + 0.2/6 (k1 + 2 k2 + 2 k3 + k4) = (1.453030948163584, 1.6994860176370348)
    seen.clear()

    def g(z):
        seen.append(np.array(z))
        return np.array([z[0] * z[1], -z[0] ** 2])

    y = rk4_step(g, np.array([1.0, 2.0]), 0.2)
    np.testing.assert_allclose(np.array(seen), [[1.0, 2.0], [1.2, 1.9], [1.228, 1.856], [1.4558336, 1.6984032]],
                               rtol=1e-15)
    np.testing.assert_allclose(y, [1.453030948163584, 1.6994860176370348], rtol=1e-15)


# ---------------------------------------------------------------------------- simulate_phase: arguments and flags


class ScriptedLaw:
    """A controller whose command and ``u, v, w`` are set by the test; it records every input it is given.

    ``rates``: constant joint rates (n,) or a function ``t -> (n,)``. Not
    reactionless, so the servo asks ``kv (phid_d - phid)``. ``probe``: joint
    offsets passed to ``inp.evaluate`` at every sample (results kept in
    ``evaluated``). A Python law: both engines run it on the reference loop.
    """

    name = "scripted"
    reactionless = False

    def __init__(self, rates=None, *, u=0.5, v=0.625, w=0.75, probe=None):
        self.rates, self.u, self.v, self.w, self.probe = rates, u, v, w, probe
        self.seen: list = []
        self.evaluated: list = []

    def __call__(self, inp):
        self.seen.append(inp)
        n = inp.phid.size
        if self.probe is not None:
            self.evaluated.append(inp.evaluate(np.asarray(self.probe, dtype=float)))
        rates = np.zeros(n) if self.rates is None else self.rates(inp.t) if callable(self.rates) else self.rates
        return ControlOutput(phid_d=np.array(rates, dtype=float), Hhat_sm=np.zeros((0, n)), R_rns=np.eye(n),
                             Hhat_pinv=np.zeros((n, 0)), u=self.u, v_m=self.v, w=self.w)


@dataclasses.dataclass(frozen=True)
class FixedAccelServo(ComputedTorqueServo):
    """A servo asking the same acceleration of every joint, whatever the law commands (NaN allowed)."""

    accel: float = 0.0

    def acceleration(self, inp, out, *, reactionless):
        return np.full(inp.phid.size, self.accel)


# a target path with known numbers: from (0.1, 0.2, 0.3) at (0.05, -0.1, 0.2) per second over 1 s
PATH_START, PATH_RATE = np.array([0.1, 0.2, 0.3]), np.array([0.05, -0.1, 0.2])


def run(law=None, *, grip="rigid", duration=0.01, settings=None, q0=None, v0=None, root="a", trajectory=None,
        servo=None, engine="reference", chain=None, axis="normal", tangent_angle=0.0, **kw):
    """A tiny phase on the reference engine (by default: the scripted law commanding zero, held still)."""
    if chain is None:
        chain = chain_for(root)[0]
    q_init, v_init = initial_state(root)
    return planar_run(
        chain, engine, q0=q_init if q0 is None else q0, v0=v_init if v0 is None else v0,
        trajectory=trajectory or LinearTipPath(PATH_START, PATH_RATE, 1.0),
        controller=law or ScriptedLaw(), servo=servo or ComputedTorqueServo(),
        grip=make_grip(grip) if isinstance(grip, str) else grip, axis=axis, tangent_angle=tangent_angle,
        duration=duration, settings=settings or SimSettings(), **kw)


def joint_rates(**by_joint):
    """Initial v0 (9,) with the given joint rates (``j1=0.5``: joint 1), the root still."""
    v0 = np.zeros(Q0.size)
    for key, val in by_joint.items():
        v0[NX + int(key[1:]) - 1] = val
    return v0


@pytest.mark.parametrize("which, size", [("q0", 8), ("q0", 10), ("v0", 8), ("v0", 10)])
def test_wrong_sized_initial_state_message(which, size):
    """q0 or v0 of the wrong size (either one alone) raises SimulationError naming the size 9."""
    state = {"q0": Q0.copy(), "v0": np.zeros(Q0.size)}
    state[which] = np.resize(state[which], size)
    for grip in ("rigid", "spring"):
        with pytest.raises(SimulationError, match=exact("initial state: expected q0 and v0 of size 9")):
            run(grip=grip, **state)
    with pytest.raises(SimulationError, match=exact("initial state: expected q0 and v0 of size 9")):
        run(q0=Q0[None, :])  # 2-D, same number of entries


@pytest.mark.parametrize("which, index, value", [("q0", 0, np.nan), ("q0", 8, np.inf), ("v0", 4, np.nan),
                                                 ("v0", 8, -np.inf)])
def test_non_finite_initial_state_message(which, index, value):
    """A NaN or infinity anywhere in q0 or in v0 alone raises SimulationError "initial state: not finite"."""
    state = {"q0": Q0.copy(), "v0": np.zeros(Q0.size)}
    state[which][index] = value
    for grip in ("rigid", "spring"):
        with pytest.raises(SimulationError, match=exact("initial state: not finite")):
            run(grip=grip, **state)


@pytest.mark.parametrize("index", [0, 1, 2])
def test_rigid_grip_with_moving_root_message(index):
    """With a rigid grip any root rate raises with the documented message; the spring grip takes it."""
    v0 = np.zeros(Q0.size)
    v0[index] = 1e-6
    with pytest.raises(SimulationError,
                       match=exact("initial state: a rigidly held gripper cannot move (v0[:3] must be 0)")):
        run(grip="rigid", v0=v0)
    res = run(grip="spring", v0=v0, duration=0.0)
    assert res.outcome is Outcome.COMPLETED and np.array_equal(res.series.v[0], v0)
    # joint rates alone are fine with a rigid grip
    assert run(grip="rigid", v0=joint_rates(j1=1e-3, j6=-1e-3), duration=0.0).outcome is Outcome.COMPLETED


@pytest.mark.parametrize("engine, shown", [("turbo", "'turbo'"), ("Fast", "'Fast'"), ("REFERENCE", "'REFERENCE'"),
                                           (None, "None")])
def test_unknown_engine_message(engine, shown):
    """An engine other than "fast" or "reference" raises ConfigError naming it."""
    with pytest.raises(ConfigError, match=exact(f"engine: expected 'fast' or 'reference', got {shown}")):
        run(engine=engine)


def test_stop_and_reach_together_raise():
    """Giving both a ``stop`` callable and a ``reach`` raises ConfigError."""
    reach = Reach(PATH_START, 1.0, 1.0, 0.0)
    with pytest.raises(ConfigError, match=exact("simulate_phase: give stop or reach, not both")):
        run(stop=lambda t, x: False, reach=reach)


def test_stop_callable_ends_the_run_early_as_reached():
    """A ``stop`` returning True at t = 5 ms ends the run there: completed, reached, 6 samples, no reason.

    It is asked at every sample with that sample's time and logged tip pose.
    """
    calls = []

    def stop(t, x_h):
        calls.append((t, np.array(x_h)))
        return t >= 0.005 - 1e-12

    res = run(stop=stop, duration=0.02)
    assert res.outcome is Outcome.COMPLETED and res.reason == ""
    assert res.reached is True
    assert len(res.series) == 6 and res.t_end == pytest.approx(0.005, abs=1e-15)
    assert [c[0] for c in calls] == list(res.series.t)
    np.testing.assert_array_equal(np.array([c[1] for c in calls]), res.series.x_h)


def test_reach_ends_a_reference_run_early():
    """A ``reach`` (at the start pose, from t = 3 ms) ends a run held still at t = 3 ms, reached."""
    chain, data = chain_for("a")
    start = dyn.tip_pose(chain, data, Q0)
    res = run(reach=Reach(start, 1e-9, 1e-9, 0.003), duration=0.02)
    assert res.outcome is Outcome.COMPLETED and res.reached is True and res.reason == ""
    assert len(res.series) == 4


def test_a_run_without_stop_is_not_reached():
    """A run that just runs out of time completes, not reached, with an empty reason, all its samples."""
    res = run(duration=0.01)
    assert res.outcome is Outcome.COMPLETED
    assert res.reached is False
    assert res.reason == ""
    assert len(res.series) == 11


@pytest.mark.parametrize("duration, dt, samples", [(0.0, 1e-3, 1), (0.01, 1e-3, 11), (0.05, 0.01, 6),
                                                   (0.0104, 1e-3, 11), (0.0106, 1e-3, 12), (0.2, 0.1, 3)])
def test_duration_gives_n_plus_one_samples(duration, dt, samples):
    """``duration`` / dt rounded to N steps gives N + 1 samples, from t0 to t0 + N dt."""
    res = run(duration=duration, settings=SimSettings(dt=dt))
    assert res.outcome is Outcome.COMPLETED
    assert len(res.series) == samples
    np.testing.assert_allclose(res.series.t, dt * np.arange(samples), rtol=0, atol=1e-15)


def test_t0_step_index_and_time_axis_are_logged():
    """From t0 = 2.5 s the samples are at 2.5 + k dt; every row carries the step index given (7)."""
    res = run(duration=0.01, t0=2.5, step_index=7)
    s = res.series
    assert len(s) == 11
    np.testing.assert_allclose(s.t, 2.5 + 0.001 * np.arange(11), rtol=0, atol=1e-14)
    assert s.t[0] == 2.5
    np.testing.assert_array_equal(s.step, 7)
    assert res.t_end == pytest.approx(2.51, abs=1e-14)
    # the target path is asked at those times (it is held at its end after 1 s)
    np.testing.assert_allclose(s.x_d, np.broadcast_to(PATH_START + PATH_RATE, (11, 3)), atol=1e-15)


@pytest.mark.parametrize("root, flag", [("a", 0), ("b", 1)])
def test_root_flag_is_logged(root, flag):
    """``series.support`` is 0 while arm a supports, 1 while arm b does; the step index defaults to 0."""
    res = run(root=root, duration=0.005)
    assert len(res.series) == 6
    np.testing.assert_array_equal(res.series.support, flag)
    np.testing.assert_array_equal(res.series.step, 0)


def test_controller_sees_the_sample_time_state_target_and_selection():
    """The law gets, at every sample: its time, the logged joint rates and tip, the path's x_d and xd_d, and ``S T``.

    Path: x_d(t) = (0.1, 0.2, 0.3) + t (0.05, -0.1, 0.2), xd_d = (0.05, -0.1, 0.2).
    Normal axis on a surface at a = 0.3 rad: S T = (-sin a, cos a, 0).
    """
    law = ScriptedLaw(np.array([0.1, -0.2, 0.0, 0.0, 0.3, 0.0]))
    res = run(law, duration=0.004, tangent_angle=0.3)
    s = res.series
    assert len(law.seen) == len(s) == 5
    for k, inp in enumerate(law.seen):
        assert inp.t == s.t[k] == pytest.approx(0.001 * k, abs=1e-15)
        np.testing.assert_array_equal(inp.phid, s.v[k, NX:])
        np.testing.assert_array_equal(inp.terms.x_h, s.x_h[k])
        np.testing.assert_allclose(inp.x_d, PATH_START + 0.001 * k * PATH_RATE, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(inp.xd_d, PATH_RATE)
        np.testing.assert_allclose(inp.S, [[-math.sin(0.3), math.cos(0.3), 0.0]], rtol=0, atol=1e-15)
    # the command and the law's u, v, w are what is logged
    np.testing.assert_array_equal(s.phid_d, np.broadcast_to([0.1, -0.2, 0.0, 0.0, 0.3, 0.0], (5, 6)))
    np.testing.assert_array_equal(s.u, 0.5)
    np.testing.assert_array_equal(s.v_m, 0.625)
    np.testing.assert_array_equal(s.w, 0.75)
    # the joints do move (the servo follows the command), so the rates seen change
    assert np.max(np.abs(s.v[-1, NX:])) > 0.0


class IntegerPath:
    """A target path given as plain lists of integers: x_d = (0, 1, 2), xd_d = (0, 0, -1)."""

    def desired(self, t):
        return [0, 1, 2]

    def desired_velocity(self, t):
        return [0, 0, -1]


def test_controller_gets_the_path_as_float_arrays():
    """A path returning lists of ints reaches the law as float arrays (and is logged as such)."""
    law = ScriptedLaw()
    res = run(law, trajectory=IntegerPath(), duration=0.001)
    for inp in law.seen:
        assert isinstance(inp.x_d, np.ndarray) and inp.x_d.dtype == np.float64
        assert isinstance(inp.xd_d, np.ndarray) and inp.xd_d.dtype == np.float64
        np.testing.assert_array_equal(inp.x_d, [0.0, 1.0, 2.0])
        np.testing.assert_array_equal(inp.xd_d, [0.0, 0.0, -1.0])
    np.testing.assert_array_equal(res.series.x_d, [[0.0, 1.0, 2.0], [0.0, 1.0, 2.0]])


def test_evaluate_gives_coupling_and_jacobian_at_displaced_joints():
    """``inp.evaluate(dphi)`` is (H_sm, J_m) at the sample's joints plus dphi (root unchanged), state untouched."""
    dphi = np.array([0.01, -0.02, 0.03, 0.0, 0.05, -0.04])
    law = ScriptedLaw(np.array([0.2, 0.0, -0.1, 0.0, 0.0, 0.1]), probe=dphi)
    res = run(law, grip="spring", duration=0.003)
    chain = chain_for("a")[0]
    data = chain.create_data()
    assert len(law.evaluated) == len(res.series) == 4
    for k, (H_sm, J_m) in enumerate(law.evaluated):
        q = res.series.q[k]
        want = dyn.coupling_and_jacobian(chain, data, np.concatenate([q[:NX], q[NX:] + dphi]))
        np.testing.assert_allclose(H_sm, want[0], rtol=1e-13, atol=1e-16)
        np.testing.assert_allclose(J_m, want[1], rtol=1e-13, atol=1e-16)
        # displaced, not at the sample itself
        assert np.max(np.abs(J_m - law.seen[k].terms.J_m)) > 1e-4
    # the logged state is the plant's, not the displaced one
    np.testing.assert_array_equal(res.series.q[0], Q0)


def test_final_state_is_the_last_logged_sample():
    """``res.q``, ``res.v``, ``res.t_end`` are the last logged row (the robot has moved from q0)."""
    law = ScriptedLaw(np.array([0.2, -0.1, 0.1, 0.0, 0.0, 0.1]))
    for grip in ("rigid", "spring"):
        res = run(law, grip=grip, duration=0.01)
        s = res.series
        assert len(s) == 11
        np.testing.assert_array_equal(res.q, s.q[-1])
        np.testing.assert_array_equal(res.v, s.v[-1])
        assert res.t_end == s.t[-1] == pytest.approx(0.01, abs=1e-15)
        assert np.max(np.abs(res.q - Q0)) > 1e-5 and np.max(np.abs(s.q[-1] - s.q[-2])) > 1e-7
        assert not np.array_equal(res.v, s.v[-2]) and not np.array_equal(res.v, s.v[1])


def test_spring_anchor_defaults_to_the_initial_grip_pose():
    """Anchor given as q0[:3]: bit-identical to none given; anchor shifted 1 mm along x: 3 N on a 3000 N/m spring."""
    law = ScriptedLaw(np.array([0.1, 0.0, 0.0, 0.0, -0.1, 0.0]))
    free = run(law, grip="spring", duration=0.005)
    same = run(law, grip="spring", duration=0.005, anchor=Q0[:3].copy())
    for name in TS_FIELDS:
        assert np.array_equal(getattr(free.series, name), getattr(same.series, name)), name
    np.testing.assert_array_equal(free.series.reaction_spring[0], 0.0)  # at rest on the anchor
    shifted = run(law, grip="spring", duration=0.0, anchor=Q0[:3] + [0.001, 0.0, 0.0])
    np.testing.assert_allclose(shifted.series.reaction_spring[0], [3.0, 0.0, 0.0], rtol=1e-12, atol=1e-15)


def test_spring_force_acts_on_the_root_and_the_servo_compensates_it():
    """A 3 N spring pull (1 mm shifted anchor) moves the whole robot, joints held: Newton on 1003.7 kg.

    The joints are commanded to rest, so the servo's torque cancels the
    spring's effect on them: the joints keep their rates (to within the hold
    of one step, ~5e-8 rad/s; a torque without the spring term lets the
    pull give them ~4e-5 rad/s) and the joint-motion reaction
    ``H_sm phidd + c_s`` is zero at rest (~0.01 N without the spring term).
    The root then takes the robot's whole mass (1000 kg gripper, 2 kg base,
    four 0.3 kg links, the 0.5 kg idle gripper) to 3 N: after one step its
    rate is ``3 / 1003.7 * 1 ms`` (the spring and damper barely change over
    that step).
    """
    res = run(grip="spring", anchor=Q0[:3] + [0.001, 0.0, 0.0], duration=0.002)
    s = res.series
    assert res.outcome is Outcome.COMPLETED and len(s) == 3
    np.testing.assert_allclose(s.reaction_rigid[0], 0.0, atol=1e-12)
    assert s.v[1, 0] == pytest.approx(3.0 / 1003.7 * 1e-3, rel=1e-2)
    assert np.max(np.abs(s.v[1, NX:])) < 1e-6


def test_surface_frame_rotates_the_logged_reactions():
    """On a surface at a = 0.3 rad the logged forces are the world ones in (tangential, normal, moment).

    The scripted law moves the robot the same way whatever the surface, so the
    rigid-grip reaction at a = 0.3 is ``T(a)`` times the one at a = 0, with
    ``T = [[c, s, 0], [-s, c, 0], [0, 0, 1]]``; the spring force of a 1 mm
    shift along world x is ``3 (cos a, -sin a, 0)`` N.
    """
    law = ScriptedLaw(np.array([0.3, 0.0, -0.2, 0.1, 0.0, 0.0]))
    flat = run(law, duration=0.003)
    tilted = run(law, duration=0.003, tangent_angle=0.3)
    c, s = math.cos(0.3), math.sin(0.3)
    T = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    assert np.max(np.abs(flat.series.reaction_rigid[:, :2])) > 1e-3
    np.testing.assert_allclose(tilted.series.reaction_rigid, flat.series.reaction_rigid @ T.T, rtol=1e-12, atol=1e-15)
    shifted = run(law, grip="spring", duration=0.0, anchor=Q0[:3] + [0.001, 0.0, 0.0], tangent_angle=0.3)
    np.testing.assert_allclose(shifted.series.reaction_spring[0], [3.0 * c, -3.0 * s, 0.0], rtol=1e-12, atol=1e-15)


def test_axis_reaction_is_the_norm_along_the_axes_and_zero_without_one():
    """``reaction_axis`` is ``|S F|`` (the norm over two axes) and 0 with no reactionless direction."""
    law = ScriptedLaw(np.array([0.3, 0.0, -0.2, 0.1, 0.0, 0.0]))
    both = run(law, duration=0.003, axis=["tangential", "normal"])
    r = both.series.reaction_rigid
    np.testing.assert_allclose(both.series.reaction_axis, np.hypot(r[:, 0], r[:, 1]), rtol=1e-14)
    assert np.all(both.series.reaction_axis > 1e-3)
    none = run(law, duration=0.003, axis=[])
    np.testing.assert_array_equal(none.series.reaction_axis, 0.0)
    assert np.max(np.abs(none.series.reaction_rigid)) > 1e-3


# ---------------------------------------------------------------------------- simulate_phase: outcomes and reasons


@pytest.mark.parametrize("t0, when", [(0.0, "0.000"), (1.25, "1.250")])
def test_joint_rate_reason(t0, when):
    """A measured joint rate |-0.123456| over the limit 0.1 ends at the first sample, reason with 3 digits."""
    law = ScriptedLaw(w=1.23456e-5)
    res = run(law, v0=joint_rates(j1=-0.123456), settings=SimSettings(max_joint_rate=0.1), t0=t0)
    assert res.outcome is Outcome.DIVERGED
    assert res.reason == f"joint rate 0.123 rad/s beyond the limit 0.1 at t = {when} s (w = 1.23e-05)"
    assert len(res.series) == 1 and res.series.t[0] == t0 and res.t_end == t0
    # the measured rate is checked before the commanded one
    law = ScriptedLaw(np.full(6, 0.5), w=2.0)
    res = run(law, v0=joint_rates(j6=0.25), settings=SimSettings(max_joint_rate=0.2))
    assert res.reason == "joint rate 0.25 rad/s beyond the limit 0.2 at t = 0.000 s (w = 2)"


def test_commanded_rate_reason():
    """A commanded rate |-0.3456| over the limit 0.25 (joints at rest) ends the run, reason with 3 digits."""
    law = ScriptedLaw(np.array([0.0, 0.0, -0.3456, 0.0, 0.0, 0.0]), w=0.75)
    res = run(law, settings=SimSettings(max_joint_rate=0.25), t0=0.5)
    assert res.outcome is Outcome.DIVERGED
    assert res.reason == "commanded joint rate 0.346 rad/s beyond the limit 0.25 at t = 0.500 s (w = 0.75)"
    assert len(res.series) == 1
    np.testing.assert_array_equal(res.series.phid_d[0], [0.0, 0.0, -0.3456, 0.0, 0.0, 0.0])


def test_rate_limits_are_strict():
    """A measured or commanded rate exactly at the limit does not end the run; just above it does."""
    at = SimSettings(max_joint_rate=0.5)
    assert run(v0=joint_rates(j1=0.5), settings=at, duration=0.0).outcome is Outcome.COMPLETED
    assert run(v0=joint_rates(j1=-0.5), settings=at, duration=0.0).outcome is Outcome.COMPLETED
    assert run(ScriptedLaw(np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.0])), settings=at,
               duration=0.0).outcome is Outcome.COMPLETED
    assert run(ScriptedLaw(np.array([0.0, 0.0, 0.0, 0.0, 0.0, -0.5])), settings=at,
               duration=0.0).outcome is Outcome.COMPLETED
    above = SimSettings(max_joint_rate=0.4999999)
    assert run(v0=joint_rates(j1=0.5), settings=above, duration=0.0).outcome is Outcome.DIVERGED
    assert run(ScriptedLaw(np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.0])), settings=above,
               duration=0.0).outcome is Outcome.DIVERGED


def test_w_floor_reason_and_boundary():
    """w = 0.75 under a floor of 0.8 ends the run with the reason; a floor of exactly 0.75 does not; w = 0 passes 0."""
    res = run(ScriptedLaw(w=0.75), settings=SimSettings(min_w=0.8), t0=0.125)
    assert res.outcome is Outcome.DIVERGED
    assert res.reason == "w = 0.75 below the floor 0.8 at t = 0.125 s"
    assert len(res.series) == 1
    assert run(ScriptedLaw(w=0.75), settings=SimSettings(min_w=0.75)).outcome is Outcome.COMPLETED
    res = run(ScriptedLaw(w=0.0))  # the default floor 0: a singular posture is not diverged
    assert res.outcome is Outcome.COMPLETED and len(res.series) == 11


def test_non_finite_command_reason():
    """A law commanding NaN from t = 5 ms ends the run there with "non-finite control", 5 rows logged."""
    law = ScriptedLaw(lambda t: np.full(6, np.nan) if t >= 0.005 - 1e-12 else np.zeros(6), w=0.75)
    res = run(law, duration=0.02)
    assert res.outcome is Outcome.DIVERGED
    assert res.reason == "non-finite control at t = 0.005 s (w = 0.75)"
    assert len(res.series) == 5 and res.t_end == pytest.approx(0.004, abs=1e-15)
    assert_finite_log(res)


@pytest.mark.parametrize("rates, accel", [(np.nan, 0.0), (0.0, np.nan)])
def test_non_finite_command_or_torque_alone_ends_the_run(rates, accel):
    """A NaN command with a finite torque, or a finite command with a NaN torque, each end the run."""
    law = ScriptedLaw(np.full(6, rates), w=0.5)
    res = run(law, servo=FixedAccelServo(accel=accel), duration=0.01)
    assert res.outcome is Outcome.DIVERGED
    assert res.reason == "non-finite control at t = 0.000 s (w = 0.5)"
    assert len(res.series) == 0


def test_nothing_logged_leaves_the_initial_state():
    """A run that ends before its first sample is logged: empty series, q0, v0 and t0 back, a full grip margin."""
    law = ScriptedLaw(np.full(6, np.nan), w=0.25)
    settings = SimSettings(grip_limits=GripLimits(tangential=10.0))
    v0 = joint_rates(j2=0.01)
    res = run(law, grip="spring", v0=v0, t0=3.0, settings=settings, duration=0.01)
    assert res.outcome is Outcome.DIVERGED and res.reason == "non-finite control at t = 3.000 s (w = 0.25)"
    assert len(res.series) == 0 and res.series.q.shape == (0, 9)
    np.testing.assert_array_equal(res.q, Q0)
    np.testing.assert_array_equal(res.v, v0)
    assert res.t_end == 3.0
    assert res.reached is False
    assert res.info == {"min_grip_margin": 1.0}


@pytest.mark.parametrize("grip", ["rigid", "spring"])
@pytest.mark.parametrize("part", ["q", "v"])
def test_non_finite_state_reason(monkeypatch, grip, part):
    """A step giving a non-finite position or rate (alone) ends the run before that state is logged.

    The plant's step is replaced by one that returns the state with its first
    position or last rate entry set to infinity.
    """
    def broken_step(f, y, dt):
        z = np.array(y, dtype=float)
        z[0 if part == "q" else -1] = np.inf
        return z

    monkeypatch.setattr(simulation, "rk4_step", broken_step)
    res = run(grip=grip, duration=0.01)
    assert res.outcome is Outcome.DIVERGED
    assert res.reason == "non-finite state at t = 0.001 s"
    assert len(res.series) == 1
    np.testing.assert_array_equal(res.q, Q0)
    assert_finite_log(res)


def test_grip_margin_is_none_without_limits():
    """Without grip limits ``info`` holds ``min_grip_margin = None``."""
    res = run(ScriptedLaw(np.array([0.3, 0.0, -0.2, 0.1, 0.0, 0.0])), duration=0.003)
    assert res.info == {"min_grip_margin": None}


def test_grip_margin_is_the_smallest_over_the_run():
    """With limits 100 N, 100 N, 100 N m the margin is min over samples of 1 - max(|F_t|, max(0, -F_n), |M|) / 100."""
    law = ScriptedLaw(np.array([0.3, 0.0, -0.2, 0.1, 0.0, 0.0]))
    res = run(law, duration=0.005, settings=SimSettings(grip_limits=GripLimits(100.0, 100.0, 100.0)))
    assert res.outcome is Outcome.COMPLETED and len(res.series) == 6
    F = res.series.reaction_rigid
    loads = np.column_stack([np.abs(F[:, 0]), np.maximum(0.0, -F[:, 1]), np.abs(F[:, 2])]) / 100.0
    margin = float(np.min(1.0 - np.max(loads, axis=1)))
    assert margin < 1.0 - 1e-5
    assert res.info["min_grip_margin"] == pytest.approx(margin, rel=1e-12)


def test_spring_grip_detaches_on_its_spring_force():
    """A 1 mm shifted anchor pulls 3 N tangentially: a 1 N limit detaches at once, margin 1 - 3 / 1 = -2.

    With the spring the check is on the spring force, not on the rigid-grip
    reaction (which is ~0 at rest); a 5 N limit keeps it attached.
    """
    anchor = Q0[:3] + [0.001, 0.0, 0.0]
    res = run(grip="spring", anchor=anchor, settings=SimSettings(grip_limits=GripLimits(tangential=1.0)), t0=0.25)
    assert res.outcome is Outcome.DETACHED
    assert res.reason == "tangential reaction 3 N beyond the grip's 1 N at t = 0.250 s"
    assert len(res.series) == 1
    assert res.info["min_grip_margin"] == pytest.approx(-2.0, rel=1e-12)
    kept = run(grip="spring", anchor=anchor, duration=0.0, settings=SimSettings(grip_limits=GripLimits(tangential=5.0)))
    assert kept.outcome is Outcome.COMPLETED
    assert kept.info["min_grip_margin"] == pytest.approx(1.0 - 3.0 / 5.0, rel=1e-12)


def test_rigid_grip_detaches_on_its_reaction():
    """With a rigid grip the rigid-grip reaction is checked: a 1 uN tangential limit detaches at the first sample."""
    law = ScriptedLaw(np.array([0.3, 0.0, -0.2, 0.1, 0.0, 0.0]))
    res = run(law, duration=0.01, settings=SimSettings(grip_limits=GripLimits(tangential=1e-6)))
    assert res.outcome is Outcome.DETACHED
    Ft = abs(res.series.reaction_rigid[0, 0])
    assert Ft > 1e-3
    assert res.reason == f"tangential reaction {Ft:.4g} N beyond the grip's 1e-06 N at t = 0.000 s"
    assert len(res.series) == 1
    assert res.info["min_grip_margin"] == pytest.approx(1.0 - Ft / 1e-6, rel=1e-12)


def limited_chain(limits_deg):
    """The 6-DOF robot with joint limits (degrees, chain order from a), rooted at a."""
    robot = dataclasses.replace(preset("planar-6dof"), joint_limits=tuple(
        (math.radians(lo), math.radians(hi)) for lo, hi in limits_deg))
    return dyn.build_chain(robot, root="a", gripping=True)


WIDE_DEG = (-170.0, 170.0)


def test_joint_limits_inclusive_and_the_first_joint_outside_is_named():
    """q0 (-15, -105, 30, 30, -105, -15 deg) on its limits is inside; beyond, the first joint out is named."""
    on_limits = [WIDE_DEG] * 6
    on_limits[1] = (-105.0, 0.0)  # joint 2 on its lower limit
    on_limits[2] = (0.0, 30.0)  # joint 3 on its upper limit
    assert run(chain=limited_chain(on_limits), duration=0.0).outcome is Outcome.COMPLETED
    out = [WIDE_DEG] * 6
    out[1] = (-100.0, 0.0)  # joint 2 below
    out[4] = (-100.0, 0.0)  # joint 5 below too
    res = run(chain=limited_chain(out), duration=0.01, t0=0.5)
    assert res.outcome is Outcome.DIVERGED
    assert res.reason == "joint 2 at -105.0 deg outside its limits at t = 0.500 s"
    assert len(res.series) == 1
    up = [WIDE_DEG] * 6
    up[3] = (-90.0, 20.0)  # joint 4 above
    res = run(chain=limited_chain(up), duration=0.01)
    assert res.reason == "joint 4 at 30.0 deg outside its limits at t = 0.000 s"
    # not checked when switched off
    res = run(chain=limited_chain(out), duration=0.01, settings=SimSettings(check_joint_limits=False))
    assert res.outcome is Outcome.COMPLETED and len(res.series) == 11


# ---------------------------------------------------------------------------- refused settings and phases


@pytest.mark.parametrize(("field", "bad"), [("max_joint_rate", True), ("min_w", True), ("min_w", math.inf),
                                            ("min_w", math.nan), ("max_joint_rate", math.nan)])
def test_settings_refuse_booleans_and_an_endless_w_floor(field, bad):
    """A boolean is not a rate or a floor, and an infinite w floor would end every run at its first sample."""
    with pytest.raises(ConfigError, match=rf"^simulation\.{field}: expected a number "):
        SimSettings(**{field: bad})


def test_settings_take_numpy_numbers():
    """numpy scalars are numbers too (a config computed with numpy must not be refused)."""
    s = SimSettings(dt=np.float32(0.002), max_joint_rate=np.float64(3.0), min_w=np.int64(0))
    assert s.dt == np.float32(0.002) and s.max_joint_rate == 3.0 and s.min_w == 0


@pytest.mark.parametrize("engine", ["reference", "fast"])
@pytest.mark.parametrize(("field", "bad"), [("duration", -0.001), ("duration", -0.005), ("duration", math.nan),
                                            ("duration", math.inf), ("t0", math.nan), ("t0", "0")])
def test_phase_refuses_a_negative_or_non_finite_time(engine, field, bad):
    """A phase with a negative or non-finite duration, or a non-finite start time, is refused by name (both engines)."""
    chain, data = chain_for("a")
    q0, v0 = initial_state("a")
    kwargs = {"duration": 0.01, "t0": 0.0, field: bad}
    with pytest.raises(SimulationError, match=rf"^{field}: expected a finite time"):
        planar_run(chain, engine, q0=q0, v0=v0, trajectory=arc_path(dyn.tip_pose(chain, data, q0)),
                   controller=TaskPriorityRNS(K=[K, K, K]), servo=ComputedTorqueServo(), grip=RigidGrip(),
                   axis="normal", tangent_angle=0.0, settings=SimSettings(), **kwargs)
