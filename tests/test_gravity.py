"""Gravity as an option (simulation.gravity): the weight of the real masses, on the general core's Python loop.

The plant under gravity is replayed in MuJoCo (tests/test_mujoco.py,
``test_phases_under_gravity_replay_in_mujoco``). Here:

* the rooted model's weight (``rooted.gravity_twin``: the tree re-rooted at a
  gripper, its virtual gripping inertia replaced by the real one) against the
  floating-base statics of :mod:`reactionless.support` with that gripper alone
  clamping: two models built differently, the same wrench on the grip;
* the weight of the real masses only: the grip carries ``m g`` with ``m`` from
  the robot file, not the 1000 kg virtual mass;
* the engines: the compiled engine, stage by stage and whole runs, equals the
  Python loop under gravity (tests/test_spatial_engine.py's tolerances); the
  planar chain's own loop refuses gravity in one line; zero gravity is the
  paper's, bit for bit;
* the configuration: names and vectors accepted, anything else named.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import re

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reactionless import sim
from reactionless.config import SimulationConfig, build_runtime
from reactionless.control import ComputedTorqueServo, TaskPriorityRNS
from reactionless.errors import ConfigError
from reactionless.experiment import load_experiment_config
from reactionless.model import load_tree
from reactionless.model import rooted as R
from reactionless import laws
from reactionless.reaction import RigidGrip, SpringDamperGrip
from reactionless.sim import compiled
from reactionless.sim.phase import _world_wrench, root_jacobian, simulate_spatial_phase
from reactionless.sim.planar import PlanarModels, planar_phase
from reactionless.simulation import SimSettings, simulate_phase
from reactionless.support import hold_posture

from planar_engines import needs_engine
from test_mujoco import scenario

CASES = [("quadruped-hubrobo", "a"), ("quadruped-hubrobo", "c"), ("spatial-dual-arm", "b"), ("planar-6dof", "a"),
         ("planar-6dof", "b")]


def rooted_at_grip(tree, root, phi):
    """``tree`` rooted at ``root`` with its origin at the grip pose the floating model (base at identity) gives."""
    fm = R.build_floating(tree)
    data = fm.model.createData()
    pin.framesForwardKinematics(fm.model, data, fm.configuration(pin.SE3.Identity(), phi))
    return R.build_rooted(tree, root, origin=pin.SE3(data.oMf[fm.grip_frames[root]]))


@settings(max_examples=10, deadline=None)
@given(case=st.sampled_from(CASES), seed=st.integers(0, 2**32 - 1))
def test_the_rooted_weight_is_the_floating_statics_of_one_clamping_grip(case, seed):
    """``g(q)``'s root rows, as a world wrench at the grip, equal the wrench that one clamping grip must exert to
    hold the floating-base robot still (support.hold_posture, contact '6d'): 1e-12 of the weight."""
    name, root = case
    tree = load_tree(name)
    rng = np.random.default_rng(seed)
    phi = tree.initial_joints + 0.3 * rng.uniform(-1, 1, tree.n_joints)
    g = rng.normal(size=3) * 4.0
    if tree.planar:
        g[2] = 0.0  # in the plane; across it the plane carries the weight
    rm = rooted_at_grip(tree, root, phi)
    twin = R.gravity_twin(rm, g)
    q = np.concatenate([np.zeros(rm.nx), phi])
    weight = R.generalized_gravity(rm, twin, twin.createData(), q)
    W = _world_wrench(rm, root_jacobian(rm, rm.create_data(), q), weight[:rm.nx])
    stance = hold_posture(tree, phi, [root], gravity=g, contact="6d")
    scale = tree.total_mass * np.linalg.norm(g)
    np.testing.assert_allclose(W, stance.wrenches[0], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(W[:3], -tree.total_mass * g, rtol=0, atol=1e-12 * scale)  # m g, real masses only
    assert tree.grip_mass == 1000.0 and tree.total_mass < 10.0  # the virtual mass would weigh 100 times more


def test_zero_gravity_has_no_twin_and_the_planar_weight_across_the_plane_is_carried_by_it():
    tree = load_tree("planar-6dof")
    rm = R.build_rooted(tree, "a")
    assert R.gravity_twin(rm, (0.0, 0.0, 0.0)) is None
    np.testing.assert_array_equal(R.generalized_gravity(rm, None, None, np.zeros(rm.nv)), 0.0)
    across = R.gravity_twin(rm, (0.0, 0.0, -9.81))
    q = np.concatenate([np.zeros(3), tree.initial_joints])
    assert np.max(np.abs(R.generalized_gravity(rm, across, across.createData(), q))) < 1e-12
    assert rm.model.gravity == pin.Motion.Zero()  # the twin is a copy: the rooted model keeps no gravity


def planar_kw(gravity):
    robot, chain, q0, traj, axis, tangent = scenario("planar-6dof", "a")
    kw = dict(q0=q0, v0=np.zeros(chain.nv), trajectory=traj, controller=TaskPriorityRNS(K=[12.0] * 3),
              servo=ComputedTorqueServo(), grip=RigidGrip(), axis=axis, tangent_angle=tangent, duration=0.02,
              settings=SimSettings(gravity=gravity))
    return robot, chain, kw


@needs_engine
def test_the_compiled_engine_runs_gravity_too():
    robot, chain, kw = planar_kw((-9.81, 0.0, 0.0))
    phase = planar_phase(PlanarModels(robot), chain, **kw)
    assert compiled.supports(phase)
    _, used = sim.simulate(phase, "fast")
    assert used == "fast"


def test_the_planar_chains_own_loop_refuses_gravity():
    robot, chain, kw = planar_kw("lab")
    with pytest.raises(ConfigError, match="simulation.gravity: the planar chain's own loop has no gravity"):
        simulate_phase(chain, **kw)


def test_zero_gravity_is_the_papers_bit_for_bit_and_gravity_changes_the_torques():
    """The same phase with ``gravity = 0`` given explicitly and by default: identical logs. Along the wall
    (-x) the servo holds the weight: the torques change by about the weight's moment, the joint motion by little."""
    robot, chain, kw = planar_kw((0.0, 0.0, 0.0))
    base = sim.simulate(planar_phase(PlanarModels(robot), chain, **kw), "reference")[0].series
    kw["settings"] = SimSettings()
    same = sim.simulate(planar_phase(PlanarModels(robot), chain, **kw), "reference")[0].series
    np.testing.assert_array_equal(base.tau, same.tau)
    np.testing.assert_array_equal(base.reaction, same.reaction)
    kw["settings"] = SimSettings(gravity=(-9.81, 0.0, 0.0))
    heavy = sim.simulate(planar_phase(PlanarModels(robot), chain, **kw), "reference")[0].series
    assert np.max(np.abs(heavy.tau - base.tau)) > 1.0  # N m: the weight's moment (4.2 kg at ~0.1 m)
    assert np.max(np.abs(heavy.phi - base.phi)) < 1e-6  # computed torque compensates it
    W = robot.total_mass * 9.81
    np.testing.assert_allclose(heavy.reaction_world[0][0], W, rtol=1e-2)  # the grip pushes up the wall
    assert abs(base.reaction_world[0][0]) < 1e-2 * W


