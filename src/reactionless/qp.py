"""The reaction-bounded law (``--controller qp``): the tip task within the grip's holding limits.

Each control step solves one small quadratic programme over the joint
accelerations ``a`` (n,)::

    minimise    |J_m (a - a_nom)|^2 + mu |a - a_nom|^2
    subject to  lo <= C (H_sm a + c_s) <= hi                 the grip's holding limits (margin m)
                S (H_sm a + c_s) + km S H_sm phid = 0          strict reactionless axes (only with ``hold_axis``;
                                                              c_s less the weight under gravity)
                |phid + dt a| <= r_max                         joint rates
                min(0, phi_lo + c - phi) / h <= phid + dt a <= max(0, phi_hi - c - phi) / h
                                                               joint positions (a velocity damper, clearance c)

* ``a_nom`` is what the nominal law asks through the servo: eq. 13's law
  (:class:`~reactionless.control.TaskPriorityRNS`) when axes are held
  strictly, the baseline (:class:`~reactionless.control.NoReactionless`)
  otherwise, turned into an acceleration by the run's own servo
  (:meth:`~reactionless.control.ComputedTorqueServo.acceleration`). Where no
  limit is active the QP's answer is ``a_nom`` itself: with ``hold_axis`` this
  is eq. 13 exactly (tested), without it the baseline.
* The first term is the tip's acceleration error: with limits active the
  law gives up the redundant (null-space) motion first and the tip's
  tracking last. ``mu`` (small) makes the Hessian positive definite and picks,
  among equally good answers, the nearest to ``a_nom``, so the command is as
  smooth in time as the nominal law's.
* ``C = G T`` turns the generalised force on the root into the grip wrench's
  surface components (``T``: :attr:`GripContext.to_surface`; t, n, m in the
  plane, t1, t2, n, m1, m2, mn in space) and those into the rows of the
  holding limits (``G``, :func:`grip_bounds`). ``lo``, ``hi`` are the limits of
  :class:`~reactionless.reaction.GripLimits` scaled by ``margin``: in the
  plane the box ``|F_t| <= m T``, ``F_n >= -m P`` (pushing is never bounded),
  ``|M| <= m M_max``; in space an octagon inside the round tangential limit
  and a cube inside the round moment limit.

How the grip wrench is predicted (:func:`predicted_grip_wrench`):

* **Rigid grip**: the reaction at this sample is ``C (H_sm a + c_s)``,
  exactly the logged one, since the servo's torque (eq. 2) makes the joints
  accelerate at ``a`` on the model. The constraint is on it.
* **Spring-damper grip** (eq. 24): the spring's wrench one step ahead is
  affine in ``a`` too (the gripper accelerates at
  ``H_s^-1 (F_spring - c_s - H_sm a)``), but its coefficient is of order
  ``dt (k_c + dt k_p) / m_v`` (3e-3 for the paper's 1000 kg, 3000, 3000 at
  1 ms): a bound on it leaves the law no authority, and once the spring is
  near its limit no single step can hold it. So the law bounds the force
  that *drives* the spring, the same ``D = C (H_sm a + c_s)``. The gripper's
  virtual mass on the spring filters it into the spring's force:
  ``m x'' + k_c x' + k_p x = -D``, ``F_spring = -(k_p x + k_c x')``, so
  ``F_spring / D = (k_c s + k_p) / (m s^2 + k_c s + k_p)``. The damper's zero
  makes this filter overshoot (16 % on a step for the paper's values, which
  a first version of this law missed and its test caught), and the largest
  ratio of ``max |F_spring|`` to ``max |D|`` from rest is the filter's
  impulse response's L1 norm (:func:`spring_force_gain`: 1.33 for the
  paper's values). The law bounds ``D`` by ``margin * limit / gain``, which
  keeps the spring's force within ``margin * limit`` from a relaxed spring
  at rest (a walk's new grip starts so), whatever the law does. That holds
  only if ``D`` is bounded on both sides: the spring's rebound after a push
  pulls (the impulse response's negative lobe), so with the spring a push
  is bounded as a pull is (the 50-terrain study found this: a first version
  left pushing free, and one terrain's 1.1 N push rebounded into a 20.03 mN
  pull-out). The bound
  is on each translational coordinate's filter (the largest gain of the
  force rows); the moment rows use the same factor (the paper's rotational
  grip, 1e9 kg m^2 on 3000 N m/rad, is so slow that its spring moment stays
  below 1e-6 N m in a walk). Under gravity the static load ``D_0 = C g_s``
  (the posture's weight) is not a pulse: a grip that takes it at once (a new
  grip starts relaxed) follows the filter's step response, which rises to
  ``S D_0`` and settles at ``D_0`` (``S`` = :func:`spring_step_peak`, 1.16 for
  the paper's values: its 16 % overshoot). So only what the swing adds is
  bounded with the gain, on both sides, within the room the load leaves:
  ``|D - D_0| <= min(margin hi - max(0, S D_0), min(0, S D_0) - margin lo) / gain``.
  A load whose overshoot passes a limit leaves no room: the QP is infeasible
  (the grip cannot be relied on to hold the robot). Bounding the whole force
  with the gain, as in zero gravity, held loads up to 0.68 of the limit; this
  holds up to 0.78 (``0.9 / 1.16``). The one-step prediction of the spring's wrench
  is still given and tested against the simulated wrench: it is what the
  run will log next.

An infeasible QP (the limits, the strict axes and the joints' limits cannot
all hold), or a solver that fails, ends the run ``infeasible`` with the
reason (:attr:`~reactionless.control.ControlOutput.failure`); never a NaN.

Where the nominal acceleration already meets every constraint it is the
QP's unique minimiser and is kept as it is (:meth:`QPProblem.feasible`);
only the other steps call the solver.

Solver: ProxSuite's ProxQP (the default, the one the compiled engine runs
too: its C++ headers ship in the ``proxsuite`` wheel), or DAQP (an exact
dual active-set method, ``solver = "daqp"``, on the reference loop);
docs/grip-limits.md gives both measured on these QPs and why.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from .control import (ComputedTorqueServo, ControlInput, ControlOutput, NoReactionless, TaskPriorityRNS, TipLaw,
                      swing_bias)
from .errors import ConfigError
from .reaction import GripLimits

__all__ = ["GripContext", "GripQP", "QPProblem", "grip_bounds", "predicted_grip_wrench", "proxqp_failure",
           "spring_force_gain", "spring_step_peak", "SOLVERS"]

#: The QP solvers the law can use.
SOLVERS = ("proxqp", "daqp")


@dataclass(frozen=True, eq=False)
class GripContext:
    """What a grip-aware law needs beyond :class:`~reactionless.control.ControlInput` (given by the loop).

    Attributes
    ----------
    to_surface : (m, nx)
        The generalised force on the root to the surface components of the
        grip wrench: (t, n, m) in the plane, (t1, t2, n, m1, m2, mn) in space.
    limits : GripLimits
        The grip's holding limits (``inf``: none).
    servo : ComputedTorqueServo
        The run's servo (the nominal law's acceleration).
    phi : (n,)
        The joint angles the law sees.
    joint_limits : (n, 2) or None
        The joints' position limits (``-inf, inf`` where none).
    max_rate : float
        The run's joint-rate limit [rad/s] (:attr:`~reactionless.simulation.SimSettings.max_joint_rate`).
    dt : float
        The control period [s].
    spring : tuple or None
        ``(x_s, xd_s, anchor, k_p, k_c)`` of a spring-damper grip (root
        coordinates); None for a rigid grip.
    spring_gain : float
        :func:`spring_force_gain` of the spring grip (1 for a rigid grip): the
        largest ratio of the spring's force to the force that drives it.
    spring_step : float
        :func:`spring_step_peak` of the spring grip (1 for a rigid grip): the
        largest ratio of the spring's force to a constant force applied at once.
    """

    to_surface: np.ndarray
    limits: GripLimits
    servo: ComputedTorqueServo
    phi: np.ndarray
    joint_limits: np.ndarray | None
    max_rate: float
    dt: float
    spring: tuple | None = None
    spring_gain: float = 1.0
    spring_step: float = 1.0

    def spring_force(self) -> np.ndarray | None:
        """The spring-damper's generalised force on the root now (None for a rigid grip)."""
        if self.spring is None:
            return None
        x_s, xd_s, anchor, kp, kc = self.spring
        return -kp * (x_s - anchor) - kc * xd_s


