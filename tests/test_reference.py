"""Physics against references built in this file, independent of the code under test.

Nothing here recomputes an expected value with the package function that
produced it. The references are:

1. **Hand-worked numbers** for the spring-damper of paper eq. 24
   (:class:`SpringDamperGrip`) and the holding limits (:class:`GripLimits`).
2. **Closed forms of a planar rigid-body chain**, written out below with numpy
   (no Pinocchio): centre-of-mass positions as functions of ``q``, their
   velocity Jacobians, ``H = sum_b m_b Jv_b^T Jv_b + I_b Jw_b^T Jw_b``, the
   nonlinear term ``c = sum_b m_b Jv_b^T (Jv_b' v)``, Newton-Euler sums for the
   root wrench, and the textbook double pendulum. They are compared with
   :func:`dynamics.compute_terms`, :func:`grip_reaction`, :func:`forward_dynamics`,
   :func:`forward_dynamics_fixed`, :func:`root_momentum`, :func:`centroidal_momentum`
   on a tiny robot given as a TOML-like mapping, to 1e-10 relative.
3. **Newton's law on logged runs**: for short walks (both engines, both grip
   models, both reactionless axes) and a single rigid-grip phase, the robot's
   linear momentum and its angular momentum about the grip point, computed by
   our own forward kinematics from the logged ``q, v``, are finite-differenced
   in time and compared with the logged reactions, mapped to the world with the
   terrain's own tangent and normal at the supporting grip point
   (``terrain.tangent`` / ``terrain.normal`` at ``q[0]`` of the phase), not with
   the package's surface rotation and the angle the gait chose.

Planar conventions used by every reference below (SPEC sections 2 and 7, and
the docstrings of ``dynamics`` and ``robot``): the chain is walked from the
supporting gripper's grip point ``(x, y)``; body 0 (the supporting gripper) has
angle ``theta = q[2]``, body ``i`` has angle ``theta_i = theta + phi_1 + ... +
phi_i``; body ``i`` starts at joint point ``p_i`` (``p_0`` the grip point), its
centre of mass is ``p_i + c_i e(theta_i)`` and the next joint point is ``p_i +
L_i e(theta_i)``, with ``e(a) = (cos a, sin a)``; ``c_i`` is measured from the
end the walk enters (``length - com`` for the links of the supporting arm,
which are walked from their outer ends). The idling tip is the far end of the
last body. There is no gravity.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from planar_engines import planar_run

from reactionless import dynamics as dyn
from reactionless.config import GripConfig
from reactionless.control import ComputedTorqueServo, TaskPriorityRNS
from reactionless.gait import WalkConfig, place_robot, walk
from reactionless.reaction import GripLimits, RigidGrip, SpringDamperGrip
from reactionless.robot import robot_from_dict
from reactionless.simulation import Outcome, SimSettings
from reactionless.surface import PolylineSurface
from reactionless.trajectory import plan_swing

NX = 3
DT = 1e-3
KP = KC = 3000.0  # paper eq. 24, SI units per component


def assert_close(actual, expected, rtol, what=""):
    """``max |actual - expected| <= rtol * max |expected|`` (relative to the block's largest entry)."""
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape, (what, actual.shape, expected.shape)
    scale = float(np.max(np.abs(expected)))
    assert scale > 0.0, f"{what}: the reference is all zeros, the comparison would be empty"
    err = float(np.max(np.abs(actual - expected)))
    assert err <= rtol * scale, f"{what}: max error {err:.3g} > {rtol:g} x {scale:.3g}"


# =============================================================================== 1. eq. 24 and limits


def test_spring_damper_force_per_component_hand_worked():
    """``SpringDamperGrip.force`` = -kp (x_s - anchor) - kc xd_s, per component, against numbers worked by hand.

    kp = (100, 200, 5), kc = (10, 20, 0.5), anchor (1.0, 0.25, 0.1), x_s (1.5, -0.25, 0.3),
    xd_s (0.2, -0.1, 0.04): dx = (0.5, -0.5, 0.2), so the spring gives (-50, 100, -1.0) and
    the damper (-2, 2, -0.02). Each term is also checked alone, so a sign error in
    either one fails. Exact to rounding (1e-12).
    """
    grip = SpringDamperGrip(kp=[100.0, 200.0, 5.0], kc=[10.0, 20.0, 0.5])
    anchor = np.array([1.0, 0.25, 0.1])
    x_s = np.array([1.5, -0.25, 0.3])
    xd_s = np.array([0.2, -0.1, 0.04])
    # spring alone (at rest): pulls the gripper back towards the anchor
    np.testing.assert_allclose(grip.force(x_s, np.zeros(3), anchor), [-50.0, 100.0, -1.0], rtol=0, atol=1e-12)
    # damper alone (at the anchor): opposes the velocity
    np.testing.assert_allclose(grip.force(anchor, xd_s, anchor), [-2.0, 2.0, -0.02], rtol=0, atol=1e-12)
    # both
    np.testing.assert_allclose(grip.force(x_s, xd_s, anchor), [-52.0, 102.0, -1.02], rtol=0, atol=1e-12)
    # the anchor matters: the same x_s about a zero anchor is a different force
    np.testing.assert_allclose(grip.force(x_s, np.zeros(3), np.zeros(3)), [-150.0, 50.0, -1.5], rtol=0, atol=1e-12)


def test_spring_damper_force_scalar_gains_hand_worked():
    """Scalar gains apply to all three components: the paper's kp = kc = 3000 on a 1 mm / 2 mm/s / 1 mrad state.

    x_s - anchor = (1e-3, -2e-3, 1e-3), xd_s = (0, 2e-3, -1e-3): F = (-3, 6 - 6, -3 + 3) = (-3, 0, 0).
    """
    grip = SpringDamperGrip(kp=KP, kc=KC)
    anchor = np.array([0.2, -0.1, 1.0])
    F = grip.force(anchor + np.array([1e-3, -2e-3, 1e-3]), np.array([0.0, 2e-3, -1e-3]), anchor)
    np.testing.assert_allclose(F, [-3.0, 0.0, 0.0], rtol=0, atol=1e-12)


def test_grip_limits_hand_worked():
    """``GripLimits.loads / margin / exceeded`` against hand-worked numbers (tangential 2 N, pull-out 4 N, moment 0.5 N m).

    Surface-frame forces (F_t, F_n, M); a positive F_n pushes into the rock and
    never counts as pull-out, a negative one beyond 4 N does. Limits are strict.
    """
    lim = GripLimits(tangential=2.0, pull_out=4.0, moment=0.5)
    assert lim.limited
    # (1, -2, 0.25): half of every limit
    np.testing.assert_allclose(lim.loads([1.0, -2.0, 0.25]), [0.5, 0.5, 0.5], rtol=0, atol=1e-15)
    assert lim.margin([1.0, -2.0, 0.25]) == pytest.approx(0.5, abs=1e-15)
    assert lim.exceeded([1.0, -2.0, 0.25]) is None
    # (-1.5, 3, -0.1): |F_t| / 2 = 0.75, pushing -> 0, |M| / 0.5 = 0.2; margin 0.25
    np.testing.assert_allclose(lim.loads([-1.5, 3.0, -0.1]), [0.75, 0.0, 0.2], rtol=0, atol=1e-15)
    assert lim.margin([-1.5, 3.0, -0.1]) == pytest.approx(0.25, abs=1e-15)
    # pushing hard into the rock is never pull-out
    np.testing.assert_allclose(lim.loads([0.0, 100.0, 0.0]), [0.0, 0.0, 0.0], rtol=0, atol=0)
    assert lim.margin([0.0, 100.0, 0.0]) == 1.0
    assert lim.exceeded([0.0, 100.0, 0.0]) is None
    # pulling 5 N out: load 1.25, margin -0.25, exceeded as pull-out
    np.testing.assert_allclose(lim.loads([0.0, -5.0, 0.0]), [0.0, 1.25, 0.0], rtol=0, atol=1e-15)
    assert lim.margin([0.0, -5.0, 0.0]) == pytest.approx(-0.25, abs=1e-15)
    assert "pull-out" in lim.exceeded([0.0, -5.0, 0.0])
    # exactly at every limit: margin 0, not exceeded (strict)
    assert lim.margin([-2.0, -4.0, 0.5]) == pytest.approx(0.0, abs=1e-15)
    assert lim.exceeded([-2.0, -4.0, 0.5]) is None
    assert lim.exceeded([2.0, -4.0, -0.5]) is None
    # each limit alone, either sign where the sign does not matter
    assert "tangential" in lim.exceeded([2.5, 0.0, 0.0])
    assert "tangential" in lim.exceeded([-2.5, 0.0, 0.0])
    assert "moment" in lim.exceeded([0.0, 0.0, 0.6])
    assert "moment" in lim.exceeded([0.0, 0.0, -0.6])
    np.testing.assert_allclose(lim.loads([0.0, 0.0, -0.6]), [0.0, 0.0, 1.2], rtol=0, atol=1e-15)
    # no limit by default
    free = GripLimits()
    assert not free.limited
    np.testing.assert_array_equal(free.loads([5.0, -7.0, 3.0]), [0.0, 0.0, 0.0])
    assert free.exceeded([1e9, -1e9, 1e9]) is None


# =============================================================================== 2. closed forms


def e(a):
    """Unit vector(s) along angle(s) ``a``: shape ``a.shape + (2,)``."""
    a = np.asarray(a, dtype=float)
    return np.stack([np.cos(a), np.sin(a)], axis=-1)


def e_perp(a):
    """``e(a)`` turned by +90 deg, i.e. ``d e / d a``."""
    a = np.asarray(a, dtype=float)
    return np.stack([-np.sin(a), np.cos(a)], axis=-1)


def cross2(a, b):
    """z-component of the cross product of planar vectors (last axis)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def kinematics(bodies, Q, V):
    """Planar forward kinematics of a chain of ``bodies`` = [(m, I, L, c), ...], vectorised over samples.

    ``Q, V``: (N, 3 + n). Returns body angles ``th`` (N, B), angular rates ``om`` (N, B),
    joint points ``pts`` (N, B + 1, 2) (grip point, every joint, tip), centres of mass
    ``com`` (N, B, 2) and their velocities ``vcom`` (N, B, 2)::

        th_i = theta + phi_1 + ... + phi_i          om_i = theta' + phi_1' + ... + phi_i'
        p_0 = (x, y),  p_{i+1} = p_i + L_i e(th_i)  com_i = p_i + c_i e(th_i)
        p_{i+1}' = p_i' + L_i om_i e_perp(th_i)     com_i' = p_i' + c_i om_i e_perp(th_i)
    """
    Q, V = np.atleast_2d(Q), np.atleast_2d(V)
    N = Q.shape[0]
    th = Q[:, 2:3] + np.concatenate([np.zeros((N, 1)), np.cumsum(Q[:, NX:], axis=1)], axis=1)
    om = V[:, 2:3] + np.concatenate([np.zeros((N, 1)), np.cumsum(V[:, NX:], axis=1)], axis=1)
    p, pd = Q[:, :2], V[:, :2]
    pts, com, vcom = [p], [], []
    for i, (_, _, L, c) in enumerate(bodies):
        com.append(p + c * e(th[:, i]))
        vcom.append(pd + c * om[:, i:i + 1] * e_perp(th[:, i]))
        p = p + L * e(th[:, i])
        pd = pd + L * om[:, i:i + 1] * e_perp(th[:, i])
        pts.append(p)
    return th, om, np.stack(pts, 1), np.stack(com, 1), np.stack(vcom, 1)


def jacobians(bodies, Q, V):
    """Centre-of-mass Jacobians ``Jv`` (N, B, 2, nv), angular ``Jw`` (B, nv), and ``Jv' v`` (N, B, 2).

    Column 0 (1) is x (y): it moves every centre of mass by e_x (e_y). Column
    ``2 + j`` is angular coordinate ``a_j`` (``theta`` for j = 0, else ``phi_j``): it
    turns bodies i >= j, so

        d com_i / d a_j = sum_{k=j}^{i-1} L_k e_perp(th_k) + c_i e_perp(th_i),   d th_i / d a_j = 1.

    ``Jw`` is constant, so the rotational bias vanishes; the translational one is the
    centripetal acceleration of the centre of mass at zero generalised acceleration:

        Jv_i' v = - sum_{k<i} L_k om_k^2 e(th_k) - c_i om_i^2 e(th_i).
    """
    Q, V = np.atleast_2d(Q), np.atleast_2d(V)
    N, nv = Q.shape
    B = len(bodies)
    th, om, _, _, _ = kinematics(bodies, Q, V)
    Jv = np.zeros((N, B, 2, nv))
    Jw = np.zeros((B, nv))
    bias = np.zeros((N, B, 2))
    for i, (_, _, _, c) in enumerate(bodies):
        Jv[:, i, 0, 0] = 1.0
        Jv[:, i, 1, 1] = 1.0
        for j in range(i + 1):
            col = c * e_perp(th[:, i])
            for k in range(j, i):
                col = col + bodies[k][2] * e_perp(th[:, k])
            Jv[:, i, :, 2 + j] = col
            Jw[i, 2 + j] = 1.0
        acc = -c * om[:, i:i + 1] ** 2 * e(th[:, i])
        for k in range(i):
            acc = acc - bodies[k][2] * om[:, k:k + 1] ** 2 * e(th[:, k])
        bias[:, i] = acc
    return Jv, Jw, bias


def mass_matrix_and_bias(bodies, Q, V):
    """``H`` (N, nv, nv) and ``c`` (N, nv) of Lagrange's equations ``H q'' + c = Q_gen``.

    Kinetic energy ``T = 1/2 sum_b m_b |Jv_b v|^2 + I_b (Jw_b v)^2`` gives
    ``H = sum_b m_b Jv_b^T Jv_b + I_b Jw_b^T Jw_b``. With ``com_b'' = Jv_b q'' + Jv_b' v`` and
    ``om_b' = Jw_b q''`` (planar: no gyroscopic term), d'Alembert's principle
    ``sum_b Jv_b^T m_b com_b'' + Jw_b^T I_b om_b' = Q_gen`` gives ``c = sum_b m_b Jv_b^T (Jv_b' v)``.
    """
    Jv, Jw, bias = jacobians(bodies, Q, V)
    m = np.array([b[0] for b in bodies])
    inertia = np.array([b[1] for b in bodies])
    H = np.einsum("b,nbki,nbkj->nij", m, Jv, Jv) + np.einsum("b,bi,bj->ij", inertia, Jw, Jw)[None]
    c = np.einsum("b,nbki,nbk->ni", m, Jv, bias)
    return H, c


def closed_form(bodies, q, v):
    """``H``, ``c`` at one state."""
    H, c = mass_matrix_and_bias(bodies, q, v)
    return H[0], c[0]


def momenta(bodies, Q, V):
    """Linear momentum ``P`` (N, 2) and angular momentum about the grip point ``L_O`` (N,).

    ``P = sum_b m_b com_b'``, ``L_O = sum_b m_b (com_b - p_0) x com_b' + I_b om_b``.
    """
    _, om, _, com, vcom = kinematics(bodies, Q, V)
    m = np.array([b[0] for b in bodies])
    inertia = np.array([b[1] for b in bodies])
    P = np.einsum("b,nbk->nk", m, vcom)
    L = np.einsum("b,nb->n", m, cross2(com - np.atleast_2d(Q)[:, None, :2], vcom)) + om @ inertia
    return P, L


def newton_euler_root_wrench(bodies, q, v, qdd):
    """Generalised force on ``(x, y, theta)`` from Newton-Euler: body by body, not through ``H``.

    Each body's centre of mass accelerates at
    ``a_i = p_i'' + c_i (al_i e_perp(th_i) - om_i^2 e(th_i))`` with
    ``p_{i+1}'' = p_i'' + L_i (al_i e_perp(th_i) - om_i^2 e(th_i))``, ``p_0'' = (x'', y'')``,
    ``al_i = theta'' + phi_1'' + ... + phi_i''``. The force the surface must apply at the
    grip point is ``sum m_i a_i``; its moment about the grip point
    ``sum (com_i - p_0) x m_i a_i + I_i al_i``.
    """
    th, om, _, com, _ = kinematics(bodies, q, v)
    th, om, com = th[0], om[0], com[0]
    al = qdd[2] + np.concatenate([[0.0], np.cumsum(qdd[NX:])])
    acc_p = np.array(qdd[:2], dtype=float)
    F = np.zeros(2)
    M = 0.0
    for i, (m, inertia, L, c) in enumerate(bodies):
        local = al[i] * e_perp(th[i]) - om[i] ** 2 * e(th[i])
        a_i = acc_p + c * local
        F += m * a_i
        M += m * cross2(com[i] - q[:2], a_i) + inertia * al[i]
        acc_p = acc_p + L * local
    return np.array([F[0], F[1], M])


# A tiny robot: one link on arm a (its gripper), two on arm b; centres of mass off the
# midpoints where a wrong "length - com" would show; a small virtual grip inertia so
# that H_s does not swamp the rest.
TINY = {
    "name": "tiny",
    "grip": {"mass": 7.0, "inertia": 0.9},
    "base": {"mass": 2.0, "inertia": 0.05, "length": 0.4, "com": 0.15},  # com from arm a's shoulder
    "arms": [
        {"links": [{"mass": 0.8, "inertia": 0.01, "length": 0.3, "com": 0.1}]},  # gripper a
        {"links": [
            {"mass": 0.6, "inertia": 0.02, "length": 0.25},  # link b1, com at its midpoint 0.125
            {"mass": 0.5, "inertia": 0.004, "length": 0.2, "com": 0.05},  # gripper b
        ]},
    ],
}
# The same robot walked by hand, (m, I, L, c from the end the walk enters), base index:
TINY_BODIES = {
    # from gripper a: gripper a (walked from its tip: c = 0.3 - 0.1), base, b1, gripper b
    ("a", True): ([(7.0, 0.9, 0.3, 0.2), (2.0, 0.05, 0.4, 0.15), (0.6, 0.02, 0.25, 0.125), (0.5, 0.004, 0.2, 0.05)], 1),
    ("a", False): ([(0.8, 0.01, 0.3, 0.2), (2.0, 0.05, 0.4, 0.15), (0.6, 0.02, 0.25, 0.125), (0.5, 0.004, 0.2, 0.05)], 1),
    # from gripper b: gripper b (c = 0.2 - 0.05), b1 (walked inward: c = 0.25 - 0.125), base (c = 0.4 - 0.15), gripper a
    ("b", True): ([(7.0, 0.9, 0.2, 0.15), (0.6, 0.02, 0.25, 0.125), (2.0, 0.05, 0.4, 0.25), (0.8, 0.01, 0.3, 0.1)], 2),
    ("b", False): ([(0.5, 0.004, 0.2, 0.15), (0.6, 0.02, 0.25, 0.125), (2.0, 0.05, 0.4, 0.25), (0.8, 0.01, 0.3, 0.1)], 2),
}
TINY_CASES = list(TINY_BODIES)
TINY_IDS = [f"{r}-{'grip' if g else 'free'}" for r, g in TINY_CASES]

# Hand-picked states with every velocity non-zero (so the c terms are exercised).
STATES = [
    (np.array([0.3, -0.2, 1.1, 0.7, -1.3, 0.4]), np.array([0.5, -0.3, 0.8, -1.2, 0.9, 1.5])),
    (np.array([-0.1, 0.4, -2.5, 2.0, 0.3, -0.9]), np.array([-0.2, 0.7, -1.1, 0.6, -2.0, 0.8])),
    (np.array([0.0, 0.0, math.pi / 2, -0.26, -1.83, 0.52]), np.array([0.0, 0.0, 0.0, 0.4, -0.6, 1.1])),
]


@functools.lru_cache(maxsize=None)
def tiny_chain(root: str, gripping: bool):
    chain = dyn.build_chain(robot_from_dict(TINY), root=root, gripping=gripping)
    return chain, chain.create_data()


def test_reference_nonlinear_term_matches_christoffel_symbols():
    """Sanity of the reference itself: ``c = sum m Jv^T (Jv' v)`` equals ``sum_ij Gamma_kij v_i v_j``.

    Christoffel symbols ``Gamma_kij = 1/2 (dH_ki/dq_j + dH_kj/dq_i - dH_ij/dq_k)`` from central
    differences (h = 1e-6) of the closed-form ``H`` (no package code involved); agreement to
    1e-7 relative (the differences' O(h^2) and rounding).
    """
    bodies, _ = TINY_BODIES[("a", True)]
    for q, v in STATES:
        nv = q.size
        dH = np.zeros((nv, nv, nv))  # dH[:, :, k] = dH / dq_k
        for k in range(nv):
            dq = np.zeros(nv)
            dq[k] = 1e-6
            dH[:, :, k] = (closed_form(bodies, q + dq, v)[0] - closed_form(bodies, q - dq, v)[0]) / 2e-6
        gamma = 0.5 * (dH + np.transpose(dH, (0, 2, 1)) - np.transpose(dH, (2, 0, 1)))
        c_christoffel = np.einsum("kij,i,j->k", gamma, v, v)
        assert_close(closed_form(bodies, q, v)[1], c_christoffel, 1e-7, "c vs Christoffel")


@pytest.mark.parametrize(("root", "gripping"), TINY_CASES, ids=TINY_IDS)
def test_compute_terms_equals_closed_form(root, gripping):
    """``compute_terms``: H_s, H_sm, H_m, c_s, c_m against the closed form (1e-10 relative per block).

    Tiny robot of ``TINY`` (n = 3), rooted at either gripper, with the virtual grip
    inertia (7 kg, 0.9 kg m^2) or the real one; states with all velocities non-zero.
    """
    chain, data = tiny_chain(root, gripping)
    bodies, _ = TINY_BODIES[(root, gripping)]
    assert chain.n == 3 and chain.nv == 6
    for q, v in STATES:
        H, c = closed_form(bodies, q, v)
        terms = dyn.compute_terms(chain, data, q, v)
        assert_close(terms.H_s, H[:NX, :NX], 1e-10, "H_s")
        assert_close(terms.H_sm, H[:NX, NX:], 1e-10, "H_sm")
        assert_close(terms.H_m, H[NX:, NX:], 1e-10, "H_m")
        assert_close(terms.c_s, c[:NX], 1e-10, "c_s")
        assert_close(terms.c_m, c[NX:], 1e-10, "c_m")
        # the translational block is the total mass: the virtual grip mass when gripping
        total = sum(b[0] for b in bodies)
        np.testing.assert_allclose(terms.H_s[:2, :2], total * np.eye(2), rtol=1e-12, atol=1e-12 * total)
        # hand sums: real masses 0.8 + 2.0 + 0.6 + 0.5 = 3.9; gripping swaps the supporting gripper's for 7
        assert total == pytest.approx({("a", True): 10.1, ("b", True): 10.4}.get((root, gripping), 3.9), abs=1e-12)


@pytest.mark.parametrize("root", ["a", "b"])
def test_tip_pose_jacobian_and_base_centre_equal_closed_form(root):
    """Tip pose ``x_h``, ``J_m``, joint points and the base's centre against hand-derived kinematics (1e-12).

    ``x_h = (p_{B}, theta + sum phi)``; ``J_m`` column j (joint phi_j turns bodies j..B-1 about p_j):
    ``d tip / d phi_j = sum_{k>=j} L_k e_perp(th_k)``, ``d gamma / d phi_j = 1``; the base's
    centre is its joint point plus half its length along it.
    """
    chain, data = tiny_chain(root, True)
    bodies, base_index = TINY_BODIES[(root, True)]
    for q, v in STATES:
        th, _, pts, _, _ = kinematics(bodies, q, v)
        th, pts = th[0], pts[0]
        J_m = np.zeros((3, chain.n))
        for j in range(1, len(bodies)):
            J_m[:2, j - 1] = sum(bodies[k][2] * e_perp(th[k]) for k in range(j, len(bodies)))
            J_m[2, j - 1] = 1.0
        x_h = np.array([pts[-1, 0], pts[-1, 1], q[2] + np.sum(q[NX:])])
        p_base = pts[base_index] + 0.5 * bodies[base_index][2] * e(th[base_index])
        terms = dyn.compute_terms(chain, data, q, v)
        np.testing.assert_allclose(terms.x_h, x_h, rtol=0, atol=1e-12)
        np.testing.assert_allclose(dyn.tip_pose(chain, data, q), x_h, rtol=0, atol=1e-12)
        np.testing.assert_allclose(terms.J_m, J_m, rtol=0, atol=1e-12)
        np.testing.assert_allclose(terms.p_base, p_base, rtol=0, atol=1e-12)
        np.testing.assert_allclose(dyn.body_positions(chain, data, q), pts, rtol=0, atol=1e-12)


def test_double_pendulum_textbook_formulas():
    """With the supporting gripper held still, one link per arm is the textbook double pendulum.

    Robot: gripper a (held), base (m1, I1, L1, c1 from arm a's shoulder), gripper b (m2, I2,
    c2). Joint 1 at the held gripper's inner end, joint 2 between base and gripper b::

        H_m = [[I1 + m1 c1^2 + I2 + m2 (L1^2 + c2^2 + 2 L1 c2 cos phi2), I2 + m2 (c2^2 + L1 c2 cos phi2)],
               [I2 + m2 (c2^2 + L1 c2 cos phi2),                          I2 + m2 c2^2]]
        c_m = [-m2 L1 c2 sin phi2 (2 phi1' phi2' + phi2'^2),  m2 L1 c2 sin phi2 phi1'^2]

    Checked: ``compute_terms`` (H_m, c_m at zero root velocity) and
    :func:`forward_dynamics_fixed` (``H_m phidd = tau - c_m``), to 1e-10 relative.
    """
    m1, I1, L1, c1 = 3.0, 0.07, 0.5, 0.2
    m2, I2, c2 = 1.2, 0.015, 0.11
    robot = robot_from_dict({
        "name": "double-pendulum",
        "base": {"mass": m1, "inertia": I1, "length": L1, "com": c1},
        "arms": [{"links": [{"mass": 0.4, "inertia": 0.003, "length": 0.2}]},
                 {"links": [{"mass": m2, "inertia": I2, "length": 0.3, "com": c2}]}],
    })
    chain = dyn.build_chain(robot, root="a")
    data = chain.create_data()
    for root_pose, phi, phid, tau in [
        ((0.1, -0.3, 0.4), (0.9, -1.4), (0.7, -1.3), (0.02, -0.05)),
        ((0.0, 0.0, -2.0), (-2.2, 2.7), (-1.5, 0.4), (-0.3, 0.1)),
    ]:
        p2, (w1, w2) = phi[1], phid
        h12 = I2 + m2 * (c2 ** 2 + L1 * c2 * math.cos(p2))
        H_m = np.array([[I1 + m1 * c1 ** 2 + I2 + m2 * (L1 ** 2 + c2 ** 2 + 2 * L1 * c2 * math.cos(p2)), h12],
                        [h12, I2 + m2 * c2 ** 2]])
        c_m = np.array([-m2 * L1 * c2 * math.sin(p2) * (2 * w1 * w2 + w2 ** 2), m2 * L1 * c2 * math.sin(p2) * w1 ** 2])
        q = np.array([*root_pose, *phi])
        v = np.array([0.0, 0.0, 0.0, *phid])
        terms = dyn.compute_terms(chain, data, q, v)
        assert_close(terms.H_m, H_m, 1e-10, "H_m")
        assert_close(terms.c_m, c_m, 1e-10, "c_m")
        fixed = dyn.fix_root(chain, np.array(root_pose))
        phidd = dyn.forward_dynamics_fixed(fixed, fixed.create_data(), np.array(phi), np.array(phid), np.array(tau))
        assert_close(phidd, np.linalg.solve(H_m, np.array(tau) - c_m), 1e-10, "phidd (fixed root)")


@pytest.mark.parametrize(("root", "gripping"), TINY_CASES, ids=TINY_IDS)
def test_grip_reaction_equals_newton_euler(root, gripping):
    """``grip_reaction`` (RNEA, xdd_s = 0) against Newton-Euler body sums: force sum m a, moment about the grip point.

    The root may move (spring grip: ``v[:3] != 0``); only its acceleration is zero.
    Also ``H_sm phidd + c_s`` of the closed form. 1e-10 relative.
    """
    chain, data = tiny_chain(root, gripping)
    bodies, _ = TINY_BODIES[(root, gripping)]
    for (q, v), phidd in zip(STATES, [np.array([1.3, -0.4, 2.2]), np.array([-0.8, 1.9, 0.5]), np.array([0.2, 0.0, -1.0])]):
        F = dyn.grip_reaction(chain, data, q, v, phidd)
        F_ne = newton_euler_root_wrench(bodies, q, v, np.concatenate([np.zeros(NX), phidd]))
        assert_close(F, F_ne, 1e-10, "grip reaction vs Newton-Euler")
        H, c = closed_form(bodies, q, v)
        assert_close(F, H[:NX, NX:] @ phidd + c[:NX], 1e-10, "grip reaction vs H_sm phidd + c_s")


@pytest.mark.parametrize(("root", "gripping"), TINY_CASES, ids=TINY_IDS)
def test_forward_dynamics_equals_closed_form(root, gripping):
    """``forward_dynamics`` (ABA) solves the closed form ``H a = [F_s; tau] - c`` (1e-10 relative).

    ``F_s`` = (fx, fy, mz): world force at the grip point and moment, the generalised
    force on ``(x, y, theta)`` (a force at the grip point has no moment about it);
    ``wrench=None`` is ``F_s = 0``. The Newton-Euler root wrench of the resulting
    accelerations is ``F_s`` again.
    """
    chain, data = tiny_chain(root, gripping)
    bodies, _ = TINY_BODIES[(root, gripping)]
    tau = np.array([0.3, -0.15, 0.05])
    wrench = np.array([2.0, -1.5, 0.4])
    for q, v in STATES:
        H, c = closed_form(bodies, q, v)
        a = dyn.forward_dynamics(chain, data, q, v, tau, wrench)
        a_ref = np.linalg.solve(H, np.concatenate([wrench, tau]) - c)
        assert_close(a[:NX], a_ref[:NX], 1e-10, "root acceleration")
        assert_close(a[NX:], a_ref[NX:], 1e-10, "joint acceleration")
        assert_close(newton_euler_root_wrench(bodies, q, v, a), wrench, 1e-9, "root wrench from the accelerations")
        a0 = dyn.forward_dynamics(chain, data, q, v, tau)
        assert_close(a0, np.linalg.solve(H, np.concatenate([np.zeros(NX), tau]) - c), 1e-10, "no wrench")


@pytest.mark.parametrize(("root", "gripping"), TINY_CASES, ids=TINY_IDS)
def test_momenta_equal_closed_form(root, gripping):
    """``root_momentum`` = (P, L about the grip point) and ``centroidal_momentum`` = (P, L about the COM), by hand (1e-10)."""
    chain, data = tiny_chain(root, gripping)
    bodies, _ = TINY_BODIES[(root, gripping)]
    m = np.array([b[0] for b in bodies])
    for q, v in STATES:
        P, L_O = momenta(bodies, q, v)
        _, _, _, com, _ = kinematics(bodies, q, v)
        r_G = (m @ com[0]) / m.sum() - q[:2]  # centre of mass from the grip point
        L_G = L_O[0] - cross2(r_G, P[0])  # L_O = L_G + r_G x P
        assert_close(dyn.root_momentum(chain, data, q, v), [P[0, 0], P[0, 1], L_O[0]], 1e-10, "root momentum")
        assert_close(dyn.centroidal_momentum(chain, data, q, v), [P[0, 0], P[0, 1], L_G], 1e-10, "centroidal momentum")


# =============================================================================== 3. logged runs


def walked_bodies(robot, root: str, gripping: bool):
    """(m, I, L, c) of the physical robot walked from gripper ``root`` (our own walk, not ``Robot.chain``).

    The supporting arm is walked from its gripper's tip inward (``c = length - com``),
    the base from that arm's shoulder (``com`` is measured from arm a's shoulder), the
    idling arm outward (``c = com``). The supporting gripper carries the virtual grip
    inertia while it grips.
    """
    sup, idle = (robot.arms[0], robot.arms[1]) if root == "a" else (robot.arms[1], robot.arms[0])
    out = []
    for k, link in enumerate(reversed(sup)):
        m, inertia = (robot.grip_mass, robot.grip_inertia) if (k == 0 and gripping) else (link.mass, link.inertia)
        out.append((m, inertia, link.length, link.length - link.com))
    b = robot.base
    out.append((b.mass, b.inertia, b.length, b.com if root == "a" else b.length - b.com))
    out.extend((link.mass, link.inertia, link.length, link.com) for link in idle)
    return out


def terrain_frame(terrain, x):
    """World (fx, fy, mz) -> (tangential, normal, moment), from the terrain's own tangent and normal at ``x``."""
    t, n = np.asarray(terrain.tangent(x)), np.asarray(terrain.normal(x))
    return np.array([[t[0], t[1], 0.0], [n[0], n[1], 0.0], [0.0, 0.0, 1.0]])


def phases(series):
    """Index arrays of the samples of each step (the chain is re-rooted between steps)."""
    return [np.flatnonzero(series.step == k) for k in np.unique(series.step)]


def central_rates(P, L):
    """Central differences (dt = 1 ms) of P and L_O at the interior samples 1..N-2."""
    return (P[2:] - P[:-2]) / (2 * DT), (L[2:] - L[:-2]) / (2 * DT)


def zoh_jump_rigid(bodies, Q, V, tau):
    """Jump of the rigid-grip reaction at each sample when the held torque switches from tau_{k-1} to tau_k.

    With the gripper held, ``phidd = H_m^-1 (tau - c_m)`` and ``F = H_sm phidd + c_s`` is affine
    in the torque, so the jump is ``H_sm H_m^-1 (tau_k - tau_{k-1})`` (closed-form H; zero at k = 0).
    """
    H, _ = mass_matrix_and_bias(bodies, Q, V)
    dtau = np.zeros_like(tau)
    dtau[1:] = tau[1:] - tau[:-1]
    return np.einsum("nij,nj->ni", H[:, :NX, NX:], np.linalg.solve(H[:, NX:, NX:], dtau[..., None])[..., 0])


def zoh_kink_spring(bodies, Q, V, tau):
    """Jump of ``dF/dt`` of the spring force at each sample when the held torque switches.

    ``dF/dt = -kp xd_s - kc xdd_s``; the state is continuous, ``xdd_s`` jumps by
    ``[H^-1 (0, tau_k - tau_{k-1})]_{x_s}`` (the spring force itself is the same on both sides).
    """
    H, _ = mass_matrix_and_bias(bodies, Q, V)
    dtau = np.zeros((len(Q), H.shape[1]))
    dtau[1:, NX:] = tau[1:] - tau[:-1]
    return -KC * np.linalg.solve(H, dtau[..., None])[..., 0][:, :NX]


# The paper's 6-DOF robot (Table 2, lengths of SPEC section 7) made asymmetric: arm b's masses,
# one centre of mass and the base's centre of mass moved. The lengths are kept, so the gait
# plans the same kind of swings, but a step walked from the wrong gripper, or with a centre of
# mass measured from the wrong end, no longer has the same dynamics.
ASYM_6DOF = robot_from_dict({
    "name": "planar-6dof-asymmetric",
    "grip": {"mass": 1000.0, "inertia": 1.0e9},
    "base": {"mass": 2.0, "inertia": 0.003333, "length": 0.1, "com": 0.045},
    "arms": [
        {"links": [{"mass": 0.30, "inertia": 0.0001675, "length": 0.08},
                   {"mass": 0.30, "inertia": 0.0001675, "length": 0.08},
                   {"mass": 0.5, "inertia": 0.0001167, "length": 0.05}]},
        {"links": [{"mass": 0.36, "inertia": 0.0001675, "length": 0.08},
                   {"mass": 0.26, "inertia": 0.0001675, "length": 0.08, "com": 0.035},
                   {"mass": 0.45, "inertia": 0.0001, "length": 0.05}]},
    ],
    "joints": {"initial_deg": [-15.0, -105.0, 30.0, 30.0, -105.0, -15.0]},
})
WALK = WalkConfig(robot=ASYM_6DOF, cycles=1, step_time=2.0, settle_time=1.0)
ENGINES = ["fast", "reference"]
AXES = ["normal", "tangential"]
AXIS_INDEX = {"tangential": 0, "normal": 1}


@functools.lru_cache(maxsize=None)
def logged_walk(grip: str, axis: str, engine: str):
    """One cycle (two 2 s steps) of ``ASYM_6DOF`` over terrain (seed 0, run 2), the given grip model, axis and engine."""
    cfg = WALK.replace(grip=GripConfig(model=grip, kp=KP, kc=KC)).with_control(axis=axis).with_engine(engine)
    res = walk(cfg, seed=0, run=2)
    assert res.outcome == Outcome.COMPLETED, res.reason
    # arm b swings first (arm a supports: root flag 0), then arm a (arm b supports: 1)
    assert [st.arm for st in res.steps] == ["b", "a"]
    np.testing.assert_array_equal(res.series.support, res.series.step % 2)
    return res


def step_data(res, idx):
    """Per step: supporting arm, our body list, logged q, v, tau, and the terrain frame at the grip point."""
    s = res.series
    root = "a" if s.support[idx[0]] == 0 else "b"
    bodies = walked_bodies(ASYM_6DOF, root, gripping=True)  # the robot we gave the walk, walked by hand
    Q, V, tau = s.q[idx], s.v[idx], s.tau[idx]
    np.testing.assert_allclose(np.diff(s.t[idx]), DT, rtol=0, atol=1e-9)
    # The supporting grip point is the root pose at the phase's start (x_s barely moves on the spring).
    x_grip = Q[0, 0]
    # The test has power against "surface frame at the wrong gripper": the terrain's slope at
    # the idling tip differs from the slope at the grip by more than 0.1 rad on both steps.
    assert abs(res.terrain.slope_angle(x_grip) - res.terrain.slope_angle(s.x_h[idx[0], 0])) > 0.1
    return root, bodies, Q, V, tau, terrain_frame(res.terrain, x_grip)


@pytest.mark.parametrize("axis", AXES)
@pytest.mark.parametrize("engine", ENGINES)
def test_walk_spring_momentum_rate_is_the_spring_force(engine, axis):
    """Spring-grip walk: rate of the robot's momentum = the logged spring-damper force (Newton / Euler).

    From the logged ``q, v`` of each step (our kinematics; the supporting gripper carries the
    virtual 1000 kg, 1e9 kg m^2): ``dP/dt = F`` and ``dL_O/dt + v_O x P = M`` (L_O about the moving
    grip point O). The logged surface-frame force is taken back to the world with the
    terrain's tangent and normal at the grip. Two estimates:

    * central differences at each sample against ``F(t_k)``, corrected for the zero-order
      hold: the held torque switches at t_k, so ``dF/dt`` jumps and the central difference
      picks up ``(dF/dt+ - dF/dt-) dt / 4`` (from the closed-form ``H``); the rest is
      O(dt^2): measured <= 4e-6 of the peak force, asserted 3e-5;
    * one-step differences ``(P_{k+1} - P_k) / dt`` against the trapezoid ``(F_k + F_{k+1}) / 2``
      (F is smooth within a step, so O(dt^2), model-free): measured <= 2e-6, asserted 2e-5.

    Also eq. 24 by hand on the logged state, anchored at the step's first pose, equals the
    logged spring force (1e-12).
    """
    res = logged_walk("spring", axis, engine)
    for idx in phases(res.series):
        root, bodies, Q, V, tau, R = step_data(res, idx)
        F_world = res.series.reaction_spring[idx] @ R  # rows: R^T (t, n, m)
        peak = np.max(np.abs(F_world[:, :2]))
        assert peak > 0.05  # the swing really loads the grip (~0.06-0.17 N)
        # eq. 24 by hand, anchored where the step started
        anchor = Q[0, :NX]
        F_eq24 = -KP * (Q[:, :NX] - anchor) - KC * V[:, :NX]
        np.testing.assert_allclose(F_world, F_eq24, rtol=0, atol=1e-12 * peak)
        P, L = momenta(bodies, Q, V)
        vxP = cross2(V[:, :2], P)
        # central differences, zero-order-hold corrected
        dP, dL = central_rates(P, L)
        rate = np.column_stack([dP, dL + vxP[1:-1]])
        expected = F_world[1:-1] + zoh_kink_spring(bodies, Q, V, tau)[1:-1] * DT / 4
        assert_close(rate, expected, 3e-5, f"step rooted at {root}: central momentum rate vs spring force")
        # without the correction the hold shows (~1e-4 of the peak near the swing's start and end)
        assert np.max(np.abs(rate - F_world[1:-1])) < 1e-3 * peak
        # one-step differences against the trapezoid
        step_rate = np.column_stack([(P[1:] - P[:-1]) / DT, (L[1:] - L[:-1]) / DT + 0.5 * (vxP[1:] + vxP[:-1])])
        assert_close(step_rate, 0.5 * (F_world[1:] + F_world[:-1]), 2e-5, f"step rooted at {root}: trapezoid")


@pytest.mark.parametrize("axis", AXES)
@pytest.mark.parametrize("engine", ENGINES)
def test_walk_rigid_momentum_rate_is_the_rigid_reaction(engine, axis):
    """Rigid-grip walk: rate of the robot's momentum = the logged rigid-grip reaction.

    The held gripper does not move (its mass is irrelevant); ``dP/dt = F``, ``dL_O/dt = M``
    about the fixed grip point. The torque is held over each step, so the reaction jumps
    at every sample by ``H_sm H_m^-1 (tau_k - tau_{k-1})`` (closed form) and the central
    difference gives the mean of the two sides: ``F_k - jump_k / 2``. Measured agreement
    <= 2.2e-6 of the peak (O(dt^2)), asserted 2e-5; without the correction the hold
    shows at ~4e-2 of the peak, so the correction is needed and asserted to matter.
    """
    res = logged_walk("rigid", axis, engine)
    for idx in phases(res.series):
        root, bodies, Q, V, tau, R = step_data(res, idx)
        np.testing.assert_array_equal(Q[:, :NX], np.broadcast_to(Q[0, :NX], (len(idx), NX)))
        np.testing.assert_array_equal(V[:, :NX], 0.0)
        F_world = res.series.reaction_rigid[idx] @ R
        peak = np.max(np.abs(F_world[:, :2]))
        assert peak > 0.1
        P, L = momenta(bodies, Q, V)
        dP, dL = central_rates(P, L)
        rate = np.column_stack([dP, dL])
        expected = F_world - 0.5 * zoh_jump_rigid(bodies, Q, V, tau)
        assert_close(rate, expected[1:-1], 2e-5, f"step rooted at {root}: central momentum rate vs rigid reaction")
        assert np.max(np.abs(rate - F_world[1:-1])) > 1e-3 * peak  # the hold is real


@pytest.mark.parametrize("grip", ["spring", "rigid"])
@pytest.mark.parametrize("axis", AXES)
@pytest.mark.parametrize("engine", ENGINES)
def test_walk_reactions_in_the_terrain_frame_at_the_grip(engine, axis, grip):
    """Logged reaction columns = our world forces projected on the terrain's tangent / normal at the supporting grip.

    * ``reaction_rigid`` = ``T (H_sm phidd + c_s)`` with the closed-form ``H, c`` at the logged
      state and ``phidd`` from the closed-form dynamics under the logged torque (floating,
      with eq. 24's wrench, for the spring; held root for the rigid grip), ``T`` from
      ``terrain.tangent / normal`` at the grip: to 1e-9 of the peak (it is the same
      arithmetic, in another order: measured 5e-15);
    * ``reaction_spring`` = ``T`` (eq. 24 by hand) for the spring, zero for the rigid grip;
    * the momentum-rate force (central differences, hold-corrected as in the tests above)
      projected with ``T`` equals the logged column of the grip model (3e-5 of the peak,
      measured 4e-6) and stays small along the reactionless axis: below 1e-3 of the
      component across it (measured ~5e-5; a frame taken at the idling tip, whose slope
      differs by > 0.1 rad, would give > 0.1), and so do the logged columns.
    """
    res = logged_walk(grip, axis, engine)
    s = res.series
    i_axis, i_cross = AXIS_INDEX[axis], 1 - AXIS_INDEX[axis]
    for idx in phases(s):
        root, bodies, Q, V, tau, R = step_data(res, idx)
        H, c = mass_matrix_and_bias(bodies, Q, V)
        if grip == "spring":
            F_spring = -KP * (Q[:, :NX] - Q[0, :NX]) - KC * V[:, :NX]
            rhs = np.concatenate([F_spring, tau], axis=1) - c
            phidd = np.linalg.solve(H, rhs[..., None])[..., 0][:, NX:]
            np.testing.assert_allclose(s.reaction_spring[idx], F_spring @ R.T, rtol=0, atol=1e-12)
        else:
            phidd = np.linalg.solve(H[:, NX:, NX:], (tau - c[:, NX:])[..., None])[..., 0]
            np.testing.assert_array_equal(s.reaction_spring[idx], 0.0)
        F_rigid = np.einsum("nij,nj->ni", H[:, :NX, NX:], phidd) + c[:, :NX]
        assert_close(s.reaction_rigid[idx], F_rigid @ R.T, 1e-9, f"step rooted at {root}: reaction_rigid")
        # Newton's law, projected on the terrain's own frame at the grip
        P, L = momenta(bodies, Q, V)
        dP, dL = central_rates(P, L)
        if grip == "spring":
            F_newton = np.column_stack([dP, dL + cross2(V[1:-1, :2], P[1:-1])])
            F_newton -= zoh_kink_spring(bodies, Q, V, tau)[1:-1] * DT / 4
            logged = s.reaction_spring[idx]
        else:
            F_newton = np.column_stack([dP, dL]) + 0.5 * zoh_jump_rigid(bodies, Q, V, tau)[1:-1]
            logged = s.reaction_rigid[idx]
        F_surface = F_newton @ R.T
        assert_close(F_surface, logged[1:-1], 3e-5, f"step rooted at {root}: {grip} reaction columns")
        cross = np.max(np.abs(F_surface[:, i_cross]))
        assert cross > 0.05
        assert np.max(np.abs(F_surface[:, i_axis])) < 1e-3 * cross
        assert np.max(np.abs(logged[:, i_axis])) < 1e-3 * np.max(np.abs(logged[:, i_cross]))


# ------------------------------------------------------------------------------- a single rigid phase

SLOPE = 0.25  # rad: a tilted flat plane, so the surface frame is not the world frame


@functools.lru_cache(maxsize=None)
def tilted_rigid_phase(engine: str):
    """One 1.5 s rigid-grip swing of ``ASYM_6DOF`` up a plane tilted by ``SLOPE``, reactionless along the normal."""
    robot = ASYM_6DOF
    plane = PolylineSurface(np.array([-1.0, 1.0]), np.array([-math.tan(SLOPE), math.tan(SLOPE)]))
    chain = dyn.build_chain(robot, root="a")
    q0 = place_robot(robot, plane, start_x=0.0, phi0=np.array(robot.initial_joints))
    start = dyn.tip_pose(chain, chain.create_data(), q0)
    x_t = start[0] + 0.03
    target = np.array([x_t, plane.height(x_t), start[2]])  # same posture: the plane has one normal
    traj = plan_swing(start_pose=start, target_pose=target, depart_angle=start[2] + math.pi, arrive_angle=start[2],
                      duration=1.5, surface=plane)
    res = planar_run(chain, engine, q0=q0, v0=np.zeros(chain.nv), trajectory=traj,
                     controller=TaskPriorityRNS(K=[12.0] * 3), servo=ComputedTorqueServo(), grip=RigidGrip(),
                     axis="normal", tangent_angle=SLOPE, duration=1.5, settings=SimSettings(dt=DT))
    assert res.outcome == Outcome.COMPLETED, res.reason
    return robot, plane, res


@pytest.mark.parametrize("engine", ENGINES)
def test_single_rigid_phase_reaction_from_momentum(engine):
    """A single ``simulate_phase`` with a rigid grip on a plane tilted by 0.25 rad: Newton's law in the plane's frame.

    The central-difference rate of the momentum (hold-corrected, as above) projected on the
    plane's tangent / normal equals the logged ``reaction_rigid`` (tangential, normal,
    moment) to 1e-6 of the peak (measured 5e-8: this swing starts and ends smoothly,
    so the O(dt^2) rest is small); the normal component (the reactionless axis) stays below
    1e-3 of the tangential one; ``reaction_axis`` is its absolute value.
    """
    robot, plane, res = tilted_rigid_phase(engine)
    s = res.series
    assert len(s) == 1501
    bodies = walked_bodies(robot, "a", gripping=True)
    R = terrain_frame(plane, s.q[0, 0])
    assert R[0, 0] == pytest.approx(math.cos(SLOPE), abs=1e-15) and R[0, 1] == pytest.approx(math.sin(SLOPE), abs=1e-15)
    P, L = momenta(bodies, s.q, s.v)
    dP, dL = central_rates(P, L)
    F_newton = np.column_stack([dP, dL]) + 0.5 * zoh_jump_rigid(bodies, s.q, s.v, s.tau)[1:-1]
    F_surface = F_newton @ R.T
    assert_close(F_surface, s.reaction_rigid[1:-1], 1e-6, "rigid reaction in the plane's frame")
    tangential = np.max(np.abs(F_surface[:, 0]))
    assert tangential > 0.05
    assert np.max(np.abs(F_surface[:, 1])) < 1e-3 * tangential
    np.testing.assert_allclose(s.reaction_axis, np.abs(s.reaction_rigid[:, 1]), rtol=0, atol=1e-15)
