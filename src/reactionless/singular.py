"""Singularity-robust reactionless control: passing algorithmic singularities.

The paper's law (eq. 13) inverts ``J~_m = J_m R_rns``; where its smallest
singular value goes to zero (``w -> 0``, an *algorithmic* singularity) the
joint rates blow up and the walk diverges. The paper leaves this open. Each
law here keeps the reactionless constraint as the first task: its joint
rates lie in the range of ``R_rns`` (``Hhat_sm phid_d = 0`` exactly), and the
servo keeps it at the acceleration level, so any leak along the axis is the
integrator's (logged as ``reaction_axis``).

* :class:`DampedRNS` (``"dls"``): eq. 13 with a damped least-squares inverse
  of ``J~_m`` whose damping switches on only as its smallest singular value
  nears a threshold (variable damping; Nakamura & Hanafusa 1986; Chiaverini,
  Siciliano & Egeland 1994).
* :class:`SingularityRobustTP` (``"sr-tp"``): the singularity-robust
  task-priority form (Chiaverini 1997), reactionless constraint first; the
  tip task is resolved with ``J_m``'s own (damped) inverse and projected,
  so ``J_m R_rns`` is never inverted.
* :class:`GradientRNS` (``"w-gradient"``): :class:`DampedRNS` plus a motion
  in the null space of both tasks that climbs the gradient of ``w``
  (the 6-DOF robot has 6 - 1 - 3 = 2 such spare degrees of freedom).

All three equal eq. 13 away from singularities, up to what they add there
(``sr-tp`` equals it when ``J_m R_rns J_m^+ = I`` on the task, which holds
without reactionless axis; see the tests for the stated tolerances).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .checks import check_number
from .control import (
    ControlInput,
    ControlOutput,
    TipLaw,
    pinv_and_w,
    sqrt_det_gram,
    reaction_null_space,
)
from .errors import ConfigError

__all__ = ["damped_pinv", "DampedRNS", "SingularityRobustTP", "GradientRNS"]


def damped_pinv(J: np.ndarray, *, sigma0: float, lambda_max: float) -> tuple[np.ndarray, float, float]:
    """Damped least-squares inverse with variable damping.

    ``J# = sum_i s_i / (s_i^2 + lambda^2) v_i u_i^T`` over the SVD of ``J``,
    with ``lambda^2 = lambda_max^2 (1 - (s_min / sigma0)^2)`` when the smallest
    singular value ``s_min < sigma0`` and 0 otherwise: the exact
    pseudo-inverse away from the singularity, bounded (``|J#| <= 1 / (2 lambda)``)
    at it.

    Returns
    -------
    J_sharp : (n, m)
    lam : float
        The damping used.
    prod_sv : float
        Product of the singular values of ``J`` (``sqrt(det(J J^T))``).
    """
    U, sv, Vt = np.linalg.svd(J, full_matrices=False)
    s_min = float(sv[-1]) if sv.size else 0.0
    lam2 = lambda_max**2 * (1.0 - (s_min / sigma0) ** 2) if s_min < sigma0 else 0.0
    denom = sv**2 + lam2
    inv = np.divide(sv, denom, out=np.zeros_like(sv), where=denom > 1e-300)
    return (Vt.T * inv) @ U.T, float(np.sqrt(lam2)), float(np.prod(sv))


def _check_positive(obj, *names: str) -> None:
    for name in names:
        check_number(getattr(obj, name), f"controller.{name}", nonneg=True)


@dataclass(frozen=True)
class _DampedLaw(TipLaw):
    """The settings of a variable-damping inverse (:func:`damped_pinv`)."""

    K: np.ndarray = field(default_factory=lambda: np.diag([12.0, 12.0, 12.0]))
    sigma0: float = 0.02
    lambda_max: float = 0.02

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_positive(self, "sigma0", "lambda_max")


@dataclass(frozen=True)
class DampedRNS(_DampedLaw):
    """Eq. 13 with a variable-damping DLS inverse of ``J~_m``.

    ``phid_d = R_rns J~_m^# K (x_d - x_h)``, ``J~_m^#`` of
    :func:`damped_pinv` with threshold ``sigma0`` and ``lambda_max``.
    Equal to eq. 13 while the smallest singular value of ``J~_m`` is above
    ``sigma0``.

    References: Y. Nakamura, H. Hanafusa, "Inverse kinematic solutions with
    singularity robustness", J. Dyn. Sys. Meas. Control 108 (1986);
    S. Chiaverini, B. Siciliano, O. Egeland, "Review of the damped
    least-squares inverse kinematics with experiments on an industrial robot
    manipulator", IEEE T-CST 2(2) (1994).
    """

    name: str = "dls"
    reactionless: bool = True

    def _primary(self, inp: ControlInput):
        terms = inp.terms
        Hhat = inp.S @ terms.H_sm
        R, Hpinv = reaction_null_space(Hhat)
        J_tilde = terms.J_m @ R
        J_sharp, lam, w = damped_pinv(J_tilde, sigma0=self.sigma0, lambda_max=self.lambda_max)
        return Hhat, R, Hpinv, J_tilde, J_sharp, lam, w

    def __call__(self, inp: ControlInput) -> ControlOutput:
        Hhat, R, Hpinv, _, J_sharp, lam, w = self._primary(inp)
        phid_d = R @ (J_sharp @ self.task_rate(inp))
        return ControlOutput(phid_d=phid_d, Hhat_sm=Hhat, R_rns=R, Hhat_pinv=Hpinv, u=sqrt_det_gram(Hhat),
                             v_m=sqrt_det_gram(inp.terms.J_m), w=w, info={"damping": lam})


@dataclass(frozen=True)
class SingularityRobustTP(_DampedLaw):
    """Singularity-robust task priority (Chiaverini 1997), reactionless first.

    With task 1 the reactionless constraint (``Hhat_sm phid = 0``, so
    ``x1_dot = 0`` and its null-space projector is ``R_rns``) and task 2 the
    tip, Chiaverini's law ``q_dot = J1^# x1_dot + N1 J2^# x2_dot`` is::

        phid_d = R_rns J_m^# K (x_d - x_h)

    ``J_m^#`` the variable-damping inverse of ``J_m`` (damped only near a
    kinematic singularity, ``v -> 0``). ``J_m R_rns`` is never inverted, so an
    algorithmic singularity costs tracking accuracy, never bounded rates;
    away from it the tip converges more slowly than with eq. 13 along
    directions the projection shortens.

    Reference: S. Chiaverini, "Singularity-robust task-priority redundancy
    resolution for real-time kinematic control of robot manipulators",
    IEEE T-RA 13(3) (1997).
    """

    name: str = "sr-tp"
    reactionless: bool = True

    def __call__(self, inp: ControlInput) -> ControlOutput:
        terms = inp.terms
        Hhat = inp.S @ terms.H_sm
        R, Hpinv = reaction_null_space(Hhat)
        J_sharp, lam, v = damped_pinv(terms.J_m, sigma0=self.sigma0, lambda_max=self.lambda_max)
        phid_d = R @ (J_sharp @ self.task_rate(inp))
        _, w = pinv_and_w(terms.J_m @ R)
        return ControlOutput(phid_d=phid_d, Hhat_sm=Hhat, R_rns=R, Hhat_pinv=Hpinv, u=sqrt_det_gram(Hhat),
                             v_m=v, w=w, info={"damping": lam})


@dataclass(frozen=True)
class GradientRNS(DampedRNS):
    """:class:`DampedRNS` plus a null-space motion that climbs the gradient of ``w``::

        phid_d = R_rns J~_m^# K e + k_w N2 grad_phi w,
        N2 = R_rns - J~_m^+ J~_m

    ``N2`` projects onto the joint motions that neither produce a reaction
    along the axis nor move the tip (the null space of both tasks), so the
    secondary motion disturbs neither. ``grad_phi w`` is a forward
    difference (step ``h`` rad) of ``w(phi)``, evaluated with the dynamics
    at perturbed joints (``ControlInput.evaluate``). The motion is limited to
    ``max_rate`` rad/s. Classic gradient projection (Liegeois 1977) applied
    to the algorithmic manipulability.

    Reference: A. Liegeois, "Automatic supervisory control of the
    configuration and behavior of multibody mechanisms", IEEE T-SMC 7(12)
    (1977); Yoshikawa, "Manipulability of robotic mechanisms", IJRR 4(2) (1985).
    """

    k_w: float = 20.0
    h: float = 1e-6
    max_rate: float = 0.2
    name: str = "w-gradient"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_positive(self, "k_w", "h", "max_rate")

    def w_gradient(self, inp: ControlInput) -> np.ndarray:
        """Forward-difference gradient of ``w`` with respect to the joint angles, shape (n,)."""
        if inp.evaluate is None:
            raise ConfigError("controller w-gradient: the simulation did not provide ControlInput.evaluate")
        n = inp.terms.J_m.shape[1]

        def w_at(H_sm, J_m):
            R, _ = reaction_null_space(inp.S @ H_sm)
            return pinv_and_w(J_m @ R)[1]

        w0 = w_at(inp.terms.H_sm, inp.terms.J_m)
        grad = np.empty(n)
        for j in range(n):
            dphi = np.zeros(n)
            dphi[j] = self.h
            H_sm, J_m = inp.evaluate(dphi)
            grad[j] = (w_at(H_sm, J_m) - w0) / self.h
        return grad

    def __call__(self, inp: ControlInput) -> ControlOutput:
        Hhat, R, Hpinv, J_tilde, J_sharp, lam, w = self._primary(inp)
        phid_d = R @ (J_sharp @ self.task_rate(inp))
        if self.k_w > 0:
            J_plus, _ = pinv_and_w(J_tilde, rcond=1e-10)
            N2 = R - J_plus @ J_tilde
            extra = self.k_w * (N2 @ self.w_gradient(inp))
            norm = float(np.max(np.abs(extra)))
            if norm > self.max_rate:
                extra *= self.max_rate / norm
            phid_d = phid_d + extra
        return ControlOutput(phid_d=phid_d, Hhat_sm=Hhat, R_rns=R, Hhat_pinv=Hpinv, u=sqrt_det_gram(Hhat),
                             v_m=sqrt_det_gram(inp.terms.J_m), w=w, info={"damping": lam})