def _responses(m: float, kp: float, kc: float):
    """``(t, g, y)``: the impulse response ``g`` and the step response ``y`` of
    ``(kc s + kp) / (m s^2 + kc s + kp)`` from their closed forms on a grid, or None without damping.

    ``g(t) = Re sum_i r_i exp(p_i t)`` over the two poles (residues ``r_i``) and ``y(t) = 1 + Re sum_i
    (r_i / p_i) exp(p_i t)`` (the step's residue at 0 is the gain at rest, 1), on a grid that resolves the
    fastest pole near 0 (geometric), the oscillation (if any) and the slowest decay (to e^-40).
    """
    poles = np.roots([m, kc, kp]).astype(complex)
    if abs(poles[0] - poles[1]) < 1e-9 * abs(poles[0]):  # critical damping: the limit from either side
        return _responses(m, kp, kc * (1 + 1e-7))
    decay = float(np.min(-poles.real))
    if not decay > 0.0:  # no damping: an undamped spring has no bound
        return None
    r = (kc * poles + kp) / (m * (poles - poles[::-1]))
    horizon = 40.0 / decay
    fast = float(np.max(np.abs(poles)))
    grids = [np.geomspace(1e-4 / fast, horizon, 100_000)]
    if abs(poles[0].imag) > 0:
        period = 2.0 * np.pi / abs(poles[0].imag)
        grids.append(np.linspace(0.0, horizon, int(min(4_000_000, max(20_000, 400 * horizon / period)))))
    t = np.unique(np.concatenate([[0.0], *grids]))
    E = np.exp(np.outer(t, poles))
    return t, np.real(E @ r), 1.0 + np.real(E @ (r / poles))


