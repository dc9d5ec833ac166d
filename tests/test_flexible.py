"""Flexible joints (issue 12): Spong's model on both engines, checked against physics.

- energy: with the motors' torque off and no damping, the links' kinetic energy (Pinocchio's
  own ``computeKineticEnergy``), the rotors' and the springs' sum is conserved;
- the rigid limit: as the stiffness grows the links follow the rigid-joint run, at the rate 1/k;
- the spring's worked numbers, the springs' statics (a held deflection gives the torque k dtheta);
- the compiled engine's flexible plant and whole run against the Python loop's, stage by stage;
- configuration: the ``[flexible]`` section, per-joint values, clear errors, ``--flexible``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from reactionless.bench import general_case
from reactionless.config import FlexibleConfig
from reactionless.control import TaskPriorityRNS
from reactionless.errors import ConfigError, SimulationError
from reactionless.experiment import ExperimentConfig, experiment_phase, plan_experiment
from reactionless.config import build_runtime
from reactionless.flexible import FlexibleJoints, joint_torque
from reactionless.model import rooted as R
from reactionless.reaction import SpringDamperGrip
from reactionless.sim import simulate
from reactionless.sim.phase import flexible_rates, motor_state, simulate_spatial_phase, welded_model
from reactionless.simulation import rk4_step

from planar_engines import needs_engine
from test_spatial_control import _dual_arm_phase

ENGINES = ("reference", pytest.param("fast", marks=needs_engine))


def _experiment(controller="paper", duration=1.0, **flex):
    """The air-floating experiment's phase (the first ``duration`` seconds), with flexible joints ``flex``."""
    cfg = ExperimentConfig().with_control(controller=controller)
    robot, chain, q0, _, _, _, traj = plan_experiment(cfg)
    phase = experiment_phase(cfg, robot, q0, traj, build_runtime(cfg), chain)
    return dataclasses.replace(phase, duration=duration, flexible=FlexibleJoints(**flex) if flex else None)


# --------------------------------------------------------------------------- the model's numbers
def test_joint_torque_worked_numbers():
    k, d = np.array([2000.0, 500.0]), np.array([1.0, 0.0])
    tau = joint_torque(k, d, twist=np.array([3e-4, 0.0]), twist_rate=np.array([-0.25, 2.0]))
    # 2000 * 3e-4 + 1.0 * (-0.25) = 0.6 - 0.25; 500 * 0 + 0 * 2
    np.testing.assert_allclose(tau, [0.35, 0.0], atol=1e-12)


