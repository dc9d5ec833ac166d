"""Reactionless control in space, on the general core (:mod:`reactionless.sim.phase`, the 3-D parts of
:mod:`reactionless.control`).

Checked against:

* the planar reference loop (:func:`reactionless.simulation.simulate_phase`, a
  separate code path on a separate model builder): the general loop on the
  planar air-floating robot gives the same joint angles, torques, reactions and
  ``w`` (1e-12 over 2 s);
* definitions: in 3-D the projector is idempotent and symmetric and
  ``Hhat_sm R_RNS = 0``; ``S`` selects the surface components of the world
  wrench ``J_root^-T F`` (checked with a wrench built by hand); the pose error's
  rotation vector turns the tip onto the target (closed form about one axis);
* physics: on the spatial dual-arm robot the reaction along the three force
  components stays below 1e-4 of the run without reactionless control, and the
  rigid-grip reaction equals the upper rows of eq. 1 recomputed here with
  Pinocchio's RNEA on the free-floating model (an independent algorithm).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from reactionless.config import build_runtime
from reactionless.control import (AXES_3D, ComputedTorqueServo, ConfigError, NoReactionless, TaskPriorityRNS,
                                  axis_rows, pose_error, reaction_null_space, wrench_selection)
from reactionless.experiment import ExperimentConfig, run_experiment
from reactionless.model import load_tree
from reactionless.model import rooted as R
from reactionless.model.tree import tree_from_planar
from reactionless.plan.swing import plan_spatial_swing
from reactionless.sim.phase import PlanarSwing, SpatialPhase, planar_surface, simulate_spatial_phase
from reactionless.simulation import SimSettings

DOWN = pin.SE3(pin.utils.rotate("x", math.pi), np.zeros(3))  # grip frame z (out of the gripper) pointing down


def test_axis_names_in_space():
    np.testing.assert_array_equal(axis_rows("force", 6), np.eye(6)[:3])
    np.testing.assert_array_equal(axis_rows("t1,t2", 6), np.eye(6)[:2])
    np.testing.assert_array_equal(axis_rows("normal", 6), np.eye(6)[[2]])
    np.testing.assert_array_equal(axis_rows(["n", "mn"], 6), np.eye(6)[[2, 5]])
    np.testing.assert_array_equal(axis_rows("all", 6), np.eye(6))
    assert set(AXES_3D) >= {"t1", "t2", "n", "m1", "m2", "mn", "force", "moment", "tangential"}
    for bad, why in [("force,t1", "linearly dependent"), ("up", "unknown reactionless axis 'up'"),
                     ([[1, 0, 0]], "6 finite numbers")]:
        with pytest.raises(ConfigError, match=why):
            axis_rows(bad, 6)
    with pytest.raises(ConfigError, match="3 \\(planar\\) or 6"):
        axis_rows("normal", 4)


def test_wrench_selection_picks_surface_components_of_the_world_wrench(rng):
    tree = load_tree("spatial-dual-arm")
    rm = R.build_rooted(tree, "a", origin=DOWN)
    data = rm.create_data()
    q = np.concatenate([rng.uniform(-0.1, 0.1, 6), tree.initial_joints])
    J_root = R.frame_jacobian(rm, data, q, "a", full=True)[:, :6]
    surface = pin.utils.rotate("y", 0.3) @ pin.utils.rotate("z", -0.2)  # a tilted rock
    W = rng.normal(size=6)  # a world wrench at the grip point (force, moment)
    F = J_root.T @ W  # the generalised force it exerts on the root coordinates (virtual work)
    S = wrench_selection(axis_rows("all", 6), surface, J_root)
    np.testing.assert_allclose(S @ F, np.concatenate([surface.T @ W[:3], surface.T @ W[3:]]), atol=1e-12)


def test_pose_error_is_the_rotation_that_reaches_the_target():
    R_h = pin.utils.rotate("x", 0.4)
    R_d = pin.utils.rotate("z", 0.3) @ R_h
    e = pose_error([1.0, 2.0, 3.0], R_d, [0.5, 2.0, 2.0], R_h)
    np.testing.assert_allclose(e, [0.5, 0.0, 1.0, 0.0, 0.0, 0.3], atol=1e-15)


@pytest.mark.parametrize("axis", ["force", "normal", "t1,t2", "all"])
def test_projector_properties_in_3d(rng, axis):
    tree = load_tree("spatial-dual-arm")
    rm = R.build_rooted(tree, "a", origin=DOWN)
    data = rm.create_data()
    q = np.concatenate([np.zeros(6), tree.initial_joints + rng.uniform(-0.3, 0.3, tree.n_joints)])
    terms = R.compute_terms(rm, data, q, np.zeros(rm.nv), "b")
    J_root = R.frame_jacobian(rm, data, q, "a", full=True)[:, :6]
    Hhat = wrench_selection(axis_rows(axis, 6), np.eye(3), J_root) @ terms.H_sm
    P, _ = reaction_null_space(Hhat)
    np.testing.assert_allclose(P @ P, P, atol=1e-12)
    np.testing.assert_allclose(P, P.T, atol=1e-12)
    assert np.abs(Hhat @ P).max() < 1e-12 * np.abs(Hhat).max()
    assert np.linalg.matrix_rank(P, tol=1e-6) == tree.n_joints - Hhat.shape[0]  # eigenvalues 0 or 1


def test_general_loop_equals_the_planar_reference_loop():
    """The air-floating experiment (2 s) through the general core = through the planar core."""
    cfg = ExperimentConfig()
    cfg = cfg.replace(control_time=2.0, measure_time=2.0, simulation=dataclasses.replace(cfg.simulation,
                                                                                          engine="reference"))
    ref = run_experiment(cfg)
    rt = build_runtime(cfg)
    q0 = ref.series.q[0]
    phase = SpatialPhase(model=R.build_rooted(tree_from_planar(ref.robot), "a"), tip="b",
                         trajectory=PlanarSwing(ref.trajectory), controller=rt.controller, servo=rt.servo,
                         axis=cfg.control.axis, surface=planar_surface(math.radians(cfg.support_tangent_deg)),
                         x_s=np.r_[q0[:2], q0[2] + math.pi], phi0=q0[3:], phid0=np.zeros(4), duration=2.0,
                         settings=rt.settings)
    got = simulate_spatial_phase(phase)
    s = ref.series
    assert got.outcome == ref.outcome and len(got.series) == len(s) == 2001
    np.testing.assert_allclose(got.series.phi, s.q[:, 3:], atol=1e-12)
    np.testing.assert_allclose(got.series.tau, s.tau, atol=1e-12)
    np.testing.assert_allclose(got.series.reaction, s.reaction_rigid, atol=1e-12)
    np.testing.assert_allclose(got.series.reaction_axis, s.reaction_axis, atol=1e-14)
    np.testing.assert_allclose(got.series.w, s.w, atol=1e-12)


def _dual_arm_phase(controller, duration=2.5, axis="force"):
    tree = load_tree("spatial-dual-arm")
    rm = R.build_rooted(tree, "a", origin=DOWN)
    data = rm.create_data()
    q0 = np.concatenate([np.zeros(6), tree.initial_joints])
    start = R.frame_pose(rm, data, q0, "b")
    target = (start.translation + [0.02, 0.01, 0.0], pin.utils.rotate("z", 0.2) @ start.rotation)
    swing = plan_spatial_swing(start=(start.translation, start.rotation), target=target, start_normal=[0, 0, 1],
                               target_normal=[0, 0, 1], duration=duration)
    return SpatialPhase(model=rm, tip="b", trajectory=swing, controller=controller, servo=ComputedTorqueServo(),
                        axis=axis, surface=np.eye(3), x_s=np.zeros(6), phi0=tree.initial_joints,
                        phid0=np.zeros(tree.n_joints), duration=duration, settings=SimSettings()), target


def test_spatial_dual_arm_keeps_the_force_reaction_at_zero():
    rns, _ = _dual_arm_phase(TaskPriorityRNS(K=np.full(6, 2.0)))
    base, _ = _dual_arm_phase(NoReactionless(K=np.full(6, 2.0)))
    a, b = simulate_spatial_phase(rns), simulate_spatial_phase(base)
    assert a.outcome.value == b.outcome.value == "completed"
    peak_rns, peak_base = a.series.reaction_axis.max(), b.series.reaction_axis.max()
    assert peak_base > 1e-3  # the baseline does push the gripper
    assert peak_rns < 1e-4 * peak_base
    np.testing.assert_allclose(np.abs(a.series.reaction[:, :3]).max(), peak_rns, rtol=0.5)
    # the moments are not constrained by "force": they stay of the baseline's order
    assert np.abs(a.series.reaction[:, 3:]).max() > 1e-2 * np.abs(b.series.reaction[:, 3:]).max()


def test_rigid_grip_reaction_against_rnea_on_the_free_floating_model():
    """The logged world wrench = upper rows of eq. 1 from RNEA (gripper held: zero root velocity and acceleration)."""
    phase, _ = _dual_arm_phase(TaskPriorityRNS(K=np.full(6, 2.0)), duration=0.3)
    res = simulate_spatial_phase(phase)
    s = res.series
    rm = phase.model
    data = rm.create_data()
    k = 200
    # the joints' accelerations under the logged torque, by ABA on the tree welded at the grip
    fixed = R.build_rooted(rm.tree, "a", fixed=True, origin=DOWN)
    phidd = R.forward_dynamics(fixed, fixed.create_data(), s.phi[k], s.phid[k], s.tau[k])
    q = np.concatenate([np.zeros(6), s.phi[k]])
    v = np.concatenate([np.zeros(6), s.phid[k]])
    a = np.concatenate([np.zeros(6), phidd])
    F = rm.from_pinocchio(pin.rnea(rm.model, data, rm.to_pinocchio(q), rm.to_pinocchio(v), rm.to_pinocchio(a)))[:6]
    J_root = R.frame_jacobian(rm, data, q, "a", full=True)[:, :6]
    W = np.linalg.solve(J_root.T, F)
    np.testing.assert_allclose(s.reaction_world[k], W, atol=1e-9 * np.abs(W).max())


def test_general_loop_spring_grip_equals_the_planar_reference_loop():
    """The walk's first swing (planar-6dof, spring-damper grip, normal axis), 1 s: general = planar core."""
    from reactionless.bench import walk_swing_case
    from reactionless.simulation import simulate_phase

    chain, kw = walk_swing_case()
    ref = simulate_phase(chain, duration=1.0, **kw)
    q0 = kw["q0"]
    phase = SpatialPhase(model=R.build_rooted(tree_from_planar(chain.robot), "a"), tip="b",
                         trajectory=PlanarSwing(kw["trajectory"]), controller=kw["controller"], servo=kw["servo"],
                         axis=kw["axis"], surface=planar_surface(kw["tangent_angle"]),
                         x_s=np.r_[q0[:2], q0[2] + math.pi], phi0=q0[3:], phid0=np.zeros(6), duration=1.0,
                         settings=kw["settings"], grip=kw["grip"])
    got = simulate_spatial_phase(phase)
    s = ref.series
    assert got.outcome == ref.outcome and len(got.series) == len(s) == 1001
    np.testing.assert_allclose(got.series.phi, s.q[:, 3:], atol=1e-11)
    np.testing.assert_allclose(got.series.x_s[:, :2], s.q[:, :2], atol=1e-15)
    np.testing.assert_allclose(got.series.x_s[:, 2] - math.pi, s.q[:, 2], atol=1e-11)
    np.testing.assert_allclose(got.series.tau, s.tau, atol=1e-11)
    np.testing.assert_allclose(got.series.reaction, s.reaction_rigid, atol=1e-10)
    # the spring's moment is k_p = 3000 times a root angle that differs by rounding (theta vs theta + pi)
    np.testing.assert_allclose(got.series.reaction_spring, s.reaction_spring, atol=1e-8)
    np.testing.assert_allclose(got.series.reaction_axis, s.reaction_axis, atol=1e-12)


