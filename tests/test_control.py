"""Tests of the reactionless control law and the joint servo (:mod:`reactionless.control`).

What is checked, on random configurations of both presets, both roots, every
kind of reactionless axis (``tangential``, ``normal``, ``moment``, the pair
``[tangential, normal]``, a direction vector ``[1, 1, 0]``) and random surface
tangent angles:

* the selection ``S T`` has orthonormal rows (a rotation of unit rows);
* the reaction null-space projector ``R_rns`` (eq. 9) is symmetric, idempotent,
  of rank ``n - k`` and annihilates ``Hhat_sm``;
* the task-priority law (eq. 13) gives joint rates with ``Hhat_sm phid_d = 0``
  and, where the tip task is feasible (``w`` well away from zero), reproduces
  the tip task ``J_m phid_d = K e``; where it is not, ``J~_m phid_d`` is the
  least-squares fit of ``K e``;
* the baseline without reactionless control gives ``J_m phid_d = K e``;
* ``u, v, w`` (eqs. 14-17) agree with products of singular values computed
  here, and with no reactionless axis the RNS law equals the baseline;
* the computed-torque servo (eq. 2): its torque makes the rigidly held plant and
  the spring-held plant accelerate at the commanded ``phidd``; its projected
  acceleration zeroes the selected rigid-grip reaction up to the momentum
  feedback, ``S (H_sm phidd + c_s) = -km S H_sm phid``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from reactionless import dynamics as dyn
from reactionless.control import (
    ComputedTorqueServo,
    ControlInput,
    NoReactionless,
    TaskPriorityRNS,
    axis_rows,
    manipulability,
    pinv_and_w,
    reaction_null_space,
    selection_matrix,
    sqrt_det_gram,
    surface_rotation,
    tip_error,
)
from reactionless.errors import ConfigError
from reactionless.reaction import SpringDamperGrip
from reactionless.robot import preset

NX = 3
AXES = {
    "tangential": "tangential",
    "normal": "normal",
    "moment": "moment",
    "tangential+normal": ["tangential", "normal"],
    "direction[1,1,0]": [[1.0, 1.0, 0.0]],
}
PRESETS = ("air-floating", "planar-6dof")

_CHAINS: dict = {}


def chain_for(name: str, root: str = "a", gripping: bool = True):
    key = (name, root, gripping)
    if key not in _CHAINS:
        chain = dyn.build_chain(preset(name), root=root, gripping=gripping)
        _CHAINS[key] = (chain, chain.create_data())
    return _CHAINS[key]


def random_inputs(rng, name, root, axis, count=15, *, root_velocity=False):
    """``count`` random ControlInputs: configuration, joint rates, tangent angle, target near the tip."""
    chain, data = chain_for(name, root)
    for _ in range(count):
        q = np.concatenate([rng.uniform(-0.1, 0.1, 2), rng.uniform(-np.pi, np.pi, 1 + chain.n)])
        v = np.concatenate([rng.uniform(-1e-3, 1e-3, NX) if root_velocity else np.zeros(NX),
                            rng.uniform(-0.5, 0.5, chain.n)])
        terms = dyn.compute_terms(chain, data, q, v)
        tangent = rng.uniform(-np.pi, np.pi)
        S = selection_matrix(axis, tangent)
        x_d = terms.x_h + np.concatenate([rng.uniform(-0.03, 0.03, 2), rng.uniform(-0.3, 0.3, 1)])
        yield chain, q, v, ControlInput(terms=terms, S=S, x_d=x_d, xd_d=np.zeros(3), phid=v[NX:], t=0.0)


def rel(a, scale) -> float:
    return float(np.linalg.norm(a) / max(scale, 1e-300))


cases = pytest.mark.parametrize(
    ("name", "root", "axis"),
    [(n, r, a) for n in PRESETS for r in ("a", "b") for a in AXES],
    ids=[f"{n}-{r}-{a}" for n in PRESETS for r in ("a", "b") for a in AXES],
)


# ---------------------------------------------------------------------------- selection


def test_surface_rotation_and_selection_rows():
    a = 0.7
    T = surface_rotation(a)
    np.testing.assert_allclose(T @ T.T, np.eye(3), atol=1e-15)
    # world tangent (cos a, sin a) maps to the first surface component, the normal to the second
    np.testing.assert_allclose(T @ [np.cos(a), np.sin(a), 0.0], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(T @ [-np.sin(a), np.cos(a), 0.0], [0, 1, 0], atol=1e-15)
    for axis in AXES.values():
        S = selection_matrix(axis, a)
        np.testing.assert_allclose(S @ S.T, np.eye(S.shape[0]), atol=1e-15)
    np.testing.assert_allclose(axis_rows([[1.0, 1.0, 0.0]]), [[2**-0.5, 2**-0.5, 0.0]], atol=1e-15)
    assert selection_matrix([], a).shape == (0, 3)
    for bad in ("sideways", [[0.0, 0.0, 0.0]], ["normal", "normal"], [[1.0, 2.0]]):
        with pytest.raises(ConfigError, match="axis"):
            axis_rows(bad)


# ---------------------------------------------------------------------------- reaction null space


@cases
def test_rns_projector_properties(name, root, axis, rng):
    for chain, q, v, inp in random_inputs(rng, name, root, AXES[axis]):
        Hhat = inp.S @ inp.terms.H_sm
        R, Hpinv = reaction_null_space(Hhat)
        n, k = chain.n, Hhat.shape[0]
        np.testing.assert_allclose(R, R.T, rtol=0, atol=1e-12)
        np.testing.assert_allclose(R @ R, R, rtol=0, atol=1e-12)
        assert rel(Hhat @ R, np.linalg.norm(Hhat)) < 1e-12
        assert np.linalg.matrix_rank(R, tol=1e-8) == n - k
        np.testing.assert_allclose(Hpinv, np.linalg.pinv(Hhat), rtol=1e-10, atol=1e-12 * np.linalg.norm(Hpinv))


def feasible(J_tilde: np.ndarray, floor: float = 1e-2) -> bool:
    """The tip task is feasible with margin: J~_m has full row rank, its smallest singular value above ``floor``."""
    return np.linalg.svd(J_tilde, compute_uv=False)[-1] > floor


@cases
def test_task_priority_law_is_reactionless_and_tracks_the_tip(name, root, axis, rng):
    law = TaskPriorityRNS(K=[12.0, 10.0, 8.0])
    checked_feasible = 0
    for chain, q, v, inp in random_inputs(rng, name, root, AXES[axis], count=30):
        out = law(inp)
        terms = inp.terms
        Hhat = inp.S @ terms.H_sm
        np.testing.assert_allclose(out.Hhat_sm, Hhat, rtol=0, atol=1e-15)
        phid_d = out.phid_d
        assert phid_d.shape == (chain.n,)
        # the reactionless constraint holds exactly (first priority)
        assert rel(Hhat @ phid_d, np.linalg.norm(Hhat) * np.linalg.norm(phid_d)) < 1e-10
        Ke = law.K @ tip_error(inp.x_d, terms.x_h)
        J_tilde = terms.J_m @ out.R_rns
        if feasible(J_tilde):
            # the tip task is met too (second priority)
            assert rel(terms.J_m @ phid_d - Ke, np.linalg.norm(Ke)) < 1e-9
            checked_feasible += 1
        else:
            # otherwise the least-squares fit: residual orthogonal to the range of J~_m
            resid = J_tilde @ phid_d - Ke
            assert rel(J_tilde.T @ resid, np.linalg.norm(J_tilde) * np.linalg.norm(Ke)) < 1e-9
    n_constraints = len(axis_rows(AXES[axis]))
    if chain.n - n_constraints >= 3:
        assert checked_feasible >= 10  # the feasible branch was really exercised


def test_six_dof_one_constraint_reproduces_tip_task_at_the_paper_posture():
    """The paper's rough-terrain robot and posture, axis normal or tangential: exact tip task."""
    chain, data = chain_for("planar-6dof", "a")
    q = np.concatenate([[0.0, 0.0, np.pi / 2], np.radians([-15, -105, 30, 30, -105, -15])])
    v = np.zeros(chain.nv)
    terms = dyn.compute_terms(chain, data, q, v)
    law = TaskPriorityRNS(K=[12, 12, 12])
    for axis in ("normal", "tangential"):
        x_d = terms.x_h + np.array([0.02, 0.01, -0.1])
        inp = ControlInput(terms=terms, S=selection_matrix(axis, 0.0), x_d=x_d, xd_d=np.zeros(3), phid=v[NX:])
        out = law(inp)
        assert out.w > 1e-3
        Ke = 12.0 * (x_d - terms.x_h)
        assert rel(terms.J_m @ out.phid_d - Ke, np.linalg.norm(Ke)) < 1e-9
        assert abs(inp.S @ terms.H_sm @ out.phid_d).max() < 1e-10 * np.linalg.norm(terms.H_sm) * np.linalg.norm(out.phid_d)


