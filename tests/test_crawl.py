"""The crawl on several grips (reactionless.crawl): plant, law, limits and the gait, each against something else.

* the plant conserves momentum with no grip (a conservation law), its springs give eq. 24's worked numbers with
  the grip point's velocity from a finite difference, and its momentum changes at the sum of the grips' forces
  (Pinocchio's centroidal momentum, not the code's own mapping of forces);
* the law's torques, replayed through Pinocchio's constrained dynamics (rigid point contacts: unique forces for
  9 constraints on 18 dof), give the accelerations and grip forces the law expected: the support limbs' torques
  are what shares the reaction, internal forces included when the qp law uses them;
* qp without limits is no-rns bit for bit; with limits every sample's grip force is within them; the spring's
  force is the command filtered by the grip's virtual mass on its spring (scipy's lsim, the prediction the law's
  bound relies on); an infeasible QP ends the run with its name, never a NaN.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pinocchio as pin
import pytest

from reactionless.crawl import CrawlConfig, CrawlLaw, CrawlPlant, crawl, crawl_start, default_order
from reactionless.errors import ConfigError
from reactionless.model import load_tree
from reactionless.qp import grip_bounds, spring_force_gain
from reactionless.reaction import SpringDamperGrip
from reactionless.records import Outcome

SHORT = CrawlConfig(cycles=1, step_time=0.6, settle_time=0.2)


def with_limits(cfg: CrawlConfig, tangential=None, pull_out=None) -> CrawlConfig:
    return cfg.replace(grip=dataclasses.replace(cfg.grip, tangential_limit=tangential, pull_out_limit=pull_out))


@pytest.fixture(scope="module")
def baseline():
    return crawl(SHORT, seed=0)


@pytest.fixture(scope="module")
def start():
    return crawl_start(SHORT, seed=0)


def centroidal(model, q, v):
    data = model.createData()
    return np.array(pin.computeCentroidalMomentum(model, data, q, v).vector)


def test_the_default_order_is_the_lateral_sequence_crawl():
    """HubRobo's legs (x forwards, y left): b rear left, a front left, c rear right, d front right."""
    assert default_order(load_tree("quadruped-hubrobo")) == ("b", "a", "c", "d")


def test_with_no_grip_and_any_torques_the_plant_keeps_its_momentum(start, rng):
    """Internal torques cannot change a free robot's linear and angular momentum (about its centre of mass,
    Pinocchio's centroidal momentum). Over 0.2 s the drift is the integrator's: below 1e-6 of the momentum at
    1 ms, and at least 3 times smaller at 0.5 ms (it converges: the RK4 stages' twists are summed in the start's
    tangent space, second order on the base's rotation, fourth where the torques dominate)."""
    tree, fm, *_ = start
    plant = CrawlPlant(fm, {}, SpringDamperGrip(), np.zeros(3), tree.grip_mass)
    q0 = fm.configuration(pin.SE3(pin.utils.rpyToMatrix(0.1, -0.2, 0.3), np.array([0.1, 0.0, 0.2])),
                          np.array(tree.initial_joints) + rng.uniform(-0.2, 0.2, tree.n_joints))
    v0 = rng.normal(size=fm.model.nv) * 0.05
    tau = rng.normal(size=tree.n_joints) * 0.002
    h0 = centroidal(fm.model, q0, v0)
    drift = []
    for dt in (1e-3, 5e-4):
        q, v = q0, v0
        for _ in range(int(round(0.2 / dt))):
            q, v = plant.step(q, v, tau, dt)
        drift.append(np.linalg.norm(centroidal(fm.model, q, v) - h0) / np.linalg.norm(h0))
    assert np.linalg.norm(v - v0) > 0.5  # the torques did move it
    assert drift[0] <= 1e-6 and drift[1] <= drift[0] / 3