@functools.lru_cache(maxsize=64)
def _filter_measures(m: float, kp: float, kc: float) -> tuple[float, float]:
    """``(L1, peak)`` of the filter (:func:`_responses`): ``int |g|`` of the impulse response (trapezoid rule) and
    the step response's largest value (1 plus its overshoot, at least 1); ``(inf, inf)`` undamped. One grid serves
    both (it holds up to 4 million samples)."""
    out = _responses(m, kp, kc)
    if out is None:
        return float("inf"), float("inf")
    t, g, y = out
    return float(np.trapezoid(np.abs(g), t)), max(1.0, float(np.max(y)))


def _per_coordinate(mass, kp, kc, which: int) -> float:
    """The largest of ``_filter_measures(...)[which]`` over the coordinates given (arrays of equal length, or
    numbers), each checked: a mass > 0, k_p > 0, k_c >= 0; at least 1."""
    m, p, c = (np.atleast_1d(np.asarray(x, dtype=float)) for x in (mass, kp, kc))
    m, p, c = np.broadcast_arrays(m, p, c)
    values = []
    for mi, pi, ci in zip(m, p, c):
        if not (mi > 0 and pi > 0 and ci >= 0):
            raise ConfigError(f"grip: the spring's force gain needs a mass > 0, k_p > 0 and k_c >= 0, "
                              f"got {mi:g}, {pi:g}, {ci:g}")
        # rounded so that the states of one walk (whose H_s differ at 1e-12) share the cached value
        values.append(_filter_measures(float(f"{mi:.9g}"), float(pi), float(ci))[which])
    return max(1.0, max(values))