def test_feedforward_adds_the_desired_tip_rate(rng):
    for chain, q, v, inp in random_inputs(rng, "planar-6dof", "a", "normal", count=5):
        xd_d = np.array([0.01, -0.02, 0.05])
        inp = ControlInput(terms=inp.terms, S=inp.S, x_d=inp.x_d, xd_d=xd_d, phid=inp.phid)
        law = TaskPriorityRNS(K=[2, 2, 2], feedforward=True)
        out = law(inp)
        target = 2.0 * tip_error(inp.x_d, inp.terms.x_h) + xd_d
        assert feasible(inp.terms.J_m @ out.R_rns)
        assert rel(inp.terms.J_m @ out.phid_d - target, np.linalg.norm(target)) < 1e-9


@pytest.mark.parametrize("name", PRESETS)
def test_no_reactionless_law_tracks_the_tip(name, rng):
    law = NoReactionless(K=[12.0, 12.0, 12.0])
    for chain, q, v, inp in random_inputs(rng, name, "a", "normal", count=30):
        out = law(inp)
        J_m = inp.terms.J_m
        if np.linalg.svd(J_m, compute_uv=False)[-1] < 1e-2:
            continue  # near a kinematic singularity of the tip
        Ke = law.K @ tip_error(inp.x_d, inp.terms.x_h)
        assert rel(J_m @ out.phid_d - Ke, np.linalg.norm(Ke)) < 1e-9
        # minimum norm: phid_d lies in the row space of J_m
        assert rel(out.phid_d - np.linalg.pinv(J_m) @ (J_m @ out.phid_d), np.linalg.norm(out.phid_d)) < 1e-9
        np.testing.assert_array_equal(out.R_rns, np.eye(chain.n))
        assert out.Hhat_pinv.shape == (chain.n, 0)
        assert not law.reactionless


