"""Reactionless control: the reaction null-space, the task-priority law and the joint servo.

Paper section 3 (SPEC section 3). Symbols follow the paper:

* ``S`` selects the reactionless directions in the surface frame at the
  grip; ``Hhat_sm = S T H_sm`` (eq. 7), ``T`` rotating world components
  (fx, fy, mz) into the surface frame (tangential, normal, moment).
* ``R_rns = I - Hhat_sm^+ Hhat_sm`` (eq. 9), the reaction null-space projector.
* ``J~_m = J_m R_rns`` (eq. 12) and the law of eq. 13::

      phid_d = R_rns J~_m^+ K (x_d - x_h)

* ``u, v, w`` the manipulability measures of eqs. 14-17.

The joint servo that realises ``phid_d`` (the paper leaves it open) is a
computed-torque velocity loop on eq. 2, see :class:`ComputedTorqueServo`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol, Sequence

import numpy as np

from .dynamics import DynamicTerms
from .errors import ConfigError

__all__ = [
    "swing_bias",
    "AXES",
    "AXES_3D",
    "surface_rotation",
    "wrench_selection",
    "pose_error",
    "selection_matrix",
    "reaction_null_space",
    "manipulability",
    "sqrt_det_gram",
    "pinv_and_w",
    "tip_error",
    "ControlInput",
    "ControlOutput",
    "Controller",
    "TipLaw",
    "TaskPriorityRNS",
    "NoReactionless",
    "ComputedTorqueServo",
]

#: Named reactionless directions, as rows in the surface frame (tangential, normal, moment).
AXES = {
    "tangential": (1.0, 0.0, 0.0),
    "normal": (0.0, 1.0, 0.0),
    "moment": (0.0, 0.0, 1.0),
}


def surface_rotation(tangent_angle: float) -> np.ndarray:
    """``T`` (3, 3): world (fx, fy, mz) to surface-frame (tangential, normal, moment).

    The surface frame at the grip has its tangent ``t = (cos a, sin a)`` and
    its outward normal ``n = (-sin a, cos a)`` (pointing away from the rock).
    """
    c, s = np.cos(tangent_angle), np.sin(tangent_angle)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


#: Named reactionless directions in space, as rows in the surface frame
#: (forces along t1, t2, n, then moments about t1, t2, n; SPEC section 9).
#: A name may stand for several rows; names may be joined with commas.
AXES_3D = {
    "t1": ((1, 0, 0, 0, 0, 0),),
    "t2": ((0, 1, 0, 0, 0, 0),),
    "n": ((0, 0, 1, 0, 0, 0),),
    "normal": ((0, 0, 1, 0, 0, 0),),
    "m1": ((0, 0, 0, 1, 0, 0),),
    "m2": ((0, 0, 0, 0, 1, 0),),
    "mn": ((0, 0, 0, 0, 0, 1),),
    "tangential": ((1, 0, 0, 0, 0, 0), (0, 1, 0, 0, 0, 0)),
    "force": ((1, 0, 0, 0, 0, 0), (0, 1, 0, 0, 0, 0), (0, 0, 1, 0, 0, 0)),
    "moment": ((0, 0, 0, 1, 0, 0), (0, 0, 0, 0, 1, 0), (0, 0, 0, 0, 0, 1)),
    "all": tuple(tuple(float(i == j) for j in range(6)) for i in range(6)),
}


def axis_rows(axis: str | Sequence, nx: int = 3) -> np.ndarray:
    """Rows of ``S`` in the surface frame for an axis specification.

    Parameters
    ----------
    axis : str, sequence of str, or array_like (k, nx)
        In the plane (``nx = 3``, components (t, n, m)): ``"tangential"``,
        ``"normal"``, ``"moment"``. In space (``nx = 6``, components (t1, t2,
        n, m1, m2, mn)): the names of :data:`AXES_3D`, e.g. ``"normal"``,
        ``"t1,t2"``, ``"force"``. Or a list of names, or ``k`` direction
        vectors in the surface frame (each is normalised). An empty list means
        no reactionless direction.
    nx : {3, 6}

    Returns
    -------
    ndarray, shape (k, nx)
    """
    if nx not in (3, 6):
        raise ConfigError(f"axis: the supporting gripper has 3 (planar) or 6 coordinates, not {nx}")
    names = AXES if nx == 3 else AXES_3D
    labels = "t, n, m" if nx == 3 else "t1, t2, n, m1, m2, mn"
    if isinstance(axis, str):
        axis = [part.strip() for part in axis.split(",")] if nx == 6 else [axis]
    rows = []
    for item in axis:
        if isinstance(item, str):
            if item not in names:
                raise ConfigError(f"axis: unknown reactionless axis {item!r} (use {', '.join(names)} "
                                  f"or a direction [{labels}])")
            rows.extend(names[item] if nx == 6 else [names[item]])
        else:
            try:
                vec = np.asarray(item, dtype=float)
            except (TypeError, ValueError):
                vec = np.zeros(0)
            if vec.shape != (nx,) or not np.all(np.isfinite(vec)) or np.linalg.norm(vec) == 0.0:
                raise ConfigError(f"axis: a direction must be {nx} finite numbers ({labels}), not all zero; got {item!r}")
            rows.append(vec / np.linalg.norm(vec))
    S = np.array(rows, dtype=float).reshape(-1, nx)
    if S.shape[0] > nx:
        where = "in the plane" if nx == 3 else "in space"
        raise ConfigError(f"axis: at most {nx} reactionless directions {where}, got {S.shape[0]}")
    if S.shape[0] and np.linalg.matrix_rank(S) < S.shape[0]:
        raise ConfigError("axis: the reactionless directions are linearly dependent")
    return S


def wrench_selection(rows: np.ndarray, surface: np.ndarray, J_root: np.ndarray) -> np.ndarray:
    """``S`` (k, 6) acting on the generalised force of a spatial root: the selected surface components.

    ``rows`` (k, 6) select surface components (t1, t2, n, m1, m2, mn);
    ``surface`` (3, 3) has the surface frame's axes (t1, t2, n) as columns;
    ``J_root`` (6, 6) maps the root's coordinate rates to the grip point's
    twist in world axes. A generalised force ``F`` on the root is the world
    wrench ``W = J_root^-T F`` at the grip point, whose surface components are
    ``blockdiag(R^T, R^T) W``; so ``S = rows blockdiag(R^T, R^T) J_root^-T``.
    """
    R6 = np.zeros((6, 6))
    R6[:3, :3] = R6[3:, 3:] = np.asarray(surface, dtype=float).T
    return np.asarray(rows, dtype=float) @ R6 @ np.linalg.inv(np.asarray(J_root, dtype=float)).T


def pose_error(p_d: np.ndarray, R_d: np.ndarray, p_h: np.ndarray, R_h: np.ndarray) -> np.ndarray:
    """``(p_d - p_h, log(R_d R_h^T))`` (6,): the spatial tip error in world axes.

    The rotation part is the rotation vector that turns ``R_h`` into ``R_d``
    (world axes), the spatial counterpart of the wrapped posture difference
    of :func:`tip_error`.
    """
    import pinocchio as pin

    rot = pin.log3(np.asarray(R_d, dtype=float) @ np.asarray(R_h, dtype=float).T)
    return np.concatenate([np.asarray(p_d, dtype=float) - np.asarray(p_h, dtype=float), rot])


def selection_matrix(axis: str | Sequence, tangent_angle: float) -> np.ndarray:
    """``S T`` (k, 3): selects the reactionless directions from world components."""
    return axis_rows(axis) @ surface_rotation(tangent_angle)


def reaction_null_space(Hhat_sm: np.ndarray, *, rcond: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """Reaction null-space projector (paper eq. 9).

    Parameters
    ----------
    Hhat_sm : (k, n)

    Returns
    -------
    R_rns : (n, n)
        ``I - Hhat_sm^+ Hhat_sm``: symmetric, idempotent, ``Hhat_sm R_rns = 0``.
    Hhat_pinv : (n, k)
        ``Hhat_sm^+``.
    """
    n = Hhat_sm.shape[1]
    if Hhat_sm.shape[0] == 0:
        return np.eye(n), np.zeros((n, 0))
    pinv, _ = pinv_and_w(Hhat_sm, rcond=rcond)
    return np.eye(n) - pinv @ Hhat_sm, pinv


def sqrt_det_gram(A: np.ndarray) -> float:
    """``sqrt(det(A A^T))`` for a wide ``A``, as the product of its singular values.

    The same number, computed stably: near a singularity ``det(A A^T)`` is
    the difference of O(1) products and bottoms out at ~1e-16, its root at
    ~1e-8, while the singular values keep their precision.
    """
    if A.shape[0] == 0:
        return 1.0
    return float(np.prod(np.linalg.svd(A, compute_uv=False)))


def manipulability(Hhat_sm: np.ndarray, J_m: np.ndarray, R_rns: np.ndarray) -> tuple[float, float, float]:
    """Manipulability measures (paper eqs. 14-17).

    ``u = sqrt(det(Hhat Hhat^T))`` (dynamic singularity of the constraint),
    ``v = sqrt(det(J_m J_m^T))`` (of the tip), ``w = sqrt(det(J_q J_q^T))``
    with ``J_q = J~_m R_rns^+`` (algorithmic singularity). With no
    reactionless direction ``u`` is 1 by convention (an empty determinant).
    """
    J_tilde = J_m @ R_rns
    # R_rns's singular values are exactly 0 or 1; its computed zeros are rounding
    # noise (1e-16 to 1e-14) that a default cut-off would invert. 1e-8 keeps the ones.
    J_q = J_tilde @ np.linalg.pinv(R_rns, rcond=1e-8)
    return sqrt_det_gram(Hhat_sm), sqrt_det_gram(J_m), sqrt_det_gram(J_q)


def pinv_and_w(J_tilde: np.ndarray, *, rcond: float = 1e-15) -> tuple[np.ndarray, float]:
    """``J~^+`` and ``w`` from one SVD of ``J~ = J_m R_rns``.

    The pseudo-inverse keeps the singular values above ``rcond`` times the
    largest (the rule of ``numpy.linalg.pinv``; the compiled engine uses the
    same). Used for every pseudo-inverse of the laws.

    ``R_rns`` is a symmetric idempotent matrix, so ``R_rns^+ = R_rns`` and
    ``J_q = J~ R_rns^+ = J_m R_rns R_rns = J~``: ``w`` (eq. 16) is the product
    of the singular values of ``J~`` (tested against :func:`manipulability`).
    """
    U, sv, Vt = np.linalg.svd(J_tilde, full_matrices=False)
    cutoff = rcond * (sv[0] if sv.size else 0.0)
    inv = np.where(sv > cutoff, 1.0 / np.where(sv > cutoff, sv, 1.0), 0.0)
    return (Vt.T * inv) @ U.T, float(np.prod(sv))


def tip_error(x_d: np.ndarray, x_h: np.ndarray) -> np.ndarray:
    """``x_d - x_h`` with the posture difference wrapped to (-pi, pi]."""
    e = np.asarray(x_d, dtype=float) - np.asarray(x_h, dtype=float)
    e[2] = -((-e[2] + np.pi) % (2.0 * np.pi) - np.pi)
    return e


@dataclass(frozen=True)
class ControlInput:
    """What a controller sees at one sample.

    ``terms``: the dynamics at the current state; ``S``: (k, 3) selection in
    world components (``S T``); ``x_d``, ``xd_d``: desired tip pose and its
    rate (3,); ``phid``: current joint rates (n,); ``t``: time [s];
    ``evaluate``: optional ``evaluate(dphi) -> (H_sm, J_m)`` at the joints
    displaced by ``dphi`` (for laws that need gradients); ``error``: the
    tip error when the caller computes it (a spatial task: :func:`pose_error`
    or its position rows), else ``tip_error(x_d, terms.x_h)``; ``grip``: what a
    grip-aware law needs (:class:`reactionless.qp.GripContext`: the grip
    wrench's map, limits, servo, joints), given by the general core's loop;
    ``weight``: under gravity, the root rows ``g_s(q)`` of the generalised
    gravity (part of ``terms.c_s``): the grip's static load, which the
    reactionless axes leave to the grip (:func:`swing_bias`); None in zero gravity.
    """

    terms: DynamicTerms
    S: np.ndarray
    x_d: np.ndarray
    xd_d: np.ndarray
    phid: np.ndarray
    t: float = 0.0
    evaluate: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
    error: np.ndarray | None = None
    grip: object | None = None
    weight: np.ndarray | None = None


def swing_bias(inp: ControlInput) -> np.ndarray:
    """The bias of the reaction that the reactionless axes null: ``c_s``, less the weight under gravity.

    ``S (H_sm phidd + c_s - g_s(q)) = 0``: the swing adds nothing along the axes to
    the static load that holding the posture takes. In zero gravity (``weight``
    None) it is the paper's ``S F_s = 0``. Nulling the weight's part too would
    mean letting the robot fall along the axis (docs/gravity.md, measured).
    """
    return inp.terms.c_s if inp.weight is None else inp.terms.c_s - inp.weight


@dataclass(frozen=True)
class ControlOutput:
    """A controller's result: desired joint rates and the quantities behind them.

    ``R_rns`` and ``Hhat_pinv`` are the projector the servo keeps (identity /
    empty for a law without reactionless constraint); ``u, v_m, w`` the
    manipulability measures. ``phidd``: a law that decides the joint
    accelerations itself (the ``qp`` law) gives them here and the servo applies
    them as they are; its ``phid_d`` is then the rate they give one step ahead. ``failure``: a law that cannot give a command says why
    here, and the run ends ``infeasible`` with that reason.
    """

    phid_d: np.ndarray
    Hhat_sm: np.ndarray
    R_rns: np.ndarray
    Hhat_pinv: np.ndarray
    u: float
    v_m: float
    w: float
    info: dict = field(default_factory=dict)
    phidd: np.ndarray | None = None
    failure: str | None = None


class Controller(Protocol):
    """A law from :class:`ControlInput` to desired joint rates (:class:`ControlOutput`).

    Attributes ``name`` (str) and ``reactionless`` (bool: the servo keeps the
    reaction null-space).
    """

    name: str
    reactionless: bool

    def __call__(self, inp: ControlInput) -> ControlOutput: ...


def _gain(K: Sequence[float] | np.ndarray) -> np.ndarray:
    K = np.asarray(K, dtype=float)
    if K.ndim == 1 and K.shape[0] in (3, 6):
        K = np.diag(K)
    if K.shape not in ((3, 3), (6, 6)) or not np.all(np.isfinite(K)):
        raise ConfigError(f"gains: expected 3 numbers (diagonal of K; 6 for a spatial pose task) or a 3x3 (6x6) "
                          f"matrix, got shape {K.shape}")
    return K


@dataclass(frozen=True)
class TipLaw:
    """Base of the built-in laws: the tip gain ``K`` and the task rate they all use.

    ``task_rate = K (x_d - x_h)`` (posture error wrapped), plus the desired tip
    rate ``xd_d`` when ``feedforward`` is on.
    """

    K: np.ndarray = field(default_factory=lambda: np.diag([2.0, 2.0, 2.0]))
    feedforward: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", _gain(self.K))

    def task_rate(self, inp: ControlInput) -> np.ndarray:
        e = tip_error(inp.x_d, inp.terms.x_h) if inp.error is None else inp.error
        if e.shape[0] != self.K.shape[0]:
            raise ConfigError(f"gains: K is {self.K.shape[0]}x{self.K.shape[0]} but the tip task has {e.shape[0]} rows")
        r = self.K @ e
        return r + inp.xd_d if self.feedforward else r


@dataclass(frozen=True)
class TaskPriorityRNS(TipLaw):
    """The paper's law (eq. 13): reactionless constraint first, tip second.

    ``phid_d = R_rns J~_m^+ (K (x_d - x_h) [+ xd_d])`` with
    ``J~_m = J_m R_rns`` (eq. 12), ``R_rns`` of eq. 9. The bracketed
    feed-forward of the desired tip rate is off for the paper's runs.

    Parameters
    ----------
    K : (3,) or (3, 3)
        Tip gain matrix (diagonal given as 3 numbers).
    feedforward : bool
    """

    name: str = "paper"
    reactionless: bool = True

    def __call__(self, inp: ControlInput) -> ControlOutput:
        terms = inp.terms
        Hhat = inp.S @ terms.H_sm
        R, Hpinv = reaction_null_space(Hhat)
        J_pinv, w = pinv_and_w(terms.J_m @ R)
        phid_d = R @ (J_pinv @ self.task_rate(inp))
        u, v = sqrt_det_gram(Hhat), sqrt_det_gram(terms.J_m)
        return ControlOutput(phid_d=phid_d, Hhat_sm=Hhat, R_rns=R, Hhat_pinv=Hpinv, u=u, v_m=v, w=w)


@dataclass(frozen=True)
class NoReactionless(TipLaw):
    """The baseline without reactionless control: ``phid_d = J_m^+ K (x_d - x_h)``.

    ``u, v, w`` are still computed for the chosen axis so runs compare.
    """

    name: str = "no-rns"
    reactionless: bool = False

    def __call__(self, inp: ControlInput) -> ControlOutput:
        terms = inp.terms
        phid_d = pinv_and_w(terms.J_m)[0] @ self.task_rate(inp)
        Hhat = inp.S @ terms.H_sm
        R, _ = reaction_null_space(Hhat)
        _, w = pinv_and_w(terms.J_m @ R)
        u, v = sqrt_det_gram(Hhat), sqrt_det_gram(terms.J_m)
        n = terms.J_m.shape[1]
        return ControlOutput(phid_d=phid_d, Hhat_sm=Hhat, R_rns=np.eye(n), Hhat_pinv=np.zeros((n, 0)), u=u, v_m=v, w=w)


@dataclass(frozen=True)
class ComputedTorqueServo:
    """Joint servo that realises ``phid_d``: a computed-torque velocity loop on eq. 2.

    Commanded acceleration (velocity loop, gain ``kv`` [1/s])::

        phidd_c = kv (phid_d - phid)

    With a reactionless controller the command is then kept in the reaction
    null-space at the acceleration level, so that the selected reaction
    ``S F_s = S (H_sm phidd + c_s)`` is zero (under gravity: beyond the
    weight, :func:`swing_bias`), and any drift of the
    selected momentum ``Hhat_sm phid`` is pulled back to zero with gain
    ``km`` [1/s]::

        phidd = R_rns phidd_c - Hhat_sm^+ (S c_s + km Hhat_sm phid)     (c_s - g_s under gravity)

    The torque is eq. 2::

        tau = H* phidd + c* + H_sm^T H_s^-1 F_s

    which for a rigidly held gripper (``H_s^-1 -> 0``) is
    ``tau = H_m phidd + c_m``. On the exact model the joints then accelerate
    at ``phidd`` (to within the zero-order hold of one step).

    Parameters
    ----------
    kv : float
        Velocity-loop gain [1/s] (default 50: a 20 ms time constant). With
        the tip loop the tip error follows ``e'' + kv e' + kv K e = 0``:
        nearly separate loops for K = 2 1/s, coupled for K = 12 1/s (poles
        at 20 and 30 1/s); see docs/inferences.md.
    km : float
        Momentum-drift gain [1/s] (default 10).
    project : bool
        Keep the command in the reaction null-space (default True; has no
        effect for a controller without reactionless constraint).
    """

    kv: float = 50.0
    km: float = 10.0
    project: bool = True

    def __post_init__(self) -> None:
        for name in ("kv", "km"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not np.isfinite(val) or val < 0:
                raise ConfigError(f"servo.{name}: expected a number >= 0, got {val!r}")

    def acceleration(self, inp: ControlInput, out: ControlOutput, *, reactionless: bool) -> np.ndarray:
        """Commanded joint acceleration ``phidd`` (n,): the law's own (``out.phidd``) when it gives one."""
        if out.phidd is not None:
            return out.phidd
        phidd = self.kv * (out.phid_d - inp.phid)
        if reactionless and self.project and out.Hhat_sm.shape[0]:
            drift = inp.S @ swing_bias(inp) + self.km * (out.Hhat_sm @ inp.phid)
            phidd = out.R_rns @ phidd - out.Hhat_pinv @ drift
        return phidd

    @staticmethod
    def torque(terms: DynamicTerms, phidd: np.ndarray, F_s: np.ndarray | None) -> np.ndarray:
        """Eq. 2: ``tau`` for the acceleration ``phidd``; ``F_s=None`` for a rigid grip."""
        if F_s is None:
            return terms.H_m @ phidd + terms.c_m
        X = np.linalg.solve(terms.H_s, np.column_stack([terms.H_sm, terms.c_s, F_s]))
        n = terms.H_m.shape[0]
        H_star = terms.H_m - terms.H_sm.T @ X[:, :n]
        c_star = terms.c_m - terms.H_sm.T @ X[:, n]
        return H_star @ phidd + c_star + terms.H_sm.T @ X[:, n + 1]
