"""One swing phase on the general core: any robot tree, any supporting gripper, in space or in the plane.

The loop is the planar reference loop's (:func:`reactionless.simulation.simulate_phase`),
stage for stage, on :mod:`reactionless.model.rooted`:

1. the dynamics at the current state, from the tree rooted at the supporting
   gripper with its virtual gripping inertia (paper eq. 1);
2. the desired tip pose and twist from the swing;
3. the tip error: position and rotation vector (``"pose"``, 6 rows), position
   only (``"position"``, 3 rows), or the planar rows (x, y, gamma) for a planar
   robot; the Jacobian ``J_m`` keeps the same rows;
4. the law (eq. 13 or another of :mod:`reactionless.control`), the servo (eq. 2);
5. the sample is logged; the outcome checks are the planar loop's own
   (:func:`~reactionless.simulation.rate_verdict`, :func:`~reactionless.simulation.posture_verdict`);
6. one RK4 step of the joints, the supporting gripper held rigidly (ABA on the
   tree welded to the world at the grip).

The reaction is the rigid-grip reaction ``F = H_sm phidd + c_s`` (the
generalised force on the root), turned into the world wrench at the grip
point ``W = J_root^-T F`` and into the surface frame (t1, t2, n, m1, m2, mn;
in the plane t, n, m). ``S`` selects the reactionless components of that same
wrench (:func:`reactionless.control.wrench_selection`).

The supporting gripper is held rigidly (the experiment's grip: the joints
alone are integrated, ABA on the tree welded at the grip) or floats on the
spring-damper of eq. 24 (the whole tree is integrated, ABA with the spring's
generalised force on the root), as in the planar loop.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .._threads import single_threaded
from ..control import ComputedTorqueServo, ControlInput, Controller, axis_rows, pose_error, wrench_selection
from ..errors import ConfigError, SimulationError
from ..flexible import FlexibleJoints, joint_torque
from ..model import rooted as R
from ..reaction import RigidGrip, SpringDamperGrip
from ..records import Outcome, SpatialResult, SpatialSeries
from ..qp import GripContext, GripQP, spring_force_gain, spring_step_peak
from ..simulation import (SimSettings, check_phase_times, failure_verdict, first_order_system, floor_digits,
                          nonfinite_verdict, posture_verdict, rate_verdict, rk4_longest_step, rk4_step)

__all__ = ["selection", "root_jacobian", "welded_model", "initial_state", "motor_state", "check_spring_step", "spring_modes", "flexible_rates", "spring_gains", "grip_constants", "SpatialPhase", "PoseReach", "SpatialSeries", "SpatialResult", "simulate_spatial_phase", "TASKS", "PlanarSwing",
           "planar_surface"]

#: Tip tasks: rows of the 6-D tip twist (v_x, v_y, v_z, w_x, w_y, w_z) that the law drives.
TASKS = {"pose": (0, 1, 2, 3, 4, 5), "position": (0, 1, 2), "planar": (0, 1, 5)}


@dataclass(frozen=True, eq=False)
class SpatialPhase:
    """Everything one swing needs, frozen (the loop takes nothing else).

    Parameters
    ----------
    model : RootedModel
        The tree rooted at the supporting gripper, gripping (virtual inertia).
    tip : str
        The swinging gripper.
    trajectory
        ``desired(t) -> (p, R)`` and ``desired_velocity(t) -> (6,)`` (world
        axes), e.g. :class:`reactionless.plan.swing.SpatialSwing`.
    controller, servo
        The law and the joint servo.
    axis
        Reactionless components (:func:`reactionless.control.axis_rows`).
    surface : (3, 3)
        The surface frame at the grip, axes (t1, t2, n) as columns (in the
        plane: (t, n, z) with t in the x-y plane).
    x_s : (nx,)
        The supporting gripper's root coordinates (held still).
    phi0, phid0 : (n,)
        Initial joint angles and rates (canonical order).
    task : {"pose", "position"}
        The tip task in space; a planar robot always has the planar one.
    duration, t0, settings
        Simulated time [s], start time [s], integrator and checks.
    grip : RigidGrip or SpringDamperGrip
        Held rigidly (``x_s`` fixed), or on the spring-damper of eq. 24 acting
        on each root coordinate: ``F_s = -k_p (x_s - anchor) - k_c xd_s`` (in
        space the same ``k_p``, ``k_c`` on all six, **inferred**: the paper's
        eq. 24 is planar).
    xd_s0, anchor : (nx,), optional
        The spring plant's initial root rates (default 0) and anchor (default ``x_s``).
    reach : PoseReach, optional
        End the phase, completed and ``reached``, once the tip is at a target pose.
    flexible : FlexibleJoints, optional
        Elastic joints (:mod:`reactionless.flexible`): each motor behind a
        torsional spring; the controller reads the motors. None: rigid joints.
    theta0, thetad0 : (n,), optional
        The motors' initial angles and rates (default ``phi0``, ``phid0``: the springs relaxed).
    """

    model: R.RootedModel
    tip: str
    trajectory: object
    controller: Controller
    servo: ComputedTorqueServo
    axis: object
    surface: np.ndarray
    x_s: np.ndarray
    phi0: np.ndarray
    phid0: np.ndarray
    task: str = "pose"
    duration: float = 1.0
    t0: float = 0.0
    settings: SimSettings = field(default_factory=SimSettings)
    grip: RigidGrip | SpringDamperGrip = field(default_factory=RigidGrip)
    xd_s0: np.ndarray | None = None
    anchor: np.ndarray | None = None
    reach: "PoseReach | None" = None
    flexible: FlexibleJoints | None = None
    theta0: np.ndarray | None = None
    thetad0: np.ndarray | None = None

    @property
    def rows(self) -> tuple[int, ...]:
        return TASKS["planar"] if self.model.planar else TASKS[self.task]


@dataclass(frozen=True, eq=False)
class PoseReach:
    """The phase ends, completed and ``reached``, once the tip is at a target pose.

    From time ``t_from`` on, when the tip is at most ``pos_tol`` [m] from
    ``position`` and its rotation at most ``ang_tol`` [rad] from ``rotation``
    (the angle of ``rotation R_h^T``). For a planar robot this is the planar
    loop's :class:`reactionless.simulation.Reach` (distance in the plane, the
    wrapped difference of the tip angles).
    """

    position: np.ndarray
    rotation: np.ndarray
    pos_tol: float
    ang_tol: float
    t_from: float

    def __call__(self, t: float, p: np.ndarray, R_h: np.ndarray) -> bool:
        if t < self.t_from - 1e-12:
            return False
        return bool(np.linalg.norm(np.asarray(self.position) - p) <= self.pos_tol
                    and np.linalg.norm(pin.log3(np.asarray(self.rotation) @ R_h.T)) <= self.ang_tol)


@dataclass(frozen=True, eq=False)
class PlanarSwing:
    """A planar swing (``desired(t) -> (x, y, gamma)``) as a pose in space: ``((x, y, 0), Rz(gamma))``."""

    planar: object

    def desired(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        x, y, gamma = self.planar.desired(t)
        c, s = math.cos(gamma), math.sin(gamma)
        return np.array([x, y, 0.0]), np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def desired_velocity(self, t: float) -> np.ndarray:
        vx, vy, gd = self.planar.desired_velocity(t)
        return np.array([vx, vy, 0.0, 0.0, 0.0, gd])


def planar_surface(tangent_angle: float) -> np.ndarray:
    """The surface frame in the plane as columns (t, n, z): tangent at ``tangent_angle``, outward normal to its left."""
    c, s = math.cos(tangent_angle), math.sin(tangent_angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def selection(model: R.RootedModel, axis, surface: np.ndarray, J_root: np.ndarray) -> np.ndarray:
    """``S`` (k, nx) on the root's generalised force: the reactionless surface components of the grip wrench.

    In space :func:`reactionless.control.wrench_selection`; in the plane the same with the planar
    surface rotation (t, n, m).
    """
    rows = axis_rows(axis, model.nx)
    surface = np.asarray(surface, dtype=float)
    if model.planar:
        T = np.zeros((3, 3))
        T[:2, :2], T[2, 2] = surface[:2, :2].T, 1.0
        return rows @ T @ np.linalg.inv(J_root).T
    return wrench_selection(rows, surface, J_root)


def root_jacobian(model: R.RootedModel, data, q: np.ndarray) -> np.ndarray:
    """The grip point's twist (world axes) per root coordinate rate: (nx, nx); planar rows in the plane."""
    J = R.frame_jacobian(model, data, q, model.root, full=True)
    return J[:, : model.nx]