@cases
def test_manipulability_measures(name, root, axis, rng):
    for chain, q, v, inp in random_inputs(rng, name, root, AXES[axis]):
        out = TaskPriorityRNS()(inp)
        Hhat, J_m, R = out.Hhat_sm, inp.terms.J_m, out.R_rns
        u, v_m, w = out.u, out.v_m, out.w
        # independently: products of singular values (= sqrt det of the Gram matrix);
        # R_rns is an orthogonal projector, so R_rns^+ = R_rns and J_q = J_m R_rns.
        u_ref = np.prod(np.linalg.svd(Hhat, compute_uv=False))
        v_ref = np.prod(np.linalg.svd(J_m, compute_uv=False))
        w_ref = np.prod(np.linalg.svd(J_m @ R, compute_uv=False))
        assert u == pytest.approx(u_ref, rel=1e-8)
        assert v_m == pytest.approx(v_ref, rel=1e-8)
        assert w == pytest.approx(w_ref, rel=1e-6, abs=1e-12)
        assert 0.0 <= w <= v_m * (1 + 1e-12)  # projecting can only lose manipulability
        # the function gives the same numbers as the law logs
        assert manipulability(Hhat, J_m, R) == pytest.approx((u, v_m, w), rel=1e-9, abs=1e-12)


def test_w_vanishes_when_the_constraints_leave_too_few_joints(rng):
    """4 joints, 2 reactionless directions: rank(J_m R_rns) <= 2 < 3, an algorithmic singularity.

    ``w`` must then be zero (to rounding), whatever the configuration, both as
    the law logs it and from :func:`manipulability`.
    """
    for chain, q, v, inp in random_inputs(rng, "air-floating", "a", ["tangential", "normal"], count=200):
        out = TaskPriorityRNS()(inp)
        assert np.linalg.matrix_rank(inp.terms.J_m @ out.R_rns, tol=1e-10) <= 2
        assert out.w < 1e-12, f"w = {out.w:.3g} for a rank-deficient J_m R_rns"
        w = manipulability(out.Hhat_sm, inp.terms.J_m, out.R_rns)[2]
        assert w < 1e-12, f"manipulability() gives w = {w:.3g} for a rank-deficient J_m R_rns"


def test_no_axis_rns_law_equals_baseline(rng):
    for name in PRESETS:
        for chain, q, v, inp in random_inputs(rng, name, "a", [], count=10):
            assert inp.S.shape == (0, 3)
            rns = TaskPriorityRNS(K=[5, 6, 7])(inp)
            base = NoReactionless(K=[5, 6, 7])(inp)
            np.testing.assert_allclose(rns.phid_d, base.phid_d, rtol=1e-12, atol=1e-14)
            np.testing.assert_array_equal(rns.R_rns, np.eye(chain.n))
            assert rns.u == 1.0
            assert rns.w == pytest.approx(rns.v_m, rel=1e-12)


def test_tip_error_wraps_the_posture():
    e = tip_error([0.0, 0.0, np.pi - 0.1], [0.0, 0.0, -np.pi + 0.1])
    assert e[2] == pytest.approx(-0.2, abs=1e-14)
    e = tip_error([1.0, 2.0, 0.0], [0.5, 0.0, 4 * np.pi + 0.3])
    np.testing.assert_allclose(e, [0.5, 2.0, -0.3], atol=1e-13)


# ---------------------------------------------------------------------------- servo


@pytest.mark.parametrize(("name", "root"), [(n, r) for n in PRESETS for r in ("a", "b")])
def test_servo_torque_rigid_grip_realises_phidd(name, root, rng):
    chain, data = chain_for(name, root)
    for _ in range(10):
        q = np.concatenate([rng.uniform(-0.1, 0.1, 2), rng.uniform(-np.pi, np.pi, 1 + chain.n)])
        v = np.concatenate([np.zeros(NX), rng.uniform(-1, 1, chain.n)])
        phidd = rng.uniform(-5, 5, chain.n)
        terms = dyn.compute_terms(chain, data, q, v)
        tau = ComputedTorqueServo.torque(terms, phidd, None)
        fixed = dyn.fix_root(chain, q[:NX])
        back = dyn.forward_dynamics_fixed(fixed, fixed.create_data(), q[NX:], v[NX:], tau)
        assert rel(back - phidd, np.linalg.norm(phidd)) < 1e-9