@pytest.mark.parametrize("value, expected", [("lab", (0.0, 0.0, -9.81)), ("asteroid", (0.0, 0.0, -1e-4)),
                                             ([0, -9.81, 0], (0.0, -9.81, 0.0)), ("zero", (0.0, 0.0, 0.0))])
def test_the_configuration_takes_names_and_vectors(value, expected):
    assert SimulationConfig(gravity=value).gravity == expected
    cfg = load_experiment_config(None)
    cfg = cfg.replace(simulation=SimulationConfig(gravity=value))
    assert build_runtime(cfg).settings.gravity == expected
    assert SimSettings(gravity=value).gravity == expected


@pytest.mark.parametrize("value", ["moon", [0, 0], [0, 0, math.nan], "1,2", 9.81, [0, 0, "x"], [0, 0, 1e308]])
def test_a_bad_gravity_is_named(value):
    expected = "at most 1000 m/s^2" if value == [0, 0, 1e308] else "expected one of zero, asteroid, lab"
    with pytest.raises(ConfigError, match=re.escape(f"simulation.gravity: {expected}")):
        SimulationConfig(gravity=value)
    with pytest.raises(ConfigError, match="simulation.gravity"):
        SimSettings(gravity=value)


def test_the_links_weigh_on_flexible_joints_too():
    """Flexible joints read at the motors: the controller's terms and the links' are apart, and both weigh.

    The motors start ahead of the links by the static twist that holds the posture (``tau / k``, with ``tau`` of
    the floating-base statics, support.hold_posture): the links then start at rest in balance, and the grip's
    logged reaction carries the weight from the first sample and through the phase."""
    import dataclasses

    from reactionless.flexible import FlexibleJoints

    robot, chain, kw = planar_kw((-9.81, 0.0, 0.0))
    models = PlanarModels(robot)
    phase = planar_phase(models, chain, **kw)
    joints = FlexibleJoints()
    W = robot.total_mass * 9.81
    rm = phase.model
    data = rm.create_data()
    pin.framesForwardKinematics(rm.model, data, rm.to_pinocchio(np.concatenate([phase.x_s, phase.phi0])))
    base = pin.SE3(data.oMf[rm.body_frames[0]])  # where the phase has the tree's first body
    stance = hold_posture(models.tree, phase.phi0, [chain.root], gravity=(-9.81, 0.0, 0.0), contact="6d", base=base)
    np.testing.assert_allclose(stance.wrenches[0, :3], [W, 0.0, 0.0], rtol=0, atol=1e-9 * W)
    phase = dataclasses.replace(phase, flexible=joints, theta0=phase.phi0 + stance.torques / joints.stiffness)
    res, _ = sim.simulate(phase, "reference")
    np.testing.assert_allclose(res.series.reaction_world[0][0], W, rtol=1e-2)
    assert np.all(np.abs(res.series.reaction_world[:, 0] - W) < 0.05 * W)


