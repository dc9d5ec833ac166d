"""The package's dynamics and both engines against an independent simulator, MuJoCo.

Nothing here goes through the package's Pinocchio model to build the reference:
:func:`reactionless.mjcf.mjcf` writes an MJCF model of the planar chain straight from a
:class:`reactionless.robot.Robot` (``robot.chain(root)``: each body's mass,
inertia, length and ``com_from_proximal``), and MuJoCo computes its own mass
matrix (CRB), bias forces (RNE), forward dynamics and RK4 step from it.

The MJCF chain mirrors the conventions of :mod:`reactionless.dynamics` (listed
in :mod:`reactionless.mjcf`); its dof order is asserted here from MuJoCo's joint
table.

Checks: the MJCF model is the chain (masses, inertias, COMs, joint table, no
stray passive terms); ``H`` and ``c`` of :func:`dynamics.compute_terms` equal
``mj_fullM`` and ``qfrc_bias``; :func:`dynamics.forward_dynamics` with the
spring's wrench equals ``mj_forward``'s ``qacc`` and
:func:`dynamics.grip_reaction` equals ``mj_inverse``; and phases logged by the
planar chain's own loop and by the general core's two engines, Python and
compiled (spring-damper and rigid grip, two robots, rooted at either gripper),
are replayed one step at a time: MuJoCo started at
the logged state ``k`` with the logged torque ``tau[k]`` (the engines'
zero-order hold) lands on the logged state ``k + 1``.

Measured with MuJoCo 4.0.1 (scaled by ``diag(H)``): ``H`` agrees to 2e-14 and
``c`` to 9e-14; one RK4 step agrees to rounding: the velocities to 1e-14 - 9e-14
of the step's own increment, the positions to an ulp or two of ``q``. The
tolerances below leave about two orders of margin on the worst case measured.
"""

from __future__ import annotations

import functools
import math
import re

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from planar_engines import needs_engine  # noqa: E402

from reactionless import dynamics as dyn  # noqa: E402
from reactionless.mjcf import mjcf  # noqa: E402
from reactionless import sim  # noqa: E402
from reactionless.sim import compiled  # noqa: E402
from reactionless.sim.planar import PlanarModels, planar_phase, planar_result  # noqa: E402
from reactionless.control import ComputedTorqueServo, TaskPriorityRNS  # noqa: E402
from reactionless.reaction import RigidGrip, SpringDamperGrip  # noqa: E402
from reactionless.robot import preset  # noqa: E402
from reactionless.simulation import Outcome, SimSettings, simulate_phase  # noqa: E402
from reactionless.trajectory import plan_swing  # noqa: E402

NX = 3
DT = 1e-3
EPS = np.finfo(float).eps
ROBOTS = ("planar-6dof", "air-floating")
ROOTS = ("a", "b")
#: ``planar``: the planar chain's own loop (reactionless.simulation.simulate_phase); ``reference`` and ``fast``:
#: the general core's Python and compiled loops, on the robot's tree (reactionless.sim.planar).
ENGINES = ("planar", "reference", pytest.param("fast", marks=needs_engine))
TERMS_RTOL = 1e-11  # H, c, accelerations (measured ~1e-14)
STEP_RTOL = 1e-10  # one RK4 step, relative to the step's increment (measured <= 1e-13, plus rounding of q)
PHASE = 0.5  # s simulated of a 1 s swing


# ================================================================================ the MJCF model


def mj_model(robot, root, **kw):
    return mujoco.MjModel.from_xml_string(mjcf(robot, root, **kw))


def full_mass_matrix(m, d) -> np.ndarray:
    """``mj_fullM`` after ``mj_forward`` (MuJoCo >= 3.3 takes ``d``; older ones ``d.qM``)."""
    M = np.zeros((m.nv, m.nv))
    try:
        mujoco.mj_fullM(m, d, M)
    except TypeError:  # pragma: no cover - older MuJoCo
        mujoco.mj_fullM(m, M, d.qM)
    return M