def spring_step_peak(mass, kp, kc) -> float:
    """The largest ratio of a spring-damper grip's force to a constant force suddenly applied to it, from rest:
    the peak of the step response of ``(k_c s + k_p) / (m s^2 + k_c s + k_p)`` (1.16 for the paper's 1000 kg on
    3000 N/m and 3000 N s/m: its 16 % overshoot), the largest over the coordinates given; at least 1."""
    return _per_coordinate(mass, kp, kc, 1)


def spring_force_gain(mass, kp, kc) -> float:
    """The largest ratio of a spring-damper grip's force to the force that drives it, from rest.

    The L1 norm of the impulse response of ``(k_c s + k_p) / (m s^2 + k_c s + k_p)``
    (module docstring), the largest over the coordinates given (arrays of
    equal length, or numbers): 1.33 for the paper's 1000 kg on 3000 N/m and
    3000 N s/m; at least 1 (the filter passes a constant force unchanged).
    """
    gain = _per_coordinate(mass, kp, kc, 0)
    if not np.isfinite(gain):
        raise ConfigError("grip: an undamped spring (k_c = 0) has no bound on its force; the qp law needs k_c > 0")
    return gain


def predicted_grip_wrench(ctx: GripContext, terms, a: np.ndarray) -> np.ndarray:
    """The grip wrench (surface components) that the joint accelerations ``a`` give.

    Rigid grip: the reaction at this sample, ``C (H_sm a + c_s)``. Spring grip:
    the spring's wrench one control step ahead, with the gripper's acceleration
    ``H_s^-1 (F_spring - c_s - H_sm a)`` held over the step (module docstring).
    """
    a = np.asarray(a, dtype=float)
    if ctx.spring is None:
        return ctx.to_surface @ (terms.H_sm @ a + terms.c_s)
    x_s, xd_s, anchor, kp, kc = ctx.spring
    dt = ctx.dt
    xdd_s = np.linalg.solve(terms.H_s, ctx.spring_force() - terms.c_s - terms.H_sm @ a)
    x_next = x_s + dt * xd_s + 0.5 * dt * dt * xdd_s
    xd_next = xd_s + dt * xdd_s
    return ctx.to_surface @ (-kp * (x_next - anchor) - kc * xd_next)


#: The tangential force's rows in space: the regular octagon inscribed in the round limit (directions 0, 45, 90
#: and 135 degrees, each bounded by the octagon's apothem ``cos(pi/8)`` of the radius).
_OCTAGON = np.array([[1.0, 0.0], [0.0, 1.0], [np.sqrt(0.5), np.sqrt(0.5)], [np.sqrt(0.5), -np.sqrt(0.5)]])
_APOTHEM = float(np.cos(np.pi / 8))


