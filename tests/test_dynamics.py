"""Tests of the rigid-body dynamics on Pinocchio (:mod:`reactionless.dynamics`).

What is checked, against quantities built independently here (no Pinocchio):

* the inertia matrix ``H`` of :func:`compute_terms` equals the one from the
  kinetic energy, ``sum_k m_k Jv_k^T Jv_k + I_k Jw_k^T Jw_k``, with the centre-of-mass
  and angular-velocity Jacobians derived by hand from planar forward kinematics
  of ``robot.chain(root)`` (both presets, both roots, gripping or not);
* the tip pose of :func:`tip_pose` / ``x_h`` agrees with the same forward kinematics,
  and ``J_m`` (and the full ``3 x (3 + n)`` Jacobian) equals central finite
  differences of :func:`tip_pose`;
* :func:`forward_dynamics` (ABA, with and without a wrench on the root) solves
  ``H a = [F_s; tau] - c``; :func:`forward_dynamics_fixed` solves
  ``H_m phidd = tau - c_m`` at zero root velocity; :func:`grip_reaction` (RNEA) is
  ``H_sm phidd + c_s``;
* a free-floating robot with zero torques conserves its centroidal momentum
  (linear and angular) over 10 s of RK4 integration;
* :func:`root_momentum` is ``H_s xd_s + H_sm phid`` and agrees with the
  centroidal momentum moved to the grip point;
* :func:`reroot_configuration` describes the same geometry from the other gripper,
  and re-rooting twice gives the original configuration back.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reactionless import dynamics as dyn
from reactionless.robot import preset
from reactionless.simulation import rk4_step

NX = 3
ROOTS = ("a", "b")
PRESETS = ("air-floating", "planar-6dof")
CASES = [(name, root, gripping) for name in PRESETS for root in ROOTS for gripping in (True, False)]
CASE_IDS = [f"{n}-{r}-{'grip' if g else 'free'}" for n, r, g in CASES]

_CHAINS: dict = {}


def chain_for(name: str, root: str = "a", gripping: bool = True):
    """Build (once) the chain and a Pinocchio data for a preset."""
    key = (name, root, gripping)
    if key not in _CHAINS:
        chain = dyn.build_chain(preset(name), root=root, gripping=gripping)
        _CHAINS[key] = (chain, chain.create_data())
    return _CHAINS[key]


def random_state(rng, n: int, *, angle_range: float = np.pi, rate: float = 1.0):
    q = np.concatenate([rng.uniform(-0.5, 0.5, 2), rng.uniform(-np.pi, np.pi, 1), rng.uniform(-angle_range, angle_range, n)])
    v = rng.uniform(-rate, rate, NX + n)
    return q, v


# ---------------------------------------------------------------------------- independent planar model


def planar_kinematics(robot, root: str, q: np.ndarray):
    """Proximal joint points, body angles and centres of mass of ``robot.chain(root)``.

    Body 0 (the supporting gripper) starts at the grip point ``q[:2]`` with angle
    ``q[2]``; body ``k`` starts at the far end of body ``k-1`` with angle
    ``q[2] + phi_1 + ... + phi_k``. Returns ``(points (n+2, 2), angles (n+1,), coms (n+1, 2))``,
    ``points`` ending with the tip.
    """
    bodies = robot.chain(root)
    angles = q[2] + np.concatenate([[0.0], np.cumsum(q[NX:])])
    points = [np.array(q[:2], dtype=float)]
    coms = []
    for body, th in zip(bodies, angles):
        axis = np.array([np.cos(th), np.sin(th)])
        coms.append(points[-1] + body.com_from_proximal * axis)
        points.append(points[-1] + body.length * axis)
    return np.array(points), angles, np.array(coms)


def planar_jacobians(robot, root: str, gripping: bool, q: np.ndarray):
    """Per body ``(m, I, Jv (2, 3+n), Jw (3+n,))``, derived by hand.

    Coordinate ``x`` (``y``) moves every centre of mass by ``e_x`` (``e_y``).
    Angular coordinate ``j`` (``theta`` for ``j = 0``, else ``phi_j``) turns
    bodies ``k >= j`` about joint point ``p_j``: ``d c_k / d q_j = e_z x (c_k - p_j)``,
    and their angular velocity by 1. With ``gripping`` the supporting gripper
    carries the virtual grip mass and inertia.
    """
    bodies = robot.chain(root)
    n = robot.n_joints
    points, _, coms = planar_kinematics(robot, root, q)
    out = []
    for k, body in enumerate(bodies):
        m, inertia = body.mass, body.inertia
        if k == 0 and gripping:
            m, inertia = robot.grip_mass, robot.grip_inertia
        Jv = np.zeros((2, NX + n))
        Jw = np.zeros(NX + n)
        Jv[:, 0] = [1.0, 0.0]
        Jv[:, 1] = [0.0, 1.0]
        for j in range(k + 1):  # angular coordinate j sits at column 2 + j
            r = coms[k] - points[j]
            Jv[:, 2 + j] = [-r[1], r[0]]
            Jw[2 + j] = 1.0
        out.append((m, inertia, Jv, Jw))
    return out


def planar_mass_matrix(robot, root: str, gripping: bool, q: np.ndarray) -> np.ndarray:
    """``H`` from the kinetic energy ``1/2 v^T H v = 1/2 sum_k m_k |Jv_k v|^2 + I_k (Jw_k v)^2``."""
    return sum(m * Jv.T @ Jv + inertia * np.outer(Jw, Jw) for m, inertia, Jv, Jw in planar_jacobians(robot, root, gripping, q))


def com_jacobian(robot, root: str, gripping: bool, q: np.ndarray) -> np.ndarray:
    parts = planar_jacobians(robot, root, gripping, q)
    return sum(m * Jv for m, _, Jv, _ in parts) / sum(m for m, *_ in parts)


def rel_err(a, b) -> float:
    scale = max(np.linalg.norm(b), 1e-300)
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / scale)


# ---------------------------------------------------------------------------- inertia matrix

angles = st.floats(min_value=-np.pi, max_value=np.pi, allow_nan=False)


@pytest.mark.parametrize(("name", "root", "gripping"), CASES, ids=CASE_IDS)
@settings(max_examples=25, deadline=None, database=None)
@given(data=st.data())
def test_mass_matrix_equals_kinetic_energy_model(name, root, gripping, data):
    chain, pdata = chain_for(name, root, gripping)
    robot = chain.robot
    n = chain.n
    pose = data.draw(st.tuples(st.floats(-1, 1), st.floats(-1, 1), angles), label="x_s")
    phi = data.draw(st.lists(angles, min_size=n, max_size=n), label="phi")
    q = np.array([*pose, *phi])
    v = np.zeros(chain.nv)
    terms = dyn.compute_terms(chain, pdata, q, v)
    H_ref = planar_mass_matrix(robot, root, gripping, q)
    H = terms.H
    np.testing.assert_array_equal(H, H.T)
    # Block by block: with gripping the 1e9 virtual inertia would swamp a global norm.
    assert rel_err(H[:NX, :NX], H_ref[:NX, :NX]) < 1e-10
    assert rel_err(H[:NX, NX:], H_ref[:NX, NX:]) < 1e-10
    assert rel_err(H[NX:, NX:], H_ref[NX:, NX:]) < 1e-10
    assert rel_err(H, H_ref) < 1e-10
    np.testing.assert_array_equal(terms.H_sm, H[:NX, NX:])


@pytest.mark.parametrize("name", PRESETS)
def test_mass_matrix_translational_block_is_total_mass(name):
    for gripping in (True, False):
        chain, pdata = chain_for(name, "a", gripping)
        robot = chain.robot
        q = np.concatenate([[0.1, -0.2, 0.3], np.linspace(-1, 1, chain.n)])
        terms = dyn.compute_terms(chain, pdata, q, np.zeros(chain.nv))
        m0 = robot.grip_mass if gripping else robot.gripper("a").mass
        total = robot.total_mass - robot.gripper("a").mass + m0
        np.testing.assert_allclose(terms.H_s[:2, :2], total * np.eye(2), rtol=1e-12, atol=1e-12 * total)


# ---------------------------------------------------------------------------- tip kinematics


@pytest.mark.parametrize(("name", "root"), [(n, r) for n in PRESETS for r in ROOTS])
def test_tip_pose_matches_planar_kinematics(name, root, rng):
    chain, pdata = chain_for(name, root)
    for _ in range(10):
        q, v = random_state(rng, chain.n)
        points, angles_, _ = planar_kinematics(chain.robot, root, q)
        x_h = dyn.tip_pose(chain, pdata, q)
        np.testing.assert_allclose(x_h[:2], points[-1], rtol=0, atol=1e-14)
        assert x_h[2] == pytest.approx(angles_[-1], abs=1e-14)
        np.testing.assert_allclose(dyn.body_positions(chain, pdata, q), points, rtol=0, atol=1e-14)
        np.testing.assert_allclose(dyn.compute_terms(chain, pdata, q, v).x_h, x_h, rtol=0, atol=1e-15)


def central_difference(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(x.size):
        dx = np.zeros_like(x)
        dx[i] = h
        cols.append((f(x + dx) - f(x - dx)) / (2 * h))
    return np.column_stack(cols)


@pytest.mark.parametrize(("name", "root"), [(n, r) for n in PRESETS for r in ROOTS])
def test_tip_jacobian_equals_finite_differences(name, root, rng):
    chain, pdata = chain_for(name, root)
    for _ in range(10):
        q, v = random_state(rng, chain.n)
        J_full_fd = central_difference(lambda x: dyn.tip_pose(chain, pdata, x), q)
        J_m_fd = central_difference(lambda phi: dyn.tip_pose(chain, pdata, np.concatenate([q[:NX], phi])), q[NX:])
        J_m = dyn.compute_terms(chain, pdata, q, v).J_m
        assert J_m.shape == (3, chain.n)
        np.testing.assert_allclose(J_m, J_m_fd, rtol=0, atol=1e-8)
        np.testing.assert_allclose(dyn.tip_jacobian(chain, pdata, q), J_m_fd, rtol=0, atol=1e-8)
        J_full = dyn.tip_jacobian(chain, pdata, q, full=True)
        assert J_full.shape == (3, NX + chain.n)
        np.testing.assert_allclose(J_full, J_full_fd, rtol=0, atol=1e-8)
        np.testing.assert_allclose(J_full[:, NX:], J_m, rtol=0, atol=1e-15)


# ---------------------------------------------------------------------------- forward / inverse dynamics


@pytest.mark.parametrize(("name", "root", "gripping"), CASES, ids=CASE_IDS)
def test_aba_solves_the_equation_of_motion(name, root, gripping, rng):
    chain, pdata = chain_for(name, root, gripping)
    for _ in range(10):
        q, v = random_state(rng, chain.n)
        tau = rng.uniform(-1, 1, chain.n)
        wrench = rng.uniform(-2, 2, 3)
        terms = dyn.compute_terms(chain, pdata, q, v)
        c = np.concatenate([terms.c_s, terms.c_m])
        for F_s in (None, wrench):
            a = dyn.forward_dynamics(chain, pdata, q, v, tau, F_s)
            F = np.zeros(NX) if F_s is None else F_s
            a_ref = np.linalg.solve(terms.H, np.concatenate([F, tau]) - c)
            assert rel_err(a, a_ref) < 1e-10
            # the root accelerations are tiny while gripping: check them on their own scale
            assert rel_err(a[:NX], a_ref[:NX]) < 1e-9
        # the wrench really acts: the difference is H^-1 [F_s; 0]
        da = dyn.forward_dynamics(chain, pdata, q, v, tau, wrench) - dyn.forward_dynamics(chain, pdata, q, v, tau)
        da_ref = np.linalg.solve(terms.H, np.concatenate([wrench, np.zeros(chain.n)]))
        assert rel_err(da, da_ref) < 1e-8


def test_wrench_is_a_world_force_at_the_grip_point():
    """The root wrench is (fx, fy) in world components, whatever the root's angle.

    On a free robot at rest (no velocity-product terms) the centre of mass
    accelerates at F / m_total along the world force, and the angular momentum
    about the grip point changes at the applied moment.
    """
    chain, pdata = chain_for("planar-6dof", "a", False)
    robot = chain.robot
    q = np.concatenate([[0.02, -0.01, np.pi / 2], np.radians([-15, -105, 30, 30, -105, -15])])
    v = np.zeros(chain.nv)
    for F in (np.array([1.5, 0.0, 0.0]), np.array([0.0, -0.7, 0.0]), np.array([0.3, 0.4, 0.0])):
        a = dyn.forward_dynamics(chain, pdata, q, v, np.zeros(chain.n), F)
        a_com = com_jacobian(robot, "a", False, q) @ a  # v = 0: no velocity-product term
        np.testing.assert_allclose(a_com, F[:2] / robot.total_mass, rtol=1e-9, atol=1e-12 * np.linalg.norm(a))
    # a pure moment: d/dt of the momentum about the (fixed, at rest) grip point is mz
    M = np.array([0.0, 0.0, 0.25])
    a = dyn.forward_dynamics(chain, pdata, q, v, np.zeros(chain.n), M)
    terms = dyn.compute_terms(chain, pdata, q, v)
    np.testing.assert_allclose(terms.H[:NX] @ a, M, rtol=0, atol=1e-12)


@pytest.mark.parametrize(("name", "root"), [(n, r) for n in PRESETS for r in ROOTS])
def test_fixed_root_dynamics_solves_the_joint_rows(name, root, rng):
    chain, pdata = chain_for(name, root, True)
    for _ in range(10):
        q, v = random_state(rng, chain.n)
        v[:NX] = 0.0
        tau = rng.uniform(-1, 1, chain.n)
        fixed = dyn.fix_root(chain, q[:NX])
        fdata = fixed.create_data()
        phidd = dyn.forward_dynamics_fixed(fixed, fdata, q[NX:], v[NX:], tau)
        terms = dyn.compute_terms(chain, pdata, q, v)
        phidd_ref = np.linalg.solve(terms.H_m, tau - terms.c_m)
        assert rel_err(phidd, phidd_ref) < 1e-10


@pytest.mark.parametrize(("name", "root", "gripping"), CASES, ids=CASE_IDS)
def test_grip_reaction_is_upper_row_of_eq1(name, root, gripping, rng):
    chain, pdata = chain_for(name, root, gripping)
    for _ in range(10):
        q, v = random_state(rng, chain.n)
        if gripping:
            v[:NX] = 0.0
        phidd = rng.uniform(-3, 3, chain.n)
        F = dyn.grip_reaction(chain, pdata, q, v, phidd)
        terms = dyn.compute_terms(chain, pdata, q, v)
        F_ref = terms.H_sm @ phidd + terms.c_s
        assert rel_err(F, F_ref) < 1e-10
        # and the joint rows of the same RNEA are the torques that produce phidd
        if gripping:
            tau = terms.H_m @ phidd + terms.c_m
            fixed = dyn.fix_root(chain, q[:NX])
            back = dyn.forward_dynamics_fixed(fixed, fixed.create_data(), q[NX:], v[NX:], tau)
            assert rel_err(back, phidd) < 1e-9


# ---------------------------------------------------------------------------- momentum


@pytest.mark.parametrize("name", PRESETS)
def test_free_floating_robot_conserves_centroidal_momentum(name, rng):
    """Zero torques, no wrench, 10 s at dt = 1 ms with RK4: momentum stays put to 1e-9.

    RK4 does not conserve momentum exactly (it is not linear in the state),
    but its error at this step is ~1e-13, far below the tolerance; a wrong
    Coriolis term or wrench bookkeeping would break it at ~1e-3.
    """
    chain, pdata = chain_for(name, "a", False)
    nv, n = chain.nv, chain.n
    q0 = np.concatenate([[0.0, 0.0, 0.3], np.array(chain.robot.initial_joints)])
    v0 = np.concatenate([rng.uniform(-0.05, 0.05, 2), rng.uniform(-0.3, 0.3, 1), rng.uniform(-1.0, 1.0, n)])
    tau = np.zeros(n)

    def f(y):
        return np.concatenate([y[nv:], dyn.forward_dynamics(chain, pdata, y[:nv], y[nv:], tau)])

    def energy(y):
        return 0.5 * y[nv:] @ dyn.compute_terms(chain, pdata, y[:nv], y[nv:]).H @ y[nv:]

    h0 = dyn.centroidal_momentum(chain, pdata, q0, v0)
    scale = np.linalg.norm(h0)
    assert scale > 1e-3  # a non-trivial motion
    y = np.concatenate([q0, v0])
    E0 = energy(y)
    dt, steps = 1e-3, 10_000
    worst_lin = worst_ang = worst_energy = 0.0
    for k in range(1, steps + 1):
        y = rk4_step(f, y, dt)
        if k % 50 == 0:
            h = dyn.centroidal_momentum(chain, pdata, y[:nv], y[nv:])
            worst_lin = max(worst_lin, np.linalg.norm(h[:2] - h0[:2]) / scale)
            worst_ang = max(worst_ang, abs(h[2] - h0[2]) / scale)
            worst_energy = max(worst_energy, abs(energy(y) - E0) / E0)
    assert np.all(np.isfinite(y))
    # the joints really moved (not a trivially static run)
    assert np.linalg.norm(y[NX:nv] - q0[NX:]) > 0.5
    assert worst_lin < 1e-9
    assert worst_ang < 1e-9
    assert worst_energy < 1e-9  # no torque, no wrench: the kinetic energy is conserved too


@pytest.mark.parametrize(("name", "root", "gripping"), CASES, ids=CASE_IDS)
def test_root_momentum_is_first_block_row_times_v(name, root, gripping, rng):
    chain, pdata = chain_for(name, root, gripping)
    robot = chain.robot
    for _ in range(10):
        q, v = random_state(rng, chain.n)
        p = dyn.root_momentum(chain, pdata, q, v)
        terms = dyn.compute_terms(chain, pdata, q, v)
        p_ref = terms.H_s @ v[:NX] + terms.H_sm @ v[NX:]
        assert rel_err(p, p_ref) < 1e-12
        # the same momentum from the centroidal one: equal linear parts,
        # angular about the grip point = about the COM + (c - p_grip) x P
        h = dyn.centroidal_momentum(chain, pdata, q, v)
        _, _, coms = planar_kinematics(robot, root, q)
        masses = np.array([b.mass for b in robot.chain(root)])
        if gripping:
            masses[0] = robot.grip_mass
        r = masses @ coms / masses.sum() - q[:2]
        L_grip = h[2] + r[0] * h[1] - r[1] * h[0]
        assert rel_err(p[:2], h[:2]) < 1e-12
        assert p[2] == pytest.approx(L_grip, rel=1e-10, abs=1e-12 * np.linalg.norm(p))


# ---------------------------------------------------------------------------- re-rooting


def wrap(angle):
    return (angle + np.pi) % (2 * np.pi) - np.pi


@pytest.mark.parametrize(("name", "root"), [(n, r) for n in PRESETS for r in ROOTS])
def test_reroot_keeps_the_geometry(name, root, rng):
    chain, pdata = chain_for(name, root)
    other = chain.rerooted()
    assert other.root == chain.idle and other.idle == root
    odata = other.create_data()
    for _ in range(10):
        q, _ = random_state(rng, chain.n)
        x_h = dyn.tip_pose(chain, pdata, q)
        q_new = dyn.reroot_configuration(chain, pdata, q)
        # the same points, walked the other way
        np.testing.assert_allclose(dyn.body_positions(other, odata, q_new),
                                   dyn.body_positions(chain, pdata, q)[::-1], rtol=0, atol=1e-13)
        # the new root sits at the old tip, its axis pointing back into the gripper
        np.testing.assert_allclose(q_new[:2], x_h[:2], rtol=0, atol=1e-15)
        assert abs(wrap(q_new[2] - (x_h[2] + np.pi))) < 1e-13
        np.testing.assert_allclose(q_new[NX:], chain.robot.joints_for_root(q[NX:], "b"), atol=0)
        # the new tip is the old grip point, pointing out of it (old angle + pi)
        x_new = dyn.tip_pose(other, odata, q_new)
        np.testing.assert_allclose(x_new[:2], q[:2], rtol=0, atol=1e-13)
        assert abs(wrap(x_new[2] - (q[2] + np.pi))) < 1e-13
        # rerooting twice is the identity (angles modulo 2 pi)
        q_back = dyn.reroot_configuration(other, odata, q_new)
        np.testing.assert_allclose(q_back[:2], q[:2], rtol=0, atol=1e-13)
        assert abs(wrap(q_back[2] - q[2])) < 1e-13
        np.testing.assert_array_equal(q_back[NX:], q[NX:])
        np.testing.assert_allclose(dyn.body_positions(chain, pdata, q_back),
                                   dyn.body_positions(chain, pdata, q), rtol=0, atol=1e-13)


# ============================================================================ pinned behaviour (mutation testing)
# Every observable behaviour of reactionless.dynamics that the tests above leave
# loose: model structure (names, frames, placements, inertias), defaults, the
# fixed-root model, the momentum and re-rooting conventions, the small helpers.
# Expectations are literals from the preset TOML files, hand-worked numbers,
# the planar kinematics above, central differences, or another Pinocchio
# algorithm; never the function under test itself.

import math  # noqa: E402

import pinocchio as pin  # noqa: E402

from reactionless.robot import robot_from_dict  # noqa: E402

# Walk orders and lengths, copied by hand from src/reactionless/presets/*.toml.
WALK_NAMES = {
    ("air-floating", "a"): ("gripper1", "link2", "base", "link4", "gripper5"),
    ("air-floating", "b"): ("gripper5", "link4", "base", "link2", "gripper1"),
    ("planar-6dof", "a"): ("gripper1", "link2", "link3", "base", "link5", "link6", "gripper7"),
    ("planar-6dof", "b"): ("gripper7", "link6", "link5", "base", "link3", "link2", "gripper1"),
}
WALK_LENGTHS = {  # both presets are symmetric: the same lengths from either root
    "air-floating": (0.13597, 0.14997, 0.15800, 0.14997, 0.13597),
    "planar-6dof": (0.05, 0.08, 0.08, 0.1, 0.08, 0.08, 0.05),
}
N_JOINTS = {"air-floating": 4, "planar-6dof": 6}
BASE_INDEX = {("air-floating", "a"): 2, ("air-floating", "b"): 2, ("planar-6dof", "a"): 3, ("planar-6dof", "b"): 3}
PRESET_ROOTS = [(n, r) for n in PRESETS for r in ROOTS]

# A small asymmetric robot with joint limits (n = 3): arm a is only its gripper.
LIMITED = {
    "name": "limited",
    "base": {"mass": 2.0, "inertia": 0.05, "length": 0.4, "com": 0.15},
    "arms": [
        {"links": [{"mass": 0.8, "inertia": 0.01, "length": 0.3}]},
        {"links": [{"mass": 0.6, "inertia": 0.02, "length": 0.25}, {"mass": 0.5, "inertia": 0.004, "length": 0.2}]},
    ],
    "grip": {"mass": 7.0, "inertia": 0.9},
    "joints": {"limits_deg": [[-10.0, 20.0], [-30.0, 40.0], [-50.0, 60.0]]},
}
LIMITED_WALK = {
    "a": (("gripper_a", "base", "b1", "gripper_b"), (0.3, 0.4, 0.25, 0.2)),
    "b": (("gripper_b", "b1", "base", "gripper_a"), (0.2, 0.25, 0.4, 0.3)),
}


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def cross2(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def expected_frames(body_names, root_name: str):
    """Frame names of a chain in creation order: universe, root frame, then per body (joint frame), body frame, tip."""
    names = ["universe", root_name, body_names[0]]
    for k, body in enumerate(body_names[1:], start=1):
        names += [f"phi{k}", body]
    return names + ["tip"]


def check_chain_structure(chain, robot_name: str, root: str, body_names, lengths):
    """Names, joint types and placements, frames (names, types, parents, placements) of a floating chain."""
    model = chain.model
    n = len(body_names) - 1
    assert model.name == f"{robot_name}@{root}"
    np.testing.assert_array_equal(model.gravity.linear, np.zeros(3))
    np.testing.assert_array_equal(model.gravity.angular, np.zeros(3))
    assert list(model.names) == ["universe", "root_x", "root_y", "root_theta"] + [f"phi{k}" for k in range(1, n + 1)]
    assert model.njoints == n + 4 and model.nq == model.nv == n + 3
    assert [j.shortname() for j in model.joints][1:] == ["JointModelPX", "JointModelPY"] + ["JointModelRZ"] * (n + 1)
    for j in range(1, 4):  # the root's three joints sit at the origin, one after the other
        assert model.parents[j] == j - 1
        np.testing.assert_array_equal(model.jointPlacements[j].homogeneous, np.eye(4))
    for k in range(1, n + 1):  # joint phi_k at the far end of body k-1, not rotated
        j = 3 + k
        assert model.parents[j] == j - 1
        np.testing.assert_array_equal(model.jointPlacements[j].rotation, np.eye(3))
        np.testing.assert_allclose(model.jointPlacements[j].translation, [lengths[k - 1], 0.0, 0.0], rtol=0, atol=1e-15)
    names = expected_frames(body_names, "root_theta")
    assert [f.name for f in model.frames] == names
    assert model.nframes == 2 * n + 4
    for i, frame in enumerate(model.frames):
        if i >= 2:  # one chain of frames, in creation order
            assert frame.parentFrame == i - 1, frame.name
    assert model.frames[1].type == pin.FrameType.JOINT and model.frames[1].parentJoint == 3
    for k, body in enumerate(body_names):
        frame = model.frames[model.getFrameId(body)]
        assert frame.type == pin.FrameType.BODY and frame.parentJoint == 3 + k
        np.testing.assert_array_equal(frame.placement.homogeneous, np.eye(4))
        if k:
            joint_frame = model.frames[model.getFrameId(f"phi{k}")]
            assert joint_frame.type == pin.FrameType.JOINT and joint_frame.parentJoint == 3 + k
    tip = model.frames[chain.tip_frame]
    assert chain.tip_frame == model.getFrameId("tip") == model.nframes - 1
    assert tip.name == "tip" and tip.type == pin.FrameType.OP_FRAME and tip.parentJoint == 3 + n
    np.testing.assert_array_equal(tip.placement.rotation, np.eye(3))
    np.testing.assert_allclose(tip.placement.translation, [lengths[-1], 0.0, 0.0], rtol=0, atol=1e-15)


@pytest.mark.parametrize(("name", "root"), PRESET_ROOTS)
def test_build_chain_model_structure_presets(name, root):
    """``build_chain`` on a preset: model name ``"{robot}@{root}"``, zero gravity, joint names and types,
    joint placements at the link lengths, frames named after the bodies (walk order of the TOML) plus ``"tip"``,
    one parent chain of frames, and the ChainModel fields ``n``, ``nv``, ``base_index``, ``idle``, ``bodies``."""
    robot = preset(name)
    for gripping in (True, False):
        chain = dyn.build_chain(robot, root=root, gripping=gripping)
        check_chain_structure(chain, name, root, WALK_NAMES[(name, root)], WALK_LENGTHS[name])
        assert chain.robot is robot
        assert chain.root == root and chain.gripping is gripping
        assert chain.n == N_JOINTS[name] and chain.nv == N_JOINTS[name] + 3
        assert chain.base_index == BASE_INDEX[(name, root)]
        assert chain.bodies[chain.base_index].name == "base"
        assert chain.idle == {"a": "b", "b": "a"}[root]
        assert tuple(b.name for b in chain.bodies) == WALK_NAMES[(name, root)]
        assert chain.bodies == robot.chain(root)
        data = chain.create_data()
        assert isinstance(data, pin.Data) and data.M.shape == (chain.nv, chain.nv)
        assert chain.create_data() is not data


@pytest.mark.parametrize("root", ROOTS)
def test_build_chain_model_structure_asymmetric_robot(root):
    """``build_chain`` on an asymmetric robot (different link lengths per arm, n = 3): the walk order and the
    joint placements follow the root, ``base_index`` is the length of the supporting arm (1 from a, 2 from b)."""
    robot = robot_from_dict(LIMITED)
    chain = dyn.build_chain(robot, root=root)
    names, lengths = LIMITED_WALK[root]
    check_chain_structure(chain, "limited", root, names, lengths)
    assert chain.n == 3 and chain.nv == 6
    assert chain.base_index == {"a": 1, "b": 2}[root]
    assert chain.bodies[chain.base_index].name == "base"


@pytest.mark.parametrize(("name", "root"), PRESET_ROOTS)
def test_build_chain_body_inertias(name, root):
    """The Pinocchio inertia on each joint: none on root_x/root_y; on root_theta the virtual grip inertia
    (1000 kg, 1e9 kg m^2) if gripping, else the supporting gripper's real one; then each body's own. Centre
    of mass on the link axis, in the plane (lever ``(c, 0, 0)``); rotational inertia ``I * eye(3)``."""
    robot = preset(name)
    bodies = robot.chain(root)
    for gripping in (True, False):
        model = dyn.build_chain(robot, root=root, gripping=gripping).model
        for j in range(3):
            assert model.inertias[j].mass == 0.0
        for k, body in enumerate(bodies):
            inertia = model.inertias[3 + k]
            m, rot = body.mass, body.inertia
            if k == 0 and gripping:
                m, rot = 1000.0, 1.0e9
            assert inertia.mass == pytest.approx(m, rel=1e-15)
            np.testing.assert_allclose(inertia.lever, [body.com_from_proximal, 0.0, 0.0], rtol=1e-15, atol=0)
            np.testing.assert_allclose(inertia.inertia, rot * np.eye(3), rtol=1e-12, atol=0)
    # the real supporting gripper of both presets: half its length from its tip (the default com), TOML masses
    first = dyn.build_chain(robot, root=root, gripping=False).model.inertias[3]
    assert first.mass == pytest.approx({"air-floating": 0.350, "planar-6dof": 0.5}[name], rel=1e-15)
    assert first.lever[0] == pytest.approx({"air-floating": 0.13597 / 2, "planar-6dof": 0.025}[name], rel=1e-14)


def test_build_chain_defaults_root_a_gripping():
    """``build_chain(robot)`` roots at arm ``a`` and grips: name ``"...@a"``, and the translational inertia is
    the total mass with the 1000 kg virtual gripper (0.565 + 9.690 + 0.565 + 0.350 + 1000 = 1011.17 kg)."""
    robot = preset("air-floating")
    chain = dyn.build_chain(robot)
    assert chain.root == "a" and chain.gripping is True
    assert chain.model.name == "air-floating@a"
    q = np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6, -0.7])
    H = dyn.compute_terms(chain, chain.create_data(), q, np.zeros(7)).H
    np.testing.assert_allclose(H[:2, :2], 1011.17 * np.eye(2), rtol=1e-12)
    np.testing.assert_allclose(H, planar_mass_matrix(robot, "a", True, q), rtol=1e-10, atol=1e-9)


def test_build_chain_free_uses_real_first_inertia():
    """``gripping=False``: the supporting gripper has its real inertia: total mass 11.52 kg (air-floating),
    and the whole ``H`` equals the kinetic-energy model with real masses."""
    robot = preset("air-floating")
    chain = dyn.build_chain(robot, root="b", gripping=False)
    q = np.array([0.3, 0.1, -1.2, 0.5, 0.6, -0.4, 1.1])
    H = dyn.compute_terms(chain, chain.create_data(), q, np.zeros(7)).H
    np.testing.assert_allclose(H[:2, :2], 11.52 * np.eye(2), rtol=1e-12)
    np.testing.assert_allclose(H, planar_mass_matrix(robot, "b", False, q), rtol=1e-12, atol=1e-14)


def test_chain_joint_limits_both_roots():
    """``ChainModel.joint_limits``: the robot's limits in radians from root a; from root b reversed in order
    and mirrored (``[lo, hi] -> [-hi, -lo]``): [[-10, 20], [-30, 40], [-50, 60]] deg becomes
    [[-60, 50], [-40, 30], [-20, 10]] deg. A preset without limits gives None."""
    robot = robot_from_dict(LIMITED)
    lim_a = dyn.build_chain(robot, root="a").joint_limits()
    lim_b = dyn.build_chain(robot, root="b").joint_limits()
    np.testing.assert_allclose(lim_a, np.radians([[-10.0, 20.0], [-30.0, 40.0], [-50.0, 60.0]]), rtol=1e-15)
    np.testing.assert_allclose(lim_b, np.radians([[-60.0, 50.0], [-40.0, 30.0], [-20.0, 10.0]]), rtol=1e-15)
    assert lim_a.shape == lim_b.shape == (3, 2)
    assert dyn.build_chain(preset("planar-6dof"), root="b").joint_limits() is None


@pytest.mark.parametrize("gripping", [True, False])
def test_rerooted_swaps_root_and_keeps_gripping(gripping):
    """``ChainModel.rerooted``: the same robot object, rooted at the other arm, with the same ``gripping``;
    re-rooting twice comes back to the first root. Checked on the model (name, walk order, inertia of root_theta)."""
    robot = robot_from_dict(LIMITED)
    chain = dyn.build_chain(robot, root="a", gripping=gripping)
    other = chain.rerooted()
    assert other.robot is robot
    assert other.root == "b" and other.gripping is gripping
    assert other.model.name == "limited@b"
    assert [f.name for f in other.model.frames] == expected_frames(LIMITED_WALK["b"][0], "root_theta")
    # root_theta carries the virtual 7 kg when gripping, else gripper b's real 0.5 kg
    assert other.model.inertias[3].mass == pytest.approx(7.0 if gripping else 0.5, rel=1e-15)
    back = other.rerooted()
    assert back.root == "a" and back.gripping is gripping and back.model.name == "limited@a"


# ---------------------------------------------------------------------------- fixed root


@pytest.mark.parametrize(("name", "root"), PRESET_ROOTS)
def test_fix_root_model_structure(name, root):
    """``fix_root``: model ``"{chain}-fixed"``, zero gravity, n revolute joints ``phi1..`` hanging from the
    universe, a ``"grip"`` frame on the universe at the root pose (rotation included), the supporting gripper's
    body frame at the same pose, one parent chain of frames, the tip frame; ``root_pose`` kept as floats."""
    chain, _ = chain_for(name, root)
    robot = chain.robot
    n = chain.n
    names = WALK_NAMES[(name, root)]
    lengths = WALK_LENGTHS[name]
    x, y, th = 0.25, -0.4, 2.2
    fixed = dyn.fix_root(chain, [x, y, th])
    model = fixed.model
    assert fixed.chain is chain
    assert isinstance(fixed.root_pose, np.ndarray) and fixed.root_pose.dtype == np.float64
    np.testing.assert_array_equal(fixed.root_pose, [x, y, th])
    assert model.name == f"{name}@{root}-fixed"
    np.testing.assert_array_equal(model.gravity.linear, np.zeros(3))
    np.testing.assert_array_equal(model.gravity.angular, np.zeros(3))
    assert list(model.names) == ["universe"] + [f"phi{k}" for k in range(1, n + 1)]
    assert model.njoints == n + 1 and model.nv == n
    assert [j.shortname() for j in model.joints][1:] == ["JointModelRZ"] * n
    assert [f.name for f in model.frames] == expected_frames(names, "grip")
    for i, frame in enumerate(model.frames):
        if i >= 1:
            assert frame.parentFrame == i - 1, frame.name
    grip = model.frames[1]
    assert grip.type == pin.FrameType.OP_FRAME and grip.parentJoint == 0
    np.testing.assert_allclose(grip.placement.rotation, rot_z(th), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(grip.placement.translation, [x, y, 0.0])
    first = model.frames[2]
    assert first.type == pin.FrameType.BODY and first.parentJoint == 0
    np.testing.assert_allclose(first.placement.homogeneous, grip.placement.homogeneous, rtol=0, atol=1e-15)
    # joint 1 at the far end of the held gripper, in the world; the others along their links
    np.testing.assert_allclose(model.jointPlacements[1].rotation, rot_z(th), rtol=0, atol=1e-15)
    np.testing.assert_allclose(model.jointPlacements[1].translation,
                               [x + lengths[0] * math.cos(th), y + lengths[0] * math.sin(th), 0.0], rtol=0, atol=1e-15)
    for k in range(2, n + 1):
        np.testing.assert_array_equal(model.jointPlacements[k].rotation, np.eye(3))
        np.testing.assert_allclose(model.jointPlacements[k].translation, [lengths[k - 1], 0.0, 0.0], rtol=0, atol=1e-15)
    for k, body in enumerate(names[1:], start=1):
        assert model.frames[model.getFrameId(body)].parentJoint == k
        assert model.frames[model.getFrameId(body)].type == pin.FrameType.BODY
        assert model.frames[model.getFrameId(f"phi{k}")].type == pin.FrameType.JOINT
    assert fixed.tip_frame == model.getFrameId("tip") == model.nframes - 1
    tip = model.frames[fixed.tip_frame]
    assert tip.type == pin.FrameType.OP_FRAME and tip.parentJoint == n
    np.testing.assert_allclose(tip.placement.translation, [lengths[-1], 0.0, 0.0], rtol=0, atol=1e-15)
    # the held gripper carries no inertia: nothing on the universe; the moving bodies their own
    assert model.inertias[0].mass == 0.0
    for k, body in enumerate(robot.chain(root)[1:], start=1):
        assert model.inertias[k].mass == pytest.approx(body.mass, rel=1e-15)
        np.testing.assert_allclose(model.inertias[k].lever, [body.com_from_proximal, 0.0, 0.0], rtol=1e-15, atol=0)
    data = fixed.create_data()
    assert isinstance(data, pin.Data) and data.M.shape == (n, n)
    # integer input is stored as floats
    fixed_int = dyn.fix_root(chain, [1, -2, 0])
    assert fixed_int.root_pose.dtype == np.float64
    np.testing.assert_array_equal(fixed_int.root_pose, [1.0, -2.0, 0.0])


@pytest.mark.parametrize(("name", "root"), PRESET_ROOTS)
def test_fix_root_frames_follow_planar_kinematics(name, root, rng):
    """After forward kinematics of the fixed model, every frame is where the planar kinematics of
    ``q = [root_pose, phi]`` puts it: the grip and the held gripper at the root pose (they do not move with
    the joints), joint ``k`` and body ``k`` at joint point ``k`` with angle ``theta + phi_1 + .. + phi_k``, the tip
    at the end. All in the plane z = 0."""
    chain, pdata = chain_for(name, root)
    robot = chain.robot
    names = WALK_NAMES[(name, root)]
    for _ in range(3):
        q, _ = random_state(rng, chain.n)
        fixed = dyn.fix_root(chain, q[:NX])
        fdata = fixed.create_data()
        pin.framesForwardKinematics(fixed.model, fdata, q[NX:])
        points, angles_, _ = planar_kinematics(robot, root, q)
        placements = {"grip": (points[0], angles_[0]), "tip": (points[-1], angles_[-1])}
        for k, body in enumerate(names):
            placements[body] = (points[k], angles_[k])
            if k:
                placements[f"phi{k}"] = (points[k], angles_[k])
        for frame_name, (p, a) in placements.items():
            M = fdata.oMf[fixed.model.getFrameId(frame_name)]
            np.testing.assert_allclose(M.translation, [p[0], p[1], 0.0], rtol=0, atol=1e-14, err_msg=frame_name)
            np.testing.assert_allclose(M.rotation, rot_z(a), rtol=0, atol=1e-14, err_msg=frame_name)
        np.testing.assert_allclose(fdata.oMf[fixed.tip_frame].translation[:2], dyn.tip_pose(chain, pdata, q)[:2],
                                   rtol=0, atol=1e-14)


@pytest.mark.parametrize(("name", "root"), PRESET_ROOTS)
def test_fix_root_dynamics_is_the_joint_block(name, root, rng):
    """The fixed model's own CRBA and nonlinear effects (Pinocchio on ``fixed.model``, not
    ``forward_dynamics_fixed``) equal the joint block of the floating chain at zero root velocity: ``H_m``
    (also the kinetic-energy model's lower-right block) and ``c_m``."""
    chain, pdata = chain_for(name, root)
    robot = chain.robot
    for _ in range(3):
        q, v = random_state(rng, chain.n)
        v[:NX] = 0.0
        fixed = dyn.fix_root(chain, q[:NX])
        fdata = fixed.create_data()
        H_fixed = pin.crba(fixed.model, fdata, q[NX:])
        c_fixed = pin.nonLinearEffects(fixed.model, fdata, q[NX:], v[NX:])
        terms = dyn.compute_terms(chain, pdata, q, v)
        H_ref = planar_mass_matrix(robot, root, False, q)[NX:, NX:]
        assert rel_err(np.triu(H_fixed), np.triu(H_ref)) < 1e-12
        assert rel_err(np.triu(H_fixed), np.triu(terms.H_m)) < 1e-12
        assert rel_err(c_fixed, terms.c_m) < 1e-11


# ---------------------------------------------------------------------------- frames in the plane


@pytest.mark.parametrize(("name", "root"), PRESET_ROOTS)
def test_all_joints_and_frames_lie_in_the_plane(name, root, rng):
    """The floating chain is planar: after forward kinematics every joint and frame has z = 0 and turns about z
    only; each body frame sits at its proximal joint point with the body's angle, the tip at the end."""
    chain, _ = chain_for(name, root)
    data = chain.create_data()
    names = WALK_NAMES[(name, root)]
    for _ in range(3):
        q, _ = random_state(rng, chain.n)
        pin.framesForwardKinematics(chain.model, data, q)
        points, angles_, _ = planar_kinematics(chain.robot, root, q)
        for M in list(data.oMi)[1:] + list(data.oMf):
            assert abs(M.translation[2]) < 1e-15
            np.testing.assert_allclose(M.rotation[2], [0.0, 0.0, 1.0], rtol=0, atol=1e-15)
        for k, body in enumerate(names):
            M = data.oMf[chain.model.getFrameId(body)]
            np.testing.assert_allclose(M.translation[:2], points[k], rtol=0, atol=1e-14)
            np.testing.assert_allclose(M.rotation, rot_z(angles_[k]), rtol=0, atol=1e-14)
        np.testing.assert_allclose(data.oMf[chain.tip_frame].rotation, rot_z(angles_[-1]), rtol=0, atol=1e-14)


# ---------------------------------------------------------------------------- tip kinematics


@pytest.mark.parametrize(("name", "root"), PRESET_ROOTS)
def test_full_tip_jacobian_root_columns(name, root, rng):
    """``tip_jacobian(full=True)``: shape (3, 3 + n); moving the root along x (y) moves the tip 1:1 along x (y)
    and leaves gamma alone; turning the root moves the tip by ``e_z x (tip - grip)`` and gamma by 1; the joint
    columns are the default (``full=False``) Jacobian; all equal central differences of ``tip_pose``."""
    chain, pdata = chain_for(name, root)
    n = chain.n
    for _ in range(3):
        q, _ = random_state(rng, n)
        J = dyn.tip_jacobian(chain, pdata, q, full=True)
        assert J.shape == (3, 3 + n)
        x_h = dyn.tip_pose(chain, pdata, q)
        r = x_h[:2] - q[:2]
        np.testing.assert_allclose(J[:, 0], [1.0, 0.0, 0.0], rtol=0, atol=1e-14)
        np.testing.assert_allclose(J[:, 1], [0.0, 1.0, 0.0], rtol=0, atol=1e-14)
        np.testing.assert_allclose(J[:, 2], [-r[1], r[0], 1.0], rtol=0, atol=1e-14)
        np.testing.assert_allclose(J[:, NX:], dyn.tip_jacobian(chain, pdata, q), rtol=0, atol=0)
        assert dyn.tip_jacobian(chain, pdata, q, full=False).shape == (3, n)
        J_fd = central_difference(lambda x: dyn.tip_pose(chain, pdata, x), q)
        np.testing.assert_allclose(J, J_fd, rtol=0, atol=1e-8)


@pytest.mark.parametrize(("name", "root"), PRESET_ROOTS)
def test_body_positions_contract(name, root, rng):
    """``body_positions``: shape (n + 2, 2); first row the grip point ``q[:2]``, last the tip of ``tip_pose``;
    consecutive points one link length apart (lengths from the TOML), the base's two joints a base length apart."""
    chain, pdata = chain_for(name, root)
    lengths = np.array(WALK_LENGTHS[name])
    for _ in range(3):
        q, _ = random_state(rng, chain.n)
        pts = dyn.body_positions(chain, pdata, q)
        assert pts.shape == (chain.n + 2, 2)
        np.testing.assert_allclose(pts[0], q[:2], rtol=0, atol=1e-15)
        np.testing.assert_allclose(pts[-1], dyn.tip_pose(chain, pdata, q)[:2], rtol=0, atol=1e-15)
        np.testing.assert_allclose(np.linalg.norm(np.diff(pts, axis=0), axis=1), lengths, rtol=1e-12)


@pytest.mark.parametrize(("name", "root"), PRESET_ROOTS)
def test_base_centre_is_midpoint_of_the_shoulders(name, root, rng):
    """``DynamicTerms.p_base``: shape (2,), the midpoint of the base's two joint points (planar kinematics,
    the base found by its name in the walk)."""
    chain, pdata = chain_for(name, root)
    k = WALK_NAMES[(name, root)].index("base")
    for _ in range(3):
        q, v = random_state(rng, chain.n)
        points, _, _ = planar_kinematics(chain.robot, root, q)
        p_base = dyn.compute_terms(chain, pdata, q, v).p_base
        assert p_base.shape == (2,)
        np.testing.assert_allclose(p_base, 0.5 * (points[k] + points[k + 1]), rtol=0, atol=1e-14)


@pytest.mark.parametrize(("name", "root"), PRESET_ROOTS)
def test_coupling_and_jacobian_match_compute_terms(name, root, rng):
    """``coupling_and_jacobian`` (CRBA + frame Jacobian, no velocity terms): ``H_sm`` equals the kinetic-energy
    model's upper-right block and ``compute_terms``' ``H_sm``; ``J_m`` equals central differences of ``tip_pose``
    and ``compute_terms``' ``J_m``. Shapes (3, n)."""
    chain, pdata = chain_for(name, root)
    data = chain.create_data()
    for _ in range(3):
        q, v = random_state(rng, chain.n)
        H_sm, J_m = dyn.coupling_and_jacobian(chain, data, q)
        assert H_sm.shape == J_m.shape == (3, chain.n)
        terms = dyn.compute_terms(chain, pdata, q, v)
        np.testing.assert_allclose(H_sm, terms.H_sm, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(J_m, terms.J_m, rtol=0, atol=1e-14)
        assert rel_err(H_sm, planar_mass_matrix(chain.robot, root, True, q)[:NX, NX:]) < 1e-10
        J_fd = central_difference(lambda phi: dyn.tip_pose(chain, pdata, np.concatenate([q[:NX], phi])), q[NX:])
        np.testing.assert_allclose(J_m, J_fd, rtol=0, atol=1e-8)


# ---------------------------------------------------------------------------- forward dynamics


@pytest.mark.parametrize(("name", "root"), PRESET_ROOTS)
def test_forward_dynamics_fext_and_zero_wrench(name, root, rng):
    """``forward_dynamics``: a work vector ``fext`` from ``external_forces`` gives the same numbers as none, also
    when reused for another wrench; ``wrench=None`` equals a zero wrench; after a call the work vector holds the
    wrench on the root body in its own frame (world force turned by ``-theta``, moment about z) and nothing else."""
    chain, pdata = chain_for(name, root, False)
    n = chain.n
    fext = dyn.external_forces(chain)
    for _ in range(3):
        q, v = random_state(rng, n)
        tau = rng.uniform(-1, 1, n)
        w1, w2 = rng.uniform(-2, 2, 3), rng.uniform(-2, 2, 3)
        a1 = dyn.forward_dynamics(chain, pdata, q, v, tau, w1)
        np.testing.assert_array_equal(dyn.forward_dynamics(chain, pdata, q, v, tau, w1, fext=fext), a1)
        a2 = dyn.forward_dynamics(chain, pdata, q, v, tau, w2, fext=fext)
        np.testing.assert_array_equal(a2, dyn.forward_dynamics(chain, pdata, q, v, tau, w2))
        assert np.linalg.norm(a2 - a1) > 1e-6  # the wrench really acts
        th = q[2]
        f_local = rot_z(th).T @ np.array([w2[0], w2[1], 0.0])
        np.testing.assert_allclose(fext[NX].linear, f_local, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(fext[NX].angular, [0.0, 0.0, w2[2]])
        for j in range(len(fext)):
            if j != NX:
                np.testing.assert_array_equal(fext[j].vector, np.zeros(6))
        a_none = dyn.forward_dynamics(chain, pdata, q, v, tau)
        a_zero = dyn.forward_dynamics(chain, pdata, q, v, tau, np.zeros(3))
        np.testing.assert_allclose(a_none, a_zero, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(dyn.forward_dynamics(chain, pdata, q, v, tau, None), a_none, rtol=0, atol=0)
        # an integer wrench is read as floats
        np.testing.assert_allclose(dyn.forward_dynamics(chain, pdata, q, v, tau, [1, -2, 0]),
                                   dyn.forward_dynamics(chain, pdata, q, v, tau, np.array([1.0, -2.0, 0.0])),
                                   rtol=1e-15, atol=0)


def test_root_wrench_hand_worked_at_quarter_turn():
    """Free air-floating robot at rest with the root turned by pi/2: a world force (1, 0) and (0, 1) enters as the
    local force (0, -1) and (1, 0) respectively (``R(pi/2)^T``); the centre of mass accelerates along the world
    force at F / 11.52 kg."""
    chain, pdata = chain_for("air-floating", "a", False)
    q = np.array([0.0, 0.0, np.pi / 2, 0.6, -0.6, -0.6, 0.6])
    v = np.zeros(7)
    fext = dyn.external_forces(chain)
    for F, local in (((1.0, 0.0, 0.0), (0.0, -1.0, 0.0)), ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0))):
        a = dyn.forward_dynamics(chain, pdata, q, v, np.zeros(4), np.array(F), fext=fext)
        np.testing.assert_allclose(fext[NX].linear, local, rtol=0, atol=1e-15)
        a_com = com_jacobian(chain.robot, "a", False, q) @ a
        np.testing.assert_allclose(a_com, np.array(F[:2]) / 11.52, rtol=1e-9, atol=1e-12)


def test_external_forces_one_zero_force_per_joint():
    """``external_forces``: a Pinocchio force vector with one zero force per joint, universe included (n + 4)."""
    for name, size in (("air-floating", 8), ("planar-6dof", 10)):
        chain, _ = chain_for(name)
        fext = dyn.external_forces(chain)
        assert isinstance(fext, pin.StdVec_Force)
        assert len(fext) == size == chain.model.njoints
        for f in fext:
            np.testing.assert_array_equal(f.vector, np.zeros(6))
        assert dyn.external_forces(chain) is not fext


# ---------------------------------------------------------------------------- momentum


@pytest.mark.parametrize(("name", "root", "gripping"), CASES, ids=CASE_IDS)
def test_momentum_of_rest_and_rigid_motion(name, root, gripping, rng):
    """Momenta of simple motions, from the body masses and inertias: at rest both are zero; the whole robot
    moving rigidly (root velocity ``(vx, vy, w)``, joints still) has linear momentum ``M (v_p + w e_z x (G - p))``,
    angular momentum about the centre of mass ``w sum_k (I_k + m_k |c_k - G|^2)`` and about the grip point that
    plus ``(G - p) x P``; a pure translation has ``P = M v`` and no angular momentum about G."""
    chain, pdata = chain_for(name, root, gripping)
    robot = chain.robot
    bodies = robot.chain(root)
    masses = np.array([b.mass for b in bodies])
    inertias = np.array([b.inertia for b in bodies])
    if gripping:
        masses[0], inertias[0] = robot.grip_mass, robot.grip_inertia
    M = masses.sum()
    for _ in range(3):
        q, _ = random_state(rng, chain.n)
        zero = np.zeros(chain.nv)
        np.testing.assert_array_equal(dyn.centroidal_momentum(chain, pdata, q, zero), np.zeros(3))
        np.testing.assert_array_equal(dyn.root_momentum(chain, pdata, q, zero), np.zeros(3))
        _, _, coms = planar_kinematics(robot, root, q)
        G = masses @ coms / M
        r = G - q[:2]
        for vx, vy, w in ((0.3, -0.7, 0.0), (0.2, 0.5, -0.4)):
            v = np.concatenate([[vx, vy, w], np.zeros(chain.n)])
            P = M * (np.array([vx, vy]) + w * np.array([-r[1], r[0]]))
            L_G = w * np.sum(inertias + masses * np.sum((coms - G) ** 2, axis=1))
            h = dyn.centroidal_momentum(chain, pdata, q, v)
            assert h.shape == (3,)
            np.testing.assert_allclose(h[:2], P, rtol=1e-12, atol=1e-12 * M)
            assert h[2] == pytest.approx(L_G, rel=1e-10, abs=1e-12 * M)
            p = dyn.root_momentum(chain, pdata, q, v)
            assert p.shape == (3,)
            np.testing.assert_allclose(p[:2], P, rtol=1e-12, atol=1e-12 * M)
            assert p[2] == pytest.approx(L_G + cross2(r, P), rel=1e-10, abs=1e-12 * M)
            if w == 0.0:
                assert abs(h[2]) < 1e-12 * M


@pytest.mark.parametrize(("name", "root", "gripping"), CASES, ids=CASE_IDS)
def test_root_momentum_is_kinetic_energy_model_rows(name, root, gripping, rng):
    """``root_momentum`` = first three rows of the kinetic-energy ``H`` times ``v`` (joints moving too)."""
    chain, pdata = chain_for(name, root, gripping)
    for _ in range(3):
        q, v = random_state(rng, chain.n)
        H_ref = planar_mass_matrix(chain.robot, root, gripping, q)
        p = dyn.root_momentum(chain, pdata, q, v)
        ref = H_ref[:NX] @ v
        assert rel_err(p[:2], ref[:2]) < 1e-10
        assert p[2] == pytest.approx(ref[2], rel=1e-9, abs=1e-12 * np.linalg.norm(ref))


# ---------------------------------------------------------------------------- re-rooting


@pytest.mark.parametrize(("x_h_angle", "expected"), [
    (3.0, 3.0 - np.pi),           # 3 + pi > pi: wraps down by 2 pi
    (-1.0, -1.0 + np.pi),         # no wrap needed
    (-7.0, -7.0 + 3 * np.pi),     # -7 + pi < -pi: wraps up by 2 pi
    (0.0, -np.pi),                # exactly pi: the range is [-pi, pi)
    (9.0, 9.0 - 3 * np.pi),       # 9 + pi > 3 pi: wraps down by 4 pi
])
def test_reroot_angle_hand_worked(x_h_angle, expected):
    """``reroot_configuration``: the new root angle is the old tip angle plus pi, wrapped into [-pi, pi)
    (hand-worked cases; the old tip angle is set by the root angle with joints summing to 0.5)."""
    chain, pdata = chain_for("air-floating", "a")
    phi = np.array([0.1, 0.2, -0.05, 0.25])  # sum 0.5
    q = np.concatenate([[0.1, -0.2, x_h_angle - 0.5], phi])
    q_new = dyn.reroot_configuration(chain, pdata, q)
    assert q_new[2] == pytest.approx(expected, abs=1e-12)
    assert -np.pi <= q_new[2] < np.pi
    points, _, _ = planar_kinematics(chain.robot, "a", q)
    np.testing.assert_allclose(q_new[:2], points[-1], rtol=0, atol=1e-14)
    np.testing.assert_array_equal(q_new[NX:], [-0.25, 0.05, -0.2, -0.1])
    assert q_new.shape == q.shape


@pytest.mark.parametrize(("name", "root"), PRESET_ROOTS)
def test_reroot_configuration_contract(name, root, rng):
    """``reroot_configuration`` for both presets: root at the old tip (planar kinematics), angle in [-pi, pi)
    and equal to the old tip angle + pi modulo 2 pi, joints reversed and negated (by hand); re-rooting twice
    gives the original pose with the root angle wrapped into [-pi, pi). Root angles up to +-3 pi."""
    chain, pdata = chain_for(name, root)
    other = chain.rerooted()
    odata = other.create_data()
    n = chain.n
    for _ in range(10):
        q, _ = random_state(rng, n)
        q[2] = rng.uniform(-3 * np.pi, 3 * np.pi)
        points, angles_, _ = planar_kinematics(chain.robot, root, q)
        q_new = dyn.reroot_configuration(chain, pdata, q)
        np.testing.assert_allclose(q_new[:2], points[-1], rtol=0, atol=1e-14)
        assert -np.pi <= q_new[2] < np.pi
        turns = (q_new[2] - (angles_[-1] + np.pi)) / (2 * np.pi)
        assert abs(turns - round(turns)) < 1e-12
        np.testing.assert_array_equal(q_new[NX:], [-q[NX + n - 1 - k] for k in range(n)])
        q_back = dyn.reroot_configuration(other, odata, q_new)
        np.testing.assert_allclose(q_back[:2], q[:2], rtol=0, atol=1e-13)
        assert -np.pi <= q_back[2] < np.pi
        turns = (q_back[2] - q[2]) / (2 * np.pi)
        assert abs(turns - round(turns)) < 1e-12
        np.testing.assert_array_equal(q_back[NX:], q[NX:])


# ---------------------------------------------------------------------------- DynamicTerms and helpers


def test_dynamic_terms_H_block_layout_and_schur_complements_hand_worked():
    """``DynamicTerms.H`` is ``[[H_s, H_sm], [H_sm^T, H_m]]``; ``H_star`` and ``c_star`` are eqs. 3-4, with
    hand-worked numbers: H_s = diag(2, 4, 5), H_sm = [[2, 0], [0, 4], [5, 5]], H_m = [[10, 1], [1, 20]]:
    H_sm^T H_s^-1 H_sm = [[2 + 5, 5], [5, 4 + 5]], so H* = [[3, -4], [-4, 11]]; c_s = (2, 8, 10), c_m = (1, 2):
    H_sm^T H_s^-1 c_s = (2 + 10, 8 + 10), so c* = (-11, -16)."""
    terms = dyn.DynamicTerms(
        H_s=np.diag([2.0, 4.0, 5.0]), H_sm=np.array([[2.0, 0.0], [0.0, 4.0], [5.0, 5.0]]),
        H_m=np.array([[10.0, 1.0], [1.0, 20.0]]), c_s=np.array([2.0, 8.0, 10.0]), c_m=np.array([1.0, 2.0]),
        J_m=np.zeros((3, 2)), x_h=np.zeros(3),
    )
    H = np.array([
        [2.0, 0.0, 0.0, 2.0, 0.0],
        [0.0, 4.0, 0.0, 0.0, 4.0],
        [0.0, 0.0, 5.0, 5.0, 5.0],
        [2.0, 0.0, 5.0, 10.0, 1.0],
        [0.0, 4.0, 5.0, 1.0, 20.0],
    ])
    np.testing.assert_array_equal(terms.H, H)
    np.testing.assert_allclose(terms.H_star(), [[3.0, -4.0], [-4.0, 11.0]], rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(terms.c_star(), [-11.0, -16.0], rtol=1e-14, atol=1e-14)
    assert terms.p_base is None


@pytest.mark.parametrize(("name", "root"), PRESET_ROOTS)
def test_schur_complements_against_inverse_and_aba(name, root, rng):
    """On the real chain (free): ``H_star`` is the inverse of the joint block of ``H^-1`` (block inversion), and
    the joint accelerations of ABA with no wrench solve ``H* phidd = tau - c*``; ``H`` is exactly symmetric."""
    chain, pdata = chain_for(name, root, False)
    for _ in range(3):
        q, v = random_state(rng, chain.n)
        tau = rng.uniform(-1, 1, chain.n)
        terms = dyn.compute_terms(chain, pdata, q, v)
        H = terms.H
        np.testing.assert_array_equal(H, H.T)
        assert rel_err(terms.H_star(), np.linalg.inv(np.linalg.inv(H)[NX:, NX:])) < 1e-9
        phidd = dyn.forward_dynamics(chain, pdata, q, v, tau)[NX:]
        assert rel_err(terms.H_star() @ phidd, tau - terms.c_star()) < 1e-9


def test_symmetric_uses_the_upper_triangle():
    """``_symmetric`` mirrors the upper triangle (diagonal once): [[1, 2, 3], [7, 4, 5], [8, 9, 6]] becomes
    [[1, 2, 3], [2, 4, 5], [3, 5, 6]]."""
    M = np.array([[1.0, 2.0, 3.0], [7.0, 4.0, 5.0], [8.0, 9.0, 6.0]])
    np.testing.assert_array_equal(dyn._symmetric(M), [[1.0, 2.0, 3.0], [2.0, 4.0, 5.0], [3.0, 5.0, 6.0]])