def test_the_spring_force_is_eq_24_with_worked_numbers(start, rng):
    """F = -k_p (p - anchor) - k_c p', with p' from a central difference of the grip point along v."""
    tree, fm, _, _, base, phi, anchors = start
    q = fm.configuration(base, phi)
    offset = np.array([1e-3, -2e-3, 0.5e-3])
    plant = CrawlPlant(fm, {"a": anchors["a"] + offset}, SpringDamperGrip(kp=3000.0, kc=500.0), np.zeros(3),
                       tree.grip_mass)
    np.testing.assert_allclose(plant.forces(q, np.zeros(fm.model.nv))["a"], [3.0, -6.0, 1.5], rtol=1e-12)
    v = rng.normal(size=fm.model.nv) * 0.1
    data = fm.create_data()

    def point(x):
        pin.framesForwardKinematics(fm.model, data, x)
        return data.oMf[fm.grip_frames["a"]].translation.copy()

    eps = 1e-6
    pdot = (point(pin.integrate(fm.model, q, eps * v)) - point(pin.integrate(fm.model, q, -eps * v))) / (2 * eps)
    np.testing.assert_allclose(plant.forces(q, v)["a"], 3000.0 * offset - 500.0 * pdot, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("gravity", [(0.0, 0.0, 0.0), (0.0, 0.0, -9.81)])
def test_the_robot_s_momentum_changes_at_the_grips_forces_plus_its_real_weight(start, rng, gravity):
    """d/dt of the plant's momentum equals the springs' forces plus the real weight m g (the virtual masses do not
    weigh), and its moment about the centre of mass theirs, each at its grip point, the weight at the real centre
    of mass: the plant's accelerations through Pinocchio's centroidal momentum rate, which knows nothing of how the
    forces were applied."""
    tree, fm, _, _, base, phi, anchors = start
    grips = {g: anchors[g] + rng.normal(size=3) * 1e-3 for g in ("a", "c", "d")}
    plant = CrawlPlant(fm, grips, SpringDamperGrip(), np.array(gravity), tree.grip_mass)
    q = fm.configuration(base, phi)
    v = np.zeros(fm.model.nv)
    a = plant.acceleration(q, v, rng.normal(size=tree.n_joints) * 0.01)
    # the plant's whole momentum (the virtual masses', which carry no weight, included), about its centre of mass
    pdata = plant.model.createData()
    dh = pin.computeCentroidalMomentumTimeVariation(plant.model, pdata, q, v, a)
    c = pdata.com[0].copy()
    forces = plant.forces(q, v)
    weight = tree.total_mass * np.array(gravity)
    np.testing.assert_allclose(dh.linear, sum(forces.values()) + weight, atol=1e-9 * (1 + np.linalg.norm(dh.linear)))
    # the moment: each force where its grip point is, the real weight at the real centre of mass
    rdata = fm.model.createData()
    c_real = pin.centerOfMass(fm.model, rdata, q)
    pdata2 = plant.model.createData()
    pin.framesForwardKinematics(plant.model, pdata2, q)
    moment = sum(np.cross(pdata2.oMf[fm.grip_frames[g]].translation - c, f) for g, f in forces.items())
    moment = moment + np.cross(c_real - c, weight)
    np.testing.assert_allclose(dh.angular, moment, atol=1e-9 * (1 + np.linalg.norm(dh.angular)))
    assert np.linalg.norm(sum(forces.values())) > 1.0  # the springs are loaded (1 mm at 3000 N/m)


def constrained(fm, gravity, supports, q, v, tau, kv=0.0):
    """Pinocchio's constrained dynamics on the real robot, rigid point contacts at ``supports``: (a, forces);
    ``kv`` its Baumgarte velocity gain (the contact points' acceleration is ``-kv`` times their velocity)."""
    model = fm.model.copy()
    model.gravity = pin.Motion(np.asarray(gravity, dtype=float), np.zeros(3))
    data = model.createData()
    cmodels = pin.StdVec_RigidConstraintModel()
    for g in supports:
        frame = model.frames[fm.grip_frames[g]]
        cm = pin.RigidConstraintModel(pin.ContactType.CONTACT_3D, model, frame.parentJoint, frame.placement,
                                      pin.LOCAL_WORLD_ALIGNED)
        gains = cm.m_baumgarte_parameters
        gains.Kd = kv * np.ones(np.shape(gains.Kd)) if np.ndim(gains.Kd) else kv
        cm.m_baumgarte_parameters = gains
        cmodels.append(cm)
    cdatas = pin.StdVec_RigidConstraintData()
    for cm in cmodels:
        cdatas.append(cm.createData())
    pin.initConstraintDynamics(model, data, cmodels, cdatas)
    u = np.zeros(model.nv)
    u[6:] = tau[fm.order]
    a = pin.constraintDynamics(model, data, q, v, u, cmodels, cdatas, pin.ProximalSettings(1e-14, 1e-12, 1))
    return a, np.array([cd.contact_force.linear for cd in cdatas])


def law_state(start, rng, cfg):
    """A moving state (the base turned, every velocity random, the support grips' points moving too) and the
    law's inputs, the base's desired orientation another."""
    tree, fm, terrain, _, base, phi, anchors = start
    from reactionless.model.terrain import surface_frame

    supports, tip = ("a", "c", "d"), "b"
    turned = pin.SE3(pin.utils.rpyToMatrix(0.05, -0.03, 0.2), base.translation)
    q = fm.configuration(turned, phi)
    v = rng.normal(size=fm.model.nv) * 0.02
    data = fm.create_data()
    pin.framesForwardKinematics(fm.model, data, q)
    tip_p = data.oMf[fm.grip_frames[tip]].translation
    tip_des = (tip_p + [0.004, 0.0, 0.003], np.array([0.01, 0.0, 0.02]))
    base_des = (base.translation + [0.002, 0.001, 0.0], pin.utils.rpyToMatrix(0.0, 0.02, 0.15),
                np.array([0.003, 0.0, 0.0]), np.array([0.0, 0.0, 0.01]))
    surfaces = [surface_frame(terrain.normal(*anchors[g][:2])) for g in supports]
    return fm, supports, tip, q, v, tip_des, base_des, surfaces


@pytest.mark.parametrize("gravity", [(0.0, 0.0, 0.0), (0.0, 0.0, -9.81)])
def test_no_rns_torques_give_the_expected_accelerations_and_least_norm_grip_forces(start, rng, gravity):
    cfg = SHORT
    fm, supports, tip, q, v, tip_des, base_des, surfaces = law_state(start, rng, cfg)
    law = CrawlLaw(fm, cfg, gravity, cfg.grip.limits())
    cmd = law(q, v, supports, tip, tip_des, base_des, surfaces)
    a, forces = constrained(fm, gravity, supports, q, v, cmd.tau, kv=cfg.servo.kv)
    scale = np.linalg.norm(cmd.a)
    np.testing.assert_allclose(a, cmd.a, atol=1e-8 * scale)
    np.testing.assert_allclose(forces, cmd.forces, atol=1e-8 * (1 + np.linalg.norm(cmd.forces)))
    # least norm: no internal force, i.e. orthogonal to every force set that balances nothing (the base rows' null space)
    data = fm.create_data()
    pin.computeJointJacobians(fm.model, data, q)
    pin.updateFramePlacements(fm.model, data)
    Jcb = np.vstack([pin.getFrameJacobian(fm.model, data, fm.grip_frames[g], pin.LOCAL_WORLD_ALIGNED)[:3, :6]
                     for g in supports])
    null = np.linalg.svd(Jcb.T)[2][6:]  # (3, 9): internal forces
    assert np.max(np.abs(null @ cmd.forces.ravel())) <= 1e-9 * (1 + np.linalg.norm(cmd.forces))


def test_the_laws_rates_follow_the_base_and_tip_tasks_in_closed_form(start, rng):
    """The rates the law asks: the support grips' points still, the base's world twist its desired one plus the
    base gain times its pose error (position, and the rotation vector of R_des R^T), the tip's velocity its desired
    one plus the gains times its error; the base's twist read in its own axes as Pinocchio's free flyer has it."""
    cfg = SHORT
    fm, supports, tip, q, v, tip_des, base_des, surfaces = law_state(start, rng, cfg)
    cmd = CrawlLaw(fm, cfg, np.zeros(3), cfg.grip.limits())(q, v, supports, tip, tip_des, base_des, surfaces)
    R = pin.Quaternion(q[3:7]).normalized().matrix()
    p_des, R_des, vb, wb = base_des
    np.testing.assert_allclose(R @ cmd.v_d[:3], vb + cfg.base_gain * (p_des - q[:3]), atol=1e-14)
    np.testing.assert_allclose(R @ cmd.v_d[3:6], wb + cfg.base_gain * pin.log3(R_des @ R.T), atol=1e-14)
    data = fm.create_data()
    pin.computeJointJacobians(fm.model, data, q)
    pin.updateFramePlacements(fm.model, data)
    J = {g: pin.getFrameJacobian(fm.model, data, fm.grip_frames[g], pin.LOCAL_WORLD_ALIGNED)[:3] for g in fm.grip_frames}
    for g in supports:
        np.testing.assert_allclose(J[g] @ cmd.v_d, 0.0, atol=1e-14)
    tip_p = data.oMf[fm.grip_frames[tip]].translation
    np.testing.assert_allclose(J[tip] @ cmd.v_d, tip_des[1] + 12.0 * (tip_des[0] - tip_p), atol=1e-13)


def test_qp_uses_internal_forces_and_its_torques_realise_them(start, rng):
    """With a limit below the least-norm forces' largest, the qp law's forces differ from them along the internal
    forces too, every one is within its bound, and the constrained dynamics give exactly those forces."""
    cfg = SHORT
    fm, supports, tip, q, v, tip_des, base_des, surfaces = law_state(start, rng, cfg)
    nominal = CrawlLaw(fm, cfg, np.zeros(3), cfg.grip.limits())(q, v, supports, tip, tip_des, base_des, surfaces)
    peak = max(np.hypot(*(S.T @ f)[:2]) for S, f in zip(surfaces, nominal.forces))
    cfg_qp = with_limits(cfg.with_control(controller="qp"), tangential=0.5 * peak)
    law = CrawlLaw(fm, cfg_qp, np.zeros(3), cfg_qp.grip.limits())
    cmd = law(q, v, supports, tip, tip_des, base_des, surfaces)
    assert cmd.solved and not cmd.failure
    bound = math.cos(math.pi / 8) * 0.5 * peak * law.qp.margin / spring_force_gain(1000.0, 3000.0, 3000.0)
    for S, f in zip(surfaces, cmd.forces):
        assert np.hypot(*(S.T @ f)[:2]) <= bound / math.cos(math.pi / 8) + 1e-9  # within the octagon's circle
    a, forces = constrained(fm, np.zeros(3), supports, q, v, cmd.tau, kv=cfg.servo.kv)
    np.testing.assert_allclose(a, cmd.a, atol=1e-7 * np.linalg.norm(cmd.a))
    np.testing.assert_allclose(forces, cmd.forces, atol=1e-8)
    assert np.max(np.abs(cmd.forces - nominal.forces)) > 0.1 * peak


def test_a_short_crawl_completes_and_summarises_every_gripper(baseline, tmp_path):
    r = baseline
    assert r.outcome == Outcome.COMPLETED, r.reason
    assert [s["tip"] for s in r.steps] == ["b", "a", "c", "d"]
    assert all(s["final_tip_error_m"] < 1e-3 for s in r.steps)
    out = r.write(tmp_path)
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["grippers"]) == {"a", "b", "c", "d"}
    assert all(p["tangential"] > 0 and p["moment"] == 0.0 for p in summary["grippers"].values())
    assert summary["steps_completed"] == summary["steps_planned"] == 4
    assert summary["peak_tangential"] == max(p["tangential"] for p in summary["grippers"].values())
    assert (out / "grip_forces.png").stat().st_size > 10_000
    import pyarrow.parquet as pq

    table = pq.read_table(out / "timeseries.parquet")
    assert table.num_rows == sum(len(p) for p in r.phases)
    assert "force_d_n" in table.column_names and "tau_leg1_tibia_joint" in table.column_names
    # a gripper's force is logged only while it grips: zero while it swings
    swing_b = np.asarray(table["swing"]) == "b"
    assert np.all(np.asarray(table["force_b_t1"])[swing_b] == 0.0)
    assert np.any(np.asarray(table["force_b_t1"])[~swing_b] != 0.0)