def _zero(m, name):
    """A MuJoCo model array that must be all zero (missing in some versions: then nothing to check)."""
    arr = getattr(m, name, None)
    if arr is not None:
        assert not np.any(np.asarray(arr)), f"{name} = {arr}"


@pytest.mark.parametrize("root", ROOTS)
@pytest.mark.parametrize("name", ROBOTS)
def test_mjcf_model_is_the_chain(name, root):
    """The MJCF written here is the robot's chain, with nothing else in it.

    Against ``robot.chain(root)`` and the robot's grip inertia (not the package's
    Pinocchio model): MuJoCo's compiled body masses, inertias and COM positions,
    body placements (previous body's length), the joint table (types, axes,
    anchors at the body origins, dof order root_x, root_y, root_theta, phi_1..n),
    the root's stiffness / springref / damping (eq. 24's kp, anchor, kc), one
    gear-1 motor per arm joint; and zero gravity, no geoms, no armature,
    friction loss, stray damping or stiffness, limits or actuator dynamics.
    """
    robot = preset(name)
    bodies = robot.chain(root)
    n = robot.n_joints
    kp, kc, anchor = np.array([3000.0, 2000.0, 1000.0]), np.array([30.0, 20.0, 10.0]), np.array([0.1, -0.2, 0.3])
    m = mj_model(robot, root, kp=kp, kc=kc, anchor=anchor)
    assert (m.nq, m.nv, m.nu, m.na, m.ngeom, m.nbody) == (NX + n, NX + n, n, 0, 0, n + 2)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)]
    assert names == ["root_x", "root_y", "root_theta"] + [f"phi{k}" for k in range(1, n + 1)]
    np.testing.assert_array_equal(m.jnt_dofadr, np.arange(NX + n))
    np.testing.assert_array_equal(m.jnt_type, [mujoco.mjtJoint.mjJNT_SLIDE] * 2 + [mujoco.mjtJoint.mjJNT_HINGE] * (n + 1))
    np.testing.assert_array_equal(m.jnt_axis, [[1, 0, 0], [0, 1, 0]] + [[0, 0, 1]] * (n + 1))
    np.testing.assert_array_equal(m.jnt_pos, np.zeros((NX + n, 3)))
    np.testing.assert_array_equal(m.jnt_bodyid, [1, 1, 1] + list(range(2, n + 2)))
    np.testing.assert_array_equal(m.jnt_stiffness, np.concatenate([kp, np.zeros(n)]))
    np.testing.assert_array_equal(m.dof_damping, np.concatenate([kc, np.zeros(n)]))
    np.testing.assert_array_equal(m.qpos_spring[:NX], anchor)
    masses = [robot.grip_mass] + [b.mass for b in bodies[1:]]
    inertias = [robot.grip_inertia] + [b.inertia for b in bodies[1:]]
    np.testing.assert_allclose(m.body_mass[1:], masses, rtol=1e-15)
    np.testing.assert_allclose(m.body_inertia[1:], np.repeat(np.array(inertias)[:, None], 3, axis=1), rtol=1e-15)
    np.testing.assert_allclose(m.body_ipos[1:, 0], [b.com_from_proximal for b in bodies], rtol=1e-15)
    np.testing.assert_array_equal(m.body_ipos[1:, 1:], 0.0)
    np.testing.assert_allclose(m.body_pos[2:, 0], [b.length for b in bodies[:-1]], rtol=1e-15)
    np.testing.assert_array_equal(m.body_pos[1], 0.0)
    np.testing.assert_array_equal(m.actuator_trnid[:, 0], np.arange(NX, NX + n))
    np.testing.assert_array_equal(m.actuator_gear[:, 0], 1.0)
    np.testing.assert_array_equal(m.actuator_gear[:, 1:], 0.0)
    np.testing.assert_array_equal(m.actuator_gainprm[:, 0], 1.0)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and m.opt.timestep == DT
    for field in ("dof_armature", "dof_frictionloss", "dof_dampingpoly", "jnt_stiffnesspoly", "jnt_springyield",
                  "jnt_limited", "jnt_actfrclimited", "actuator_ctrllimited", "actuator_forcelimited",
                  "actuator_dyntype", "actuator_biastype", "actuator_biasprm", "actuator_damping",
                  "actuator_armature", "actuator_delay", "body_gravcomp"):
        _zero(m, field)
    np.testing.assert_array_equal(m.actuator_gainprm[:, 1:], 0.0)
    assert not np.any(m.opt.gravity) and m.opt.viscosity == 0.0 and m.opt.density == 0.0 and not np.any(m.opt.wind)


