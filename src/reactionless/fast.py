"""The compiled engine (``reactionless._engine``, C++17 on Pinocchio's C++ API).

:func:`simulate_phase_fast` runs the same phase as
:func:`reactionless.simulation.simulate_phase` (the reference engine, which
stays the readable specification and the test oracle) with the whole step
loop compiled: controller, servo, dynamics, RK4 and outcome checks. It takes
the built-in laws (:mod:`reactionless.laws`) and a
:class:`reactionless.trajectory.SwingTrajectory`; anything else runs on the
reference engine (:func:`supports`).
"""

from __future__ import annotations

import numpy as np

from . import laws
from .records import Outcome, PhaseResult, TimeSeries
from .errors import ConfigError

__all__ = ["available", "supports", "simulate_phase_fast", "floor_us"]

try:  # the extension is built by `pip install`; a source checkout may lack it
    from . import _engine
except ImportError as exc:  # pragma: no cover - exercised only without a build
    _engine = None
    _IMPORT_ERROR = str(exc)
else:
    _IMPORT_ERROR = ""


def available() -> bool:
    """Whether the compiled engine is importable."""
    return _engine is not None


def supports(controller, trajectory, stop) -> bool:
    """True if the compiled engine can run this phase (built-in law, swing ellipse, no Python ``stop``)."""
    from .trajectory import SwingTrajectory

    return (available() and laws.planar_code(controller) is not None and type(trajectory) is SwingTrajectory
            and stop is None)


def require() -> None:
    """Raise a clear error if the compiled engine is missing."""
    if not available():
        raise ConfigError(
            "engine 'fast': the compiled engine is not built (" + _IMPORT_ERROR + "); reinstall the package "
            "with `pip install .` or use --engine reference")


def _base_spec(chain, q0, v0):
    """A spec holding the robot (bodies walked from the root, grip inertia) and the state."""
    sp = _engine.PhaseSpec()
    sp.bodies = [(b.mass, b.inertia, b.length, b.com_from_proximal) for b in chain.bodies]
    sp.grip_mass, sp.grip_inertia, sp.gripping = chain.robot.grip_mass, chain.robot.grip_inertia, chain.gripping
    sp.base_index = chain.base_index
    sp.q0, sp.v0 = np.asarray(q0, dtype=float), np.asarray(v0, dtype=float)
    return sp


def _spec(chain, *, q0, v0, trajectory, controller, servo, grip, S, T, duration, settings, t0, anchor, reach,
          step_index):
    from .reaction import RigidGrip

    sp = _base_spec(chain, q0, v0)
    sp.rigid = isinstance(grip, RigidGrip)
    if not sp.rigid:
        sp.kp, sp.kc = np.asarray(grip.kp, dtype=float), np.asarray(grip.kc, dtype=float)
        sp.anchor = np.asarray(q0[:3] if anchor is None else anchor, dtype=float)
    e = trajectory.ellipse
    sp.a, sp.b, sp.psi, sp.rx, sp.ry, sp.theta1, sp.theta2 = e.a, e.b, e.psi, e.rx, e.ry, e.theta1, e.theta2
    sp.gamma0, sp.gamma_f = trajectory.gamma0, trajectory.gamma_f
    sp.traj_duration, sp.traj_t0 = trajectory.duration, trajectory.t0
    sp.controller = laws.planar_code(controller)
    sp.reactionless = bool(controller.reactionless)
    sp.K = np.asarray(controller.K, dtype=float)
    sp.feedforward = bool(controller.feedforward)
    for name in ("sigma0", "lambda_max", "k_w", "h", "max_rate"):
        if hasattr(controller, name):
            setattr(sp, name, float(getattr(controller, name)))
    sp.kv, sp.km, sp.project = float(servo.kv), float(servo.km), bool(servo.project)
    sp.S = np.ascontiguousarray(S, dtype=float).reshape(-1, 3)
    sp.T = np.asarray(T, dtype=float)
    sp.dt = float(settings.dt)
    sp.N = int(round(duration / settings.dt))
    sp.t0 = float(t0)
    sp.max_joint_rate, sp.min_w = float(settings.max_joint_rate), float(settings.min_w)
    limits = chain.joint_limits() if settings.check_joint_limits else None
    sp.limits = np.zeros((0, 2)) if limits is None else np.asarray(limits, dtype=float)
    gl = settings.grip_limits
    sp.grip_limits = np.array([gl.tangential, gl.pull_out, gl.moment], dtype=float)
    if reach is not None:
        sp.reach = True
        sp.reach_target = np.asarray(reach.target, dtype=float)
        sp.reach_pos_tol, sp.reach_ang_tol, sp.reach_t_from = reach.pos_tol, reach.ang_tol, reach.t_from
    sp.step_index = int(step_index)
    sp.root_flag = 0 if chain.root == "a" else 1
    return sp


def simulate_phase_fast(chain, **kw):
    """Run one phase on the compiled engine; same arguments and result as the reference."""
    require()
    q0, v0 = kw["q0"], kw["v0"]
    out = _engine.simulate_phase(_spec(chain, **kw))
    N = out.samples
    series = TimeSeries(
        t=out.t[:, 0].copy(), q=out.q, v=out.v, tau=out.tau, phid_d=out.phid_d, reaction_rigid=out.reaction_rigid,
        reaction_spring=out.reaction_spring, reaction_axis=out.reaction_axis[:, 0].copy(), x_h=out.x_h,
        x_d=out.x_d, p_base=out.p_base, u=out.u[:, 0].copy(), v_m=out.v_m[:, 0].copy(), w=out.w[:, 0].copy(),
        support=np.full(N, 0 if chain.root == "a" else 1, dtype=int), step=np.full(N, kw["step_index"], dtype=int),
    )
    outcome = {0: Outcome.COMPLETED, 1: Outcome.DIVERGED, 3: Outcome.DETACHED}[out.outcome]
    if N:
        q_end, v_end, t_end = series.q[-1].copy(), series.v[-1].copy(), float(series.t[-1])
    else:
        q_end, v_end, t_end = np.array(q0, dtype=float), np.array(v0, dtype=float), float(kw["t0"])
    limited = kw["settings"].grip_limits.limited
    return PhaseResult(outcome=outcome, reason=out.reason, series=series, q=q_end, v=v_end, t_end=t_end,
                       reached=out.reached, info={"min_grip_margin": out.min_margin if limited else None})


def floor_us(chain, q0, v0, steps: int = 20000) -> float:
    """Microseconds per step of Pinocchio's own C++ calls that one spring-plant step needs.

    CRBA, the nonlinear effects, the joint Jacobians and the tip frame once,
    and ABA with the grip wrench four times (RK4): the floor under any engine
    on this model.
    """
    require()
    sp = _base_spec(chain, q0, v0)
    sp.rigid = False
    return float(_engine.floor_us(sp, int(steps)))