def test_the_body_moves_on_by_the_stride_each_cycle(baseline):
    r = baseline
    x0 = r.phases[0].base[0, 0]
    assert r.phases[-1].base[-1, 0] - x0 == pytest.approx(SHORT.stride, abs=2e-4)
    for step in r.steps:  # each tip went a stride ahead, to the nearest facet's grip point (facets are 1 cm apart)
        assert step["target"][0] - r.phases[step["index"]].tip[0, 0] == pytest.approx(SHORT.stride, abs=0.009)


def test_the_same_seed_gives_the_same_bits(baseline):
    again = crawl(SHORT, seed=0)
    for p, o in zip(baseline.phases, again.phases):
        assert np.array_equal(p.q, o.q) and np.array_equal(p.surface, o.surface)


def test_qp_without_limits_is_no_rns_bit_for_bit(baseline):
    r = crawl(SHORT.with_control(controller="qp"), seed=0)
    assert r.record()["qp_steps_solved"] == 0
    for p, o in zip(baseline.phases, r.phases):
        assert np.array_equal(p.q, o.q) and np.array_equal(p.tau, o.tau)


@pytest.fixture(scope="module")
def limited(baseline):
    rec = baseline.record()
    cfg = with_limits(SHORT, tangential=0.5 * rec["peak_tangential"], pull_out=0.5 * rec["peak_pull_out"])
    return cfg, crawl(cfg.with_control(controller="qp"), seed=0), crawl(cfg, seed=0)