# ================================================================================ H, c, ABA, RNEA


def random_states(rng, nv, count):
    """States with every velocity nonzero, and the same with the root at rest (the case a rigid grip sees)."""
    out = []
    for _ in range(count):
        q = np.concatenate([rng.normal(scale=0.5, size=2), rng.uniform(-math.pi, math.pi, size=nv - 2)])
        v = rng.normal(size=nv)
        out.append((q, v))
        out.append((q, np.concatenate([np.zeros(NX), v[NX:]])))
    return out


def assert_scaled_close(actual, expected, D, rtol, what):
    """``|D (actual - expected)| <= rtol max |D expected|`` (D: diag(H)^-1/2, so every row has the same weight)."""
    err = np.max(np.abs(D * (actual - expected)))
    scale = np.max(np.abs(D * expected))
    assert scale > 0 and err <= rtol * scale, f"{what}: scaled error {err:.3g} > {rtol:g} x {scale:.3g}"


@pytest.mark.parametrize("gripping", [True, False], ids=["gripping", "free"])
@pytest.mark.parametrize("root", ROOTS)
@pytest.mark.parametrize("name", ROBOTS)
def test_mass_matrix_and_bias_forces_match_mujoco(name, root, gripping, rng):
    """``compute_terms(...).H`` and ``c = [c_s, c_m]`` against MuJoCo's ``mj_fullM`` and ``qfrc_bias``.

    At 6 random states (root anywhere, any angles, all velocities nonzero, then
    the same with the root at rest), for the chain with the virtual grip inertia
    and with the gripper's real one. MuJoCo's CRB and RNE are independent of
    Pinocchio's; its hinge-z root sits at the grip point, so its root row is the
    moment about the grip point, like ours, and the slide rows are world forces.
    Compared after scaling by ``D = diag(H)^-1/2`` (H spans 1e9 to 1e-4), to
    1e-11 of the largest scaled entry (measured <= 1e-13). Each block (H_s, H_sm,
    H_m) is also compared to 1e-11 of its own largest entry.
    """
    robot = preset(name)
    chain = dyn.build_chain(robot, root=root, gripping=gripping)
    data = chain.create_data()
    m = mj_model(robot, root, gripping=gripping)
    d = mujoco.MjData(m)
    for q, v in random_states(rng, chain.nv, 3):
        terms = dyn.compute_terms(chain, data, q, v)
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        M = full_mass_matrix(m, d)
        H = terms.H
        D = 1.0 / np.sqrt(np.diag(H))
        assert_scaled_close(M, H, np.outer(D, D), TERMS_RTOL, "H")
        for block, sl in (("H_s", np.s_[:NX, :NX]), ("H_sm", np.s_[:NX, NX:]), ("H_m", np.s_[NX:, NX:])):
            err, scale = np.max(np.abs(M[sl] - H[sl])), np.max(np.abs(H[sl]))
            assert err <= TERMS_RTOL * scale, f"{block}: {err:.3g} > {TERMS_RTOL:g} x {scale:.3g}"
        c = np.concatenate([terms.c_s, terms.c_m])
        assert_scaled_close(d.qfrc_bias, c, D, TERMS_RTOL, "c")
        err, scale = np.max(np.abs(d.qfrc_bias[NX:] - terms.c_m)), np.max(np.abs(terms.c_m))
        assert err <= TERMS_RTOL * scale, f"c_m: {err:.3g} > {TERMS_RTOL:g} x {scale:.3g}"