def _world_wrench(model: R.RootedModel, J_root: np.ndarray, F: np.ndarray) -> np.ndarray:
    W = np.linalg.solve(J_root.T, F)
    if model.planar:  # (fx, fy, mz) -> a 6-D wrench
        return np.array([W[0], W[1], 0.0, 0.0, 0.0, W[2]])
    return W


def surface_components(model: R.RootedModel, surface: np.ndarray, W: np.ndarray) -> np.ndarray:
    """A world wrench (6,) in the surface frame: (t1, t2, n, m1, m2, mn), or (t, n, m) in the plane."""
    f, m = surface.T @ W[:3], surface.T @ W[3:]
    if model.planar:
        return np.array([f[0], f[1], m[2]])
    return np.concatenate([f, m])


def simulate_spatial_phase(phase: SpatialPhase) -> SpatialResult:
    """Run one swing (see the module's docstring)."""
    with single_threaded():
        return _simulate(phase)


def spring_gains(grip: SpringDamperGrip, nx: int) -> tuple[np.ndarray, np.ndarray]:
    """The spring-damper's ``k_p``, ``k_c`` per root coordinate (nx,): in space one of each for all six."""
    if nx == 3:
        return grip.kp, grip.kc
    if np.ptp(grip.kp) or np.ptp(grip.kc):
        raise ConfigError("grip: in space the spring-damper takes one k_p and one k_c for all six root coordinates")
    return np.full(6, grip.kp[0]), np.full(6, grip.kc[0])


