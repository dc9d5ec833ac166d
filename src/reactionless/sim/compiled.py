"""The compiled engine for the general core: :class:`~reactionless.sim.phase.SpatialPhase` in C++.

:func:`engine_for` hands the C++ engine (``cpp/spatial.cpp``) the Pinocchio
models that :mod:`reactionless.model.rooted` built, as their joints, placements
and inertias (:func:`model_spec`), with the selection ``S``, the swing's
parameters and the law's settings computed here in Python, once. The engine's
stages (terms, the plants' ABA, desired pose, law, servo, RK4 steps) are bound
one by one and tested against their Python counterparts; its ``run`` returns
the samples and a code, and :func:`simulate_compiled` words the outcome with the
Python loop's own checks (:func:`~reactionless.simulation.rate_verdict`,
:func:`~reactionless.simulation.posture_verdict`).

Supported: every built-in law of :mod:`reactionless.laws` (``paper``, ``no-rns``
and the singularity-robust ``dls``, ``sr-tp``, ``w-gradient`` of
:mod:`reactionless.singular`, chosen by the registry's code; a user's own law runs
in Python), a swing of :class:`reactionless.plan.swing.SpatialSwing`, the gripper
held rigidly or on the spring-damper of eq. 24
(:class:`~reactionless.reaction.SpringDamperGrip`), rigid or flexible joints
(:mod:`reactionless.flexible`), grip limits (planar robots), a
reach target (:class:`~reactionless.sim.phase.PoseReach`) and gravity (``SimSettings.gravity``: the weight model
of :func:`~reactionless.model.rooted.gravity_twin`); spatial and planar robots alike.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .. import generated, laws, qp, singular
from ..errors import ConfigError
from ..model import rooted as R
from ..plan.swing import SpatialSwing
from ..qp import GripQP, grip_bounds, proxqp_failure
from ..reaction import RigidGrip, SpringDamperGrip
from ..records import Outcome, SpatialResult, SpatialSeries
from ..simulation import failure_verdict, nonfinite_verdict, posture_verdict, rate_verdict
from .phase import (SpatialPhase, check_spring_step, grip_constants, initial_state, motor_state, root_jacobian,
                    selection, spring_gains, welded_model)

__all__ = ["model_spec", "engine_for", "supports", "simulate_compiled"]

def _engine_module():
    try:
        from .. import _engine
    except ImportError as exc:
        raise ConfigError(f"engine 'fast': the compiled engine is not built ({exc}); reinstall the package with "
                          "`pip install .` or use --engine reference") from None
    return _engine


def model_spec(model: pin.Model, frames: list[int]):
    """The C++ ``ModelSpec`` of a Pinocchio model: every joint and body, and the frames ``frames``
    (:func:`reactionless.generated.model_arrays`, which the code generator takes too)."""
    eng = _engine_module()
    try:
        arrays = generated.model_arrays(model, frames)
    except ValueError as exc:
        raise ConfigError(f"engine 'fast': {exc}") from None
    spec = eng.ModelSpec()
    for name, value in arrays.items():
        setattr(spec, name, value)
    return spec


def supports(phase: SpatialPhase) -> bool:
    """True if the compiled engine runs ``phase``: a law it has (:func:`reactionless.laws.runs_compiled`:
    every built-in law, not a user's own), a :class:`SpatialSwing` (either timing profile), a grip it has (rigid or the spring-damper);
    grip limits (planar robots, as the Python loop) and a :class:`~reactionless.sim.phase.PoseReach` target are
    checked in C++ too, and gravity (the weight model of :func:`~reactionless.model.rooted.gravity_twin`)."""
    return (laws.runs_compiled(phase.controller) and isinstance(phase.trajectory, SpatialSwing)
            and isinstance(phase.grip, (RigidGrip, SpringDamperGrip)))


def engine_for(phase: SpatialPhase, *, generate: bool = True):
    """The C++ ``SpatialEngine`` for ``phase`` (its stages are callable one by one).

    The phase passes the Python loop's own gate first (:func:`~reactionless.sim.phase.initial_state`).
    ``generate``: the engine calls the robot's generated dynamics (:mod:`reactionless.generated`) where they
    can be had (else, and with False, Pinocchio's generic algorithms; ``engine.generated`` tells which).
    """
    eng = _engine_module()
    x_s, xd_s, anchor, phi, phid = initial_state(phase)
    model = phase.model
    n, nx = model.n, model.nx
    data = model.create_data()
    q_root = np.concatenate([x_s, np.zeros(n)])
    spring = isinstance(phase.grip, SpringDamperGrip)
    surface = np.asarray(phase.surface, dtype=float)
    J_root = root_jacobian(model, data, q_root)
    S = selection(model, phase.axis, surface, J_root)
    spec = eng.SpatialSpec()
    spec.model = model_spec(model.model, [model.grip_frames[model.root], model.grip_frames[phase.tip]])
    if spring:  # the whole tree is integrated: no welded model
        spec.spring = True
        kp, kc = spring_gains(phase.grip, nx)
        spec.kp, spec.kc, spec.anchor, spec.xd_s0 = (np.asarray(x, dtype=float) for x in (kp, kc, anchor, xd_s))
    else:
        fixed = welded_model(model, x_s)
        if not (np.array_equal(fixed.order, model.order) and np.array_equal(fixed.sign, model.sign)):
            raise AssertionError("engine_for: the welded tree's joint order differs from the rooted one's")
        spec.fixed = model_spec(fixed.model, [])
    spec.nx, spec.order, spec.sign, spec.planar = nx, [int(k) for k in model.order], model.sign.astype(float), \
        bool(model.planar)
    spec.rows = list(phase.rows)
    spec.S, spec.surface = S.reshape(-1, nx), surface
    spec.x_s, spec.phi0, spec.phid0 = x_s, phi, phid
    sw = phase.trajectory
    e = sw.planar.ellipse
    spec.a, spec.b, spec.psi, spec.rx, spec.ry, spec.theta1, spec.theta2 = e.a, e.b, e.psi, e.rx, e.ry, e.theta1, \
        e.theta2
    spec.traj_t0, spec.traj_duration = sw.planar.t0, sw.planar.duration
    spec.traj_min_jerk = sw.planar.profile == "min-jerk"
    spec.origin, spec.basis, spec.R0 = sw.origin, sw.basis, sw.R0
    spec.rotvec = pin.log3(sw.R0.T @ sw.R1)
    law = phase.controller
    spec.law = laws.code(law)
    spec.reactionless, spec.feedforward, spec.K = bool(law.reactionless), bool(law.feedforward), law.K
    # the Cholesky path of eq. 13 (cpp: SmallChol, normal_ok) is taken only while J~'s smallest singular value is
    # provably above the dls threshold; a law without its own threshold gets dls's default
    spec.sigma0 = float(singular.DampedRNS.sigma0)
    for name in ("sigma0", "lambda_max", "k_w", "h", "max_rate"):  # the robust laws' own settings
        if hasattr(law, name):
            setattr(spec, name, float(getattr(law, name)))
    spec.kv, spec.km, spec.project = float(phase.servo.kv), float(phase.servo.km), bool(phase.servo.project)
    if isinstance(law, GripQP):  # its nominal law (GripQP.nominal) and QP (GripQP.problem), the grip's map and box
        to_surface, spring_gain, spring_step = grip_constants(phase, J_root)
        spec.qp_hold = bool(law.hold_axis)
        spec.qp_mu, spec.qp_horizon, spec.qp_rate_fraction = float(law.mu), float(law.horizon), float(law.rate_fraction)
        spec.qp_eps_abs, spec.qp_eps_primal_inf = qp.EPS_ABS, qp.EPS_PRIMAL_INF
        G, spec.qp_lo, spec.qp_hi = grip_bounds(phase.settings.grip_limits, model.nx, law.margin / spring_gain,
                                                spring=spring)
        spec.qp_C = G @ to_surface
        spec.qp_gain, spec.qp_step = float(spring_gain), float(spring_step)
        robot_limits = model.tree.joint_limits()
        spec.qp_limits = np.zeros((0, 2)) if robot_limits is None else law.damped_limits(robot_limits)
    st = phase.settings
    twin = R.gravity_twin(model, st.gravity)
    if twin is not None:  # the weight of the real masses (the Python loop's weight(q): one twin for both)
        spec.weight, spec.gravity = model_spec(twin, []), np.asarray(st.gravity, dtype=float)
    spec.dt, spec.t0, spec.max_joint_rate, spec.min_w = st.dt, float(phase.t0), st.max_joint_rate, st.min_w
    spec.N = int(round(phase.duration / st.dt))
    limits = model.tree.joint_limits() if st.check_joint_limits else None
    spec.limits = np.zeros((0, 2)) if limits is None else limits
    glim = st.grip_limits
    if glim.limited:  # the engine checks them as GripLimits.exceeded does (round in space)
        spec.grip_limited = True
        spec.grip_limits = np.array([glim.tangential, glim.pull_out, glim.moment], dtype=float)
    motors = motor_state(phase)
    check_spring_step(phase, 1 if motors is None else motors[5])  # the Python loop's own gate
    if motors is not None:  # flexible joints: the same checked values as the Python loop's
        spec.flexible, spec.motor_sensing = True, phase.flexible.sensing == "motor"
        spec.fk, spec.fd, spec.fB, spec.theta0, spec.thetad0, spec.substeps = motors
    if phase.reach is not None:
        r = phase.reach
        spec.reach = True
        spec.reach_p, spec.reach_R = np.asarray(r.position, dtype=float), np.asarray(r.rotation, dtype=float)
        spec.reach_pos_tol, spec.reach_ang_tol, spec.reach_t_from = float(r.pos_tol), float(r.ang_tol), float(r.t_from)
    if generate:
        library = generated.library_for(generated.canonical_arrays(model, phase.tip),
                                        None if spring else generated.welded_arrays(model), name=model.tree.name)
        if library is not None:
            spec.generated = library
            spec.gen_R, spec.gen_p = model.origin.rotation, model.origin.translation
            try:
                return eng.SpatialEngine(spec)
            except ValueError as exc:  # the engine checks the library against Pinocchio at the first state
                if "generated dynamics" not in str(exc):
                    raise
                generated.notice(f"{exc}; the engine runs Pinocchio's generic algorithms (same results, slower)")
                spec.generated = ""
    return eng.SpatialEngine(spec)


def simulate_compiled(phase: SpatialPhase) -> SpatialResult:
    """Run ``phase`` on the compiled engine; the same result as :func:`reactionless.sim.phase.simulate_spatial_phase`."""
    if not supports(phase):
        raise ConfigError("engine 'fast': the compiled engine runs the built-in laws (not a user's own) on a "
                          "spatial swing, the gripper held rigidly or on the spring-damper")
    out = engine_for(phase).run()
    N = out.samples
    # the engine's arrays (N rows each), copied out: a view would keep the engine's output object alive, and one
    # still held in a reference cycle at interpreter exit (matplotlib's figures are full of them) makes nanobind
    # report a leak; the copies cost about 1 % of the run
    c = np.array
    series = SpatialSeries(
        t=c(out.t[:, 0]), phi=c(out.phi), phid=c(out.phid), tau=c(out.tau), phid_d=c(out.phid_d), x_s=c(out.x_s),
        xd_s=c(out.xd_s), reaction=c(out.reaction), reaction_spring=c(out.reaction_spring),
        reaction_world=c(out.reaction_world), reaction_axis=c(out.reaction_axis[:, 0]),
        tip_position=c(out.tip_position), tip_rotation=c(out.tip_rotation).reshape(N, 3, 3),
        desired_position=c(out.desired_position), desired_rotation=c(out.desired_rotation).reshape(N, 3, 3),
        u=c(out.u[:, 0]), v_m=c(out.v_m[:, 0]), w=c(out.w[:, 0]), theta=c(out.theta), thetad=c(out.thetad))
    outcome, reason = Outcome.COMPLETED, ""
    if out.code == 1:  # the state stopped being finite before sample N
        outcome, reason = nonfinite_verdict(out.t_stop)
    elif out.code == 2:
        outcome, reason = nonfinite_verdict(out.t_stop, out.w_stop)
    elif out.code == 3:  # a check failed at the last logged sample: word it with the Python loop's checks
        s, st = series, phase.settings
        limits = phase.model.tree.joint_limits() if st.check_joint_limits else None
        verdict = (rate_verdict(s.t[-1], s.phid[-1], s.phid_d[-1], s.w[-1], st)
                   or posture_verdict(s.t[-1], s.w[-1], s.phi[-1], limits, st))
        if verdict is None:
            raise AssertionError("compiled engine: a check failed that the Python checks do not see")
        outcome, reason = verdict
    if out.code == 5:  # the qp law's QP had no answer at t_stop (nothing logged there)
        outcome, reason = failure_verdict(out.t_stop, proxqp_failure(out.qp_status))
    glim = phase.settings.grip_limits
    # the force the grip transmits (what its limits apply to): the spring's, or the rigid-grip reaction
    grip_force = series.reaction_spring if isinstance(phase.grip, SpringDamperGrip) else series.reaction
    if out.code == 4:  # the grip's force beyond a limit at the last logged sample: worded by GripLimits
        why = glim.exceeded(grip_force[-1])
        if why is None:
            raise AssertionError("compiled engine: a grip limit failed that GripLimits does not see")
        outcome, reason = Outcome.DETACHED, f"{why} at t = {series.t[-1]:.3f} s"
    margin = None
    if glim.limited:  # the smallest margin over the logged samples, as the Python loop keeps it
        margin = min([1.0] + [glim.margin(F) for F in grip_force])
    return SpatialResult(outcome=outcome, reason=reason, series=series,
                         t_end=float(series.t[-1]) if N else float(phase.t0), reached=bool(out.reached),
                         info={"min_grip_margin": margin})