def assert_groups_close(actual, expected, rtol, what):
    """Root translation, root rotation and joints each to ``rtol`` of their own largest entry."""
    for group, sl in (("root xy", np.s_[..., :2]), ("root theta", np.s_[..., 2:3]), ("joints", np.s_[..., NX:])):
        err, scale = np.max(np.abs(actual[sl] - expected[sl])), np.max(np.abs(expected[sl]))
        assert scale > 0 and err <= rtol * scale, f"{what}, {group}: {err:.3g} > {rtol:g} x {scale:.3g}"


@pytest.mark.parametrize("root", ROOTS)
@pytest.mark.parametrize("name", ROBOTS)
def test_forward_dynamics_with_grip_wrench_and_grip_reaction_match_mujoco(name, root, rng):
    """``forward_dynamics`` with the eq. 24 wrench, and ``grip_reaction``, against ``mj_forward`` / ``mj_inverse``.

    At 6 random states (any root angle, so the world wrench's rotation into the
    root's local frame is exercised), random torques, a spring-damper with
    different gains per component and an anchor away from the state: MuJoCo's
    passive force on the root joints is ``SpringDamperGrip.force`` (eq. 24 as
    MuJoCo's own stiffness / springref / damping) and its ``qacc`` equals
    ``forward_dynamics(chain, data, q, v, tau, F_s)`` to 1e-11 per group (root
    translation, root rotation, joints). On the model without springs,
    ``mj_inverse`` with ``qacc = [0, phidd]`` gives on the root rows the
    rigid-grip reaction ``grip_reaction(q, v, phidd) = H_sm phidd + c_s``.
    """
    robot = preset(name)
    chain = dyn.build_chain(robot, root=root)
    data = chain.create_data()
    grip = SpringDamperGrip(kp=[3000.0, 1500.0, 4.0e6], kc=[3000.0, 700.0, 2.0e6])
    for q, v in random_states(rng, chain.nv, 3):
        anchor = q[:NX] + rng.normal(scale=[1e-3, 1e-3, 1e-2])
        m = mj_model(robot, root, kp=grip.kp, kc=grip.kc, anchor=anchor)
        d = mujoco.MjData(m)
        tau = rng.normal(scale=0.1, size=chain.n)
        d.qpos[:], d.qvel[:], d.ctrl[:] = q, v, tau
        mujoco.mj_forward(m, d)
        F_s = grip.force(q[:NX], v[:NX], anchor)
        np.testing.assert_allclose(d.qfrc_passive[:NX], F_s, rtol=1e-13, atol=0)
        np.testing.assert_array_equal(d.qfrc_passive[NX:], 0.0)
        np.testing.assert_array_equal(d.qfrc_actuator[NX:], tau)
        a = dyn.forward_dynamics(chain, data, q, v, tau, F_s)
        assert_groups_close(d.qacc, a, TERMS_RTOL, "qacc")

        m0 = mj_model(robot, root)
        d0 = mujoco.MjData(m0)
        phidd = rng.normal(size=chain.n)
        d0.qpos[:], d0.qvel[:], d0.qacc[:] = q, v, np.concatenate([np.zeros(NX), phidd])
        mujoco.mj_inverse(m0, d0)
        F_rigid = dyn.grip_reaction(chain, data, q, v, phidd)
        for group, sl in (("force", np.s_[:2]), ("moment", np.s_[2:3])):
            err, scale = np.max(np.abs(d0.qfrc_inverse[sl] - F_rigid[sl])), np.max(np.abs(F_rigid[sl]))
            assert err <= TERMS_RTOL * scale, f"rigid-grip reaction, {group}: {err:.3g} > {TERMS_RTOL:g} x {scale:.3g}"


# ================================================================================ replaying logged phases


