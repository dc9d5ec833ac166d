"""Tests of the general core's robot model (:mod:`reactionless.model`): trees, URDF, rooted dynamics.

What is checked, and against what independent of the code under test:

* **the planar core**: the planar presets as trees, rooted at either gripper,
  give the planar core's ``H``, ``c``, ``J_m`` and tip position
  (:mod:`reactionless.dynamics`, a separate model builder) to 1e-12; written as
  URDF and read back through Pinocchio's parser, to 1e-9; with a spatial root,
  the planar rows are the planar ones and the out-of-plane coupling is zero;
* **another formulation**: the floating-base model of the same tree gives the
  same joint accelerations and kinetic energy as the tree rooted at any gripper,
  for the same physical state (spatial presets, every gripper);
* **the kinetic energy by hand**: ``v^T H v / 2`` equals the sum over bodies of
  ``m |v_c|^2 / 2 + w^T I w / 2`` with the centre-of-mass velocities and angular
  velocities from central finite differences of the bodies' poses;
* **finite differences**: each grip frame's Jacobian (linear and angular rows);
* **conservation**: with no external force the centroidal momentum's time
  derivative is zero (to rounding) for random torques, and over 0.2 s of RK4 it
  stays constant to 1e-9 of its scale;
* the quadruped's forward dynamics (ABA) solves ``H a = tau - c`` and matches
  the floating-base model carrying the same virtual gripping inertia;
* validation: every bad sidecar or URDF is one ``RobotFileError`` naming the field.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from reactionless import dynamics as dyn
from reactionless.checks import check_inertia, wrap_angle
from reactionless.errors import RobotFileError
from reactionless.model import rooted as R
from reactionless.model.tree import RobotTree, TreeBody, TreeGripper, TreeJoint, rot_z, tree_from_planar
from reactionless.model.urdf import load_sidecar, tree_from_urdf, tree_to_urdf
from reactionless.robot import preset

PRESETS = Path(__file__).resolve().parents[1] / "src" / "reactionless" / "presets"
SPATIAL = ("spatial-dual-arm", "quadruped-hubrobo")
_TREES: dict = {}


def spatial_tree(name: str) -> RobotTree:
    if name not in _TREES:
        import reactionless

        _TREES[name] = load_sidecar(Path(reactionless.__file__).parent / "presets" / f"{name}.toml")
    return _TREES[name]


def random_state(rng, rm: R.RootedModel, *, scale: float = 1.0):
    q = np.concatenate([rng.uniform(-0.2, 0.2, rm.nx), rng.uniform(-1.0, 1.0, rm.n)])
    v = scale * rng.uniform(-1.0, 1.0, rm.nv)
    return q, v


def planar_to_general(q, root: str, n: int):
    """Planar-core coordinates -> general-core ones (the root angle of the grip frame, x out of the gripper)."""
    g = np.array(q, dtype=float)
    g[2] = q[2] + np.pi
    if root == "b":
        g[3:] = -np.asarray(q[3:])[::-1]
    return g


def joint_map(root: str, n: int) -> np.ndarray:
    """``phi_planar_core = M phi_general`` (the planar core reverses and negates the joints rooted at b)."""
    return np.eye(n) if root == "a" else -np.eye(n)[::-1]


# ---------------------------------------------------------------------------- the planar core
@pytest.mark.parametrize("name", ["air-floating", "planar-6dof"])
@pytest.mark.parametrize("root", ["a", "b"])
@pytest.mark.parametrize("gripping", [True, False])
def test_planar_tree_equals_planar_core(rng, name, root, gripping):
    """The planar robot as a tree gives the planar core's partitioned dynamics and tip kinematics."""
    robot = preset(name)
    n = robot.n_joints
    chain = dyn.build_chain(robot, root=root, gripping=gripping)
    rm = R.build_rooted(tree_from_planar(robot), root, gripping=gripping)
    assert rm.nx == 3 and rm.planar
    d0, d1 = chain.create_data(), rm.create_data()
    M = joint_map(root, n)
    tip = "b" if root == "a" else "a"
    for _ in range(5):
        q = np.concatenate([rng.uniform(-0.5, 0.5, 3), rng.uniform(-np.pi, np.pi, n)])
        v = rng.uniform(-1, 1, 3 + n)
        ref = dyn.compute_terms(chain, d0, q, v)
        got = R.compute_terms(rm, d1, planar_to_general(q, root, n), _velocity_to_general(v, root), tip)
        np.testing.assert_allclose(got.H_s, ref.H_s, rtol=1e-12, atol=1e-12 * np.abs(ref.H_s).max())
        np.testing.assert_allclose(got.H_sm, ref.H_sm @ M, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(got.H_m, M.T @ ref.H_m @ M, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(got.c_s, ref.c_s, rtol=1e-12, atol=1e-12 * (1 + np.abs(ref.c_s).max()))
        np.testing.assert_allclose(got.c_m, M.T @ ref.c_m, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(got.J_m, ref.J_m @ M, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(got.tip.translation[:2], ref.x_h[:2], atol=1e-14)
        gamma = math.atan2(got.tip.rotation[1, 0], got.tip.rotation[0, 0])
        assert abs(wrap_angle(gamma - ref.x_h[2])) < 1e-12  # the tip's x axis points out of the gripper


def _velocity_to_general(v, root: str):
    g = np.array(v, dtype=float)
    if root == "b":
        g[3:] = -np.asarray(v[3:])[::-1]
    return g


@pytest.mark.parametrize("root", ["a", "b"])
def test_planar_robot_written_as_urdf_gives_the_planar_core(rng, tmp_path, root):
    """planar-6dof -> URDF text -> Pinocchio's parser -> rooted model: the planar core's terms to 1e-9."""
    robot = preset("planar-6dof")
    n = robot.n_joints
    path = tmp_path / "planar.urdf"
    path.write_text(tree_to_urdf(tree_from_planar(robot)))
    tree = tree_from_urdf(path, {"a": "a_grip", "b": "b_grip"}, approach="x", planar=True)
    chain = dyn.build_chain(robot, root=root)
    rm = R.build_rooted(tree, root)
    M = joint_map(root, n)
    q = np.concatenate([rng.uniform(-0.5, 0.5, 3), np.radians([-15, -105, 30, 30, -105, -15])])
    v = rng.uniform(-1, 1, 3 + n)
    ref = dyn.compute_terms(chain, chain.create_data(), q, v)
    got = R.compute_terms(rm, rm.create_data(), planar_to_general(q, root, n), _velocity_to_general(v, root),
                          "b" if root == "a" else "a")
    np.testing.assert_allclose(got.H_s, ref.H_s, rtol=1e-9)
    np.testing.assert_allclose(got.H_sm, ref.H_sm @ M, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got.H_m, M.T @ ref.H_m @ M, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got.c_m, M.T @ ref.c_m, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got.c_s, ref.c_s, rtol=1e-9, atol=1e-9 * np.abs(ref.c_s).max())
    np.testing.assert_allclose(got.J_m, ref.J_m @ M, rtol=1e-9, atol=1e-12)


def test_spatial_root_on_a_planar_robot_keeps_the_planar_rows(rng):
    """Rooted with 6 coordinates, the planar robot's in-plane rows are the planar root's; nothing couples out of plane."""
    tree = tree_from_planar(preset("planar-6dof"))
    planar, spatial = R.build_rooted(tree, "a"), R.build_rooted(tree, "a", planar=False)
    assert spatial.nx == 6
    q, v = random_state(rng, planar)
    qs, vs = np.zeros(spatial.nv), np.zeros(spatial.nv)
    qs[[0, 1, 3]], qs[6:] = q[:3], q[3:]  # x, y, yaw
    vs[[0, 1, 3]], vs[6:] = v[:3], v[3:]
    p = R.compute_terms(planar, planar.create_data(), q, v, "b")
    s = R.compute_terms(spatial, spatial.create_data(), qs, vs, "b")
    rows = [0, 1, 3]
    np.testing.assert_allclose(s.H_s[np.ix_(rows, rows)], p.H_s, rtol=1e-12)
    np.testing.assert_allclose(s.H_sm[rows], p.H_sm, atol=1e-14)
    np.testing.assert_allclose(s.H_m, p.H_m, atol=1e-14)
    np.testing.assert_allclose(s.c_m, p.c_m, atol=1e-13)
    np.testing.assert_allclose(s.J_m[R.PLANAR_ROWS], p.J_m, atol=1e-14)
    assert np.abs(s.H_sm[[2, 4, 5]]).max() < 1e-15  # z force, pitch and roll moments: no coupling
    assert np.abs(s.J_m[[2, 3, 4]]).max() < 1e-15


def test_planar_root_refuses_a_spatial_robot():
    with pytest.raises(ValueError, match="planar"):
        R.build_rooted(spatial_tree("spatial-dual-arm"), "a", planar=True)


# ---------------------------------------------------------------------------- another formulation
def _floating_state(rm: R.RootedModel, data, fm: R.FloatingModel, q, v):
    """The floating-base model's q, v for the physical state (q, v) of the rooted model."""
    pin.forwardKinematics(rm.model, data, rm.to_pinocchio(q), rm.to_pinocchio(v))
    pin.updateFramePlacements(rm.model, data)
    frame = rm.body_frames[0]
    twist = pin.getFrameVelocity(rm.model, data, frame, pin.ReferenceFrame.LOCAL).vector
    return fm.configuration(data.oMf[frame], q[rm.nx:]), fm.velocity(twist, v[rm.nx:])


@pytest.mark.parametrize("name", SPATIAL)
def test_rooted_equals_floating_base(rng, name):
    """Rooted at any gripper or floating at the base: same joint accelerations and kinetic energy."""
    tree = spatial_tree(name)
    fm = R.build_floating(tree)
    fd = fm.create_data()
    for root in tree.gripper_names:
        rm = R.build_rooted(tree, root, gripping=False)
        data = rm.create_data()
        q, v = random_state(rng, rm)
        tau = rng.uniform(-0.05, 0.05, rm.n)
        a = R.forward_dynamics(rm, data, q, v, tau)
        qf, vf = _floating_state(rm, data, fm, q, v)
        af = pin.aba(fm.model, fd, qf, vf, np.concatenate([np.zeros(6), tau[fm.order]]))
        scale = np.abs(a[rm.nx:]).max()
        np.testing.assert_allclose(fm.joints_from_pinocchio(af), a[rm.nx:], atol=1e-10 * scale)
        assert R.kinetic_energy(rm, data, q, v) == pytest.approx(pin.computeKineticEnergy(fm.model, fd, qf, vf),
                                                                 rel=1e-12)


@pytest.mark.parametrize("name", SPATIAL)
def test_rooted_models_at_two_grippers_agree(rng, name):
    """The same physical state seen from two supporting grippers: same joint accelerations."""
    tree = spatial_tree(name)
    a_model = R.build_rooted(tree, tree.gripper_names[0], gripping=False)
    b_model = R.build_rooted(tree, tree.gripper_names[1], gripping=False)
    da, db = a_model.create_data(), b_model.create_data()
    q, v = random_state(rng, a_model)
    tau = rng.uniform(-0.05, 0.05, a_model.n)
    acc_a = R.forward_dynamics(a_model, da, q, v, tau)
    # b's grip frame pose and velocity in a's model give b's root coordinates (origin: that pose, so x_s = 0).
    pin.forwardKinematics(a_model.model, da, a_model.to_pinocchio(q), a_model.to_pinocchio(v))
    pin.updateFramePlacements(a_model.model, da)
    fb = a_model.grip_frames[tree.gripper_names[1]]
    pose = pin.SE3(da.oMf[fb])
    twist = pin.getFrameVelocity(a_model.model, da, fb, pin.ReferenceFrame.LOCAL).vector
    b_model = R.build_rooted(tree, tree.gripper_names[1], gripping=False, origin=pose)
    db = b_model.create_data()
    # At zero angles the root's rates are (v_local, w about z, y, x of the local frame).
    vb = np.concatenate([twist[:3], twist[[5, 4, 3]], v[6:]])
    acc_b = R.forward_dynamics(b_model, db, np.concatenate([np.zeros(6), q[6:]]), vb, tau)
    np.testing.assert_allclose(acc_b[6:], acc_a[6:], atol=1e-10 * np.abs(acc_a[6:]).max())


# ---------------------------------------------------------------------------- by hand and by differences
def _body_poses(rm, data, q):
    pin.framesForwardKinematics(rm.model, data, rm.to_pinocchio(q))
    return {b: pin.SE3(data.oMf[f]) for b, f in rm.body_frames.items()}


@pytest.mark.parametrize("name", SPATIAL)
def test_mass_matrix_against_kinetic_energy_by_hand(rng, name):
    """``v^T H v / 2`` = sum of body kinetic energies from finite differences of the body poses."""
    tree = spatial_tree(name)
    rm = R.build_rooted(tree, tree.gripper_names[0], gripping=True)
    data = rm.create_data()
    q, v = random_state(rng, rm)
    h = 1e-6
    plus, minus = _body_poses(rm, data, q + h * v), _body_poses(rm, data, q - h * v)
    now = _body_poses(rm, data, q)
    energy = 0.0
    for b, pose in now.items():
        body = tree.bodies[b]
        virtual = b == tree.gripper(rm.root).body
        mass = tree.grip_mass if virtual else body.mass
        inertia = tree.grip_inertia if virtual else body.inertia
        c_dot = (plus[b].act(body.com) - minus[b].act(body.com)) / (2 * h)
        w = pin.log3(plus[b].rotation @ minus[b].rotation.T) / (2 * h)  # world angular velocity
        I_world = pose.rotation @ inertia @ pose.rotation.T
        energy += 0.5 * mass * c_dot @ c_dot + 0.5 * w @ I_world @ w
    terms = R.compute_terms(rm, data, q, v, tree.gripper_names[1])
    assert 0.5 * v @ terms.H @ v == pytest.approx(energy, rel=1e-7)


@pytest.mark.parametrize("name", SPATIAL)
def test_grip_jacobians_against_finite_differences(rng, name):
    tree = spatial_tree(name)
    rm = R.build_rooted(tree, tree.gripper_names[-1])
    data = rm.create_data()
    q, _ = random_state(rng, rm)
    h = 1e-6
    for g in tree.gripper_names:
        J = R.frame_jacobian(rm, data, q, g, full=True)
        fd = np.empty_like(J)
        for k in range(rm.nv):
            dq = np.zeros(rm.nv)
            dq[k] = h
            p, m = R.frame_pose(rm, data, q + dq, g), R.frame_pose(rm, data, q - dq, g)
            fd[:3, k] = (p.translation - m.translation) / (2 * h)
            fd[3:, k] = pin.log3(p.rotation @ m.rotation.T) / (2 * h)
        np.testing.assert_allclose(J, fd, atol=1e-8)
        np.testing.assert_allclose(R.frame_jacobian(rm, data, q, g), J[:, rm.nx:])


# ---------------------------------------------------------------------------- conservation
@pytest.mark.parametrize("name", SPATIAL)
def test_momentum_rate_is_zero_without_external_force(rng, name):
    """dh/dt of the centroidal momentum, at ABA's accelerations with random torques, is zero."""
    tree = spatial_tree(name)
    rm = R.build_rooted(tree, tree.gripper_names[0], gripping=False)
    data = rm.create_data()
    for _ in range(3):
        q, v = random_state(rng, rm)
        tau = rng.uniform(-0.1, 0.1, rm.n)
        a = R.forward_dynamics(rm, data, q, v, tau)
        dh = pin.computeCentroidalMomentumTimeVariation(rm.model, data, rm.to_pinocchio(q), rm.to_pinocchio(v),
                                                        rm.to_pinocchio(a))
        scale = tree.total_mass * np.abs(a).max() * 0.3
        assert np.abs(dh.vector).max() < 1e-11 * scale


def _rk4(rm, data, q, v, tau, dt):
    def f(q, v):
        return v, R.forward_dynamics(rm, data, q, v, tau)

    k1 = f(q, v)
    k2 = f(q + 0.5 * dt * k1[0], v + 0.5 * dt * k1[1])
    k3 = f(q + 0.5 * dt * k2[0], v + 0.5 * dt * k2[1])
    k4 = f(q + dt * k3[0], v + dt * k3[1])
    return (q + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
            v + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]))


def test_free_floating_quadruped_conserves_momentum(rng):
    """0.2 s of RK4 (dt = 1 ms) with joint torques and no external force: momentum constant to 1e-9."""
    tree = spatial_tree("quadruped-hubrobo")
    rm = R.build_rooted(tree, "a", gripping=False)
    data = rm.create_data()
    q, v = random_state(rng, rm, scale=0.5)
    tau = rng.uniform(-5e-4, 5e-4, rm.n)
    h0 = R.centroidal_momentum(rm, data, q, v)
    for _ in range(200):
        q, v = _rk4(rm, data, q, v, tau, 1e-3)
    h1 = R.centroidal_momentum(rm, data, q, v)
    assert np.abs(v).max() > 0.5  # it did move
    scale = max(np.abs(h0).max(), 1e-3)
    assert np.abs(h1 - h0).max() < 1e-9 * scale


# ---------------------------------------------------------------------------- the quadruped
def test_quadruped_forward_dynamics(rng):
    """Rooted at leg 1 holding: ABA solves H a = tau - c, and agrees with a floating base carrying the same grip."""
    tree = spatial_tree("quadruped-hubrobo")
    assert tree.n_joints == 12 and tree.gripper_names == ("a", "b", "c", "d")
    assert tree.holding_force == 9.0
    rm = R.build_rooted(tree, "a", gripping=True)
    data = rm.create_data()
    q, v = random_state(rng, rm, scale=0.5)
    v[:6] *= 1e-4  # a held gripper hardly moves (1e9 kg m^2 turning at 0.5 rad/s is no state to be in)
    tau = rng.uniform(-0.05, 0.05, rm.n)
    a = R.forward_dynamics(rm, data, q, v, tau)
    terms = R.compute_terms(rm, data, q, v, "b")
    rhs = np.concatenate([np.zeros(6), tau]) - np.concatenate([terms.c_s, terms.c_m])
    row_scale = np.abs(terms.H) @ np.abs(a) + np.abs(rhs)  # the size of what cancels in each row
    assert np.all(np.abs(terms.H @ a - rhs) <= 1e-10 * row_scale)
    # The held gripper barely moves: its acceleration is of order (coupling) / 1000 kg.
    assert np.abs(a[:3]).max() < 1e-2 * np.abs(a[6:]).max()
    fm = R.build_floating(tree, virtual="a")
    fd = fm.create_data()
    qf, vf = _floating_state(rm, data, fm, q, v)
    af = pin.aba(fm.model, fd, qf, vf, np.concatenate([np.zeros(6), tau[fm.order]]))
    # The floating base carries the 1e9 kg m^2 gripper at the end of a leg: its articulated inertias
    # mix 1e9 with 1e-5 and keep only about 6 digits (measured: 1e-6 relative), which is why the
    # core roots the tree at the gripper instead (reactionless.model.rooted's docstring).
    np.testing.assert_allclose(fm.joints_from_pinocchio(af), a[6:], atol=1e-5 * np.abs(a[6:]).max())


@pytest.mark.parametrize("name", SPATIAL)
def test_mass_matrix_crba_equals_rnea_columns(rng, name):
    """CRBA's H (rooted at each gripper) equals RNEA's response to unit accelerations, column by column."""
    tree = spatial_tree(name)
    for root in tree.gripper_names:
        rm = R.build_rooted(tree, root, gripping=False)
        data = rm.create_data()
        q, _ = random_state(rng, rm)
        H = R.compute_terms(rm, data, q, np.zeros(rm.nv), tree.gripper_names[0]).H
        qp = rm.to_pinocchio(q)
        columns = np.column_stack([
            rm.from_pinocchio(pin.rnea(rm.model, data, qp, np.zeros(rm.nv), rm.to_pinocchio(e)))
            for e in np.eye(rm.nv)
        ])
        np.testing.assert_allclose(H, columns, atol=1e-12 * np.abs(H).max())


def test_quadruped_figures_from_climblab():
    """Masses and limits as published (ClimbLab ini_HubRobo_v3_2_grip_to_palm_LP.m)."""
    tree = spatial_tree("quadruped-hubrobo")
    base = 0.4417225774
    leg = 0.205573522155681 + 0.0273056120035877 + 0.111252512707499 + 0.10891073026
    assert tree.total_mass == pytest.approx(base + 4 * leg, rel=1e-9)
    lims = np.degrees(tree.joint_limits())
    np.testing.assert_allclose(lims[:3], [[-60, 60], [-60, 90], [-160, 0]], atol=1e-9)
    assert len(tree.limb_joints("c")) == 3


# ---------------------------------------------------------------------------- maps and round trips
def test_coordinate_maps_are_inverse_signed_permutations(rng):
    tree = tree_from_planar(preset("planar-6dof"))
    rm = R.build_rooted(tree, "b")
    x = rng.normal(size=rm.nv)
    np.testing.assert_array_equal(rm.from_pinocchio(rm.to_pinocchio(x)), x)
    T = rm.transform()
    np.testing.assert_array_equal(T @ T.T, np.eye(rm.nv))
    np.testing.assert_array_equal(T @ x, rm.to_pinocchio(x))
    assert list(rm.order) == [5, 4, 3, 2, 1, 0] and list(rm.sign) == [-1] * 6


@pytest.mark.parametrize("name", SPATIAL)
def test_urdf_round_trip(tmp_path, name):
    """tree -> URDF -> tree keeps every body, joint and grip frame."""
    tree = spatial_tree(name)
    path = tmp_path / "robot.urdf"
    path.write_text(tree_to_urdf(tree))
    back = tree_from_urdf(path, {g: f"{g}_grip" for g in tree.gripper_names})
    assert back.joint_names == tree.joint_names
    for b0, b1 in zip(tree.bodies, back.bodies):
        assert (b0.name, b0.mass) == (b1.name, b1.mass)
        np.testing.assert_allclose(b1.com, b0.com, atol=1e-15)
        np.testing.assert_allclose(b1.inertia, b0.inertia, atol=1e-18)
    for j0, j1 in zip(tree.joints, back.joints):
        assert (j0.parent, j0.child, j0.limits) == (j1.parent, j1.child, j1.limits)
        np.testing.assert_allclose(j1.rotation, j0.rotation, atol=1e-14)
        np.testing.assert_allclose(j1.translation, j0.translation, atol=1e-15)
        np.testing.assert_allclose(j1.axis, j0.axis, atol=1e-15)
    for g0, g1 in zip(tree.grippers, back.grippers):
        assert g0.body == g1.body
        np.testing.assert_allclose(g1.translation, g0.translation, atol=1e-15)


def test_presets_are_inside_their_joint_limits():
    for name in SPATIAL:
        tree = spatial_tree(name)
        lim = tree.joint_limits()
        assert np.all(lim[:, 0] <= tree.initial_joints) and np.all(tree.initial_joints <= lim[:, 1])


# ---------------------------------------------------------------------------- validation
URDF_OK = """<robot name="r">
  <link name="base"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l1"><inertial><mass value="0.2"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><mass value="0.2"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="tip1"/><link name="tip2"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0.1 0 0"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="base"/><child link="l2"/><origin xyz="-0.1 0 0"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="t1" type="fixed"><parent link="l1"/><child link="tip1"/><origin xyz="0.1 0 0"/></joint>
  <joint name="t2" type="fixed"><parent link="l2"/><child link="tip2"/><origin xyz="-0.1 0 0"/></joint>
</robot>
"""
SIDECAR_OK = 'name = "r"\nurdf = "r.urdf"\n[grippers]\na = "tip1"\nb = "tip2"\n'


def write_robot(tmp_path, urdf=URDF_OK, sidecar=SIDECAR_OK):
    (tmp_path / "r.urdf").write_text(urdf)
    (tmp_path / "r.toml").write_text(sidecar)
    return tmp_path / "r.toml"


def test_a_small_sidecar_loads(tmp_path):
    tree = load_sidecar(write_robot(tmp_path))
    assert tree.name == "r" and tree.joint_names == ("j1", "j2") and tree.gripper_names == ("a", "b")
    assert tree.total_mass == pytest.approx(1.4)
    assert tree.joint_limits().tolist() == [[-1.0, 1.0], [-1.0, 1.0]]


@pytest.mark.parametrize("urdf_edit, sidecar_edit, message", [
    (None, ('"tip2"', '"tip3"'), r"grippers\.b: no link or frame 'tip3'"),
    (None, ('"tip2"', '"base"'), r"grippers\.b: .*'base' is not a leaf"),
    (('<mass value="0.2"/>', '<mass value="0"/>'), None, r"link 'l1' mass: must be > 0"),
    (('ixx="0.001" iyy="0.001" izz="0.001"', 'ixx="0.001" iyy="0.001" izz="-0.001"'), None,
     r"link 'l1' inertia: .*positive definite"),
    (('ixx="0.001" iyy="0.001" izz="0.001"', 'ixx="0.001" iyy="0.001" izz="0.003"'), None,
     r"link 'l1' inertia: .*triangle inequality"),
    (('type="revolute"><parent link="base"/><child link="l1"/>', 'type="floating"><parent link="base"/><child link="l1"/>'),
     None, r"joint 'j1': joint type 'floating' is not supported"),
    (('<child link="tip2"/>', '<child link="l1"/>'), None, r"closed loops are not supported"),
    (("</robot>", "<robot>"), None, r"not a well-formed URDF"),
    (('<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>\n  <joint name="j2"',
      '</joint>\n  <joint name="j2"'), None, r"joint 'j1': a revolute joint needs <limit"),
    (None, ('name = "r"', 'name = "r"\ncolour = "red"'), r"unknown key\(s\) 'colour'"),
    (None, ('urdf = "r.urdf"', 'urdf = "missing.urdf"'), r"URDF file not found"),
    (None, ('[grippers]', '[grip]\ninertia = [[1, 0, 0], [0, 1, 0], [0, 0, 3]]\n[grippers]'),
     r"grip\.inertia: .*triangle inequality"),
    (None, ('[grippers]', '[joints]\ninitial_deg = { j9 = 3.0 }\n[grippers]'), r"joints\.initial: no joint 'j9'"),
])
def test_bad_robot_files_name_the_field(tmp_path, urdf_edit, sidecar_edit, message):
    urdf, sidecar = URDF_OK, SIDECAR_OK
    if urdf_edit:
        assert urdf_edit[0] in urdf
        urdf = urdf.replace(urdf_edit[0], urdf_edit[1], 1)
    if sidecar_edit:
        assert sidecar_edit[0] in sidecar
        sidecar = sidecar.replace(sidecar_edit[0], sidecar_edit[1], 1)
    with pytest.raises(RobotFileError, match=message) as info:
        load_sidecar(write_robot(tmp_path, urdf, sidecar))
    assert "\n" not in str(info.value)


def test_tree_validation_names_the_problem():
    body = TreeBody("b0", 1.0, [0, 0, 0], 0.01)
    leaf1, leaf2 = TreeBody("b1", 1.0, [0, 0, 0], 0.01), TreeBody("b2", 1.0, [0, 0, 0], 0.01)
    j1 = TreeJoint("j1", "revolute", 0, 1, np.eye(3), [1, 0, 0], [0, 0, 1])
    j2 = TreeJoint("j2", "revolute", 0, 2, np.eye(3), [-1, 0, 0], [0, 0, 1])
    g = (TreeGripper("a", 1, np.eye(3), [0, 0, 0]), TreeGripper("b", 2, np.eye(3), [0, 0, 0]))
    tree = RobotTree("t", (body, leaf1, leaf2), (j1, j2), g, planar=True)
    assert tree.n_joints == 2
    with pytest.raises(RobotFileError, match="not connected"):
        RobotTree("t", (body, leaf1, leaf2), (j1,), g)
    with pytest.raises(RobotFileError, match="at least 2 grippers"):
        RobotTree("t", (body, leaf1, leaf2), (j1, j2), g[:1])
    with pytest.raises(RobotFileError, match="used twice"):
        RobotTree("t", (body, leaf1, leaf2), (j1, TreeJoint("j1", "revolute", 0, 2, np.eye(3), [0, 0, 0], [0, 0, 1])), g)
    with pytest.raises(RobotFileError, match="not supported"):
        TreeJoint("j", "spherical", 0, 1, np.eye(3), [0, 0, 0], [0, 0, 1])
    with pytest.raises(RobotFileError, match="axis must be non-zero"):
        TreeJoint("j", "revolute", 0, 1, np.eye(3), [0, 0, 0], [0, 0, 0])
    tilted = TreeJoint("j2", "revolute", 0, 2, np.eye(3), [-1, 0, 0], [0, 1, 0])
    with pytest.raises(RobotFileError, match="moves out of the plane"):
        RobotTree("t", (body, leaf1, leaf2), (j1, tilted), g, planar=True)


def test_check_inertia_accepts_real_bodies_and_refuses_the_rest():
    rod = 0.3 * np.diag([0.01 ** 2 / 2, (3 * 0.01 ** 2 + 0.08 ** 2) / 12, (3 * 0.01 ** 2 + 0.08 ** 2) / 12])
    np.testing.assert_array_equal(check_inertia(rod, "rod"), rod)
    np.testing.assert_array_equal(check_inertia(2.0, "s"), 2.0 * np.eye(3))
    thin_plate = np.diag([1.0, 2.0, 3.0])  # I1 + I2 = I3: the limit, allowed
    check_inertia(thin_plate, "plate")
    for bad, why in ([np.diag([1.0, 1.0, 2.5]), "triangle"], [np.diag([1.0, -1.0, 1.0]), "positive definite"],
                     [[[1, 0.5, 0], [0, 1, 0], [0, 0, 1]], "symmetric"], [0.0, "> 0"]):
        with pytest.raises(Exception, match=why):
            check_inertia(bad, "I")


def test_rot_z_is_exact_at_quarter_turns():
    np.testing.assert_array_equal(rot_z(math.pi), np.diag([-1.0, -1.0, 1.0]))
    np.testing.assert_array_equal(rot_z(-math.pi / 2), [[0, 1, 0], [-1, 0, 0], [0, 0, 1]])
    np.testing.assert_allclose(rot_z(0.3), pin.utils.rotate("z", 0.3), atol=1e-16)


# ---------------------------------------------------------------------------- command line
def test_cli_robot_describes_a_sidecar_and_lists_every_preset(tmp_path):
    import json

    from conftest import run_cli

    proc = run_cli("robot", str(write_robot(tmp_path)))
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["joints"][0] == {"name": "j1", "type": "revolute", "parent": "base", "child": "l1",
                                 "limits_deg": [pytest.approx(math.degrees(-1)), pytest.approx(math.degrees(1))]}
    assert info["grippers"] == {"a": "l1", "b": "l2"} and info["grip"]["inertia"] == 1e9
    listing = run_cli("robot", "--list")
    assert listing.returncode == 0
    kinds = {line.split()[0]: line.split()[1] for line in listing.stdout.splitlines()}
    assert kinds == {"air-floating": "planar", "planar-6dof": "planar", "quadruped-hubrobo": "spatial",
                     "spatial-dual-arm": "spatial"}


@pytest.mark.parametrize("urdf_edit, sidecar_edit, needle", [
    (None, ('"tip2"', '"no_such_link"'), "no link or frame 'no_such_link'"),
    (('ixx="0.001" iyy="0.001" izz="0.001"', 'ixx="0.001" iyy="0.001" izz="0.005"'), None, "link 'l1' inertia"),
    (('<joint name="j1"', '<joint name="j1" <broken'), None, "not a well-formed URDF"),
])
def test_cli_bad_sidecar_exits_2_with_one_line(tmp_path, urdf_edit, sidecar_edit, needle):
    from conftest import run_cli

    urdf, sidecar = URDF_OK, SIDECAR_OK
    if urdf_edit:
        assert urdf_edit[0] in urdf
        urdf = urdf.replace(*urdf_edit, 1)
    if sidecar_edit:
        sidecar = sidecar.replace(*sidecar_edit, 1)
    proc = run_cli("robot", str(write_robot(tmp_path, urdf, sidecar)))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in proc.stderr


def test_scenarios_refuse_a_spatial_robot_clearly():
    from reactionless.robot import preset as planar_preset

    with pytest.raises(RobotFileError, match="spatial robot"):
        planar_preset("spatial-dual-arm")