@pytest.mark.parametrize("law", ["paper", "qp"])
def test_under_gravity_the_axis_holds_the_reaction_beyond_the_weight(law):
    """The lab's gravity along the floor's normal, strict RNS on the normal axis: the logged normal reaction stays
    at the weight's part (the grip's static load, -m g . n). Nulling the weight too would mean letting the robot
    fall: on this phase the law would command 6.4 rad/s within 0.08 s (measured; docs/gravity.md gives the walk's).

    What the swing adds along the axis is the zero-order hold of the weight's torque: the servo's torque is held
    over the 1 ms step while the weight's torque changes with the posture. Measured 1.09 mN (2.6e-5 of the weight)
    over 0.3 s; first order in the step (halved with half the step), as a hold's error is."""
    from reactionless import laws

    robot, chain, kw = planar_kw((0.0, -9.81, 0.0))
    assert kw["axis"] == "normal"
    kw["duration"] = 0.3
    kw["controller"] = laws.make(law, K=[12.0] * 3, **({"hold_axis": True} if law == "qp" else {}))
    W = robot.total_mass * 9.81
    excess = []
    for dt in (1e-3, 5e-4):
        kw["settings"] = SimSettings(dt=dt, gravity=(0.0, -9.81, 0.0))
        res, _ = sim.simulate(planar_phase(PlanarModels(robot), chain, **kw), "reference")
        assert res.outcome.value == "completed", res.reason
        excess.append(np.max(np.abs(res.series.reaction[:, 1] - W)))  # (t, n, m), surface frame: n is +y here
        assert np.max(np.abs(res.series.reaction[:, 0])) > 1e-2  # the tangent is free: the swing loads it
    assert excess[0] < 3e-5 * W
    assert 0.4 < excess[1] / excess[0] < 0.6  # the hold's first-order error


def test_swing_bias_takes_the_weight_off_only_under_gravity():
    from reactionless.control import ControlInput, swing_bias
    from reactionless.dynamics import DynamicTerms

    c_s = np.array([1.0, 2.0, 3.0])
    terms = DynamicTerms(H_s=np.eye(3), H_sm=np.zeros((3, 2)), H_m=np.eye(2), c_s=c_s, c_m=np.zeros(2),
                         J_m=np.zeros((3, 2)), x_h=np.zeros(3), p_base=np.zeros(2))
    inp = ControlInput(terms=terms, S=np.eye(3)[:1], x_d=None, xd_d=np.zeros(3), phid=np.zeros(2))
    assert swing_bias(inp) is c_s
    heavy = dataclasses.replace(inp, weight=np.array([0.5, 2.0, -1.0]))
    np.testing.assert_array_equal(swing_bias(heavy), [0.5, 0.0, 4.0])


# ---------------------------------------------------------------------------- the compiled engine under gravity

LAB = (0.0, 0.0, -9.81)


def _dual(grip="rigid", gravity=LAB):
    """The dual arm's swing (tests/test_spatial_control.py) under ``gravity``, 0.5 s, held rigidly or on the spring."""
    from test_spatial_control import _dual_arm_phase

    phase = _dual_arm_phase(TaskPriorityRNS(K=np.full(6, 2.0)), duration=0.5)[0]
    phase = dataclasses.replace(phase, settings=dataclasses.replace(phase.settings, gravity=gravity))
    if grip == "spring":
        phase = dataclasses.replace(phase, grip=SpringDamperGrip())
    return phase