def scenario(name: str, root: str):
    """A swing on ``name`` rooted at ``root``: robot, chain, q0, 1 s trajectory, axis, tangent angle.

    planar-6dof: the paper's posture standing on a floor (gripper a along +y),
    the tip moved 3 cm along +x, reactionless along the normal. air-floating:
    the paper's posture with gripper a along -y, the tip moved (1, 0.5) cm,
    reactionless along the tangent of the plate (tangent angle 90 deg). Rooted
    at ``b``: the same pose seen from gripper b (``reroot_configuration``).
    """
    robot = preset(name)
    chain_a = dyn.build_chain(robot, root="a")
    if name == "planar-6dof":
        xs, offset, axis, tangent = (0.0, 0.0, math.pi / 2), (0.03, 0.0), "normal", 0.0
    else:
        xs, offset, axis, tangent = (0.0, 0.0, -math.pi / 2), (0.01, 0.005), "tangential", math.pi / 2
    q0 = np.concatenate([xs, robot.initial_joints])
    chain = chain_a
    if root == "b":
        chain = dyn.build_chain(robot, root="b")
        q0 = dyn.reroot_configuration(chain_a, chain_a.create_data(), q0)
    start = dyn.tip_pose(chain, chain.create_data(), q0)
    target = start + np.array([offset[0], offset[1], 0.0])
    traj = plan_swing(start_pose=start, target_pose=target, depart_angle=start[2] + math.pi, arrive_angle=start[2],
                      duration=1.0)
    return robot, chain, q0, traj, axis, tangent


@functools.lru_cache(maxsize=None)
def logged_phase(name: str, root: str, engine: str, grip_kind: str, anchor_offset=None, gravity=(0.0, 0.0, 0.0)):
    """``PHASE`` s of the swing on ``engine`` with the paper's law (K = 12), the default servo and the given grip
    (and ``gravity``, world frame)."""
    robot, chain, q0, traj, axis, tangent = scenario(name, root)
    law = TaskPriorityRNS(K=[12.0] * 3)
    if grip_kind == "rigid":
        grip = RigidGrip()
    elif grip_kind == "paper":
        grip = SpringDamperGrip(kp=3000.0, kc=3000.0)  # eq. 24
    else:  # different gains per component, so a swapped component shows
        grip = SpringDamperGrip(kp=[3000.0, 1500.0, 4.0e6], kc=[3000.0, 700.0, 2.0e6])
    anchor = None if anchor_offset is None else q0[:NX] + np.asarray(anchor_offset)
    kw = dict(q0=q0, v0=np.zeros(chain.nv), trajectory=traj, controller=law, servo=ComputedTorqueServo(), grip=grip,
              axis=axis, tangent_angle=tangent, duration=PHASE, settings=SimSettings(dt=DT, gravity=gravity),
              anchor=anchor)
    if engine == "planar":
        res = simulate_phase(chain, **kw)
    else:
        phase = planar_phase(PlanarModels(robot), chain, **kw)
        if engine == "fast":  # sim.simulate falls back quietly: make sure the compiled loop runs
            assert compiled.supports(phase)
        general, used = sim.simulate(phase, engine)
        assert used == engine
        res = planar_result(general, chain, traj, q0=q0, v0=kw["v0"])
    assert res.outcome == Outcome.COMPLETED, res.reason
    assert len(res.series) == round(PHASE / DT) + 1
    return robot, grip, (q0[:NX] if anchor is None else anchor), res


def replay(m, Q, V, tau):
    """MuJoCo's ``mj_step`` from every logged state ``k`` with ``ctrl = tau[k]``: the states at ``k + 1``."""
    d = mujoco.MjData(m)
    N = len(Q) - 1
    q_next, v_next = np.empty((N, m.nq)), np.empty((N, m.nv))
    for k in range(N):
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:], d.ctrl[:] = Q[k], V[k], tau[k]
        mujoco.mj_step(m, d)
        q_next[k], v_next[k] = d.qpos, d.qvel
    return q_next, v_next


def step_errors(Q, V, q_next, v_next, groups):
    """Per group of coordinates, ``max |MuJoCo - logged|`` at ``k + 1`` over the allowed error.

    The allowed error is ``STEP_RTOL`` times the largest increment of the group
    over one logged step (``|q[k+1] - q[k]|``, ``|v[k+1] - v[k]|``) plus 4 ulp of
    the group's largest value (rounding the state itself). A ratio <= 1 passes.
    """
    out = {}
    for label, X, X_next in (("q", Q, q_next), ("v", V, v_next)):
        for group, cols in groups.items():
            inc = X[1:, cols] - X[:-1, cols]
            err = np.max(np.abs(X_next[:, cols] - X[1:, cols]))
            allowed = STEP_RTOL * np.max(np.abs(inc)) + 4 * EPS * np.max(np.abs(X[:, cols]))
            assert allowed > 0
            out[f"{label} {group}"] = err / allowed
    return out