def test_at_half_the_baselines_peaks_qp_completes_within_the_limits_and_no_rns_detaches(limited):
    cfg, qp, nr = limited
    assert nr.outcome == Outcome.DETACHED
    assert qp.outcome == Outcome.COMPLETED, qp.reason
    limits = cfg.grip.limits()
    G, lo, hi = grip_bounds(limits, 6, qp.config.control.margin or 0.9, spring=True)
    gain = spring_force_gain(1000.0, cfg.grip.kp, cfg.grip.kc)
    for p in qp.phases:
        held = p.gripping
        F = p.surface[held]  # (m, 3): every sample of every holding grip
        assert np.all(np.hypot(F[:, 0], F[:, 1]) <= limits.tangential)
        assert np.all(-F[:, 2] <= limits.pull_out)
        # the commanded forces within the law's own bounds (margin / gain), to the solver's tolerance
        for j in np.flatnonzero(held[0]):
            rows = (p.commanded[:, j] @ p.frames[j]) @ G[:5, :3].T  # surface components, then the limit's rows
            assert np.all(rows <= hi[:5] / gain + 1e-9) and np.all(rows >= lo[:5] / gain - 1e-9)
    assert qp.record()["qp_steps_solved"] > 0
    assert all(s["final_tip_error_m"] < 1e-3 for s in qp.steps)


