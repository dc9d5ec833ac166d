"""The compiled general engine (``cpp/spatial.cpp`` through :mod:`reactionless.sim.compiled`), stage by stage.

Each bound stage is compared with its Python counterpart on the same input, one
call at a time (as MuJoCo tests MJX): the dynamics terms (``model.rooted``),
the held plant's ABA, the desired pose and twist (``plan.swing``), the law
(``control.TaskPriorityRNS``/``NoReactionless``), the servo
(``control.ComputedTorqueServo``), one RK4 step; then whole runs (to 1e-9) and
an outcome the C++ detects and Python words, the same as the Python loop's. The
same for the spring-damper grip (eq. 24: the spring plant's ABA and RK4 step, the
servo's eq. 2 with the spring's force, whole runs of both laws) and for a planar
robot (the air-floating swing, rigid and on the spring). Then the singularity-robust laws
(``singular.DampedRNS``/``SingularityRobustTP``/``GradientRNS``): the law stage at healthy and near-singular
states (the damping on), and whole runs on the dual arm and on the walk's planar robot, rigid and on the spring.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from reactionless import laws
from reactionless.bench import general_case, walk_swing_case
from reactionless.control import ComputedTorqueServo, ControlInput, NoReactionless, TaskPriorityRNS, pose_error
from reactionless.errors import ConfigError, SimulationError
from reactionless.model import rooted as R
from reactionless.reaction import RigidGrip, SpringDamperGrip
from reactionless.sim.compiled import engine_for, simulate_compiled, supports
from reactionless.sim.phase import PoseReach, root_jacobian, selection, simulate_spatial_phase
from reactionless.sim.planar import PlanarModels
from reactionless.sim.planar import planar_phase as chain_phase
from reactionless.simulation import rk4_step
from reactionless.singular import DampedRNS
from test_spatial_control import _dual_arm_phase

pytest.importorskip("reactionless._engine")


@pytest.fixture(scope="module", params=["paper", "no-rns"])
def phase(request):
    law = TaskPriorityRNS if request.param == "paper" else NoReactionless
    return _dual_arm_phase(law(K=np.full(6, 2.0)), duration=1.0)[0]


def _state(phase, rng):
    n = phase.model.n
    phi = np.asarray(phase.phi0) + rng.uniform(-0.2, 0.2, n)
    phid = rng.uniform(-0.3, 0.3, n)
    return phi, phid


def test_terms_stage(phase, rng):
    eng = engine_for(phase)
    rm = phase.model
    phi, phid = _state(phase, rng)
    q, v = np.concatenate([phase.x_s, phi]), np.concatenate([np.zeros(6), phid])
    H, c, J, tip_R, tip_p = eng.terms(q, v)
    ref = R.compute_terms(rm, rm.create_data(), q, v, phase.tip)
    np.testing.assert_allclose(H, ref.H, rtol=1e-13, atol=1e-13 * np.abs(ref.H).max())
    np.testing.assert_allclose(c[6:], ref.c_m, atol=1e-13)
    np.testing.assert_allclose(c[:6], ref.c_s, atol=1e-13 * (1 + np.abs(ref.c_s).max()))
    np.testing.assert_allclose(J[:, 6:], ref.J_m, atol=1e-14)
    np.testing.assert_allclose(tip_R, ref.tip.rotation, atol=1e-15)
    np.testing.assert_allclose(tip_p, ref.tip.translation, atol=1e-15)


def test_held_plant_and_rk4_stages(phase, rng):
    eng = engine_for(phase)
    rm = phase.model
    data = rm.create_data()
    grip = R.frame_pose(rm, data, np.concatenate([phase.x_s, np.zeros(rm.n)]), rm.root)
    fixed = R.build_rooted(rm.tree, rm.root, fixed=True, origin=grip)
    fdata = fixed.create_data()
    phi, phid = _state(phase, rng)
    tau = rng.uniform(-0.01, 0.01, rm.n)
    ref = R.forward_dynamics(fixed, fdata, phi, phid, tau)
    np.testing.assert_allclose(eng.fixed_accel(phi, phid, tau), ref, atol=1e-12 * np.abs(ref).max())
    y = np.concatenate([phi, phid])
    n = rm.n
    step = rk4_step(lambda z: np.concatenate([z[n:], R.forward_dynamics(fixed, fdata, z[:n], z[n:], tau)]), y, 1e-3)
    np.testing.assert_allclose(eng.step(y, tau), step, atol=1e-14)


def test_desired_pose_stage(phase):
    eng = engine_for(phase)
    sw = phase.trajectory
    for t in (-0.5, 0.0, 0.3, 0.77, 1.0, 1.5):
        p, Rm, tw = eng.desired(t)
        p_ref, R_ref = sw.desired(t)
        np.testing.assert_allclose(p, p_ref, atol=1e-15)
        np.testing.assert_allclose(Rm, R_ref, atol=1e-15)
        np.testing.assert_allclose(tw, sw.desired_velocity(t), atol=1e-15)


def test_law_and_servo_stages(phase, rng):
    eng = engine_for(phase)
    rm = phase.model
    data = rm.create_data()
    phi, phid = _state(phase, rng)
    q, v = np.concatenate([phase.x_s, phi]), np.concatenate([np.zeros(6), phid])
    terms = R.compute_terms(rm, data, q, v, phase.tip)
    S = phase_S(phase)
    p_d, R_d = phase.trajectory.desired(0.4)
    e = pose_error(p_d, R_d, terms.tip.translation, terms.tip.rotation)
    xd = phase.trajectory.desired_velocity(0.4)
    phid_d, Rr, Hpinv, u, vv, w, damping = eng.law(terms.H_sm, terms.J_m, e, xd)
    inp = ControlInput(terms=terms, S=S, x_d=None, xd_d=xd, phid=phid, error=e)
    out = phase.controller(inp)
    np.testing.assert_allclose(phid_d, out.phid_d, atol=1e-12 * (1 + np.abs(out.phid_d).max()))
    np.testing.assert_allclose(Rr, out.R_rns, atol=1e-12)
    assert (u, vv, w) == pytest.approx((out.u, out.v_m, out.w), rel=1e-10) and damping == 0.0
    phidd, tau = eng.servo(q, v, terms.H_sm, terms.J_m, e, xd)
    servo = ComputedTorqueServo()
    phidd_ref = servo.acceleration(inp, out, reactionless=phase.controller.reactionless)
    np.testing.assert_allclose(phidd, phidd_ref, atol=1e-11 * (1 + np.abs(phidd_ref).max()))
    np.testing.assert_allclose(tau, servo.torque(terms, phidd_ref, None), atol=1e-12)


def phase_S(phase):
    """S as the Python loop builds it."""
    from reactionless.control import axis_rows, wrench_selection

    rm = phase.model
    q = np.concatenate([phase.x_s, np.zeros(rm.n)])
    J_root = R.frame_jacobian(rm, rm.create_data(), q, rm.root, full=True)[:, :6]
    return wrench_selection(axis_rows(phase.axis, 6), phase.surface, J_root)


def test_whole_run_equals_the_python_loop(phase):
    assert supports(phase)
    a, b = simulate_spatial_phase(phase), simulate_compiled(phase)
    assert a.outcome == b.outcome and a.reason == b.reason and len(a.series) == len(b.series) == 1001
    for name in ("phi", "phid", "tau", "reaction", "reaction_world", "reaction_axis", "tip_position", "u", "v_m", "w"):
        x, y = getattr(a.series, name), getattr(b.series, name)
        np.testing.assert_allclose(y, x, rtol=1e-9, atol=1e-12 * (1 + np.abs(x).max()), err_msg=name)


def _min_jerk(phase):
    """``phase`` with the swing's minimum-jerk timing (trajectory.SwingTrajectory.profile)."""
    sw = phase.trajectory
    return dataclasses.replace(phase, trajectory=dataclasses.replace(
        sw, planar=dataclasses.replace(sw.planar, profile="min-jerk")))