SPRING_GROUPS = {"root xy": np.s_[:2], "root theta": np.s_[2:3], "joints": np.s_[NX:]}


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("root", ROOTS)
@pytest.mark.parametrize("name", ROBOTS)
def test_spring_damper_phase_replays_in_mujoco(name, root, engine):
    """Every logged RK4 step of a spring-damper phase (eq. 24, kp = kc = 3000) against one MuJoCo RK4 step.

    0.5 s of the swing on ``engine`` (500 steps): MuJoCo's model has the grip as
    joint stiffness / springref / damping on the root, evaluated at every RK4
    stage; set to the logged ``q[k], v[k]`` with ``ctrl = tau[k]`` (held over
    the step, as the engines hold it), ``mj_step`` lands on the logged ``q[k+1],
    v[k+1]`` to 1e-10 of the step's own increment (per group: root x/y, root
    angle, joints; measured ~1e-13, i.e. rounding). The check has teeth: the
    same replay without the spring's stiffness, or without its damping, misses
    by more than 100 times the tolerance.
    """
    robot, grip, anchor, res = logged_phase(name, root, engine, "paper")
    s = res.series
    m = mj_model(robot, root, kp=grip.kp, kc=grip.kc, anchor=anchor)
    ratios = step_errors(s.q, s.v, *replay(m, s.q, s.v, s.tau), SPRING_GROUPS)
    assert max(ratios.values()) <= 1.0, ratios
    for what, kw in (("no stiffness", dict(kp=0.0, kc=grip.kc)), ("no damping", dict(kp=grip.kp, kc=0.0))):
        wrong = step_errors(s.q, s.v, *replay(mj_model(robot, root, anchor=anchor, **kw), s.q, s.v, s.tau),
                            SPRING_GROUPS)
        assert max(wrong.values()) > 100.0, (what, wrong)


@pytest.mark.parametrize("engine", ENGINES)
def test_displaced_anisotropic_spring_phase_replays_in_mujoco(engine):
    """A spring-damper with different gains per component, released 1-2 mm / 10 mrad from its anchor, in MuJoCo.

    planar-6dof rooted at b, kp = (3000, 1500, 4e6), kc = (3000, 700, 2e6),
    anchor = q0[:3] + (1, -2 mm, 10 mrad): the spring's force is large (N, kN m)
    and differs per component, so a component swapped or a sign or anchor wrong
    in either the package or the MJCF mapping shows. Each logged step equals one
    MuJoCo RK4 step to 1e-10 of its increment (as in the test above).
    """
    robot, grip, anchor, res = logged_phase("planar-6dof", "b", engine, "anisotropic", (1e-3, -2e-3, 1e-2))
    s = res.series
    assert np.max(np.abs(s.reaction_spring[0])) > 1.0  # the spring is loaded from the start
    m = mj_model(robot, "b", kp=grip.kp, kc=grip.kc, anchor=anchor)
    ratios = step_errors(s.q, s.v, *replay(m, s.q, s.v, s.tau), SPRING_GROUPS)
    assert max(ratios.values()) <= 1.0, ratios
    swapped = mj_model(robot, "b", kp=grip.kp[[1, 0, 2]], kc=grip.kc[[1, 0, 2]], anchor=anchor)
    wrong = step_errors(s.q, s.v, *replay(swapped, s.q, s.v, s.tau), SPRING_GROUPS)
    assert max(wrong.values()) > 100.0, wrong


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("root", ROOTS)
@pytest.mark.parametrize("name", ROBOTS)
def test_rigid_grip_phase_replays_in_mujoco(name, root, engine):
    """Every logged RK4 step of a rigid-grip phase against MuJoCo with the supporting gripper welded in place.

    The MuJoCo model has no root joints: body 0 is fixed at the logged grip pose
    ``q[0, :3]`` and only the arm joints move (the package's ``fix_root`` model,
    built independently). The logged root stays at that pose with zero velocity;
    ``mj_step`` from the logged ``phi[k], phid[k]`` with ``ctrl = tau[k]`` lands
    on ``phi[k+1], phid[k+1]`` to 1e-10 of the step's increment (measured ~1e-13).
    """
    robot, _, anchor, res = logged_phase(name, root, engine, "rigid")
    s = res.series
    np.testing.assert_array_equal(s.q[:, :NX], np.broadcast_to(anchor, (len(s), NX)))
    np.testing.assert_array_equal(s.v[:, :NX], 0.0)
    m = mj_model(robot, root, fixed_pose=anchor)
    assert m.nq == m.nv == robot.n_joints
    Q, V = s.q[:, NX:], s.v[:, NX:]
    ratios = step_errors(Q, V, *replay(m, Q, V, s.tau), {"joints": np.s_[:]})
    assert max(ratios.values()) <= 1.0, ratios