def test_the_spring_force_is_the_command_filtered_by_the_virtual_mass_on_the_spring(baseline):
    """The law's prediction: a grip's spring force is its commanded force through
    (k_c s + k_p) / (m s^2 + k_c s + k_p) (scipy's lsim from a relaxed spring): within 2 % of the peak."""
    from scipy.signal import lsim

    cfg = SHORT
    p = baseline.phases[0]  # grips a, c, d start relaxed at t = 0
    m, kp, kc = 1000.0, cfg.grip.kp, cfg.grip.kc
    for j in np.flatnonzero(p.gripping[0]):
        for axis in range(3):
            u = p.commanded[:, j, axis]
            _, y, _ = lsim(([kc, kp], [m, kc, kp]), u, p.t - p.t[0])
            peak = np.max(np.abs(p.force[:, j, axis]))
            assert peak > 0
            np.testing.assert_allclose(p.force[:, j, axis], y, atol=0.02 * peak)


def test_an_infeasible_qp_ends_the_crawl_with_its_name_and_no_nan():
    """Under the lab's gravity the grips must carry the weight; limits of 1 mN cannot."""
    cfg = with_limits(SHORT.with_control(controller="qp"), tangential=1e-3, pull_out=1e-3)
    cfg = cfg.replace(simulation=dataclasses.replace(cfg.simulation, gravity="lab"))
    r = crawl(cfg, seed=0)
    assert r.outcome in (Outcome.INFEASIBLE, Outcome.DETACHED)
    assert r.outcome == Outcome.INFEASIBLE and "infeasible" in r.reason
    for p in r.phases:
        assert np.all(np.isfinite(p.q)) and np.all(np.isfinite(p.tau))