def test_the_min_jerk_profile_in_cpp_is_python_s(phase):
    """The desired stage with the min-jerk timing equals plan.swing's (it differs from the linear one), and a whole
    run equals the Python loop's."""
    smooth = _min_jerk(phase)
    eng, linear = engine_for(smooth), engine_for(phase)
    sw = smooth.trajectory
    for t in (-0.5, 0.0, 0.3, 0.77, 1.0, 1.5):
        p, Rm, tw = eng.desired(t)
        p_ref, R_ref = sw.desired(t)
        np.testing.assert_allclose(p, p_ref, atol=1e-15)
        np.testing.assert_allclose(Rm, R_ref, atol=1e-15)
        np.testing.assert_allclose(tw, sw.desired_velocity(t), atol=1e-15)
    assert np.abs(eng.desired(0.3)[0] - linear.desired(0.3)[0]).max() > 1e-4
    assert np.abs(eng.desired(0.0)[2]).max() == 0.0 < np.abs(linear.desired(0.0)[2]).max()  # starts at rest
    assert supports(smooth)
    a, b = simulate_spatial_phase(smooth), simulate_compiled(smooth)
    assert a.outcome == b.outcome and len(a.series) == len(b.series) == 1001
    for name in ("phi", "phid", "tau", "reaction", "tip_position"):
        x, y = getattr(a.series, name), getattr(b.series, name)
        np.testing.assert_allclose(y, x, rtol=1e-9, atol=1e-12 * (1 + np.abs(x).max()), err_msg=name)