def grip_constants(phase: SpatialPhase, J_root: np.ndarray) -> tuple[np.ndarray, float, float]:
    """``(to_surface, spring_gain, spring_step)`` of a phase, for grip-aware laws (:class:`reactionless.qp.GripContext`).

    ``to_surface`` (nx, nx) maps the generalised force on the root to the grip wrench's surface components;
    ``spring_gain`` and ``spring_step`` are :func:`reactionless.qp.spring_force_gain` and
    :func:`~reactionless.qp.spring_step_peak` of a spring grip's translational coordinates (their virtual mass:
    ``H_s``'s diagonal at the phase's first state) for the qp law with grip limits, else 1.
    Both loops take them from here.
    """
    model = phase.model
    to_surface = selection(model, np.eye(model.nx), np.asarray(phase.surface, dtype=float), J_root)
    gain = step = 1.0
    if (isinstance(phase.grip, SpringDamperGrip) and phase.settings.grip_limits.limited
            and isinstance(phase.controller, GripQP)):
        kp, kc = spring_gains(phase.grip, model.nx)
        q0 = np.concatenate([np.asarray(phase.x_s, dtype=float), np.asarray(phase.phi0, dtype=float)])
        H_s = R.compute_terms(model, model.create_data(), q0, np.zeros(model.nv), phase.tip).H_s
        lin = [0, 1] if model.planar else [0, 1, 2]  # the translational root coordinates
        gain = spring_force_gain(np.diag(H_s)[lin], kp[lin], kc[lin])
        step = spring_step_peak(np.diag(H_s)[lin], kp[lin], kc[lin])
    return to_surface, gain, step


