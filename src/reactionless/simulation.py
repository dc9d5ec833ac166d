"""Time integration of one swing phase: controller, servo, plant, RK4, outcome checks.

The loop, at every sample ``t_k = t0 + k dt``:

1. the dynamics at the current state (:func:`reactionless.dynamics.compute_terms`);
2. the desired tip pose ``x_d(t_k)`` from the swing trajectory;
3. the controller's desired joint rates (eq. 13 or another law);
4. the servo's torque (eq. 2), held constant over the step (zero-order hold);
5. the sample is logged (state, torque, reactions, tip, u, v, w);
6. outcome checks: a non-finite state, a joint rate (measured or commanded)
   beyond the limit, ``w`` below a floor, a joint limit, ends the phase as
   *diverged* with its reason; nothing non-finite is ever logged;
7. one fixed-step classical Runge-Kutta (RK4) step of the plant.

Two plants, by grip model: a rigidly held gripper (state ``phi, phid``,
Pinocchio's ABA on the fixed-root model) or the spring-damper of eq. 24
(state ``x_s, phi, xd_s, phid``, ABA with the spring's wrench on the root).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import dynamics as dyn
from ._threads import single_threaded
from .checks import check_gravity, is_number
from .control import ComputedTorqueServo, ControlInput, Controller, selection_matrix, surface_rotation, tip_error
from .dynamics import NX, ChainModel
from .errors import ConfigError, SimulationError
from .reaction import GripLimits, RigidGrip, SpringDamperGrip
from .records import Outcome, PhaseResult, TimeSeries

__all__ = ["Outcome", "SimSettings", "Reach", "TimeSeries", "PhaseResult", "simulate_phase", "rk4_step", "rk4_gain", "rk4_longest_step", "floor_digits", "first_order_system", "failure_verdict", "rate_verdict",
           "posture_verdict", "nonfinite_verdict", "check_phase_times"]


@dataclass(frozen=True)
class SimSettings:
    """Integrator and outcome-check settings.

    Parameters
    ----------
    dt : float
        Fixed RK4 step and control period [s] (default 1 ms).
    max_joint_rate : float
        A measured or commanded joint rate above this [rad/s] ends the run as
        diverged (default 2 pi rad/s: one turn a second, ~100 times the
        rates of a normal swing).
    min_w : float
        A ``w`` below this ends the run as diverged (default 0: no floor).
    check_joint_limits : bool
        End the run when a joint leaves the robot's limits (if it has any).
    grip_limits : GripLimits
        The supporting grip's holding limits; exceeding one ends the run as
        detached (default: none).
    gravity : (3,) tuple
        Gravity [m/s^2], world frame (default zero, the paper's; a name of
        :data:`reactionless.checks.GRAVITY` is accepted). It acts on the real
        masses only: the virtual gripping inertia has no weight
        (:func:`reactionless.model.rooted.gravity_twin`). The general core's
        two loops have it; the planar chain's own loop refuses it.
    """

    dt: float = 1e-3
    max_joint_rate: float = 2.0 * math.pi
    min_w: float = 0.0
    check_joint_limits: bool = True
    grip_limits: GripLimits = GripLimits()
    gravity: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not (is_number(self.dt) and math.isfinite(self.dt) and 0 < self.dt <= 0.1):
            raise ConfigError(f"simulation.dt: expected a step in (0, 0.1] s, got {self.dt!r}")
        if not (is_number(self.max_joint_rate) and self.max_joint_rate > 0):
            raise ConfigError(f"simulation.max_joint_rate: expected a number > 0, got {self.max_joint_rate!r}")
        if not (is_number(self.min_w) and math.isfinite(self.min_w) and self.min_w >= 0):
            raise ConfigError(f"simulation.min_w: expected a number >= 0, got {self.min_w!r}")
        object.__setattr__(self, "gravity", check_gravity(self.gravity, "simulation.gravity"))


@dataclass(frozen=True)
class Reach:
    """The phase ends, completed and ``reached``, once the tip is at ``target``.

    From time ``t_from`` on, when ``|x_h - target|`` (position) is at most
    ``pos_tol`` [m] and the posture error at most ``ang_tol`` [rad].
    """

    target: np.ndarray
    pos_tol: float
    ang_tol: float
    t_from: float

    def __call__(self, t: float, x_h: np.ndarray) -> bool:
        if t < self.t_from - 1e-12:
            return False
        e = tip_error(self.target, x_h)
        return bool(np.hypot(e[0], e[1]) <= self.pos_tol and abs(e[2]) <= self.ang_tol)


def rk4_step(f: Callable[[np.ndarray], np.ndarray], y: np.ndarray, dt: float) -> np.ndarray:
    """One classical fourth-order Runge-Kutta step of ``y' = f(y)``."""
    k1 = f(y)
    k2 = f(y + 0.5 * dt * k1)
    k3 = f(y + 0.5 * dt * k2)
    k4 = f(y + dt * k3)
    return y + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_gain(z) -> np.ndarray:
    """``|R(z)|``, classical RK4's amplification of the mode ``y' = lambda y`` over a step ``h`` (``z = lambda h``)."""
    z = np.asarray(z)
    return np.abs(1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z / 24.0))))