def test_an_outcome_found_in_cpp_is_worded_as_python_words_it(phase):
    """A joint-rate limit the run exceeds: same sample, same reason, from both engines."""
    slow = dataclasses.replace(phase, settings=dataclasses.replace(phase.settings, max_joint_rate=0.05))
    a, b = simulate_spatial_phase(slow), simulate_compiled(slow)
    assert a.outcome.value == b.outcome.value == "diverged"
    assert b.reason == a.reason and "beyond the limit 0.05" in a.reason
    assert len(a.series) == len(b.series) < 1001


def test_unsupported_phases_are_refused_clearly(phase):
    class MyDLS(DampedRNS):  # a user's own law (it may change the law): the reference loop's
        pass

    other = dataclasses.replace(phase, controller=MyDLS(K=np.full(6, 2.0)))
    assert not supports(other)
    with pytest.raises(ConfigError, match="built-in laws"):
        simulate_compiled(other)


# --------------------------------------------------------------------------- the spring-damper grip (eq. 24)
#: every logged series the two loops must agree on (to 1e-9)
SERIES = ("phi", "phid", "tau", "phid_d", "x_s", "xd_s", "reaction", "reaction_spring", "reaction_world",
          "reaction_axis", "tip_position", "tip_rotation", "desired_position", "desired_rotation", "u", "v_m", "w",
          "theta", "thetad")


def _assert_same_run(a, b, samples, noise=0.0):
    """Every series to rtol 1e-9, atol 1e-12 (1 + max|x|) + ``noise`` max|x| (a law's own noise floor)."""
    assert a.outcome == b.outcome and a.reason == b.reason and len(a.series) == len(b.series) == samples
    assert b.t_end == a.t_end and b.reached == a.reached and b.info.keys() == a.info.keys()
    if a.info["min_grip_margin"] is None:
        assert b.info["min_grip_margin"] is None
    else:
        assert b.info["min_grip_margin"] == pytest.approx(a.info["min_grip_margin"], rel=1e-9, abs=1e-12)
    for name in SERIES:
        x, y = getattr(a.series, name), getattr(b.series, name)
        scale = np.abs(x).max() if x.size else 0.0
        np.testing.assert_allclose(y, x, rtol=1e-9, atol=1e-12 * (1 + scale) + noise * scale, err_msg=name)


@pytest.fixture(scope="module", params=["paper", "no-rns"])
def spring_phase(request):
    """The dual arm's swing with the supporting gripper on the spring-damper, pulled off its anchor and moving."""
    law = TaskPriorityRNS if request.param == "paper" else NoReactionless
    phase = _dual_arm_phase(law(K=np.full(6, 2.0)), duration=1.0)[0]
    return dataclasses.replace(phase, grip=SpringDamperGrip(), anchor=phase.x_s + np.r_[2e-6, -1e-6, 1e-6, 0, 0, 1e-8],
                               xd_s0=np.r_[0.0, 1e-5, 0.0, 1e-8, 0.0, 0.0])


@pytest.fixture(scope="module")
def planar_phase():
    """The air-floating swing on the general core (planar root, the bench's case), 1 s."""
    return dataclasses.replace(general_case("air-floating"), duration=1.0)


def _spring_force(phase, q, v):
    """Eq. 24 on the root coordinates, as the Python loop applies it."""
    nx = phase.model.nx
    kp = phase.grip.kp if nx == 3 else np.full(6, phase.grip.kp[0])
    kc = phase.grip.kc if nx == 3 else np.full(6, phase.grip.kc[0])
    anchor = phase.x_s if phase.anchor is None else phase.anchor
    return -kp * (q[:nx] - anchor) - kc * v[:nx]