@needs_engine
def test_compiled_stages_weigh_as_the_python_loop(rng):
    """terms (c with g), the held and the spring plants' ABA (g off the torques and the root force), the servo
    (its projection off the weight: control.swing_bias), each against the Python loop's own formulas."""
    from reactionless.control import ControlInput, pose_error

    phase = _dual()
    eng = compiled.engine_for(phase)
    rm = phase.model
    twin = R.gravity_twin(rm, LAB)
    wd = twin.createData()
    n, nx = rm.n, rm.nx
    phi = np.asarray(phase.phi0) + rng.uniform(-0.2, 0.2, n)
    phid = rng.uniform(-0.3, 0.3, n)
    q, v = np.concatenate([phase.x_s, phi]), np.concatenate([np.zeros(nx), phid])
    g = R.generalized_gravity(rm, twin, wd, q)
    assert np.abs(g).max() > 1.0  # N, N m: the weight is there to be seen
    H, c, J, _, _ = eng.terms(q, v)
    ref = R.compute_terms(rm, rm.create_data(), q, v, phase.tip)
    np.testing.assert_allclose(c, np.concatenate([ref.c_s, ref.c_m]) + g, atol=1e-12 * np.abs(g).max())
    tau = rng.uniform(-0.5, 0.5, n)
    grip_pose = R.frame_pose(rm, rm.create_data(), np.concatenate([phase.x_s, np.zeros(n)]), rm.root)
    fixed = R.build_rooted(rm.tree, rm.root, fixed=True, origin=grip_pose)
    a_ref = R.forward_dynamics(fixed, fixed.create_data(), phi, phid, tau - g[nx:])
    np.testing.assert_allclose(eng.fixed_accel(phi, phid, tau), a_ref, atol=1e-11 * np.abs(a_ref).max())
    # the servo: law then projection, with the weight taken off the axes' bias
    terms = dataclasses.replace(ref, c_s=ref.c_s + g[:nx], c_m=ref.c_m + g[nx:], J_m=ref.J_m[list(phase.rows)])
    from test_spatial_engine import phase_S

    S = phase_S(phase)
    p_d, R_d = phase.trajectory.desired(0.4)
    e = pose_error(p_d, R_d, ref.tip.translation, ref.tip.rotation)[list(phase.rows)]
    xd = np.asarray(phase.trajectory.desired_velocity(0.4))[list(phase.rows)]
    inp = ControlInput(terms=terms, S=S, x_d=None, xd_d=xd, phid=phid, error=e, weight=g[:nx])
    out = phase.controller(inp)
    phidd_ref = phase.servo.acceleration(inp, out, reactionless=True)
    phidd, tau_got = eng.servo(q, v, terms.H_sm, terms.J_m, e, xd)
    np.testing.assert_allclose(phidd, phidd_ref, atol=1e-11 * (1 + np.abs(phidd_ref).max()))
    np.testing.assert_allclose(tau_got, phase.servo.torque(terms, phidd_ref, None), atol=1e-11 * np.abs(g).max())
    # the spring plant
    sp = _dual("spring")
    eng = compiled.engine_for(sp)
    qs = q + np.concatenate([rng.uniform(-1e-4, 1e-4, nx), np.zeros(n)])
    vs = v + np.concatenate([rng.uniform(-1e-3, 1e-3, nx), np.zeros(n)])
    gs = R.generalized_gravity(rm, twin, wd, qs)
    F = -3000.0 * (qs[:nx] - sp.x_s) - 3000.0 * vs[:nx]
    a_ref = R.forward_dynamics(rm, rm.create_data(), qs, vs, tau - gs[nx:], F - gs[:nx])
    np.testing.assert_allclose(eng.spring_accel(qs, vs, tau), a_ref, rtol=1e-10, atol=1e-12 * np.abs(a_ref).max())