def test_per_joint_values_and_clear_errors():
    k, d, B = FlexibleJoints(stiffness=[1.0, 2.0, 3.0], damping=0.0, rotor_inertia=0.5).resolved(3)
    np.testing.assert_array_equal(k, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(d, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(B, [0.5, 0.5, 0.5])
    with pytest.raises(ConfigError, match=r"flexible\.stiffness: expected a number or a list of 4 numbers"):
        FlexibleJoints(stiffness=[1.0, 2.0, 3.0]).resolved(4)
    for bad, match in [(dict(stiffness=0.0), r"flexible\.stiffness: expected numbers > 0"),
                       (dict(damping=-1.0), r"flexible\.damping: expected numbers >= 0"),
                       (dict(rotor_inertia="big"), r"flexible\.rotor_inertia: expected a number"),
                       (dict(stiffness=["a"]), r"flexible\.stiffness: expected a number"),
                       (dict(damping=math.nan), r"flexible\.damping: expected a number"),
                       (dict(substeps=0), r"flexible\.substeps: expected an integer in 1\.\.10000"),
                       (dict(substeps=True), r"flexible\.substeps"),
                       (dict(sensing="both"), r"flexible\.sensing: expected 'link' or 'motor'")]:
        with pytest.raises(ConfigError, match=match):
            FlexibleJoints(**bad)


def test_substeps_resolve_the_fastest_joint_mode():
    """Decoupled links (diagonal H): each joint's mode in closed form, omega^2 = k (1/B + 1/H_jj)."""
    flex = FlexibleJoints(stiffness=[100.0, 400.0], rotor_inertia=[1.0, 1.0])
    H = np.diag([1.0, 3.0])
    omega = math.sqrt(400.0 * (1.0 + 1.0 / 3.0))  # the faster of 200 and 533.3 rad^2/s^2
    assert flex.fastest_mode(H) == pytest.approx(omega, rel=1e-12)
    assert flex.steps(0.1, H) == math.ceil(omega * 0.1 / 0.25) == 10
    assert flex.steps(1e-3, H) == 1
    assert FlexibleJoints(substeps=7).steps(1e-3, H) == 7


def test_a_light_link_behind_a_damper_is_resolved_for_stability():
    """One joint, worked numbers: a link of 2.5e-5 kg m^2 (the dual arm's wrist) behind d = 1.35 N m s/rad. The
    twist obeys deltadd = -a (k delta + d deltad), a = 1/H + 1/B: overdamped, its fast root
    -(a d + sqrt(a^2 d^2 - 4 a k)) / 2 is about -5.4e4 1/s, and RK4 (stable to 2.785 on the real axis) needs
    h |lambda| <= 2 there: 27 steps per ms, where the undamped omega = sqrt(a k) = 4473 rad/s alone asks 18."""
    H, B, k, d = 2.5e-5, 0.067, 500.0, 1.35
    a = 1.0 / H + 1.0 / B
    fast = (a * d + math.sqrt((a * d) ** 2 - 4.0 * a * k)) / 2.0
    flex = FlexibleJoints(stiffness=k, damping=d, rotor_inertia=B)
    assert flex.fastest_rate(np.array([[H]])) == pytest.approx(fast, rel=1e-12)
    assert flex.fastest_mode(np.array([[H]])) == pytest.approx(math.sqrt(a * k), rel=1e-12)
    undamped = FlexibleJoints(stiffness=k, damping=0.0, rotor_inertia=B)  # |lambda| = omega: accuracy decides
    assert undamped.steps(1e-3, np.array([[H]])) == math.ceil(1e-3 * math.sqrt(a * k) / 0.25) == 18
    assert flex.steps(1e-3, np.array([[H]])) == math.ceil(1e-3 * fast / 2.0) == 27
    # lightly damped (the paper's robot): |lambda| = omega, and the accuracy bound is the one that counts
    light = FlexibleJoints(stiffness=k, damping=0.01, rotor_inertia=B)
    assert light.fastest_rate(np.array([[0.02]])) == pytest.approx(light.fastest_mode(np.array([[0.02]])), rel=1e-12)


def _rk4_growth(z):
    """RK4's amplification of the mode e^(lambda t) over one step, z = h lambda."""
    return np.abs(1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24)


def test_the_substeps_keep_every_damped_mode_of_the_dual_arm_stable():
    """spatial-dual-arm's links at the start of its swing, coupled: the rate is the largest |lambda| of the
    twists' damped equation written in the coordinates [phi, theta] (M qdd + C qd + K q = 0, M = diag(H, B); its
    other roots are the zeros of the rigid motion), and RK4 at the chosen step damps every mode (growth < 1).
    The accuracy bound alone (the rule before) made the fastest mode grow, and the run diverged at once."""
    from scipy.linalg import eig

    phase = _dual_arm_phase(TaskPriorityRNS(K=np.full(6, 2.0)), duration=0.1)[0]
    H = R.compute_terms(phase.model, phase.model.create_data(), np.concatenate([phase.x_s, phase.phi0]),
                        np.zeros(phase.model.nv), phase.tip).H_m
    n = H.shape[0]
    for stiffness in (500.0, 2700.0):
        flex = FlexibleJoints(stiffness=stiffness)
        k, d, B = flex.resolved(n)
        Kq = np.block([[np.diag(k), -np.diag(k)], [-np.diag(k), np.diag(k)]])
        Cq = np.block([[np.diag(d), -np.diag(d)], [-np.diag(d), np.diag(d)]])
        Mq = np.block([[H, np.zeros((n, n))], [np.zeros((n, n)), np.diag(B)]])
        lhs = np.block([[np.zeros((2 * n, 2 * n)), np.eye(2 * n)], [-Kq, -Cq]])
        rhs = np.block([[np.eye(2 * n), np.zeros((2 * n, 2 * n))], [np.zeros((2 * n, 2 * n)), Mq]])
        lam = eig(lhs, rhs, right=False)
        lam = lam[np.abs(lam) > 1e-6 * np.abs(lam).max()]  # the rigid motion's zeros (1e-8 in rounding) left out
        assert len(lam) == 2 * n  # the twists' modes, each joint's pair
        assert flex.fastest_rate(H) == pytest.approx(np.abs(lam).max(), rel=1e-8)
        h = 1e-3 / flex.steps(1e-3, H)
        assert _rk4_growth(h * lam).max() < 1.0 + 1e-12, stiffness
        accuracy_only = 1e-3 / max(1, math.ceil(flex.fastest_mode(H) * 1e-3 / 0.25))
        if stiffness == 500.0:
            assert _rk4_growth(accuracy_only * lam).max() > 1.0
        phase_k = dataclasses.replace(phase, flexible=flex)
        a, _ = simulate(phase_k, "reference")
        assert a.outcome.value == "completed" and len(a.series) == 101, (stiffness, a.reason)


def test_fastest_mode_of_coupled_links_is_the_generalised_eigenvalue():
    """Coupled links: the largest omega of K q = omega^2 M q in the coordinates [phi, theta] (scipy), M = diag(H, B)."""
    from scipy.linalg import eigh

    phase = _experiment()
    H = R.compute_terms(phase.model, phase.model.create_data(), np.concatenate([phase.x_s, phase.phi0]),
                        np.zeros(phase.model.nv), phase.tip).H_m
    flex = FlexibleJoints(stiffness=[2700.0, 1000.0, 4700.0, 910.0], rotor_inertia=[0.067, 0.03, 0.2, 0.029])
    k, _, B = flex.resolved(4)
    K = np.diag(k)
    stiffness = np.block([[K, -K], [-K, K]])
    mass = np.block([[H, np.zeros((4, 4))], [np.zeros((4, 4)), np.diag(B)]])
    omega = math.sqrt(eigh(stiffness, mass, eigvals_only=True).max())
    assert flex.fastest_mode(H) == pytest.approx(omega, rel=1e-9)
    diagonal = np.max(np.sqrt(k * (1.0 / B + 1.0 / np.diag(H))))
    assert omega > 1.2 * diagonal  # the coupling makes it faster than any one joint alone
    # the default joints: 1623 rad/s, 7 RK4 steps per millisecond
    assert FlexibleJoints().steps(1e-3, H) == 7


def test_motor_states_need_flexible_joints_and_the_right_size():
    phase = _experiment()
    with pytest.raises(ConfigError, match="theta0, thetad0: motor states need flexible joints"):
        simulate_spatial_phase(dataclasses.replace(phase, theta0=phase.phi0))
    with pytest.raises(SimulationError, match="expected finite theta0, thetad0 of size 4"):
        simulate_spatial_phase(dataclasses.replace(phase, flexible=FlexibleJoints(), theta0=np.zeros(3)))
    with pytest.raises(ConfigError, match="flexible: expected FlexibleJoints or None"):
        simulate_spatial_phase(dataclasses.replace(phase, flexible={"stiffness": 1.0}))


# --------------------------------------------------------------------------- physics of the plant
def _held_plant(phase):
    fixed = welded_model(phase.model, phase.x_s)
    data = fixed.create_data()
    n = phase.model.n
    return fixed, data, lambda y, tau: R.forward_dynamics(fixed, data, y[:n], y[len(y) // 2:len(y) // 2 + n], tau)


def _energy(fixed, data, k, B, y):
    """Links' kinetic energy (Pinocchio's own), the rotors' and the springs' potential; y = [phi, twist, rates]."""
    n = len(k)
    phi, twist, phid, twist_rate = y[:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:]
    T_links = R.kinetic_energy(fixed, data, phi, phid)
    return T_links + 0.5 * np.sum(B * (phid + twist_rate) ** 2) + 0.5 * np.sum(k * twist**2)


def test_energy_is_conserved_with_the_motors_off_and_no_damping():
    """10 s of free vibration from twisted springs and moving links: the energy to 1e-9 relative.

    Soft springs (k = 2 N m/rad, B = 0.02 kg m^2: the fastest mode near 30 rad/s) so that RK4 at
    0.25 ms resolves them: RK4's energy error falls as h^4 over a fixed time; measured 2.6e-9 at
    0.5 ms, 1.6e-10 at 0.25 ms.
    """
    phase = _experiment()
    fixed, data, link_accel = _held_plant(phase)
    n = phase.model.n
    k, B, d = np.full(n, 2.0), np.full(n, 0.02), np.zeros(n)
    y = np.concatenate([phase.phi0, [0.05, -0.03, 0.02, 0.04], [0.1, -0.2, 0.3, 0.0], [-0.1, 0.2, -0.3, 0.0]])
    E0 = _energy(fixed, data, k, B, y)
    f = lambda z: flexible_rates(link_accel, k, d, B, n, z, np.zeros(n))  # noqa: E731
    h, drift = 2.5e-4, 0.0
    exchanged = 0.0
    for i in range(40000):
        y = rk4_step(f, y, h)
        if i % 1000 == 0:
            drift = max(drift, abs(_energy(fixed, data, k, B, y) / E0 - 1.0))
            exchanged = max(exchanged, abs(0.5 * np.sum(k * y[n:2 * n] ** 2) / E0))
    drift = max(drift, abs(_energy(fixed, data, k, B, y) / E0 - 1.0))
    assert drift < 1e-9
    assert exchanged > 0.1  # the springs do store and give back a good part of the energy


def test_damping_dissipates_at_the_rate_d_times_the_twist_rate_squared():
    """dE/dt = -sum d (thetad - phid)^2 with the motors off (checked over one short step)."""
    phase = _experiment()
    fixed, data, link_accel = _held_plant(phase)
    n = phase.model.n
    k, B, d = np.full(n, 50.0), np.full(n, 0.05), np.full(n, 0.3)
    y = np.concatenate([phase.phi0, np.full(n, 0.01), [0.1, -0.2, 0.3, 0.1], [0.3, 0.3, -0.5, -0.1]])
    f = lambda z: flexible_rates(link_accel, k, d, B, n, z, np.zeros(n))  # noqa: E731
    h = 1e-5
    E = [_energy(fixed, data, k, B, z) for z in (rk4_step(f, y, -h), rk4_step(f, y, h))]
    rate = (E[1] - E[0]) / (2 * h)
    expected = -np.sum(d * y[3 * n:] ** 2)
    assert rate == pytest.approx(expected, rel=1e-5)


def test_a_held_twist_is_the_torque_k_times_the_twist():
    """Statics: motors 1e-3 rad ahead of links at rest and holding, the links' acceleration is H^-1 k 1e-3."""
    phase = _experiment()
    fixed, data, link_accel = _held_plant(phase)
    n = phase.model.n
    k, B, d = np.array([1000.0, 2000.0, 3000.0, 4000.0]), np.full(n, 0.07), np.full(n, 2.0)
    y = np.concatenate([phase.phi0, np.full(n, 1e-3), np.zeros(2 * n)])
    rates = flexible_rates(link_accel, k, d, B, n, y, tau_m=k * 1e-3)  # the motors hold the twist
    H = pin.crba(fixed.model, data, fixed.to_pinocchio(phase.phi0))
    H = np.triu(H) + np.triu(H, 1).T
    H = fixed.matrix_from_pinocchio(H)
    phidd = np.linalg.solve(H, k * 1e-3)
    np.testing.assert_allclose(rates[2 * n:3 * n], phidd, rtol=1e-10)
    np.testing.assert_allclose(rates[3 * n:], -phidd, rtol=1e-10)  # the rotors stay (tau_m = tau_j): the twist closes
    np.testing.assert_array_equal(rates[:2 * n], 0.0)


# --------------------------------------------------------------------------- whole runs
def _peak(res, col=0):
    return float(np.abs(res.series.reaction[:, col]).max())


@pytest.mark.parametrize("engine", ENGINES)
def test_converges_to_rigid_joints_at_the_rate_one_over_k(engine):
    """k = 1e4, 1e5, 1e6 N m/rad (damping ratio 0.05 held): the links' deviation from the rigid run falls as 1/k.

    The controller reads the motors, which lead the links by the twist tau_j / k, so the links lag the
    rigid run by O(1/k): measured deviations 1.36e-6, 1.19e-7, 7.8e-9 rad (fitted exponent -1.12; the
    twist itself falls as 1/k exactly, its torque being the rigid run's to O(1/k)).
    """
    rigid, _ = simulate(_experiment("no-rns", duration=0.5), engine)
    devs, twists = [], []
    for k in (1e4, 1e5, 1e6):
        B = 0.067
        res, used = simulate(_experiment("no-rns", duration=0.5, stiffness=k, rotor_inertia=B,
                                         damping=2 * 0.05 * math.sqrt(k * B)), engine)
        assert used == engine and res.outcome.value == "completed"
        devs.append(np.abs(res.series.phi - rigid.series.phi).max())
        twists.append(np.abs(res.series.theta - res.series.phi).max())
    slope = np.polyfit(np.log10([1e4, 1e5, 1e6]), np.log10(devs), 1)[0]
    assert -1.3 < slope < -0.9, devs
    twist_slope = np.polyfit(np.log10([1e4, 1e5, 1e6]), np.log10(twists), 1)[0]
    assert twist_slope == pytest.approx(-1.0, abs=0.02), twists
    assert devs[-1] < 1e-6 * np.abs(rigid.series.phi - rigid.series.phi[0]).max() + 1e-9
    assert twists[0] > twists[1] > twists[2] > 0.0


@pytest.mark.parametrize("engine", ENGINES)
def test_soft_joints_vibrate_and_raise_the_reaction(engine):
    """The paper's Fig. 6(a) effect: soft joints ring (the twist oscillates) and the reaction grows over the rigid one."""
    rigid, _ = simulate(_experiment("no-rns", duration=1.0), engine)
    soft, _ = simulate(_experiment("no-rns", duration=1.0, stiffness=100.0, damping=0.05, rotor_inertia=0.067),
                       engine)
    assert soft.outcome.value == "completed"
    twist = soft.series.theta[:, 0] - soft.series.phi[:, 0]
    crossings = np.count_nonzero(np.diff(np.sign(twist - twist.mean())))
    assert crossings >= 3  # the links ring on their springs (joint 1: sqrt(k / H_11) = 11 rad/s)
    assert _peak(soft) > 1.5 * _peak(rigid)


@needs_engine
@pytest.mark.parametrize("controller,sensing", [("paper", "motor"), ("no-rns", "motor"), ("w-gradient", "motor"),
                                               ("paper", "link"), ("no-rns", "link")])
def test_compiled_flexible_run_equals_the_python_loop(controller, sensing):
    """Both engines, the experiment's first 0.4 s: the default (inferred) joints with motor sensing, a light
    rotor with link sensing (stable there); every series to 1e-9."""
    phase = _experiment(controller, duration=0.4 if controller != "w-gradient" else 0.15, sensing=sensing,
                        **({} if sensing == "motor" else {"rotor_inertia": 0.005, "damping": 1.0}))
    a, used_a = simulate(phase, "reference")
    b, used_b = simulate(phase, "fast")
    assert (used_a, used_b) == ("reference", "fast")
    _assert_same(a, b)


@needs_engine
def test_a_diverging_flexible_run_ends_alike_on_both_engines_on_the_links_rates():
    """Link sensing at the default (heavy) rotor: the joints' mode goes unstable (docs/flexible.md); both
    engines stop at the same sample for the same reason, and the rate that tripped is a link's."""
    phase = _experiment("no-rns", duration=1.2, sensing="link")
    a, _ = simulate(phase, "reference")
    b, _ = simulate(phase, "fast")
    assert a.outcome.value == "diverged" and "joint rate" in a.reason
    _assert_same(a, b)
    s, limit = a.series, phase.settings.max_joint_rate
    assert max(np.abs(s.phid[-1]).max(), np.abs(s.phid_d[-1]).max()) > limit  # the links' own, or the command
    assert np.abs(s.phid[:-1]).max() <= limit and np.abs(s.phid_d[:-1]).max() <= limit


@needs_engine
def test_reach_and_initial_twists_on_both_engines():
    """A reach target, initial twists and twist rates: both engines alike; the log's tip is the links' tip,
    the first sample's motor state is the one given, and the law read the motors (motor sensing)."""
    from reactionless.control import ControlInput, pose_error
    from reactionless.sim.phase import PoseReach

    base = _experiment("paper", duration=2.0)
    p_end, R_end = base.trajectory.desired(base.t0 + 2.0)
    theta0 = base.phi0 + np.array([2e-4, -1e-4, 3e-4, -2e-4])
    thetad0 = np.array([1e-3, -2e-3, 0.0, 1e-3])
    phase = dataclasses.replace(base, flexible=FlexibleJoints(), theta0=theta0, thetad0=thetad0,
                                reach=PoseReach(position=p_end, rotation=R_end, pos_tol=5e-3, ang_tol=0.05,
                                                t_from=0.3))
    a, _ = simulate(phase, "reference")
    b, _ = simulate(phase, "fast")
    assert a.reached and b.reached and a.t_end < 2.0
    _assert_same(a, b)
    s = a.series
    np.testing.assert_array_equal(s.theta[0], theta0)
    np.testing.assert_array_equal(s.thetad[0], thetad0)
    model, data = phase.model, phase.model.create_data()
    for k in (0, len(s) // 2, len(s) - 1):  # the logged tip: forward kinematics of the links' angles
        tip = R.frame_pose(model, data, np.concatenate([phase.x_s, s.phi[k]]), phase.tip)
        np.testing.assert_allclose(s.tip_position[k], tip.translation, atol=1e-14)
    # the law's first command, from the rigid model at the motors' angles and rates
    q_c = np.concatenate([phase.x_s, theta0])
    terms = R.compute_terms(model, data, q_c, np.concatenate([np.zeros(model.nx), thetad0]), phase.tip)
    rows = list(phase.rows)
    p_d, R_d = phase.trajectory.desired(phase.t0)
    e = pose_error(p_d, R_d, terms.tip.translation, terms.tip.rotation)[rows]
    from reactionless.sim.phase import selection, root_jacobian

    S = selection(model, phase.axis, phase.surface, root_jacobian(model, data, np.concatenate([phase.x_s,
                                                                                             np.zeros(model.n)])))
    inp = ControlInput(terms=terms, S=S, x_d=None, xd_d=np.asarray(phase.trajectory.desired_velocity(phase.t0))[rows],
                       phid=thetad0, t=phase.t0, evaluate=None, error=e)
    np.testing.assert_allclose(s.phid_d[0], phase.controller(inp).phid_d, rtol=1e-12, atol=1e-15)


@needs_engine
def test_compiled_flexible_run_on_the_spring_grip_in_space_equals_the_python_loop():
    phase = _dual_arm_phase(TaskPriorityRNS(K=np.full(6, 2.0)), duration=0.3)[0]
    phase = dataclasses.replace(phase, grip=SpringDamperGrip(), flexible=FlexibleJoints(stiffness=500.0),
                                theta0=phase.phi0 + 1e-4)
    a, _ = simulate(phase, "reference")
    b, _ = simulate(phase, "fast")
    assert a.outcome.value == "completed" and len(a.series) == 301  # (with too few substeps both diverged at once)
    _assert_same(a, b)
    assert np.abs(a.series.theta - a.series.phi)[1:].max() > 1e-5


@needs_engine
def test_compiled_flexible_step_equals_the_python_plant():
    phase = dataclasses.replace(general_case("air-floating"), flexible=FlexibleJoints(stiffness=800.0, damping=0.7))
    from reactionless.sim.compiled import engine_for

    eng = engine_for(phase)
    fixed, data, link_accel = _held_plant(phase)
    n = phase.model.n
    k, d, B = phase.flexible.resolved(n)
    rng = np.random.default_rng(3)
    y = np.concatenate([phase.phi0 + 0.1 * rng.standard_normal(n), phase.phi0 + 0.1 * rng.standard_normal(n),
                        rng.standard_normal(2 * n)])
    tau = rng.standard_normal(n)
    m = motor_state(phase)[-1]
    assert m > 1  # several RK4 steps per control period
    expected = y.copy()
    for _ in range(m):
        expected = rk4_step(lambda z: flexible_rates(link_accel, k, d, B, n, z, tau), expected,
                            phase.settings.dt / m)
    np.testing.assert_allclose(eng.flex_step(y, tau), expected, rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match="flex_step: y"):
        eng.flex_step(y[:-1], tau)


def _assert_same(a, b):
    """Every series to 1e-9 of its peak (measured: 1.3e-12 on the default joints)."""
    assert a.outcome == b.outcome and a.reason == b.reason and len(a.series) == len(b.series)
    for f in dataclasses.fields(a.series):
        x, y = getattr(a.series, f.name), getattr(b.series, f.name)
        scale = np.abs(x).max() if x.size else 0.0
        np.testing.assert_allclose(y, x, rtol=0.0, atol=1e-9 * scale + 1e-15, err_msg=f.name)


# --------------------------------------------------------------------------- configuration and CLI
def test_flexible_section_builds_the_joints_and_is_off_by_default():
    assert ExperimentConfig().flexible.joints() is None
    cfg = FlexibleConfig(enabled=True, stiffness=[1e3, 2e3, 3e3, 4e3], damping=0.5)
    joints = cfg.joints()
    assert isinstance(joints, FlexibleJoints) and joints.sensing == "motor"
    np.testing.assert_array_equal(joints.resolved(4)[0], [1e3, 2e3, 3e3, 4e3])
    with pytest.raises(ConfigError, match=r"flexible\.damping: expected numbers >= 0"):
        FlexibleConfig(damping=-1.0)


def test_cli_flexible_experiment(tmp_path):
    cfg = tmp_path / "short.toml"
    cfg.write_text("control_time = 1.0\nmeasure_time = 1.0\n[flexible]\nstiffness = 1500.0\n", encoding="utf-8")
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, "-m", "reactionless", "experiment", "--flexible", "--config", str(cfg),
                          "--no-figures", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "flexible joints" in run.stdout
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["config"]["flexible"]["enabled"] is True
    assert summary["config"]["flexible"]["stiffness"] == 1500.0
    bad = tmp_path / "bad.toml"
    bad.write_text("[flexible]\nenabled = true\nstiffness = [1.0, 2.0]\n", encoding="utf-8")
    run = subprocess.run([sys.executable, "-m", "reactionless", "experiment", "--config", str(bad), "--no-figures",
                          "--out", str(tmp_path / "o2")], capture_output=True, text=True, timeout=300)
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert "flexible.stiffness: expected a number or a list of 4 numbers" in run.stderr


def test_cli_flexible_spatial_experiment_logs_the_motors(tmp_path):
    import pyarrow.parquet as pq

    cfg = tmp_path / "short.toml"
    cfg.write_text("control_time = 0.2\nmeasure_time = 0.2\n", encoding="utf-8")
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, "-m", "reactionless", "experiment", "--robot", "spatial-dual-arm",
                          "--flexible", "--config", str(cfg), "--no-figures", "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "flexible joints" in run.stdout
    table = pq.read_table(out / "timeseries.parquet")
    theta = [c for c in table.column_names if c.startswith("theta_")]
    phi = [c for c in table.column_names if c.startswith("phi_")]
    assert len(theta) == len(phi) > 0 and len([c for c in table.column_names if c.startswith("thetad_")]) == len(phi)
    twist = max(np.abs(np.asarray(table[t]) - np.asarray(table[p])).max() for t, p in zip(theta, phi))
    assert 0.0 < twist < 1e-3


def test_without_the_flag_the_joints_stay_rigid():
    """The default experiment and a rigid phase do not change: the motor series are the joints' own."""
    phase = _experiment("no-rns", duration=0.2)
    res = simulate_spatial_phase(phase)
    np.testing.assert_array_equal(res.series.theta, res.series.phi)
    np.testing.assert_array_equal(res.series.thetad, res.series.phid)



def test_sweep_writes_its_table_and_figures(tmp_path):
    from reactionless.flexible_study import sweep, write

    base = ExperimentConfig(control_time=1.0, measure_time=1.0)
    rows, results = sweep([1000.0], base=base)
    assert [(r.stiffness, r.reactionless) for r in rows] == [(None, False), (None, True), (1000.0, False),
                                                              (1000.0, True)]
    assert all(r.outcome == "completed" for r in rows)
    rigid_rns, flex_rns = rows[1], rows[3]
    assert rigid_rns.peak_twist_rad == 0.0 and flex_rns.peak_twist_rad > 0.0
    assert rows[2].damping == pytest.approx(2 * 0.05 * math.sqrt(1000.0 * 0.067))
    # RNS keeps F_y far below the baseline on both; on flexible joints no longer at rounding level
    assert rigid_rns.peak_tangential < 1e-3 * rows[0].peak_tangential
    assert 1e-3 * rows[2].peak_tangential < flex_rns.peak_tangential < rows[2].peak_tangential
    out = write(rows, results, tmp_path / "flex", base=base)
    for name in ("sweep.csv", "sweep.json", "flexible-sweep.png", "flexible-reactions.png"):
        assert (out / name).stat().st_size > 0, name
    doc = json.loads((out / "sweep.json").read_text(encoding="utf-8"))
    assert doc["rows"][3]["stiffness"] == 1000.0 and doc["config"]["measure_time"] == 1.0
    with pytest.raises(ConfigError, match="--stiffness: expected numbers > 0"):
        sweep([0.0], base=base)
    with pytest.raises(ConfigError, match=r"flexible\.rotor_inertia: expected numbers > 0"):
        sweep([10.0], base=base, rotor_inertia=-1.0)
    with pytest.raises(ConfigError, match=r"flexible\.rotor_inertia: the sweep takes one number"):
        sweep([10.0], base=base.replace(flexible=FlexibleConfig(rotor_inertia=[0.1, 0.1, 0.1, 0.1])))


def test_cli_flexible_sweep_refuses_bad_stiffness(tmp_path):
    run = subprocess.run([sys.executable, "-m", "reactionless", "flexible", "--stiffness", "100,abc",
                          "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert "expected numbers separated by commas" in run.stderr