def _check_spring_stages(phase, rng):
    """The spring plant's ABA and RK4 step, and the servo's eq. 2 with F_s, against Python at a floating state."""
    eng = engine_for(phase)
    rm = phase.model
    n, nx, nv = rm.n, rm.nx, rm.nv
    data = rm.create_data()
    phi, phid = _state(phase, rng)
    q = np.concatenate([np.asarray(phase.x_s) + rng.uniform(-1e-4, 1e-4, nx), phi])
    v = np.concatenate([rng.uniform(-1e-3, 1e-3, nx), phid])
    tau = rng.uniform(-0.01, 0.01, n)
    F = _spring_force(phase, q, v)
    assert np.abs(F).max() > 1e-2  # the spring does pull
    ref = R.forward_dynamics(rm, data, q, v, tau, F)
    np.testing.assert_allclose(eng.spring_accel(q, v, tau), ref, rtol=1e-10, atol=1e-13 * np.abs(ref).max())

    def f(z):
        return np.concatenate([z[nv:], R.forward_dynamics(rm, data, z[:nv], z[nv:], tau, _spring_force(phase, z[:nv],
                                                                                                       z[nv:]))])

    y = np.concatenate([q, v])
    np.testing.assert_allclose(eng.spring_step(y, tau), rk4_step(f, y, phase.settings.dt), rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match="spring"):
        eng.step(np.concatenate([phi, phid]), tau)  # the held plant's stage is not this engine's

    terms = R.compute_terms(rm, data, q, v, phase.tip)
    rows = list(phase.rows)
    J_m = terms.J_m if rm.planar else terms.J_m[rows]
    S = selection(rm, phase.axis, phase.surface, root_jacobian(rm, rm.create_data(),
                                                               np.concatenate([phase.x_s, np.zeros(n)])))
    p_d, R_d = phase.trajectory.desired(0.4)
    e = pose_error(p_d, R_d, terms.tip.translation, terms.tip.rotation)[rows]
    xd = np.asarray(phase.trajectory.desired_velocity(0.4))[rows]
    law_terms = dataclasses.replace(terms, J_m=J_m)
    inp = ControlInput(terms=law_terms, S=S, x_d=None, xd_d=xd, phid=phid, error=e)
    out = phase.controller(inp)
    phidd_ref = phase.servo.acceleration(inp, out, reactionless=phase.controller.reactionless)
    tau_ref = phase.servo.torque(law_terms, phidd_ref, F)
    phidd, tau_got = eng.servo(q, v, terms.H_sm, J_m, e, xd, F)
    np.testing.assert_allclose(phidd, phidd_ref, atol=1e-11 * (1 + np.abs(phidd_ref).max()))
    np.testing.assert_allclose(tau_got, tau_ref, atol=1e-12 * (1 + np.abs(tau_ref).max()))
    # the spring's part of eq. 2 is well above that tolerance: the test sees it
    assert np.abs(tau_ref - phase.servo.torque(law_terms, phidd_ref, None)).max() > 1e-7


def test_spring_plant_servo_and_rk4_stages(spring_phase, rng):
    _check_spring_stages(spring_phase, rng)


def test_planar_spring_stages(planar_phase, rng):
    _check_spring_stages(dataclasses.replace(planar_phase, grip=SpringDamperGrip()), rng)


def test_whole_spring_run_equals_the_python_loop(spring_phase):
    assert supports(spring_phase)
    a, b = simulate_spatial_phase(spring_phase), simulate_compiled(spring_phase)
    _assert_same_run(a, b, 1001)
    assert np.abs(a.series.x_s - spring_phase.x_s).max() > 1e-7  # the gripper floats: the spring is exercised
    assert np.abs(a.series.reaction_spring).max() > 1e-4


def test_planar_whole_run_equals_the_python_loop(planar_phase):
    assert supports(planar_phase)
    _assert_same_run(simulate_spatial_phase(planar_phase), simulate_compiled(planar_phase), 1001)


@pytest.mark.parametrize("law", ["paper", "no-rns"])
def test_planar_spring_run_equals_the_python_loop(planar_phase, law):
    K = planar_phase.controller.K
    controller = TaskPriorityRNS(K=K) if law == "paper" else NoReactionless(K=K)
    phase = dataclasses.replace(planar_phase, controller=controller, grip=SpringDamperGrip(kp=[3000.0, 2000.0, 1000.0],
                                                                                           kc=[3000.0, 2500.0, 500.0]),
                                anchor=planar_phase.x_s + np.r_[1e-5, -2e-5, 1e-4], xd_s0=np.r_[1e-4, 0.0, -1e-3])
    a, b = simulate_spatial_phase(phase), simulate_compiled(phase)
    _assert_same_run(a, b, 1001)
    assert np.abs(a.series.x_s - phase.x_s).max() > 1e-7 and np.abs(a.series.reaction_spring).max() > 1e-3


def test_grip_settings_are_refused_as_the_python_loop_refuses_them(phase, spring_phase):
    uneven = dataclasses.replace(spring_phase, grip=SpringDamperGrip(kp=[3000.0, 2000.0, 3000.0]))
    for run in (simulate_spatial_phase, simulate_compiled):
        with pytest.raises(ConfigError, match="one k_p and one k_c"):
            run(uneven)
    moving = dataclasses.replace(phase, xd_s0=np.r_[1e-3, 0, 0, 0, 0, 0])
    for run in (simulate_spatial_phase, simulate_compiled):
        with pytest.raises(SimulationError, match="cannot move"):
            run(moving)