def first_order_system(stiffness: np.ndarray, damping: np.ndarray) -> np.ndarray:
    """``[[0, I], [-K, -C]]`` (2n, 2n): ``xdd = -K x - C xd`` as a first-order system, whose eigenvalues are its
    modes [1/s]."""
    n = stiffness.shape[0]
    Z = np.zeros((2 * n, 2 * n))
    Z[:n, n:] = np.eye(n)
    Z[n:, :n], Z[n:, n:] = -stiffness, -damping
    return Z


#: RK4's region holds the left half-disc of this radius: its boundary comes nearest the origin at 2.616, at an
#: angle of 0.68 pi (2.785 on the negative real axis, 2.83 on the imaginary one)
RK4_DISC = 2.6


def floor_digits(x: float, digits: int = 3) -> float:
    """``x > 0`` rounded down to ``digits`` significant digits (a limit that, printed, still holds)."""
    if not (math.isfinite(x) and x > 0.0):
        raise ValueError(f"floor_digits: expected a finite number > 0, got {x!r}")
    unit = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    return math.floor(x / unit) * unit


def rk4_longest_step(modes, h: float, bound: float | None = None) -> float | None:
    """None if RK4 at step ``h`` is stable on every one of ``modes`` (eigenvalues [1/s] with real parts <= 0,
    a damped linear system's), else the longest step that is, by bisection.

    ``bound`` (an upper bound on ``|lambda|``, e.g. a norm of the system's matrix) settles the question without
    the modes when ``bound h`` is inside RK4's half-disc; ``modes`` may then be a callable giving them.
    Modes with ``|lambda h| < 1e-6`` pass: a system's zero modes come out of an eigensolver as round-off.
    """
    if bound is not None and bound * h <= RK4_DISC:
        return None
    lam = np.asarray(modes() if callable(modes) else modes)

    def stable(step: float) -> bool:
        z = lam * step
        return bool(np.all((rk4_gain(z) <= 1.0 + 1e-9) | (np.abs(z) < 1e-6)))

    if stable(h):
        return None
    lo, hi = 0.0, h  # RK4's region meets each ray from the origin into the left half-plane once
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