def grip_bounds(limits: GripLimits, m: int, margin: float, *,
                spring: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(G, lo, hi)``: the holding limits scaled by ``margin`` as ``lo <= G w <= hi`` on the grip wrench's
    surface components ``w`` (m,).

    In the plane (m = 3: t, n, m) ``G`` is the identity: ``|F_t| <= margin T``,
    ``F_n >= -margin P``, ``|M| <= margin M``.

    In space (m = 6: t1, t2, n, m1, m2, mn) the limits are round
    (:class:`~reactionless.reaction.GripLimits`: ``|(F_t1, F_t2)| <= T``,
    ``|M| <= M``), so linear rows can only lie inside them:

    * the tangential force within the regular octagon inscribed in the circle
      of radius ``margin T`` (4 rows, each bounded by the apothem
      ``cos(pi/8) margin T``; it gives up at most 7.6 % of the circle's radius);
    * the normal as in the plane;
    * the moment within the cube inscribed in the sphere of radius
      ``margin M`` (3 rows, each ``margin M / sqrt(3)``: a moment along one
      axis is held to 58 % of the limit, our simple choice; the moment limit
      is off by default).

    Every wrench that meets the rows meets the limits scaled by ``margin``.

    A rigid grip is never bounded when it pushes (``F_n > 0``). With ``spring``
    the bounds are on the force that drives the spring, whose rebound after a
    push pulls (its filter's impulse response has a negative lobe), so a push
    is bounded as a pull is: ``|F_n| <= margin P`` (module docstring).
    """
    T, P, M = margin * limits.tangential, margin * limits.pull_out, margin * limits.moment
    push = P if spring else np.inf
    if m == 3:
        return np.eye(3), np.array([-T, -P, -M]), np.array([T, push, M])
    if m == 6:
        G = np.zeros((8, 6))
        G[:4, :2] = _OCTAGON
        G[4, 2] = 1.0
        G[5:, 3:] = np.eye(3)
        t, mm = _APOTHEM * T, M / np.sqrt(3.0)
        lo = np.array([-t] * 4 + [-P] + [-mm] * 3)
        hi = np.array([t] * 4 + [push] + [mm] * 3)
        return G, lo, hi
    raise ConfigError(f"qp: the grip wrench has 3 (planar) or 6 components, not {m}")


#: ProxQP's absolute tolerance on each constraint and the optimality conditions (both engines).
EPS_ABS = 1e-10
#: ProxQP's tolerance of its primal-infeasibility test (both engines). Its default, 1e-4, is absolute, and on
#: our small rows (forces of millinewtons, rate rows of norm dt = 1e-3) it declared feasible QPs infeasible:
#: every spatial walk under grip limits ended ``infeasible`` within its first second while DAQP solved the
#: same QPs (docs/grip-limits.md). An infeasible QP is still found (tests/test_qp.py).
EPS_PRIMAL_INF = 1e-12

_INFEASIBLE = "the QP is infeasible (grip limits, strict axes and joint limits cannot all hold)"
_NONFINITE = "the QP solver gave a non-finite answer"


def proxqp_failure(status: int) -> str:
    """Why ProxQP gave no answer, from its status (``QPSolverOutput``; -1: a non-finite answer): the
    reason of an ``infeasible`` run, on either engine."""
    if status == -1:
        return _NONFINITE
    import proxsuite

    out = proxsuite.proxqp.QPSolverOutput(status)
    if out == proxsuite.proxqp.PROXQP_PRIMAL_INFEASIBLE:
        return _INFEASIBLE
    return f"the QP solver (ProxQP) stopped: {out.name}"


@dataclass(frozen=True)
class QPProblem:
    """``min 1/2 a^T P a + q^T a`` s.t. ``A_eq a = b_eq``, ``lo <= A a <= hi``: one control step's QP."""

    P: np.ndarray
    q: np.ndarray
    A_eq: np.ndarray
    b_eq: np.ndarray
    A: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def feasible(self, a: np.ndarray) -> bool:
        """Whether ``a`` meets every constraint: the inequalities exactly, the equalities to 1e-12 of their scale.

        The law keeps the nominal acceleration when it is feasible: it is then the QP's unique minimiser
        (the objective is centred on it), with no solver's tolerance (the compiled engine has the same rule).
        """
        if self.A.shape[0]:
            g = self.A @ a
            if not (np.all(self.lo <= g) and np.all(g <= self.hi)):
                return False
        if self.A_eq.shape[0]:
            scale = np.abs(self.b_eq) + np.abs(self.A_eq) @ np.abs(a)
            return bool(np.all(np.abs(self.A_eq @ a - self.b_eq) <= 1e-12 * scale))
        return True

    def violation(self, a: np.ndarray) -> float:
        """The largest violation of a constraint at ``a`` (0 when every one holds)."""
        worst = 0.0
        if self.A_eq.shape[0]:
            worst = float(np.max(np.abs(self.A_eq @ a - self.b_eq)))
        if self.A.shape[0]:
            g = self.A @ a
            worst = max(worst, float(np.max(np.maximum(self.lo - g, 0.0))), float(np.max(np.maximum(g - self.hi, 0.0))))
        return worst

    def solve(self, solver: str = "proxqp") -> tuple[np.ndarray | None, str]:
        """``(a, "")``, or ``(None, why)`` when the QP is infeasible or the solver fails.

        A row whose lower bound lies above its upper one (a static load beyond a limit) is infeasible as posed: no
        solver is called (ProxQP only stops at its iteration limit there); the compiled engine has the same rule.
        """
        if self.A.shape[0] and np.any(self.lo > self.hi):
            return None, _INFEASIBLE
        if solver == "daqp":
            return self._daqp()
        if solver == "proxqp":
            return self._proxqp()
        raise ConfigError(f"qp.solver: expected one of {', '.join(SOLVERS)}, got {solver!r}")

    def _daqp(self):
        import daqp

        # DAQP's rows: the equalities (sense 5) then the inequalities; infinite bounds are its "no bound"
        A = np.vstack([self.A_eq, self.A])
        hi = np.concatenate([self.b_eq, self.hi])
        lo = np.concatenate([self.b_eq, self.lo])
        keep = np.concatenate([np.ones(self.A_eq.shape[0], dtype=bool), np.isfinite(self.lo) | np.isfinite(self.hi)])
        A, lo, hi = np.ascontiguousarray(A[keep]), lo[keep], hi[keep]
        big = 1e30
        sense = np.zeros(A.shape[0], dtype=np.intc)
        sense[: self.A_eq.shape[0]] = 5
        x, _, flag, _ = daqp.solve(np.ascontiguousarray(self.P), self.q.copy(), A, np.minimum(hi, big),
                                   np.maximum(lo, -big), sense)
        if flag == 1:
            return np.asarray(x, dtype=float), ""
        if flag == -1:
            return None, _INFEASIBLE
        return None, f"the QP solver (DAQP) stopped with exit flag {flag}"

    def _proxqp(self):
        import proxsuite

        n = self.P.shape[0]
        rows = np.isfinite(self.lo) | np.isfinite(self.hi)
        A, lo, hi = self.A[rows], self.lo[rows], self.hi[rows]
        A_eq, b_eq = self.A_eq, self.b_eq
        big = 1e20
        qp = proxsuite.proxqp.dense.QP(n, self.A_eq.shape[0], A.shape[0])
        qp.settings.eps_abs = EPS_ABS
        qp.settings.eps_rel = 0.0
        qp.settings.eps_primal_inf = EPS_PRIMAL_INF
        qp.init(self.P, self.q, A_eq if A_eq.shape[0] else None,
                b_eq if A_eq.shape[0] else None, A if A.shape[0] else None,
                np.maximum(lo, -big) if A.shape[0] else None, np.minimum(hi, big) if A.shape[0] else None)
        qp.solve()
        status = qp.results.info.status
        if status == proxsuite.proxqp.PROXQP_SOLVED:
            return np.array(qp.results.x, dtype=float), ""
        return None, proxqp_failure(status.value)


@dataclass(frozen=True)
class GripQP(TipLaw):
    """The reaction-bounded law (module docstring): the nominal law's acceleration, within the grip's limits.

    Parameters
    ----------
    K, feedforward
        The tip gain and feed-forward of the nominal law.
    hold_axis : bool
        Hold the run's reactionless axis strictly (equalities; the nominal law
        is then eq. 13). Default False: no axis is held, the limits alone bound
        the grip (the axis still gives u, v, w).
    margin : float
        Fraction of each holding limit the law allows (default 0.9, our
        choice: room for the spring's overshoot and transients).
    mu : float
        Weight of ``|a - a_nom|^2`` beside the tip's acceleration error (default 1e-3).
    horizon : float
        The joints' position limits as a velocity damper: a joint may move at
        most (its distance to the point ``joint_clearance`` inside the limit) /
        ``horizon`` [s] (default 0.2 s).
    rate_fraction : float
        The joints' rates are held within this fraction of the run's
        ``max_joint_rate`` (default 0.5), which ends a run as diverged.
    joint_clearance : float
        The damper aims this far [rad] inside each position limit (default 1e-3, our choice;
        :meth:`damped_limits`). Aimed at the limit itself, a joint approaches it geometrically and
        the integrator's error, however small, eventually carries it over (a spatial walk measured
        6.6e-12 rad over its limit after 8 s pressed against it, which ends the run). A joint
        that starts inside the clearance may stay there or move away; it is not driven out (nor is a
        joint past its limit pulled back, where the run's ``check_joint_limits`` is off).
    solver : {"proxqp", "daqp"}
        ProxSuite's ProxQP (default: the compiled engine runs it too, from the same library's C++
        headers) or DAQP (an exact active-set method; the reference loop only).
    """

    hold_axis: bool = False
    margin: float = 0.9
    mu: float = 1e-3
    horizon: float = 0.2
    rate_fraction: float = 0.5
    joint_clearance: float = 1e-3
    solver: str = "proxqp"
    name: str = "qp"
    reactionless: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "reactionless", self.hold_axis is True)  # the servo's and the records' flag
        if not isinstance(self.hold_axis, bool):
            raise ConfigError(f"control.hold_axis: expected true or false, got {self.hold_axis!r}")
        for key, lo, hi in (("margin", 0.0, 1.0), ("rate_fraction", 0.0, 1.0)):
            val = getattr(self, key)
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not (lo < val <= hi):
                raise ConfigError(f"control.{key}: expected a number in ({lo:g}, {hi:g}], got {val!r}")
        for key in ("mu", "horizon"):
            val = getattr(self, key)
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not (np.isfinite(val) and val > 0):
                raise ConfigError(f"control.{key}: expected a number > 0, got {val!r}")
        val = self.joint_clearance
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not (np.isfinite(val) and val >= 0):
            raise ConfigError(f"control.joint_clearance: expected a number of radians >= 0, got {val!r}")
        if self.solver not in SOLVERS:
            raise ConfigError(f"control.solver: expected one of {', '.join(SOLVERS)}, got {self.solver!r}")

    def damped_limits(self, joint_limits: np.ndarray | None) -> np.ndarray | None:
        """The positions (n, 2) the velocity damper aims at: each limit moved ``joint_clearance`` inwards (both
        engines take them from here); a range narrower than twice the clearance aims at its middle."""
        from .model.tree import limits_inside

        return None if joint_limits is None else limits_inside(joint_limits, self.joint_clearance)

    @property
    def compiled(self) -> bool:
        """Whether the compiled engine runs this law (its solver is ProxQP)."""
        return self.solver == "proxqp"

    @property
    def nominal(self) -> TipLaw:
        """The law whose acceleration the QP keeps where no limit is active."""
        cls = TaskPriorityRNS if self.hold_axis else NoReactionless
        return cls(K=self.K, feedforward=self.feedforward)

    def problem(self, inp: ControlInput, out_nom: ControlOutput, a_nom: np.ndarray) -> QPProblem:
        """This step's QP (module docstring)."""
        ctx = inp.grip
        terms = inp.terms
        n = terms.H_sm.shape[1]
        J = terms.J_m
        P = 2.0 * (J.T @ J + self.mu * np.eye(n))
        q = -P @ a_nom
        if self.hold_axis and inp.S.shape[0]:
            Hhat = out_nom.Hhat_sm
            A_eq = Hhat
            b_eq = -(inp.S @ swing_bias(inp) + ctx.servo.km * (Hhat @ inp.phid))
        else:
            A_eq, b_eq = np.zeros((0, n)), np.zeros(0)
        to_surface = np.asarray(ctx.to_surface, dtype=float)
        G, g_lo, g_hi = grip_bounds(ctx.limits, to_surface.shape[0], self.margin / ctx.spring_gain,
                                    spring=ctx.spring is not None)
        C = G @ to_surface
        rows = [C @ terms.H_sm]
        base = C @ terms.c_s
        if ctx.spring is not None and inp.weight is not None:
            # under gravity on the spring: the static load C g_s reaches the spring through the filter's step
            # response (between 0 and spring_step times the load); what the swing adds beyond it is bounded on both
            # sides with the gain, within the room the load leaves below each limit (module docstring); the
            # compiled engine computes the same
            static = C @ inp.weight
            k = ctx.spring_gain
            peak = ctx.spring_step * static  # a new grip's spring overshoots the load it takes at once
            half = np.minimum(g_hi * k - np.maximum(0.0, peak), np.minimum(0.0, peak) - g_lo * k) / k
            lo, hi = [static - half - base], [static + half - base]
        else:
            lo, hi = [g_lo - base], [g_hi - base]
        dt = ctx.dt
        r = self.rate_fraction * ctx.max_rate
        rate_lo, rate_hi = np.full(n, -r), np.full(n, r)
        if ctx.joint_limits is not None:
            jl = self.damped_limits(ctx.joint_limits)
            with np.errstate(invalid="ignore"):
                # a joint already past its aim (it started there) may stay, is not driven back: a start at
                # rest on a limit would otherwise need an acceleration that no grip limit allows
                rate_lo = np.maximum(rate_lo, np.minimum(0.0, (jl[:, 0] - ctx.phi) / self.horizon))
                rate_hi = np.minimum(rate_hi, np.maximum(0.0, (jl[:, 1] - ctx.phi) / self.horizon))
        rows.append(dt * np.eye(n))
        lo.append(rate_lo - inp.phid)
        hi.append(rate_hi - inp.phid)
        return QPProblem(P=P, q=q, A_eq=A_eq, b_eq=b_eq, A=np.vstack(rows), lo=np.concatenate(lo),
                         hi=np.concatenate(hi))

    def __call__(self, inp: ControlInput) -> ControlOutput:
        ctx = inp.grip
        if ctx is None:
            raise ConfigError("controller qp: this loop gives no grip context (the general core's loops do)")
        nominal = self.nominal
        out_nom = nominal(inp)
        a_nom = ctx.servo.acceleration(inp, out_nom, reactionless=nominal.reactionless)
        if not np.all(np.isfinite(a_nom)):  # the nominal law failed (a singularity): the run ends diverged, as its own
            return dataclasses.replace(out_nom, phidd=a_nom)
        problem = self.problem(inp, out_nom, a_nom)
        a, why = (a_nom, "") if problem.feasible(a_nom) else problem.solve(self.solver)
        info = {"nominal": a_nom}
        if a is None or not np.all(np.isfinite(a)):
            return ControlOutput(phid_d=out_nom.phid_d, Hhat_sm=out_nom.Hhat_sm, R_rns=out_nom.R_rns,
                                 Hhat_pinv=out_nom.Hhat_pinv, u=out_nom.u, v_m=out_nom.v_m, w=out_nom.w, info=info,
                                 failure=why or _NONFINITE)
        # the rate it commands: the joints' rate one step ahead (what its rate rows bound, and the run's rate check reads)
        return ControlOutput(phid_d=inp.phid + ctx.dt * a, Hhat_sm=out_nom.Hhat_sm, R_rns=out_nom.R_rns,
                             Hhat_pinv=out_nom.Hhat_pinv, u=out_nom.u, v_m=out_nom.v_m, w=out_nom.w, info=info,
                             phidd=a)
