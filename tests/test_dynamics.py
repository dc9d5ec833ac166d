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