def test_spatial_spring_grip_obeys_newton():
    """Dual arm on the spring-damper: the robot's momentum changes at the rate of the spring's force (world)."""
    from reactionless.reaction import SpringDamperGrip

    # without reactionless control, so that the spring force (~1e-3 N) stands well above the
    # integrator's error in the momentum (with it, the force is ~1e-8 N: RK4's own error shows)
    phase, _ = _dual_arm_phase(NoReactionless(K=np.full(6, 2.0)), duration=0.4)
    phase = dataclasses.replace(phase, grip=SpringDamperGrip())
    res = simulate_spatial_phase(phase)
    assert res.outcome.value == "completed"
    s, rm = res.series, phase.model
    data = rm.create_data()
    assert 0 < np.abs(s.x_s).max() < 1e-4  # the gripper floats, a little (10 um)
    dt = phase.settings.dt
    kp = kc = 3000.0
    for k in (100, 250, 380):
        def momentum(i):
            return R.centroidal_momentum(rm, data, np.concatenate([s.x_s[i], s.phi[i]]),
                                         np.concatenate([s.xd_s[i], s.phid[i]]))[:3]
        # over one step (torque held, so the motion is smooth in it): the change of momentum is the
        # spring force integrated, the trapezoid of its two ends to O(dt^3)
        dP = (momentum(k + 1) - momentum(k)) / dt
        F_gen = -kp * 0.5 * (s.x_s[k] + s.x_s[k + 1]) - kc * 0.5 * (s.xd_s[k] + s.xd_s[k + 1])
        F_world = DOWN.rotation @ F_gen[:3]  # the root's prismatic coordinates run along the anchor frame's axes
        assert np.abs(F_world).max() > 1e-6
        np.testing.assert_allclose(dP, F_world, atol=1e-4 * np.abs(F_world).max())  # trapezoid: O(dt^2)