@pytest.mark.parametrize("rate, stop", [(1e200, "non-finite control at t = 0.000 s (w = "),
                                        (1e60, "non-finite state at t = 0.001 s")])
def test_a_non_finite_stop_is_worded_as_python_words_it(phase, rate, stop):
    """A runaway joint rate: the control (at once) or the state (after one step) stops being finite, in both loops."""
    wild = dataclasses.replace(phase, phid0=np.r_[rate, np.zeros(phase.model.n - 1)],
                               settings=dataclasses.replace(phase.settings, max_joint_rate=math.inf))
    a, b = simulate_spatial_phase(wild), simulate_compiled(wild)
    assert a.outcome.value == b.outcome.value == "diverged"
    assert b.reason == a.reason and a.reason.startswith(stop)
    assert len(b.series) == len(a.series) < 2 and b.t_end == a.t_end
    np.testing.assert_array_equal(b.series.phid, a.series.phid)


def test_stage_arguments_of_the_wrong_size_are_refused(phase):
    eng = engine_for(phase)
    n = phase.model.n
    with pytest.raises(ValueError, match=f"terms: q: expected {n + 6} x 1"):
        eng.terms(np.zeros(n), np.zeros(n + 6))
    with pytest.raises(ValueError, match="law: J_m"):
        eng.law(np.zeros((6, n)), np.zeros((3, n)), np.zeros(6), np.zeros(6))
    with pytest.raises(ValueError, match="spring"):
        eng.spring_accel(np.zeros(n + 6), np.zeros(n + 6), np.zeros(n))  # a rigid grip's engine has no spring


@pytest.mark.parametrize("field, bad", [("origin", np.zeros(2)), ("rotvec", np.zeros(4)), ("basis", np.eye(2)),
                                        ("R0", np.zeros((3, 2)))])
def test_a_swing_plane_of_the_wrong_size_is_refused(phase, field, bad, monkeypatch):
    """The desired pose's plane and rotation are held at fixed size (3, 3 x 3): another size is named, not read
    out of bounds."""
    from reactionless.sim import compiled

    eng = compiled._engine_module()
    real = eng.SpatialEngine

    def with_bad_field(spec):
        setattr(spec, field, bad)
        return real(spec)

    monkeypatch.setattr(eng, "SpatialEngine", with_bad_field)
    with pytest.raises(ValueError, match="spatial spec: origin and rotvec need 3 entries, basis and R0 must be 3 x 3"):
        engine_for(phase, generate=False)


# --------------------------------------------------------------------------- reach targets and grip limits
def test_a_reach_target_stops_both_loops_at_the_same_sample(phase):
    """The tip's logged pose at 0.4 s, offset within the tolerances: both loops stop there, ``reached``."""
    free = simulate_spatial_phase(phase)
    k = 400
    p, R = free.series.tip_position[k], free.series.tip_rotation[k]
    target = PoseReach(position=p + [2e-5, 0.0, 0.0], rotation=R, pos_tol=5e-5, ang_tol=1e-3, t_from=0.3)
    reaching = dataclasses.replace(phase, reach=target)
    assert supports(reaching)
    a, b = simulate_spatial_phase(reaching), simulate_compiled(reaching)
    assert a.reached and b.reached and a.outcome.value == b.outcome.value == "completed"
    _assert_same_run(a, b, len(a.series))
    assert len(a.series) < len(free.series)
    far = dataclasses.replace(phase, reach=dataclasses.replace(target, position=p + [0.05, 0.0, 0.0]))
    a, b = simulate_spatial_phase(far), simulate_compiled(far)
    assert not a.reached and not b.reached and len(b.series) == len(free.series)


@pytest.mark.parametrize("grip", ["rigid", "spring"])
def test_a_grip_limit_detaches_both_loops_at_the_same_sample(grip):
    """A planar robot (air-floating) with a moment limit at a tenth of its peak: the same sample, reason, margin."""
    from reactionless.bench import general_case
    from reactionless.reaction import GripLimits, SpringDamperGrip

    base = dataclasses.replace(general_case("air-floating"), duration=1.0)
    if grip == "spring":
        base = dataclasses.replace(base, grip=SpringDamperGrip())
    free = simulate_spatial_phase(base)
    force = free.series.reaction_spring if grip == "spring" else free.series.reaction
    limit = 0.1 * float(np.abs(force[:, 2]).max())
    limited = dataclasses.replace(base, settings=dataclasses.replace(base.settings,
                                                                      grip_limits=GripLimits(moment=limit)))
    assert supports(limited)
    a, b = simulate_spatial_phase(limited), simulate_compiled(limited)
    assert a.outcome.value == b.outcome.value == "detached" and "moment" in a.reason
    _assert_same_run(a, b, len(a.series))
    assert len(a.series) == int(np.flatnonzero(np.abs(force[:, 2]) > limit)[0]) + 1
    assert a.info["min_grip_margin"] < 0


