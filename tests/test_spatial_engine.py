"""The compiled general engine (``cpp/spatial.cpp`` through :mod:`reactionless.sim.compiled`), stage by stage.

Each bound stage is compared with its Python counterpart on the same input, one
call at a time (as MuJoCo tests MJX): the dynamics terms (``model.rooted``),
the held plant's ABA, the desired pose and twist (``plan.swing``), the law
(``control.TaskPriorityRNS``/``NoReactionless``), the servo
(``control.ComputedTorqueServo``), one RK4 step; then whole runs (to 1e-9) and
an outcome the C++ detects and Python words, the same as the Python loop's.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from reactionless.control import ComputedTorqueServo, ControlInput, NoReactionless, TaskPriorityRNS, pose_error
from reactionless.model import rooted as R
from reactionless.sim.compiled import engine_for, simulate_compiled, supports
from reactionless.sim.phase import simulate_spatial_phase
from reactionless.simulation import rk4_step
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
    phid_d, Rr, Hpinv, u, vv, w = eng.law(terms.H_sm, terms.J_m, e, xd)
    inp = ControlInput(terms=terms, S=S, x_d=None, xd_d=xd, phid=phid, error=e)
    out = phase.controller(inp)
    np.testing.assert_allclose(phid_d, out.phid_d, atol=1e-12 * (1 + np.abs(out.phid_d).max()))
    np.testing.assert_allclose(Rr, out.R_rns, atol=1e-12)
    assert (u, vv, w) == pytest.approx((out.u, out.v, out.w), rel=1e-10)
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


def test_an_outcome_found_in_cpp_is_worded_as_python_words_it(phase):
    """A joint-rate limit the run exceeds: same sample, same reason, from both engines."""
    slow = dataclasses.replace(phase, settings=dataclasses.replace(phase.settings, max_joint_rate=0.05))
    a, b = simulate_spatial_phase(slow), simulate_compiled(slow)
    assert a.outcome.value == b.outcome.value == "diverged"
    assert b.reason == a.reason and "beyond the limit 0.05" in a.reason
    assert len(a.series) == len(b.series) < 1001


def test_unsupported_phases_are_refused_clearly(phase):
    from reactionless.errors import ConfigError
    from reactionless.singular import DampedRNS

    other = dataclasses.replace(phase, controller=DampedRNS(K=np.full(6, 2.0)))
    assert not supports(other)
    with pytest.raises(ConfigError, match="paper' and 'no-rns'"):
        simulate_compiled(other)