@needs_engine
@pytest.mark.parametrize("case", ["dual-rigid", "dual-spring", "planar-qp", "planar-flexible"])
def test_compiled_runs_under_gravity_equal_the_python_loop(case):
    from reactionless.flexible import FlexibleJoints
    from test_spatial_engine import _assert_same_run

    if case.startswith("dual"):
        phase = _dual(case.split("-")[1])
    else:
        robot, chain, kw = planar_kw((-9.81, 0.0, 0.0))
        kw["duration"] = 0.3
        if case == "planar-qp":
            kw["controller"] = laws.make("qp", K=[12.0] * 3, hold_axis=True)
        phase = planar_phase(PlanarModels(robot), chain, **kw)
        if case == "planar-flexible":
            phase = dataclasses.replace(phase, flexible=FlexibleJoints())
    assert compiled.supports(phase)
    a, b = simulate_spatial_phase(phase), compiled.simulate_compiled(phase)
    _assert_same_run(a, b, len(a.series), noise=1e-9 if case == "planar-qp" else 0.0)
    zero = dataclasses.replace(phase, settings=dataclasses.replace(phase.settings, gravity=(0.0, 0.0, 0.0)))
    assert np.abs(compiled.simulate_compiled(zero).series.tau - b.series.tau).max() > 1e-2  # the weight shows


@pytest.mark.parametrize("engine", ["reference", pytest.param("fast", marks=needs_engine)])
def test_qp_on_the_spring_cannot_hold_a_weight_beyond_its_pull_out_limit_and_says_so(engine):
    """A weight above the pull-out limit leaves the grip no room: the run ends ``infeasible``, named, on both
    engines alike (the grip cannot hold the robot)."""
    from reactionless.reaction import GripLimits

    robot, chain, kw = planar_kw((0.0, -9.81, 0.0))
    kw.update(duration=0.3, grip=SpringDamperGrip(), controller=laws.make("qp", K=[12.0] * 3),
              settings=SimSettings(gravity=(0.0, -9.81, 0.0), grip_limits=GripLimits(pull_out=20.0)))
    assert robot.total_mass * 9.81 > 20.0
    res, used = sim.simulate(planar_phase(PlanarModels(robot), chain, **kw), engine)
    assert used == engine
    assert res.outcome.value == "infeasible" and "QP is infeasible" in res.reason
    assert np.all(np.isfinite(res.series.tau))


def test_qp_on_the_spring_under_gravity_bounds_what_the_swing_adds_beyond_the_weight():
    """A new grip takes the weight at once and its spring overshoots it (the step response's peak S = 1.16), so
    qp bounds what the swing adds with the spring's gain within the room S times the load leaves (reactionless.qp).
    A limit 1.4 times the static load (here a push: the grip carries the robot): bounding the whole force with
    the gain (0.9 / 1.33 of the limit, below the load) was infeasible at once; now the 4 s run completes, the
    spring's force overshoots the load but stays within the limit at every sample, and the compiled engine agrees."""
    from reactionless.qp import spring_force_gain, spring_step_peak
    from reactionless.reaction import GripLimits, wrench_parts
    from test_spatial_engine import _assert_same_run

    robot, chain, kw = planar_kw((0.0, -9.81, 0.0))
    kw.update(duration=0.01, grip=SpringDamperGrip(), controller=laws.make("qp", K=[12.0] * 3))
    load = abs(wrench_parts(simulate_spatial_phase(planar_phase(PlanarModels(robot), chain, **kw))
                            .series.reaction[0])[1])  # the static load along the normal, at rest
    assert load > 10.0
    limit = 1.4 * load
    gain, step = spring_force_gain(1000.0, 3000.0, 3000.0), spring_step_peak(1000.0, 3000.0, 3000.0)
    assert 0.9 / gain * limit < load < 0.9 / step * limit  # infeasible with the old bound, room with the new
    kw.update(duration=4.0, settings=SimSettings(gravity=(0.0, -9.81, 0.0), grip_limits=GripLimits(pull_out=limit)))
    phase = planar_phase(PlanarModels(robot), chain, **kw)
    used = "fast" if compiled.supports(phase) and importlib.util.find_spec("reactionless._engine") else "reference"
    res, _ = sim.simulate(phase, used)
    assert res.outcome.value == "completed", res.reason
    F_n = wrench_parts(res.series.reaction_spring)[1]
    assert np.max(np.abs(F_n)) <= limit  # pushing is bounded as pulling is, with the spring
    assert np.max(np.abs(F_n)) > 1.05 * load  # the overshoot is there, within the room left for it
    if used == "fast":  # the first 0.3 s on the reference loop, against the compiled one
        short = dataclasses.replace(phase, duration=0.3)
        _assert_same_run(simulate_spatial_phase(short), compiled.simulate_compiled(short), 301, noise=1e-9)