@pytest.mark.parametrize(("name", "root"), [(n, r) for n in PRESETS for r in ("a", "b")])
def test_servo_torque_with_spring_wrench_realises_phidd(name, root, rng):
    """Eq. 2 with F_s: the floating (spring-held) plant's joints accelerate at phidd."""
    chain, data = chain_for(name, root)
    spring = SpringDamperGrip(kp=3000.0, kc=3000.0)
    for _ in range(10):
        q = np.concatenate([rng.uniform(-0.1, 0.1, 2), rng.uniform(-np.pi, np.pi, 1 + chain.n)])
        v = np.concatenate([rng.uniform(-1e-3, 1e-3, NX), rng.uniform(-1, 1, chain.n)])
        anchor = q[:NX] + rng.uniform(-1e-3, 1e-3, NX)
        F_s = spring.force(q[:NX], v[:NX], anchor)
        phidd = rng.uniform(-5, 5, chain.n)
        terms = dyn.compute_terms(chain, data, q, v)
        tau = ComputedTorqueServo.torque(terms, phidd, F_s)
        a = dyn.forward_dynamics(chain, data, q, v, tau, F_s)
        assert rel(a[NX:] - phidd, np.linalg.norm(phidd)) < 1e-8
        # eq. 2 is eq. 1 with xdd_s eliminated: the same torque from the full system
        xdd_s = a[:NX]
        tau_full = terms.H_sm.T @ xdd_s + terms.H_m @ phidd + terms.c_m
        assert rel(tau - tau_full, np.linalg.norm(tau)) < 1e-8


@cases
def test_servo_projection_zeroes_the_selected_reaction(name, root, axis, rng):
    servo = ComputedTorqueServo(kv=50.0, km=10.0)
    law = TaskPriorityRNS(K=[12, 12, 12])
    for chain, q, v, inp in random_inputs(rng, name, root, AXES[axis]):
        out = law(inp)
        terms, S = inp.terms, inp.S
        phidd = servo.acceleration(inp, out, reactionless=True)
        reaction = S @ (terms.H_sm @ phidd + terms.c_s)
        momentum = S @ terms.H_sm @ inp.phid
        scale = np.linalg.norm(S @ terms.c_s) + servo.km * np.linalg.norm(momentum) + np.linalg.norm(S @ terms.H_sm @ phidd)
        assert rel(reaction + servo.km * momentum, scale) < 1e-10
        # with joint rates in the reaction null space the selected reaction vanishes
        inp0 = ControlInput(terms=dyn.compute_terms(chain, chain_for(name, root)[1], q,
                                                    np.concatenate([v[:NX], out.R_rns @ v[NX:]])),
                            S=S, x_d=inp.x_d, xd_d=inp.xd_d, phid=out.R_rns @ v[NX:])
        out0 = law(inp0)
        phidd0 = servo.acceleration(inp0, out0, reactionless=True)
        reaction0 = S @ (inp0.terms.H_sm @ phidd0 + inp0.terms.c_s)
        scale0 = np.linalg.norm(S @ inp0.terms.c_s) + np.linalg.norm(inp0.terms.H_sm) * np.linalg.norm(phidd0)
        assert rel(reaction0, scale0) < 1e-10
        # without the reactionless flag it is the plain velocity loop
        plain = servo.acceleration(inp, out, reactionless=False)
        np.testing.assert_allclose(plain, servo.kv * (out.phid_d - inp.phid), rtol=1e-15, atol=0)


def test_servo_rejects_bad_gains():
    for bad in (-1.0, float("nan"), True, "50"):
        with pytest.raises(ConfigError, match="servo"):
            ComputedTorqueServo(kv=bad)
        with pytest.raises(ConfigError, match="servo"):
            ComputedTorqueServo(km=bad)


# ---------------------------------------------------------------------------- the registry of laws