# --------------------------------------------------------------------------- the singularity-robust laws
ROBUST = ("dls", "sr-tp", "w-gradient")


@pytest.fixture(scope="module")
def dual_phase():
    """The dual arm's 1 s swing (its law replaced by each test)."""
    return _dual_arm_phase(DampedRNS(K=np.full(6, 2.0)), duration=1.0)[0]


def test_every_built_in_law_runs_on_the_general_engine(dual_phase):
    phase = dual_phase
    for name, law in laws.LAWS.items():
        controller = law.cls(K=np.full(6, 2.0))
        assert laws.runs_compiled(controller), name
        assert supports(dataclasses.replace(phase, controller=controller)), name


def _law_input(phase, q, t):
    """The Python loop's ControlInput at q = [x_s, phi] (zero rates), with its ``evaluate`` at perturbed joints."""
    rm = phase.model
    nx, rows = rm.nx, list(phase.rows)
    data, data_eval = rm.create_data(), rm.create_data()
    S = selection(rm, phase.axis, phase.surface, root_jacobian(rm, data, np.concatenate([phase.x_s, np.zeros(rm.n)])))
    terms = R.compute_terms(rm, data, q, np.zeros(rm.nv), phase.tip)
    J_m = terms.J_m if rm.planar else terms.J_m[rows]

    def evaluate(dphi):
        q_eval = q.copy()
        q_eval[nx:] += dphi
        t_eval = R.compute_terms(rm, data_eval, q_eval, np.zeros(rm.nv), phase.tip)
        return t_eval.H_sm, (t_eval.J_m if rm.planar else t_eval.J_m[rows])

    p_d, R_d = phase.trajectory.desired(t)
    e = pose_error(p_d, R_d, terms.tip.translation, terms.tip.rotation)[rows]
    xd = np.asarray(phase.trajectory.desired_velocity(t))[rows]
    return ControlInput(terms=dataclasses.replace(terms, J_m=J_m), S=S, x_d=None, xd_d=xd, phid=np.zeros(rm.n), t=t,
                        evaluate=evaluate, error=e)


def _stage_states(phase, planar_phase, rng):
    """(phase, q): the dual arm near its start, held and with the root off x_s (w-gradient's evaluate keeps q's
    root); the air-floating robot near the algorithmic singularity of joint 3 at phi0 + 35 deg (s_min(J~) ~ 5e-4)
    and near the stretched posture (kinematic: J_m, J~ both singular)."""
    n = phase.model.n
    states = [(phase, np.concatenate([phase.x_s, np.asarray(phase.phi0) + rng.uniform(-0.2, 0.2, n)])),
              (phase, np.concatenate([phase.x_s + rng.uniform(-1e-3, 1e-3, 6),
                                      np.asarray(phase.phi0) + rng.uniform(-0.2, 0.2, n)]))]
    air = planar_phase
    states.append((air, np.concatenate([air.x_s, air.phi0 + np.radians([0.0, 0.0, 34.0, 0.0])])))
    states.append((air, np.concatenate([air.x_s, np.radians([1.0, 0.5, 0.0, -0.5])])))
    return states