class _RigidPlant:
    """Joints only; the supporting gripper held at ``root_pose``."""

    def __init__(self, chain: ChainModel, root_pose: np.ndarray):
        self.fixed = dyn.fix_root(chain, root_pose)
        self.fdata = self.fixed.create_data()
        self.root_pose = np.array(root_pose, dtype=float)
        self.n = chain.n

    def state(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.concatenate([q[NX:], v[NX:]])

    def full(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = self.n
        return np.concatenate([self.root_pose, y[:n]]), np.concatenate([np.zeros(NX), y[n:]])

    def spring_force(self, q, v) -> None:
        return None

    def accel(self, q, v, tau, F_s) -> np.ndarray:
        return dyn.forward_dynamics_fixed(self.fixed, self.fdata, q[NX:], v[NX:], tau)

    def derivative(self, tau: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        n, fixed, fdata = self.n, self.fixed, self.fdata

        def f(y: np.ndarray) -> np.ndarray:
            return np.concatenate([y[n:], dyn.forward_dynamics_fixed(fixed, fdata, y[:n], y[n:], tau)])

        return f


class _SpringPlant:
    """The whole chain, the supporting gripper on the spring-damper of eq. 24."""

    def __init__(self, chain: ChainModel, grip: SpringDamperGrip, anchor: np.ndarray):
        self.chain = chain
        self.data = chain.create_data()
        self.grip = grip
        self.anchor = np.array(anchor, dtype=float)
        self.nv = chain.nv
        self.fext = dyn.external_forces(chain)

    def state(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.concatenate([q, v])

    def full(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return y[: self.nv], y[self.nv:]

    def spring_force(self, q, v) -> np.ndarray:
        return self.grip.force(q[:NX], v[:NX], self.anchor)

    def accel(self, q, v, tau, F_s) -> np.ndarray:
        return dyn.forward_dynamics(self.chain, self.data, q, v, tau, F_s, fext=self.fext)[NX:]

    def derivative(self, tau: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        nv, chain, data, grip, anchor, fext = self.nv, self.chain, self.data, self.grip, self.anchor, self.fext

        def f(y: np.ndarray) -> np.ndarray:
            q, v = y[:nv], y[nv:]
            F_s = grip.force(q[:NX], v[:NX], anchor)
            return np.concatenate([v, dyn.forward_dynamics(chain, data, q, v, tau, F_s, fext=fext)])

        return f


def nonfinite_verdict(t: float, w: float | None = None) -> tuple[Outcome, str]:
    """``(DIVERGED, reason)`` for a state (``w`` None) or a control (its ``w``) that stopped being finite at ``t``."""
    if w is None:
        return Outcome.DIVERGED, f"non-finite state at t = {t:.3f} s"
    return Outcome.DIVERGED, f"non-finite control at t = {t:.3f} s (w = {w:.3g})"


def failure_verdict(t: float, why: str) -> tuple[Outcome, str]:
    """``(INFEASIBLE, reason)`` for a law that could give no command at ``t`` (``why``: its ``ControlOutput.failure``)."""
    return Outcome.INFEASIBLE, f"{why} at t = {t:.3f} s"


def rate_verdict(t: float, phid: np.ndarray, phid_d: np.ndarray, w: float,
                 settings: SimSettings) -> tuple[Outcome, str] | None:
    """``(DIVERGED, reason)`` if a measured or commanded joint rate is beyond ``settings.max_joint_rate``."""
    rate = float(np.max(np.abs(phid)))
    cmd = float(np.max(np.abs(phid_d)))
    if rate > settings.max_joint_rate:
        return Outcome.DIVERGED, (
            f"joint rate {rate:.3g} rad/s beyond the limit {settings.max_joint_rate:.3g} at t = {t:.3f} s (w = {w:.3g})")
    if cmd > settings.max_joint_rate:
        return Outcome.DIVERGED, (
            f"commanded joint rate {cmd:.3g} rad/s beyond the limit {settings.max_joint_rate:.3g} "
            f"at t = {t:.3f} s (w = {w:.3g})")
    return None


def posture_verdict(t: float, w: float, phi: np.ndarray, limits: np.ndarray | None,
                    settings: SimSettings) -> tuple[Outcome, str] | None:
    """``(DIVERGED, reason)`` if ``w`` is below ``settings.min_w`` or a joint is outside ``limits`` (n, 2)."""
    if w < settings.min_w:
        return Outcome.DIVERGED, f"w = {w:.3g} below the floor {settings.min_w:.3g} at t = {t:.3f} s"
    if limits is not None:
        bad = np.flatnonzero((phi < limits[:, 0]) | (phi > limits[:, 1]))
        if bad.size:
            j = int(bad[0])
            return Outcome.DIVERGED, f"joint {j + 1} at {math.degrees(phi[j]):.1f} deg outside its limits at t = {t:.3f} s"
    return None


def check_phase_times(duration, t0) -> None:
    """A phase's ``duration`` (finite, >= 0) and start time ``t0`` (finite), or a :class:`SimulationError` naming it.

    The one check of both loops (this one and :mod:`reactionless.sim.phase`).
    """
    if not (is_number(duration) and math.isfinite(duration) and duration >= 0):
        raise SimulationError(f"duration: expected a finite time >= 0 s, got {duration!r}")
    if not (is_number(t0) and math.isfinite(t0)):
        raise SimulationError(f"t0: expected a finite time [s], got {t0!r}")


def simulate_phase(
    chain: ChainModel,
    *,
    q0: np.ndarray,
    v0: np.ndarray,
    trajectory,
    controller: Controller,
    servo: ComputedTorqueServo,
    grip: RigidGrip | SpringDamperGrip,
    axis,
    tangent_angle: float,
    duration: float,
    settings: SimSettings = SimSettings(),
    t0: float = 0.0,
    anchor: np.ndarray | None = None,
    stop: Callable[[float, np.ndarray], bool] | None = None,
    reach: Reach | None = None,
    step_index: int = 0,
) -> PhaseResult:
    """Simulate one swing of the idling arm on the planar chain (the planar robots' own loop).

    The planar scenarios run on the general core (:mod:`reactionless.sim.planar`,
    :func:`reactionless.sim.planar.simulate_planar`, on either engine); this loop
    is its independent reference: the planar chain's own dynamics
    (:mod:`reactionless.dynamics`, checked against MuJoCo), in its own coordinates.

    Parameters
    ----------
    chain : ChainModel
        The robot rooted at the supporting gripper.
    q0, v0 : (3 + n,)
        Initial state (with a rigid grip the root pose is held at ``q0[:3]``
        and ``v0[:3]`` must be zero).
    trajectory
        Object with ``desired(t) -> (3,)`` and ``desired_velocity(t) -> (3,)``
        (e.g. :class:`reactionless.trajectory.SwingTrajectory`).
    controller : Controller
    servo : ComputedTorqueServo
    grip : RigidGrip or SpringDamperGrip
    axis
        Reactionless direction(s), see :func:`reactionless.control.axis_rows`.
    tangent_angle : float
        Angle of the gripped surface's tangent [rad] (fixes the surface frame).
    duration : float
        Longest simulated time of the phase [s].
    anchor : (3,), optional
        Grip point pose for the spring (default ``q0[:3]``).
    stop : callable, optional
        ``stop(t, x_h) -> bool``, checked at every sample; True ends the
        phase as completed with ``reached=True``.
    reach : Reach, optional
        The same, declared (the general core's engines take it too).

    Returns
    -------
    PhaseResult
    """
    with single_threaded():
        q0 = np.array(q0, dtype=float)
        v0 = np.array(v0, dtype=float)
        if q0.shape != (chain.nv,) or v0.shape != (chain.nv,):
            raise SimulationError(f"initial state: expected q0 and v0 of size {chain.nv}")
        if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(v0))):
            raise SimulationError("initial state: not finite")
        check_phase_times(duration, t0)
        if isinstance(grip, RigidGrip) and np.any(v0[:NX] != 0.0):
            raise SimulationError("initial state: a rigidly held gripper cannot move (v0[:3] must be 0)")
        if any(settings.gravity):
            raise ConfigError("simulation.gravity: the planar chain's own loop has no gravity; the general core's "
                              "(reactionless.sim.simulate, engine 'reference') has")
        if reach is not None:
            if stop is not None:
                raise ConfigError("simulate_phase: give stop or reach, not both")
            stop = reach
        if isinstance(grip, RigidGrip):
            plant = _RigidPlant(chain, q0[:NX])
        else:
            plant = _SpringPlant(chain, grip, q0[:NX] if anchor is None else anchor)
        data = chain.create_data()
        data_eval = chain.create_data()
        dt = settings.dt
        N = int(round(duration / dt))
        S = selection_matrix(axis, tangent_angle)
        T = surface_rotation(tangent_angle)
        limits = chain.joint_limits() if settings.check_joint_limits else None
        log = TimeSeries.empty(N + 1, chain.n)
        support = 0 if chain.root == "a" else 1
        y = plant.state(q0, v0)
        outcome, reason, reached = Outcome.COMPLETED, "", False
        k_logged = 0
        glim = settings.grip_limits
        min_margin = 1.0
        for k in range(N + 1):
            t = t0 + k * dt
            q, v = plant.full(y)
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
                outcome, reason = nonfinite_verdict(t)
                break
            terms = dyn.compute_terms(chain, data, q, v)
            x_d = np.asarray(trajectory.desired(t), dtype=float)
            xd_d = np.asarray(trajectory.desired_velocity(t), dtype=float)

            def evaluate(dphi, q=q):
                q_eval = q.copy()
                q_eval[NX:] += dphi
                return dyn.coupling_and_jacobian(chain, data_eval, q_eval)

            inp = ControlInput(terms=terms, S=S, x_d=x_d, xd_d=xd_d, phid=v[NX:], t=t, evaluate=evaluate)
            out = controller(inp)
            if out.failure:
                outcome, reason = failure_verdict(t, out.failure)
                break
            F_s = plant.spring_force(q, v)
            phidd_c = servo.acceleration(inp, out, reactionless=controller.reactionless)
            tau = servo.torque(terms, phidd_c, F_s)
            if not (np.all(np.isfinite(tau)) and np.all(np.isfinite(out.phid_d))):
                outcome, reason = nonfinite_verdict(t, out.w)
                break
            phidd = plant.accel(q, v, tau, F_s)
            F_rigid = terms.H_sm @ phidd + terms.c_s
            # log the sample
            log.t[k] = t
            log.q[k], log.v[k], log.tau[k], log.phid_d[k] = q, v, tau, out.phid_d
            log.reaction_rigid[k] = T @ F_rigid
            if F_s is not None:
                log.reaction_spring[k] = T @ F_s
            log.reaction_axis[k] = np.linalg.norm(S @ F_rigid) if S.shape[0] else 0.0
            log.x_h[k], log.x_d[k], log.p_base[k] = terms.x_h, x_d, terms.p_base
            log.u[k], log.v_m[k], log.w[k] = out.u, out.v_m, out.w
            log.support[k], log.step[k] = support, step_index
            k_logged = k + 1
            # outcome checks
            verdict = rate_verdict(t, v[NX:], out.phid_d, out.w, settings)
            if verdict:
                outcome, reason = verdict
                break
            if glim.limited:
                F_grip = log.reaction_spring[k] if F_s is not None else log.reaction_rigid[k]
                min_margin = min(min_margin, glim.margin(F_grip))
                why = glim.exceeded(F_grip)
                if why:
                    outcome, reason = Outcome.DETACHED, f"{why} at t = {t:.3f} s"
                    break
            verdict = posture_verdict(t, out.w, q[NX:], limits, settings)
            if verdict:
                outcome, reason = verdict
                break
            if stop is not None and stop(t, terms.x_h):
                reached = True
                break
            if k == N:
                break
            y = rk4_step(plant.derivative(tau), y, dt)
        series = log.truncated(k_logged)
        if k_logged:
            q_end, v_end = series.q[-1].copy(), series.v[-1].copy()
            t_end = float(series.t[-1])
        else:
            q_end, v_end, t_end = q0, v0, t0
        return PhaseResult(outcome=outcome, reason=reason, series=series, q=q_end, v=v_end, t_end=t_end, reached=reached,
                           info={"min_grip_margin": min_margin if glim.limited else None})