@pytest.mark.parametrize("name", ["paper", "no-rns", "dls", "sr-tp", "w-gradient"])
def test_make_controller_passes_every_setting_to_the_law(name):
    """``laws.make`` builds the named law with exactly the settings given, and its defaults otherwise.

    K as three numbers becomes diag(K); ``feedforward`` reaches the law; the damped
    laws get ``sigma0`` and ``lambda_max``, the gradient law also ``k_w``.
    """
    from reactionless import singular
    from reactionless.laws import make as make_controller

    kinds = {"paper": TaskPriorityRNS, "no-rns": NoReactionless, "dls": singular.DampedRNS,
             "sr-tp": singular.SingularityRobustTP, "w-gradient": singular.GradientRNS}
    law = make_controller(name, K=[1.0, 5.0, 9.0], feedforward=True, sigma0=0.0123, lambda_max=0.0456, k_w=0.789)
    assert type(law) is kinds[name] and law.name == name
    np.testing.assert_array_equal(law.K, np.diag([1.0, 5.0, 9.0]))
    assert law.feedforward is True
    assert make_controller(name, K=[1.0, 5.0, 9.0]).feedforward is False
    if name in ("dls", "sr-tp", "w-gradient"):
        assert (law.sigma0, law.lambda_max) == (0.0123, 0.0456)
        default = kinds[name]()
        plain = make_controller(name, K=[1.0, 5.0, 9.0], sigma0=None, lambda_max=None, k_w=None)
        assert (plain.sigma0, plain.lambda_max) == (default.sigma0, default.lambda_max)
    if name == "w-gradient":
        assert law.k_w == 0.789
        assert make_controller(name, K=[1.0, 5.0, 9.0]).k_w == singular.GradientRNS().k_w


def test_make_controller_unknown_name():
    """An unknown law is refused, naming it and listing the built-in ones."""
    from reactionless.laws import make as make_controller

    with pytest.raises(ConfigError, match=r"^controller: unknown controller 'pid' \(available: paper, dls, sr-tp, "
                                          r"w-gradient, no-rns, qp\)$"):
        make_controller("pid", K=[1.0, 1.0, 1.0])


def test_no_reactionless_law_reports_the_axis_it_ignores(rng):
    """The baseline still reports ``Hhat_sm = S H_sm`` and u, v, w for the chosen axis, so runs compare."""
    for chain, q, v, inp in random_inputs(rng, "planar-6dof", "b", "tangential", count=5):
        out = NoReactionless(K=[3.0, 3.0, 3.0])(inp)
        rns = TaskPriorityRNS(K=[3.0, 3.0, 3.0])(inp)
        np.testing.assert_allclose(out.Hhat_sm, inp.S @ inp.terms.H_sm, rtol=1e-14, atol=1e-15)
        assert (out.u, out.v_m, out.w) == pytest.approx((rns.u, rns.v_m, rns.w), rel=1e-12)


# ---------------------------------------------------------------------------- pseudo-inverses at their edges


def _with_singular_values(rng, rows, cols, values):
    """A ``rows x cols`` matrix with the given singular values (random orthonormal factors)."""
    U, _ = np.linalg.qr(rng.standard_normal((rows, rows)))
    V, _ = np.linalg.qr(rng.standard_normal((cols, cols)))
    S = np.zeros((rows, cols))
    S[np.arange(len(values)), np.arange(len(values))] = values
    return U @ S @ V.T