@pytest.mark.parametrize("name", ROBUST)
def test_robust_law_stage_equals_the_python_law(name, dual_phase, planar_phase, rng):
    """The C++ law stage = the Python law (phid_d, R_rns, Hhat^+, u, v_m, w, the damping), healthy and damped."""
    dampings, extras = [], []
    for ph, q in _stage_states(dual_phase, planar_phase, rng):
        law = laws.get(name).cls(K=ph.controller.K)  # the defaults: sigma0 = lambda_max = 0.02
        eng = engine_for(dataclasses.replace(ph, controller=law))
        inp = _law_input(ph, q, 0.4)
        out = law(inp)
        phid_d, Rr, Hpinv, u, v, w, damping = eng.law(inp.terms.H_sm, inp.terms.J_m, inp.error, inp.xd_d, q)
        scale = np.abs(out.phid_d).max()
        np.testing.assert_allclose(phid_d, out.phid_d, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(Rr, out.R_rns, atol=1e-12)
        np.testing.assert_allclose(Hpinv, out.Hhat_pinv, atol=1e-12 * (1 + np.abs(out.Hhat_pinv).max()))
        assert (u, v, w) == pytest.approx((out.u, out.v_m, out.w), rel=1e-9)
        assert damping == pytest.approx(out.info["damping"], rel=1e-9, abs=1e-15)
        dampings.append(damping)
        extras.append(np.abs(out.phid_d - DampedRNS(K=law.K)(inp).phid_d).max() / scale)
    assert dampings[0] == 0.0 and max(dampings) > 0.01  # healthy on the dual arm; damped near the singularities
    if name == "w-gradient":
        assert extras[0] > 1e-4 and extras[1] > 1e-4  # the dual arm's spare joints do move (5 of them)
        with pytest.raises(ValueError, match="needs the state q"):
            eng.law(inp.terms.H_sm, inp.terms.J_m, inp.error, inp.xd_d)


@pytest.mark.parametrize("name", ["paper", "dls"])
def test_law_stage_on_both_of_its_paths_equals_the_python_law(name, dual_phase, planar_phase, rng):
    """The C++ laws take the normal equations (a Cholesky factor of A A^T) where they are safe and the SVD
    elsewhere (``svd_always`` forces the SVD): Hhat's pseudo-inverse and u in every law, J~^+ and v, w in eq. 13.
    Both paths equal the Python law (its SVD) at healthy states and near the algorithmic and kinematic
    singularities of ``_stage_states``, where the safe-path test must fall back."""
    cls = laws.get(name).cls
    paths = []
    for ph, q in _stage_states(dual_phase, planar_phase, rng):
        law = cls(K=ph.controller.K)
        inp = _law_input(ph, q, 0.4)
        out = law(inp)
        scale = np.abs(out.phid_d).max()
        for svd_always in (False, True):
            eng = engine_for(dataclasses.replace(ph, controller=law))
            eng.svd_always = svd_always
            phid_d, Rr, Hpinv, u, v, w, damping = eng.law(inp.terms.H_sm, inp.terms.J_m, inp.error, inp.xd_d, q)
            np.testing.assert_allclose(phid_d, out.phid_d, rtol=0, atol=1e-9 * scale)
            np.testing.assert_allclose(Rr, out.R_rns, rtol=0, atol=1e-11)
            assert (u, v, w) == pytest.approx((out.u, out.v_m, out.w), rel=1e-9)
            if name == "paper":
                assert damping == 0.0
                paths.append(eng.t_path)
    if name == "paper":  # the dual arm healthy: the normal equations; both air-floating states: the SVD
        assert paths == [0, 2, 0, 2, 2, 2, 2, 2]


def test_paper_law_takes_a_qr_factor_below_sigma0_and_equals_the_python_law(rng):
    """quadruped-hubrobo's experiment swing: J~'s smallest singular value is about 0.01, below dls's sigma0 = 0.02
    where the normal equations hand over, but J~ is far from rank loss (kappa about 140). There the paper law
    takes J~ by a Householder QR factor of J~^T (``t_path`` 1) and its phid_d and w equal the Python law's (numpy's
    SVD) and the engine's own SVD path (``svd_always``) to rounding, not to the normal equations' kappa^2 eps."""
    ph = general_case("quadruped-hubrobo")
    law = TaskPriorityRNS(K=ph.controller.K)
    n = ph.model.n
    for _ in range(4):
        q = np.concatenate([ph.x_s, np.asarray(ph.phi0) + rng.uniform(-0.05, 0.05, n)])
        inp = _law_input(ph, q, 1.0 + rng.uniform(0.0, 2.0))
        out = law(inp)
        Jt = inp.terms.J_m @ out.R_rns
        sv = np.linalg.svd(Jt, compute_uv=False)
        assert sv[-1] < 0.02 and sv[0] / sv[-1] < 1e3  # the regime: below sigma0, well conditioned
        eng = engine_for(ph)
        res = eng.law(inp.terms.H_sm, inp.terms.J_m, inp.error, inp.xd_d, q)
        assert eng.t_path == 1
        eng.svd_always = True
        ref = eng.law(inp.terms.H_sm, inp.terms.J_m, inp.error, inp.xd_d, q)
        assert eng.t_path == 2
        scale = np.abs(out.phid_d).max()
        assert scale > 0
        for phid_d, w in ((res[0], res[5]), (ref[0], ref[5])):
            np.testing.assert_allclose(phid_d, out.phid_d, rtol=0, atol=1e-12 * scale)
            assert w == pytest.approx(out.w, rel=1e-12)
        np.testing.assert_allclose(res[0], ref[0], rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("s_max, s_min, path", [(1.0, 0.5, 0), (4.0, 0.03, 1), (40.0, 0.03, 2)])
def test_paper_law_path_follows_its_bounds_on_the_conditioning_of_j_tilde(dual_phase, rng, s_max, s_min, path):
    """Eq. 13's gate on a J~ of chosen singular values (J_m = U diag(s) V^T, H_sm = 0 so that J~ = J_m), all of them
    at or above dls's sigma0 = 0.02: the normal equations while the bound k2 = trace(G) trace(G^-1) >= kappa^2 is
    at most 1e4 (kappa^2 = 4), the QR while it is at most 1e6 (kappa^2 = 1.8e4), else the SVD (1.8e6). On every
    path phid_d = V diag(1 / s) U^T K e and w = prod s, the closed forms of the construction."""
    law = TaskPriorityRNS(K=np.full(6, 2.0))
    eng = engine_for(dataclasses.replace(dual_phase, controller=law))
    n, nx, m = dual_phase.model.n, dual_phase.model.nx, 6
    s = np.geomspace(s_max, s_min, m)
    U = np.linalg.qr(rng.normal(size=(m, m)))[0]
    V = np.linalg.qr(rng.normal(size=(n, m)))[0]
    J = U @ np.diag(s) @ V.T
    err = rng.normal(size=m)
    phid_d, _, _, _, _, w, damping = eng.law(np.zeros((nx, n)), J, err, np.zeros(m))
    assert eng.t_path == path and damping == 0.0
    K = np.asarray(law.K) if np.ndim(law.K) == 2 else np.diag(law.K)
    want = V @ ((U.T @ (K @ err)) / s)
    np.testing.assert_allclose(phid_d, want, rtol=0, atol=1e-12 * np.abs(want).max() * s_max / s_min)
    assert w == pytest.approx(np.prod(s), rel=1e-12)


#: the robust laws' settings in the whole runs: sigma0 above the smallest singular values of J~ and J_m along
#: both swings (~0.04-0.08), so that every law damps all the way
DAMPED = {"sigma0": 0.1, "lambda_max": 0.05}


def _robust_phase(name, robot, grip):
    """A 1 s swing under law ``name``: the dual arm's, or the planar walk's first swing (planar-6dof rooted at its
    supporting gripper as the walk roots it), the gripper held or on the spring, pulled off its anchor and moving."""
    if robot == "dual-arm":
        phase = _dual_arm_phase(laws.get(name).cls(K=np.full(6, 2.0), **DAMPED), duration=1.0)[0]
        if grip == "spring":
            phase = dataclasses.replace(phase, grip=SpringDamperGrip(),
                                        anchor=phase.x_s + np.r_[1e-4, -1e-4, 2e-4, 0.0, 1e-4, 1e-4],
                                        xd_s0=np.r_[0.0, 1e-3, 0.0, 1e-3, 0.0, 0.0])
        return phase
    chain, kw = walk_swing_case()
    kw = dict(kw, controller=laws.get(name).cls(K=kw["controller"].K, **DAMPED))
    if grip == "rigid":
        kw["grip"] = RigidGrip()
    else:
        kw["anchor"] = kw["q0"][:3] + np.r_[1e-4, -2e-4, 1e-3]
        kw["v0"] = np.concatenate([[1e-4, 0.0, -1e-3], kw["v0"][3:]])
    return chain_phase(PlanarModels(chain.robot), chain, duration=1.0, **kw)


@pytest.mark.parametrize("grip", ["rigid", "spring"])
@pytest.mark.parametrize("robot", ["dual-arm", "planar-6dof"])
@pytest.mark.parametrize("name", ROBUST)
def test_robust_law_whole_run_equals_the_python_loop(name, robot, grip):
    phase = _robust_phase(name, robot, grip)
    assert supports(phase)
    # the law as it starts: damped; w-gradient adds a motion of the spare joints
    inp = _law_input(phase, np.concatenate([phase.x_s, phase.phi0]), phase.t0)
    out = phase.controller(inp)
    assert out.info["damping"] > 0.01
    if name == "w-gradient":
        dls = DampedRNS(K=phase.controller.K, **DAMPED)(inp)
        assert np.abs(out.phid_d - dls.phid_d).max() > 1e-4 * np.abs(out.phid_d).max()
    a, b = simulate_spatial_phase(phase), simulate_compiled(phase)
    # w-gradient's forward difference (h = 1e-6) divides rounding-level differences of w by h: its gradient's own
    # noise floor (~1e-11 of w, as two Python forms of J~ also differ) reaches the series at ~1e-7 of their range
    _assert_same_run(a, b, 1001, noise=1e-6 if name == "w-gradient" else 0.0)
    if grip == "spring":  # the gripper floats: w-gradient's perturbed dynamics keep the floating root
        assert np.abs(a.series.x_s - phase.x_s).max() > 1e-5