def welded_model(model: R.RootedModel, x_s: np.ndarray) -> R.RootedModel:
    """The held plant: ``model``'s tree welded to the world at the supporting gripper's grip pose for root coordinates ``x_s``."""
    q_root = np.concatenate([np.asarray(x_s, dtype=float), np.zeros(model.n)])
    grip_pose = R.frame_pose(model, model.create_data(), q_root, model.root)
    return R.build_rooted(model.tree, model.root, fixed=True, origin=grip_pose, planar=model.planar)


def initial_state(phase: SpatialPhase) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(x_s, xd_s, anchor, phi, phid)`` of ``phase``, checked: the one gate of both loops.

    Refuses, with the field's name, a model not rooted at a gripping gripper,
    an unknown tip or task, a grip model other than the two, a negative or
    non-finite duration or start time, initial arrays of
    the wrong size or not finite, and a rigidly held gripper that moves.
    """
    model = phase.model
    if not model.gripping or model.nx == 0:
        raise ConfigError("simulate_spatial_phase: the model must be rooted at the gripper, gripping")
    if phase.tip not in model.tips:
        raise ConfigError(f"tip: {phase.tip!r} is not a swinging gripper of this model (tips: {', '.join(model.tips)})")
    if phase.task not in ("pose", "position"):
        raise ConfigError(f"task: expected 'pose' or 'position', got {phase.task!r}")
    if not isinstance(phase.grip, (RigidGrip, SpringDamperGrip)):
        raise ConfigError(f"grip: expected RigidGrip or SpringDamperGrip, got {type(phase.grip).__name__}")
    check_phase_times(phase.duration, phase.t0)
    n, nx = model.n, model.nx
    x_s = np.asarray(phase.x_s, dtype=float)
    xd_s = np.zeros(nx) if phase.xd_s0 is None else np.asarray(phase.xd_s0, dtype=float)
    anchor = x_s.copy() if phase.anchor is None else np.asarray(phase.anchor, dtype=float)
    phi, phid = np.array(phase.phi0, dtype=float), np.array(phase.phid0, dtype=float)
    if x_s.shape != (nx,) or xd_s.shape != (nx,) or anchor.shape != (nx,) or phi.shape != (n,) or phid.shape != (n,):
        raise SimulationError(f"initial state: expected x_s, xd_s0, anchor of size {nx} and phi, phid of size {n}")
    if not all(np.all(np.isfinite(a)) for a in (x_s, xd_s, anchor, phi, phid)):
        raise SimulationError("initial state: not finite")
    if isinstance(phase.grip, RigidGrip) and np.any(xd_s != 0.0):
        raise SimulationError("initial state: a rigidly held gripper cannot move (xd_s0 must be 0)")
    return x_s, xd_s, anchor, phi, phid


def motor_state(phase: SpatialPhase) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int] | None:
    """``(k, d, B, theta, thetad, substeps)`` of a phase with flexible joints, checked; None for rigid joints."""
    flex = phase.flexible
    if flex is None:
        if phase.theta0 is not None or phase.thetad0 is not None:
            raise ConfigError("theta0, thetad0: motor states need flexible joints (flexible=None)")
        return None
    if not isinstance(flex, FlexibleJoints):
        raise ConfigError(f"flexible: expected FlexibleJoints or None, got {type(flex).__name__}")
    model = phase.model
    n = model.n
    k, d, B = flex.resolved(n)
    theta = np.array(phase.phi0 if phase.theta0 is None else phase.theta0, dtype=float)
    thetad = np.array(phase.phid0 if phase.thetad0 is None else phase.thetad0, dtype=float)
    if theta.shape != (n,) or thetad.shape != (n,) or not (np.all(np.isfinite(theta)) and np.all(np.isfinite(thetad))):
        raise SimulationError(f"initial state: expected finite theta0, thetad0 of size {n}")
    q = np.concatenate([np.asarray(phase.x_s, dtype=float), np.asarray(phase.phi0, dtype=float)])
    terms = R.compute_terms(model, model.create_data(), q, np.zeros(model.nv), phase.tip)
    # the inertia the joints' springs see within a step: the links' with the root held rigidly, or on the spring
    # grip, with the root free (H*, eq. 3: the joints' modes are far faster than the grip's)
    H = terms.H_star() if isinstance(phase.grip, SpringDamperGrip) else terms.H_m
    return k, d, B, theta, thetad, flex.steps(phase.settings.dt, H)


def _spring_system(phase: SpatialPhase) -> np.ndarray:
    """The first-order system ``Z`` (2 nx, 2 nx) of :func:`spring_modes`."""
    model = phase.model
    nx = model.nx
    q = np.concatenate([np.asarray(phase.x_s, dtype=float), np.asarray(phase.phi0, dtype=float)])
    # Pinocchio's joint order is a signed permutation of ours (RootedModel.transform), which leaves the root's
    # block of H^-1 as it is; crba fills the upper triangle
    M = pin.crba(model.model, model.create_data(), model.to_pinocchio(q))
    A = np.linalg.inv(np.triu(M) + np.triu(M, 1).T)[:nx, :nx]
    kp, kc = spring_gains(phase.grip, nx)
    return first_order_system(A * kp[None, :], A * kc[None, :])


def spring_modes(phase: SpatialPhase) -> np.ndarray:
    """The eigenvalues [1/s] of the spring grip's modes at the phase's start, the joints free.

    Within a step the joints' torques are held, so the root moves on the spring-damper
    (``k_p``, ``k_c``, :func:`spring_gains`) with the inverse inertia the whole tree gives it,
    ``A = (H^-1)_ss``: ``xdd_s = -A (k_p dx_s + k_c xd_s)``, as a first-order system. A
    gripper's virtual inertia (the paper's 1000 kg, 1e9 kg m^2) keeps them slow; a light
    gripper on a stiff damper makes them fast.
    """
    return np.linalg.eigvals(_spring_system(phase))


def check_spring_step(phase: SpatialPhase, substeps: int = 1) -> None:
    """Refuse a spring grip that RK4 cannot integrate at the plant's step ``dt / substeps``.

    RK4 is unstable on a mode whose ``|R(lambda h)|`` (:func:`~reactionless.simulation.rk4_gain`) exceeds 1: the state
    grows by that factor every step, and the run would end in a divergence that says nothing of
    its cause. Each of :func:`spring_modes` must pass; the message gives the longest step that
    would (on the negative real axis ``|lambda| h <= 2.785``), rounded down. A rigid grip has no
    such mode.

    What it leaves out: the modes are the phase's start's (the posture changes the inertia a
    little over a swing); with flexible joints the grip's modes and the joints'
    (:meth:`~reactionless.flexible.FlexibleJoints.steps`) are checked apart, and the rotors'
    inertia, which slows the grip's mode, is left out (on the safe side). The check has no
    margin: a step just inside passes.
    """
    if not isinstance(phase.grip, SpringDamperGrip):
        return
    Z = _spring_system(phase)
    h = phase.settings.dt / substeps
    # a damped spring's modes lie in the closed left half-plane (its energy never grows): a bound on |lambda|, the
    # largest row sum of |Z|, inside RK4's half-disc settles most phases without them
    longest = rk4_longest_step(lambda: np.linalg.eigvals(Z), h, bound=np.abs(Z).sum(axis=1).max())
    if longest is None:
        return
    fastest = np.abs(np.linalg.eigvals(Z)).max()  # for the message: a refusal's only cost
    if substeps > 1:
        step, need = (f"its plant step dt / substeps = {phase.settings.dt:g} s / {substeps}",
                      f"a plant step of at most {floor_digits(longest):.3g} s (lower simulation.dt or raise "
                      f"flexible.substeps)")
    else:
        step, need = (f"dt = {phase.settings.dt:g} s",
                      f"simulation.dt of at most {floor_digits(longest):.3g} s")
    raise ConfigError(
        f"simulation.dt: the spring grip's fastest mode (|lambda| = {fastest:.3g} 1/s at t = {phase.t0:g} s, the "
        f"joints free, the gripper's inertia on k_p and k_c) makes RK4 unstable at {step}; it needs {need}, or more "
        f"inertia in the gripper (the robot file's [grip] mass and inertia), or a softer grip.kc and grip.kp")


def flexible_rates(link_accel, k: np.ndarray, d: np.ndarray, B: np.ndarray, nq: int, y: np.ndarray,
                   tau_m: np.ndarray) -> np.ndarray:
    """``y'`` of the flexible plant (Spong's model, :mod:`reactionless.flexible`) under motor torques ``tau_m``.

    ``y`` is positions then rates, each ``[links (nq: the joints, or the root and the joints), twists (n)]``:
    the state holds the gears' twists ``delta = theta - phi``, not the motors' angles, so that the spring's
    torque is not the difference of two nearly equal angles (a twist of 1e-6 rad on an angle of 1 rad
    would lose six digits). ``link_accel(y, tau)`` gives the links' accelerations under joint torques
    ``tau``. The gear's torque ``tau_j = k delta + d deltad`` drives the links; the rotors accelerate at
    ``thetadd = (tau_m - tau_j) / B``, so the twists at ``thetadd - phidd``.
    """
    n = len(k)
    half = len(y) // 2
    tau_j = joint_torque(k, d, y[nq:half], y[half + nq:])
    a = link_accel(y, tau_j)
    return np.concatenate([y[half:], a, (tau_m - tau_j) / B - a[nq - n:]])


def _simulate(phase: SpatialPhase) -> SpatialResult:
    model = phase.model
    x_s, xd_s, anchor, phi, phid = initial_state(phase)
    motors = motor_state(phase)
    check_spring_step(phase, 1 if motors is None else motors[5])
    flexible = motors is not None
    n, nx, nv = model.n, model.nx, model.nv
    spring = isinstance(phase.grip, SpringDamperGrip)
    settings, dt = phase.settings, phase.settings.dt
    glim = settings.grip_limits
    data, data_eval, data_plant = model.create_data(), model.create_data(), model.create_data()
    motor_side = flexible and phase.flexible.sensing == "motor"  # the controller reads the motors
    data_true = model.create_data() if motor_side else data
    q_root = np.concatenate([x_s, np.zeros(n)])
    J_root = root_jacobian(model, data, q_root)
    weigh = R.gravity_twin(model, settings.gravity)  # None in zero gravity (the paper's)
    wdata = None if weigh is None else weigh.createData()

    def weight(q):
        """The generalised gravity ``g(q)`` (nv,): part of the bias that the law, the servo and the plant see."""
        return R.generalized_gravity(model, weigh, wdata, q)

    def with_weight(terms, g):
        """``terms`` with the weight ``g`` (from :func:`weight`, None in zero gravity) in their bias."""
        if g is None:
            return terms
        return dataclasses.replace(terms, c_s=terms.c_s + g[:nx], c_m=terms.c_m + g[nx:])

    fixed = fdata = None
    if not spring:
        fixed = welded_model(model, x_s)
        fdata = fixed.create_data()
    else:
        kp, kc = spring_gains(phase.grip, nx)
    substeps = 1
    if flexible:
        k_j, d_j, B, theta, thetad, substeps = motors
    else:
        theta, thetad = phi, phid
    surface = np.asarray(phase.surface, dtype=float)
    S = selection(model, phase.axis, surface, J_root)
    to_surface, spring_gain, spring_step = grip_constants(phase, J_root)  # for grip-aware laws (the qp law)
    rows = list(phase.rows)
    robot_limits = model.tree.joint_limits()
    limits = robot_limits if settings.check_joint_limits else None
    N = int(round(phase.duration / dt))
    log = SpatialSeries.empty(N + 1, n, nx)
    outcome, reason, k_logged, reached = Outcome.COMPLETED, "", 0, False
    min_margin = 1.0
    # the plant's state, positions then rates: [phi, phid] held, [x_s, phi, xd_s, phid] on the spring; with
    # flexible joints the motors' angles follow the positions and their rates the rates
    pos = [x_s, phi] if spring else [phi]
    rates = [xd_s, phid] if spring else [phid]
    if flexible:  # the twists theta - phi (see flexible_rates)
        pos, rates = pos + [theta - phi], rates + [thetad - phid]
    y = np.concatenate(pos + rates)
    half = len(y) // 2
    nq = nv if spring else n  # the links' part of each half

    def split(y):
        """``(x_s, phi, xd_s, phid, theta, thetad)`` of a plant state (theta = phi + the twist)."""
        qs, vs = y[:half], y[half:]
        xs, xsd = (qs[:nx], vs[:nx]) if spring else (x_s, np.zeros(nx))
        phi, phid = qs[nq - n:nq], vs[nq - n:nq]
        th, thd = (phi + qs[nq:], phid + vs[nq:]) if flexible else (phi, phid)
        return xs, phi, xsd, phid, th, thd

    def spring_force(xs, xsd):
        return -kp * (xs - anchor) - kc * xsd

    def link_accel(y, tau):
        """The links' accelerations (``[xdd_s, phidd]`` on the spring, ``phidd`` held) under joint torques ``tau``."""
        if spring:
            force = spring_force(y[:nx], y[half:half + nx])
            if weigh is not None:
                g = weight(y[:nv])
                force, tau = force - g[:nx], tau - g[nx:]
            return R.forward_dynamics(model, data_plant, y[:nv], y[half:half + nv], tau, force)
        if weigh is not None:  # the welded plant weighs as the rooted model does with its root held at x_s
            tau = tau - weight(np.concatenate([x_s, y[:n]]))[nx:]
        return R.forward_dynamics(fixed, fdata, y[:n], y[half:half + n], tau)

    def derivative(tau):
        if not flexible:
            return lambda y: np.concatenate([y[half:], link_accel(y, tau)])
        return lambda y: flexible_rates(link_accel, k_j, d_j, B, nq, y, tau)

    for k in range(N + 1):
        t = phase.t0 + k * dt
        xs, phi, xsd, phid, theta, thetad = split(y)
        if not np.all(np.isfinite(y)):
            outcome, reason = nonfinite_verdict(t)
            break
        q = np.concatenate([xs, phi])
        v = np.concatenate([xsd, phid])
        q_c, v_c = (np.concatenate([xs, theta]), np.concatenate([xsd, thetad])) if motor_side else (q, v)
        g_c = None if weigh is None else weight(q_c)  # once per sample: the bias and the law's weight share it
        terms = with_weight(R.compute_terms(model, data, q_c, v_c, phase.tip), g_c)  # what the controller sees
        if motor_side:  # the links
            true = with_weight(R.compute_terms(model, data_true, q, v, phase.tip), None if weigh is None else weight(q))
        else:
            true = terms
        J_m = terms.J_m if model.planar else terms.J_m[rows]  # a planar model's Jacobians keep the planar rows
        p_d, R_d = phase.trajectory.desired(t)
        twist_d = np.asarray(phase.trajectory.desired_velocity(t), dtype=float)
        e = pose_error(p_d, R_d, terms.tip.translation, terms.tip.rotation)[rows]
        law_terms = dataclasses.replace(terms, J_m=J_m)  # the laws and the servo read the task's rows

        def evaluate(dphi, q=q_c):
            q_eval = q.copy()
            q_eval[nx:] += dphi
            t_eval = R.compute_terms(model, data_eval, q_eval, np.zeros(model.nv), phase.tip)
            J_eval = t_eval.J_m if model.planar else t_eval.J_m[rows]
            return t_eval.H_sm, J_eval

        grip = GripContext(to_surface=to_surface, limits=glim, servo=phase.servo, phi=q_c[nx:],
                           joint_limits=robot_limits, max_rate=settings.max_joint_rate, dt=dt,
                           spring=(xs, xsd, anchor, kp, kc) if spring else None, spring_gain=spring_gain,
                           spring_step=spring_step)
        inp = ControlInput(terms=law_terms, S=S, x_d=None, xd_d=twist_d[rows], phid=v_c[nx:], t=t, evaluate=evaluate,
                           error=e, grip=grip, weight=None if g_c is None else g_c[:nx])
        out = phase.controller(inp)
        if out.failure:
            outcome, reason = failure_verdict(t, out.failure)
            break
        F_s = spring_force(xs, xsd) if spring else None
        phidd_c = phase.servo.acceleration(inp, out, reactionless=phase.controller.reactionless)
        tau = phase.servo.torque(law_terms, phidd_c, F_s)
        if flexible:  # the rigid model's torque with the rotors' inertia: the motor torque
            tau = tau + B * phidd_c
        if not (np.all(np.isfinite(tau)) and np.all(np.isfinite(out.phid_d))):
            outcome, reason = nonfinite_verdict(t, out.w)
            break
        tau_links = joint_torque(k_j, d_j, y[nq:half], y[half + nq:]) if flexible else tau
        phidd = link_accel(y, tau_links)[nx:] if spring else link_accel(y, tau_links)
        F = true.H_sm @ phidd + true.c_s
        W = _world_wrench(model, J_root, F)
        log.t[k], log.phi[k], log.phid[k], log.tau[k], log.phid_d[k] = t, phi, phid, tau, out.phid_d
        log.theta[k], log.thetad[k] = theta, thetad
        log.x_s[k], log.xd_s[k] = xs, xsd
        log.reaction[k] = surface_components(model, surface, W)
        if spring:
            log.reaction_spring[k] = surface_components(model, surface, _world_wrench(model, J_root, F_s))
        log.reaction_world[k] = W
        log.reaction_axis[k] = np.linalg.norm(S @ F) if S.shape[0] else 0.0
        log.tip_position[k], log.tip_rotation[k] = true.tip.translation, true.tip.rotation
        log.desired_position[k], log.desired_rotation[k] = p_d, R_d
        log.u[k], log.v_m[k], log.w[k] = out.u, out.v_m, out.w
        k_logged = k + 1
        verdict = rate_verdict(t, phid, out.phid_d, out.w, settings)
        if verdict:
            outcome, reason = verdict
            break
        if glim.limited:
            F_grip = log.reaction_spring[k] if spring else log.reaction[k]
            min_margin = min(min_margin, glim.margin(F_grip))
            why = glim.exceeded(F_grip)
            if why:
                outcome, reason = Outcome.DETACHED, f"{why} at t = {t:.3f} s"
                break
        verdict = posture_verdict(t, out.w, phi, limits, settings)
        if verdict:
            outcome, reason = verdict
            break
        if phase.reach is not None and phase.reach(t, true.tip.translation, true.tip.rotation):
            reached = True
            break
        if k == N:
            break
        f = derivative(tau)
        for _ in range(substeps):
            y = rk4_step(f, y, dt / substeps)
    series = log.truncated(k_logged)
    return SpatialResult(outcome=outcome, reason=reason, series=series,
                         t_end=float(series.t[-1]) if k_logged else phase.t0, reached=reached,
                         info={"min_grip_margin": min_margin if glim.limited else None})