def test_pinv_cuts_singular_values_relative_to_the_largest(rng):
    """The laws' pseudo-inverse keeps singular values above 1e-15 of the largest, as ``numpy.linalg.pinv``.

    Reference: numpy's own ``pinv`` with the same relative cut-off, on matrices
    whose smallest singular value lies just below or above it; a zero matrix
    gives a zero pseudo-inverse and w = 0, an empty one an empty inverse and w = 1.
    """
    from reactionless.control import pinv_and_w

    for values in ([1e3, 2.0, 1e-13], [1e3, 2.0, 1e-11], [1e-3, 1e-3, 1e-3], [5.0, 0.0, 0.0]):
        A = _with_singular_values(rng, 3, 5, values)
        pinv, w = pinv_and_w(A)
        ref = np.linalg.pinv(A, rcond=1e-15)
        np.testing.assert_allclose(pinv, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
        assert w == pytest.approx(np.prod(np.linalg.svd(A, compute_uv=False)), rel=1e-9, abs=1e-300)
    pinv, w = pinv_and_w(np.zeros((3, 4)))
    np.testing.assert_array_equal(pinv, np.zeros((4, 3)))
    assert w == 0.0
    pinv, w = pinv_and_w(np.zeros((0, 4)))
    assert pinv.shape == (4, 0) and w == 1.0


def test_rns_projector_cuts_at_1e_12(rng):
    """``reaction_null_space`` drops directions of ``Hhat_sm`` below 1e-12 of the largest (numpy's rule, rcond 1e-12).

    Two reactionless rows whose second singular value is 1e-13 of the first
    constrain one direction only: ``R_rns`` has rank n - 1, as
    ``I - pinv(H, rcond=1e-12) H`` computed here with numpy (the laws' own
    default, 1e-15, would keep it); at 1e-9 both count. With no row the
    projector is the identity and the pseudo-inverse is (n, 0).
    """
    n = 6
    H = _with_singular_values(rng, 2, n, [2.0, 2e-13])
    R, pinv = reaction_null_space(H)
    ref = np.eye(n) - np.linalg.pinv(H, rcond=1e-12) @ H
    np.testing.assert_allclose(R, ref, atol=1e-12)
    assert np.linalg.matrix_rank(R, tol=1e-6) == n - 1
    H2 = _with_singular_values(rng, 2, n, [2.0, 2e-9])  # above the cut: both directions constrained
    assert np.linalg.matrix_rank(reaction_null_space(H2)[0], tol=1e-3) == n - 2
    R0, pinv0 = reaction_null_space(np.zeros((0, n)))
    np.testing.assert_array_equal(R0, np.eye(n))
    assert pinv0.shape == (n, 0)


# ---------------------------------------------------------------------------- axes, gains, posture error


def test_surface_rotation_worked_numbers():
    """``T`` at 30 deg, element by element (cos 30 = sqrt(3)/2, sin 30 = 1/2): rows t, n, and the moment kept."""
    c, s = math.sqrt(3.0) / 2.0, 0.5
    np.testing.assert_allclose(surface_rotation(math.radians(30.0)),
                               [[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]], atol=1e-15)
    np.testing.assert_array_equal(surface_rotation(0.0), np.eye(3))


def test_axis_rows_by_name_list_and_direction():
    """Named axes are the unit rows of the surface frame; directions are normalised; order is kept."""
    np.testing.assert_array_equal(axis_rows("tangential"), [[1.0, 0.0, 0.0]])
    np.testing.assert_array_equal(axis_rows("normal"), [[0.0, 1.0, 0.0]])
    np.testing.assert_array_equal(axis_rows("moment"), [[0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(axis_rows(["moment", "tangential"]), [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    np.testing.assert_allclose(axis_rows([[0.0, 3.0, 4.0], "tangential"]), [[0.0, 0.6, 0.8], [1.0, 0.0, 0.0]],
                               atol=1e-15)
    np.testing.assert_array_equal(axis_rows(["tangential", "normal", "moment"]), np.eye(3))
    assert axis_rows([]).shape == (0, 3)
    # always a float array, also for the spatial names (whose table rows are written as integers) and none
    for axis, nx in (("t1,n", 6), ("force", 6), ("all", 6), ([], 6), ("tangential", 3), ([], 3)):
        assert axis_rows(axis, nx).dtype == np.float64, axis
    # S T picks the world components: on a 90 deg slope the tangent is world +y
    np.testing.assert_allclose(selection_matrix("tangential", math.pi / 2), [[0.0, 1.0, 0.0]], atol=1e-15)


@pytest.mark.parametrize(("axis", "message"), [
    ("sideways", r"^axis: unknown reactionless axis 'sideways' \(use tangential, normal, moment or a direction "
                 r"\[t, n, m\]\)$"),
    ([[0.0, 0.0, 0.0]], r"^axis: a direction must be 3 finite numbers \(t, n, m\), not all zero; got "),
    ([[1.0, 2.0]], r"^axis: a direction must be 3 finite numbers"),
    ([[1.0, math.nan, 0.0]], r"^axis: a direction must be 3 finite numbers"),
    ([["a", "b", "c"]], r"^axis: a direction must be 3 finite numbers"),
    ([[1.0, [2.0], 3.0]], r"^axis: a direction must be 3 finite numbers"),
    ([None], r"^axis: a direction must be 3 finite numbers"),
    ([[math.inf, 0.0, 0.0]], r"^axis: a direction must be 3 finite numbers"),
    (["normal", "normal"], r"^axis: the reactionless directions are linearly dependent$"),
    (["normal", [0.0, -2.0, 0.0]], r"^axis: the reactionless directions are linearly dependent$"),
    (["tangential", "normal", "moment", [1.0, 1.0, 1.0]],
     r"^axis: at most 3 reactionless directions in the plane, got 4$"),
])
def test_axis_rows_refuses_bad_axes_naming_the_problem(axis, message):
    """Each kind of bad axis gets its own message."""
    with pytest.raises(ConfigError, match=message):
        axis_rows(axis)


def test_gains_as_three_numbers_or_a_matrix():
    """K given as 3 numbers is diag(K); a 3x3 matrix is kept as given (floats); anything else is refused by shape."""
    law = TaskPriorityRNS(K=[1, 2, 3])
    assert law.K.dtype == np.float64
    np.testing.assert_array_equal(law.K, np.diag([1.0, 2.0, 3.0]))
    M = [[1.0, 0.5, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]]
    np.testing.assert_array_equal(NoReactionless(K=M).K, M)
    np.testing.assert_array_equal(TaskPriorityRNS(K=[2.0] * 6).K, 2.0 * np.eye(6))  # a spatial pose task
    for bad, shape in (([1.0, 2.0], r"\(2,\)"), (np.eye(4), r"\(4, 4\)"), (np.ones((3, 4)), r"\(3, 4\)"),
                       (np.ones((4, 3)), r"\(4, 3\)"), (5.0, r"\(\)")):
        with pytest.raises(ConfigError, match=rf"^gains: expected 3 numbers \(diagonal of K; 6 for a spatial pose "
                                              rf"task\) or a 3x3 \(6x6\) matrix, got shape {shape}$"):
            TaskPriorityRNS(K=bad)
    for bad in ([1.0, math.nan, 1.0], [[math.inf, 0, 0], [0, 1, 0], [0, 0, 1]]):
        with pytest.raises(ConfigError, match=r"^gains: "):
            TaskPriorityRNS(K=bad)


def test_task_rate_is_gain_times_wrapped_error_plus_feedforward():
    """``task_rate = K (x_d - x_h)`` with the posture error wrapped, plus ``xd_d`` only with feedforward (worked numbers)."""
    terms = dyn.DynamicTerms(H_s=np.eye(3), H_sm=np.zeros((3, 2)), H_m=np.eye(2), c_s=np.zeros(3), c_m=np.zeros(2),
                             J_m=np.zeros((3, 2)), x_h=np.array([1.0, 2.0, math.pi - 0.1]))
    inp = ControlInput(terms=terms, S=np.zeros((0, 3)), x_d=np.array([1.5, 1.0, -math.pi + 0.1]),
                       xd_d=np.array([0.1, 0.2, 0.3]), phid=np.zeros(2))
    K = np.diag([2.0, 3.0, 4.0])
    np.testing.assert_allclose(TaskPriorityRNS(K=K).task_rate(inp), [1.0, -3.0, 0.8], atol=1e-14)
    np.testing.assert_allclose(TaskPriorityRNS(K=K, feedforward=True).task_rate(inp), [1.1, -2.8, 1.1], atol=1e-14)


@pytest.mark.parametrize(("x_d", "x_h", "expected"), [
    ([0.0, 0.0, 0.5], [0.0, 0.0, 0.2], [0.0, 0.0, 0.3]),
    ([0.0, 0.0, -3.0], [0.0, 0.0, 3.0], [0.0, 0.0, 2 * math.pi - 6.0]),
    ([0.0, 0.0, 3.0], [0.0, 0.0, -3.0], [0.0, 0.0, 6.0 - 2 * math.pi]),
    ([1.0, -1.0, 7.0], [0.25, 0.5, 0.0], [0.75, -1.5, 7.0 - 2 * math.pi]),
    ([0.0, 0.0, math.pi], [0.0, 0.0, 0.0], [0.0, 0.0, math.pi]),
    ([0.0, 0.0, -math.pi], [0.0, 0.0, 0.0], [0.0, 0.0, math.pi]),
])
def test_tip_error_worked_numbers(x_d, x_h, expected):
    """``x_d - x_h`` with the posture difference wrapped to (-pi, pi] (pi itself stays pi); inputs are not changed."""
    xd, xh = np.array(x_d), np.array(x_h)
    before = xd.copy(), xh.copy()
    np.testing.assert_allclose(tip_error(xd, xh), expected, atol=1e-14)
    np.testing.assert_array_equal(xd, before[0])
    np.testing.assert_array_equal(xh, before[1])
    assert tip_error([0, 0, 1], [0, 0, 0]).dtype == np.float64  # integer poses are not truncated


@pytest.mark.parametrize("field", ["kv", "km"])
@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf, True, "50", None])
def test_servo_gains_must_be_numbers_at_least_zero(field, bad):
    """The servo's gains are refused unless a finite number >= 0, naming the field; 0 is allowed."""
    with pytest.raises(ConfigError, match=rf"^servo\.{field}: expected a number >= 0, got "):
        ComputedTorqueServo(**{field: bad})
    assert getattr(ComputedTorqueServo(**{field: 0}), field) == 0


def test_the_registry_is_the_one_source_of_law_names():
    """Every registered law's key is its class's own ``name``; the CLI, the config and the comparison read it.

    The codes are the compiled engine's own enum (a copied code would run the wrong law
    there); a user's subclass of a built-in law is not taken for it.
    """
    from reactionless import cli, compare, laws, singular
    from reactionless.config import ControlConfig

    assert laws.NAMES == ("paper", "dls", "sr-tp", "w-gradient", "no-rns", "qp")
    for name, law in laws.LAWS.items():
        assert law.cls.name == name and law.name == name
        assert laws.law_of(law.cls()) is law
    try:  # the codes are the compiled engine's own (cpp/spatial.cpp's enum Law, bound as _engine.Law)
        from reactionless import _engine
    except ImportError:
        _engine = None
    if _engine is not None:
        for name, law in laws.LAWS.items():
            assert law.code == _engine.Law[name.upper().replace("-", "_")].value, name
        assert len(_engine.Law.__members__) == len(laws.LAWS)
    assert len({law.code for law in laws.LAWS.values()}) == len(laws.LAWS)
    assert all(laws.runs_compiled(law.cls()) for law in laws.LAWS.values())
    assert compare.LAWS == laws.NAMES[:-1]  # qp bounds the grip; the singularity study compares the others

    class MyDLS(singular.DampedRNS):
        pass

    assert laws.law_of(MyDLS()) is None and laws.code(MyDLS()) is None
    assert not laws.runs_compiled(MyDLS()) and laws.runs_compiled(TaskPriorityRNS())
    assert laws.code(object()) is None and not laws.runs_compiled(object())
    parser = cli.build_parser()
    args = parser.parse_args(["walk", "--controller", "sr-tp"])
    assert args.controller == "sr-tp"
    with pytest.raises(SystemExit):
        parser.parse_args(["walk", "--controller", "pid"])
    assert ControlConfig(controller="w-gradient").controller == "w-gradient"
    with pytest.raises(ConfigError, match=r"control.controller: unknown 'pid' \(available: paper, dls"):
        ControlConfig(controller="pid")
    with pytest.raises(ConfigError, match="unknown controller"):
        laws.get(["paper"])


# ---------------------------------------------------------------------------- edge cases with worked numbers


def test_pinv_drops_the_rounding_level_singular_value_of_a_rank_one_matrix():
    """A rank-one ``J = s a b^T`` (its second singular value is rounding, ~1e-16 s) has ``J^+ = b a^T / (s |a|^2 |b|^2)``.

    At s = 1e3 the rounding singular value is ~1e-13: above ``rcond / s_max`` but below
    ``rcond * s_max`` (1e-12), so only the documented relative cut-off drops it; kept, it would
    add ~1e13 to the inverse. ``w`` is the product of the singular values: rounding, ~0.
    """
    a, b = np.array([0.3, -1.1, 0.7]), np.array([0.9, 0.2, -0.4, 1.3])
    for s in (1.0, 1e3):
        J = s * np.outer(a, b)
        sv = np.linalg.svd(J, compute_uv=False)
        assert 0.0 < sv[1] < 1e-15 * sv[0] * 10  # the rounding-level value the cut-off must drop
        J_plus, w = pinv_and_w(J, rcond=1e-12)
        np.testing.assert_allclose(J_plus, np.outer(b, a) / (s * (a @ a) * (b @ b)), rtol=1e-10, atol=0)
        assert abs(w) < 1e-12 * s * s


def test_pinv_keeps_only_values_strictly_above_the_cut_off():
    """``rcond = 1`` on the identity: every singular value equals the cut-off ``1 * s_max`` and is dropped."""
    J_plus, w = pinv_and_w(np.eye(3), rcond=1.0)
    np.testing.assert_array_equal(J_plus, np.zeros((3, 3)))
    assert w == 1.0
    J_plus, _ = pinv_and_w(np.diag([2.0, 1.0]), rcond=0.5)  # 1.0 is at the cut-off 0.5 * 2: dropped
    np.testing.assert_array_equal(J_plus, np.diag([0.5, 0.0]))


def test_empty_matrices_have_an_empty_inverse_and_a_unit_product():
    """No row (no reactionless axis): ``J^+`` is n x 0, ``w`` and ``sqrt(det(A A^T))`` the empty product 1."""
    J_plus, w = pinv_and_w(np.zeros((0, 4)))
    assert J_plus.shape == (4, 0) and w == 1.0
    assert sqrt_det_gram(np.zeros((0, 4))) == 1.0
    assert sqrt_det_gram(np.array([[3.0, 4.0]])) == pytest.approx(5.0, rel=1e-15)


def test_axis_messages_list_the_components_of_the_plane_or_of_space():
    """An unknown axis names the components it could have used: (t, n, m) in the plane, six in space."""
    with pytest.raises(ConfigError, match=r"or a direction \[t1, t2, n, m1, m2, mn\]\)$"):
        axis_rows("sideways", 6)
    with pytest.raises(ConfigError, match=r"or a direction \[t, n, m\]\)$"):
        axis_rows("sideways", 3)
    # in the plane a comma is not a list separator: the whole string is one (unknown) name
    with pytest.raises(ConfigError, match=r"^axis: unknown reactionless axis 'tangential,normal' "):
        axis_rows("tangential,normal", 3)
    np.testing.assert_array_equal(axis_rows("t1, n", 6), [[1.0, 0, 0, 0, 0, 0], [0, 0, 1.0, 0, 0, 0]])
    # too many directions: the count and where
    with pytest.raises(ConfigError, match=r"^axis: at most 6 reactionless directions in space, got 7$"):
        axis_rows(["all", "t1"], 6)


def test_a_gain_of_the_wrong_size_for_the_task_is_refused_by_name():
    """K 3x3 on a 6-row pose error: the message gives both sizes."""
    law = TaskPriorityRNS(K=[12.0, 12.0, 12.0])
    inp = ControlInput(terms=None, S=np.zeros((1, 6)), x_d=None, xd_d=np.zeros(6), phid=np.zeros(7), t=0.0,
                       error=np.zeros(6))
    with pytest.raises(ConfigError, match=r"^gains: K is 3x3 but the tip task has 6 rows$"):
        law.task_rate(inp)