@pytest.mark.parametrize("change, match", [
    (dict(control={"controller": "paper"}), "a crawl runs no-rns or qp"),
    (dict(grip={"model": "rigid"}), "spring-dampers"),
    (dict(order=["a", "a", "b", "c"]), "each gripper once"),
    (dict(control={"gains": [1.0] * 6}), "3 gains"),
    (dict(trajectory={"preview": True}), "planar walks only"),
    (dict(control={"axis": "normal"}), "no reactionless axis"),
    (dict(control={"controller": "qp", "hold_axis": True}), "no reactionless axis"),
])
def test_bad_settings_name_the_field(change, match):
    from reactionless.config import from_mapping

    with pytest.raises(ConfigError, match=match):
        from_mapping(CrawlConfig, change, "config")


def test_a_partial_grip_section_keeps_the_crawls_spring_and_a_partial_trajectory_its_profile():
    from reactionless.config import from_mapping

    cfg = from_mapping(CrawlConfig, {"grip": {"tangential_limit": 0.01}, "trajectory": {"clearance": 0.003}}, "c")
    assert cfg.grip.model == "spring" and cfg.trajectory.profile == "min-jerk"


def test_an_order_that_misses_a_gripper_or_a_two_gripper_robot_is_refused():
    with pytest.raises(ConfigError, match="every gripper"):
        crawl_start(SHORT.replace(order=("a", "b", "c")), seed=0)
    with pytest.raises(ConfigError, match="at least 3"):
        crawl_start(SHORT.replace(robot="spatial-dual-arm"), seed=0)


def test_a_limb_of_other_than_three_joints_is_refused_in_one_line(tmp_path):
    """A wrist joint on one leg: the rates' system is no longer square (a review found the LinAlgError)."""
    from importlib import resources

    presets = resources.files("reactionless") / "presets"
    urdf = (presets / "quadruped-hubrobo.urdf").read_text(encoding="utf-8")
    old = '<joint name="leg1_grip_joint" type="fixed">'
    assert old in urdf
    head, tail = urdf.split(old)
    tail = tail.replace("</joint>", '  <axis xyz="1 0 0"/>\n    <limit lower="-1.5" upper="1.5" effort="3" velocity="5"/>\n'
                        "  </joint>", 1)
    tail = tail.replace('<link name="leg1_grip"/>', '<link name="leg1_grip"><inertial><origin xyz="0 0 0.01"/>'
                        '<mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/>'
                        '</inertial></link>', 1)  # a moving link has a mass
    (tmp_path / "q.urdf").write_text(head + '<joint name="leg1_wrist_joint" type="revolute">' + tail, encoding="utf-8")
    toml = (presets / "quadruped-hubrobo.toml").read_text(encoding="utf-8")
    toml = toml.replace('urdf = "quadruped-hubrobo.urdf"', 'urdf = "q.urdf"').replace(
        "leg1_tibia_joint = -120.0,", "leg1_tibia_joint = -120.0, leg1_wrist_joint = 0.0,")
    (tmp_path / "q.toml").write_text(toml, encoding="utf-8")
    with pytest.raises(ConfigError, match="every limb of 3 joints"):
        crawl_start(SHORT.replace(robot=str(tmp_path / "q.toml")), seed=0)


def test_a_spring_of_different_stiffness_per_axis_is_refused(start):
    tree, fm, *_ = start
    with pytest.raises(ConfigError, match="one kp and one kc"):
        CrawlPlant(fm, {}, SpringDamperGrip(kp=(1.0, 2.0, 3.0)), np.zeros(3), tree.grip_mass)


def test_the_crawl_runs_on_the_reference_loop_and_says_so(baseline):
    assert baseline.engine == "reference" and baseline.record()["engine"] == "reference"