# The lab's gravity in the plane of motion, along the floor (-x): a planar robot on a vertical wall. Along the
# reactionless axis (the floor's normal here) the weight could not be nulled: the law would have to let the robot
# fall (docs/gravity.md).
LAB_IN_PLANE = (-9.81, 0.0, 0.0)


@pytest.mark.parametrize("engine", ["reference", pytest.param("fast", marks=needs_engine)])
@pytest.mark.parametrize("grip_kind", ["rigid", "paper"])
@pytest.mark.parametrize("root", ROOTS)
def test_phases_under_gravity_replay_in_mujoco(root, grip_kind, engine):
    """The lab's gravity (9.81 m/s^2 in the plane, along the wall) on the general core's two loops, against
    MuJoCo's own gravity.

    The package weighs the real masses only (the virtual gripping inertia has none:
    ``rooted.gravity_twin``); the MJCF gives the gripping body MuJoCo's ``gravcomp = 1 - m / m_grip``, so that its
    1000 kg weigh its real mass. Each logged RK4 step lands on MuJoCo's to the tolerance of the zero-gravity
    replays. Teeth: the same replay in zero gravity, or with the whole virtual mass weighing, misses by more
    than 100 times the tolerance. The weight shows in the log: the grip carries it.
    """
    robot, grip, anchor, res = logged_phase("planar-6dof", root, engine, grip_kind, None, LAB_IN_PLANE)
    s = res.series
    if grip_kind == "rigid":
        kw, Q, V, groups = dict(fixed_pose=anchor), s.q[:, NX:], s.v[:, NX:], {"joints": np.s_[:]}
    else:
        kw, Q, V, groups = dict(kp=grip.kp, kc=grip.kc, anchor=anchor), s.q, s.v, SPRING_GROUPS
    m = mj_model(robot, root, gravity=LAB_IN_PLANE, **kw)
    ratios = step_errors(Q, V, *replay(m, Q, V, s.tau), groups)
    assert max(ratios.values()) <= 1.0, ratios
    wrong = [mj_model(robot, root, **kw)]  # no gravity
    if grip_kind != "rigid":  # the virtual 1000 kg weighing in full
        xml = mjcf(robot, root, gravity=LAB_IN_PLANE, **kw)
        assert xml.count(' gravcomp="') == 1
        wrong.append(mujoco.MjModel.from_xml_string(re.sub(r' gravcomp="[^"]*"', ' gravcomp="0"', xml)))
    for w in wrong:
        assert max(step_errors(Q, V, *replay(w, Q, V, s.tau), groups).values()) > 100.0
    # the grip carries the robot's weight (the rigid reaction at rest, at the first sample: 4.2 kg x 9.81)
    weight = sum(b.mass for b in robot.chain(root)) * 9.81
    assert weight == pytest.approx(robot.total_mass * 9.81)
    if grip_kind == "rigid":
        np.testing.assert_allclose(np.linalg.norm(s.reaction_rigid[0][:2]), weight, rtol=1e-2)  # (t, n) of the grip
