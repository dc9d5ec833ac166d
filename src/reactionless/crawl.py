"""Walking on several grips: a crawl for robots with more than two limbs (``quadruped-hubrobo``).

One limb swings while all the others grip, each on its own spring-damper; the
body moves on meanwhile, and after one *cycle* every limb has stepped once.

The plant
---------
Pinocchio's floating-base model of the tree with its real inertias
(:func:`reactionless.model.rooted.build_floating`). Every gripping gripper
carries the paper's virtual gripping mass (the robot file's ``grip.mass``,
1000 kg) as a point mass at its grip point, held by a translational
spring-damper to the point where it gripped (eq. 24 on each world axis, the
grip's ``kp``, ``kc``)::

    F_i = -k_p (p_i - anchor_i) - k_c p_i'

the force of the surface on the robot at grip ``i``. Where the paper's one
supporting gripper also has a rotational inertia (1e9 kg m^2), a crawling
grip has none added: a gripper at the end of a 3-joint leg cannot hold its
orientation while the body moves (three grips of 6 constraints would lock the
15 degrees of freedom they hold), so a grip is a **point contact** that
transmits a force and no moment, ClimbLab's model of the same robot (its
grip rule checks the force alone). The virtual mass does not weigh: under
gravity each carries an opposite force. One RK4 step of ``(q, v)`` per control
period, the stages' twists summed in the start's tangent space and applied with
``pin.integrate`` (second order, from the base's rotation: the state's error
falls 4 times per halving of the step, below 1e-7 over 0.1 s at 1 ms), ABA with
the springs' forces as external forces, the torques held over the step.

The law
-------
The controller treats the grips as held (rigid point contacts, the real
masses). With ``J_c`` the grips' point Jacobians, ``E_b`` the base rows and
``J_t`` the swinging tip's, the rates ``v_d`` solve ``[J_c; E_b; J_t] v_d =
[0; v_b*; v_t*]`` (square for HubRobo: 9 + 6 + 3 = 18), with the desired base
and tip velocities fed back with the base gain and the tip gains (the tip
task is its position: a 3-joint leg does not orient its gripper). The servo
turns them into task accelerations, ``A a = kv (r - A v) - Adot v``, the
computed torque is ``M a + h = S^T tau + J_c^T lambda``, whose six base rows
``J_cb^T lambda = (M a + h)_b`` leave the grip forces ``lambda`` free along the
*internal* forces (3 of 9 for three point grips): the support limbs' torques
choose how the grips share the reaction.

* ``no-rns``: ``a`` as above and the least-norm ``lambda`` (no internal force),
  then ``tau``.
* ``qp``: one QP over ``(a, lambda)`` (:class:`reactionless.qp.QPProblem`, the
  ``qp`` law's settings and solver) minimising
  ``|J_t (a - a_nom)|^2 + w_b |E_b (a - a_nom)|^2 + mu |a - a_nom|^2 + mu |lambda - lambda_nom|^2``
  (``w_b = BASE_WEIGHT``, ``mu`` the config's or ``CRAWL_MU``, both 1e-8)
  subject to the contact rows, the base rows, each grip's ``lambda`` within its
  holding limits (:func:`reactionless.qp.grip_bounds`' octagon and normal rows,
  scaled by ``margin / gain``) and the joints' rate and position limits, as the
  two-grip ``qp``. The base's weight is tiny, next to a priority: with a
  limit active the law lets the body give way, it absorbs the swinging limb's
  reaction, and keeps the tip on its path; the body catches up with its plan
  as the limits allow. Where the nominal answer meets every
  constraint it is kept as it is: ``qp`` without limits *is* ``no-rns``.

How the grip force is predicted: ``lambda`` is the force that drives each
grip's virtual mass on its spring, filtered into the spring's force as in the
two-grip law (``(k_c s + k_p) / (m s^2 + k_c s + k_p)``,
:func:`reactionless.qp.spring_force_gain`: 1.33 for the paper's values): the
bound ``margin * limit / gain`` on ``lambda`` keeps the spring's force within
``margin * limit`` for a grip that starts relaxed, as each does here.

The gait (**inferred** choices, ``docs/inferences.md``)
-------------------------------------------------------
* the robot stands with its base level at ``(0, 0)``, each gripper on the
  terrain point under where the robot's initial posture puts it (3-joint
  inverse kinematics, within the joint limits), the base's height above the
  grips' mean as in that posture;
* the limbs swing in ``order`` (default the lateral-sequence crawl, rear left,
  front left, rear right, front right: ``b, a, c, d`` on HubRobo), each to the
  terrain point ``stride`` ahead (the walk's step planner,
  :func:`reactionless.spatial_walk.plan_step`, the paper's ellipse);
* the base moves ``stride / limbs`` forwards during each swing (minimum-jerk,
  at rest at the swaps), its height following the grips' mean;
* at a swap the tip grips where it is (a plastic impact: its velocity is
  removed, its spring starts relaxed), then the next limb lets go.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from . import engines, laws
from ._threads import single_threaded
from .checks import check_whole
from .config import (ControlConfig, GripConfig, Scenario, ServoConfig, SimulationConfig, TrajectoryConfig,
                     check_walk_timing, from_mapping, read_toml, to_dict)
from .errors import ConfigError, TrajectoryError
from .model import load_tree
from .model.rooted import FloatingModel, build_floating
from .model.terrain import FacetTerrain, TerrainParams3D, surface_frame
from .model.tree import RobotTree, limits_inside
from .qp import QPProblem, grip_bounds, spring_force_gain
from .reaction import GripLimits, SpringDamperGrip, grip_peaks
from .records import Outcome, write_summary
from .simulation import (SimSettings, failure_verdict, first_order_system, floor_digits, nonfinite_verdict,
                         posture_verdict, rate_verdict, rk4_longest_step)
from .spatial_walk import PLACE_CLEARANCE_DEG, plan_step

__all__ = ["CrawlConfig", "CrawlResult", "CrawlSeries", "CrawlPlant", "CrawlLaw", "crawl", "crawl_start",
           "load_crawl_config", "LAWS", "BASE_WEIGHT", "CRAWL_MU", "default_order"]

#: The laws the crawl runs (its own whole-body forms of the registry's ``no-rns`` and ``qp``).
LAWS = ("no-rns", "qp")
#: Weight of the base's acceleration error beside the tip's in the ``qp`` law (our choice: the body gives way first;
#: 1e-2 let a base far from its plan, whose nominal acceleration grows with its error, outweigh the tip, which then
#: missed its target by 1.5 mm on the first step of seed 0 at half the baseline's peaks).
BASE_WEIGHT = 1e-8
#: The ``qp`` law's ``mu`` in a crawl when ``[control] mu`` is not given: the weight of ``|a - a_nom|^2`` and
#: ``|lambda - lambda_nom|^2`` (small beside the base's, for the same reason).
CRAWL_MU = 1e-8


@dataclass(frozen=True)
class CrawlConfig(Scenario):
    """Settings of a crawl (TOML sections in brackets); see the module's docstring.

    ``order``: the grippers in the order they swing (default :func:`default_order`);
    ``base_gain`` [1/s]: the base's pose feedback; ``control.gains``: the tip's
    (3 numbers, its position). The law always feeds the desired base and tip
    velocities forward; ``control.feedforward``, ``servo.km``, ``servo.project``
    and ``simulation.min_w`` belong to the two-grip laws and are not used.
    """

    robot: str = "quadruped-hubrobo"
    order: tuple[str, ...] | None = None
    stride: float = 0.02
    step_time: float = 4.0
    settle_time: float = 1.0
    cycles: int = 4
    pos_tol: float = 1e-3
    base_gain: float = 2.0
    control: ControlConfig = field(default_factory=lambda: ControlConfig(controller="no-rns", gains=(12.0,) * 3))
    servo: ServoConfig = field(default_factory=ServoConfig)
    grip: GripConfig = field(default_factory=lambda: GripConfig(model="spring"))
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    trajectory: TrajectoryConfig = field(default_factory=lambda: TrajectoryConfig(profile="min-jerk"))
    terrain: TerrainParams3D = field(default_factory=TerrainParams3D)

    def __post_init__(self) -> None:
        check_walk_timing(self)
        if self.control.controller not in LAWS:
            raise ConfigError(f"control.controller: a crawl runs {' or '.join(LAWS)} (its whole-body forms), "
                              f"not {self.control.controller!r}")
        if len(self.control.gains) != 3:
            raise ConfigError("control.gains: a crawl's tip task is its position; give 3 gains")
        if self.control.axis != ControlConfig.axis or self.control.hold_axis:
            raise ConfigError("control.axis: a crawl holds no reactionless axis (its grips share the reaction; "
                              "the qp law keeps each within its holding limits)")
        if self.grip.model != "spring":
            raise ConfigError("grip.model: a crawl's grips are spring-dampers (eq. 24 at each grip); "
                              "rigid grips on several limbs are not built")
        if self.trajectory.preview:
            raise ConfigError("trajectory.preview: the swing preview is for planar walks only")
        if not (math.isfinite(self.base_gain) and self.base_gain >= 0):
            raise ConfigError(f"base_gain: must be a number >= 0, got {self.base_gain!r}")
        if self.order is not None and (not self.order or len(set(self.order)) != len(self.order)):
            raise ConfigError(f"order: give each gripper once, got {list(self.order)!r}")


def load_crawl_config(path: str | Path | None = None) -> CrawlConfig:
    data: dict[str, Any] = read_toml(path) if path is not None else {}
    return from_mapping(CrawlConfig, data, "config" if path is None else str(path))


def default_order(tree: RobotTree, fm: FloatingModel | None = None) -> tuple[str, ...]:
    """The lateral-sequence crawl: rear left, front left, rear right, front right (in the initial posture, x
    forwards, y left); for other limb counts, left side rear to front, then right side rear to front."""
    fm = fm or build_floating(tree)
    data = fm.create_data()
    q = fm.configuration(pin.SE3.Identity(), np.asarray(tree.initial_joints, dtype=float))
    pin.framesForwardKinematics(fm.model, data, q)
    where = {g: data.oMf[fm.grip_frames[g]].translation for g in tree.gripper_names}
    left = sorted((g for g in where if where[g][1] >= 0), key=lambda g: where[g][0])
    right = sorted((g for g in where if where[g][1] < 0), key=lambda g: where[g][0])
    return tuple(left + right)


# --------------------------------------------------------------------------- plant
class CrawlPlant:
    """The floating-base robot with its gripping grippers on spring-dampers (module docstring).

    ``grips`` maps a gripper to its anchor (world point); the model carries
    each one's virtual mass at its grip point.
    """

    def __init__(self, fm: FloatingModel, grips: dict[str, np.ndarray], spring: SpringDamperGrip, gravity,
                 virtual_mass: float):
        self.fm = fm
        self.grips = {g: np.asarray(p, dtype=float).copy() for g, p in grips.items()}
        kp, kc = np.asarray(spring.kp, dtype=float), np.asarray(spring.kc, dtype=float)
        if np.ptp(kp) > 0 or np.ptp(kc) > 0:
            raise ConfigError("grip: a crawl's grips take one kp and one kc for the three axes")
        self.kp, self.kc = float(kp.flat[0]), float(kc.flat[0])
        self.gravity = np.asarray(gravity, dtype=float)
        self.virtual_mass = float(virtual_mass)
        model = pin.Model(fm.model)
        for g in self.grips:
            frame = fm.model.frames[fm.grip_frames[g]]
            model.inertias[frame.parentJoint] = (model.inertias[frame.parentJoint]
                                                 + pin.Inertia(self.virtual_mass, frame.placement.translation,
                                                               np.zeros((3, 3))))
        model.gravity = pin.Motion(self.gravity, np.zeros(3))
        self.model = model
        self.data = model.createData()
        self._frames = {g: (fm.grip_frames[g], model.frames[fm.grip_frames[g]].parentJoint,
                            model.frames[fm.grip_frames[g]].placement) for g in self.grips}
        self._jids = sorted({jid for _, jid, _ in self._frames.values()})
        self._fext = pin.StdVec_Force()
        for _ in range(model.njoints):
            self._fext.append(pin.Force.Zero())
        self._cancel = -self.virtual_mass * self.gravity  # the virtual mass does not weigh
        self._no_moment = np.zeros(3)
        self._u = np.zeros(model.nv)

    def forces(self, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
        """Each grip's spring force on the robot (world components) at ``(q, v)``."""
        pin.forwardKinematics(self.model, self.data, q, v)
        return self._forces()

    def _forces(self) -> dict[str, np.ndarray]:
        """The springs' forces from the joints' placements and velocities in ``self.data`` (forward kinematics done)."""
        data, out = self.data, {}
        for g, (fid, jid, placement) in self._frames.items():
            oMf = data.oMi[jid] * placement
            vel = pin.getFrameVelocity(self.model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
            out[g] = -self.kp * (oMf.translation - self.grips[g]) - self.kc * vel
        return out

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """ABA of the plant: joint torques ``tau`` (canonical order), the springs' forces, the real weight."""
        data = self.data
        pin.forwardKinematics(self.model, data, q, v)
        fext = self._fext
        for jid in self._jids:
            fext[jid] = pin.Force.Zero()
        for g, f in self._forces().items():
            fid, jid, placement = self._frames[g]
            R = data.oMi[jid].rotation @ placement.rotation  # the grip frame's axes
            # the force at the grip point, in the grip frame, moved to the joint's frame
            fext[jid] = fext[jid] + placement.act(pin.Force(R.T @ (f + self._cancel), self._no_moment))
        u = self._u
        u[6:] = np.asarray(tau, dtype=float)[self.fm.order]
        return pin.aba(self.model, data, q, v, u, fext)

    def spring_system(self, q: np.ndarray) -> np.ndarray:
        """The linear first-order system ``Z`` (2 nv, 2 nv) of the grips' springs at ``q``, the torques held.

        Each gripping gripper's point is pulled by ``k_p`` and ``k_c`` along the three world axes: with
        ``G = sum_g J_g^T J_g`` (``J_g`` its point's linear Jacobian), ``vd = -H^-1 (k_p G dq + k_c G v)``
        (``H`` the plant's inertia, the virtual masses on), at the grips' anchors.
        """
        model, data = self.model, self.data
        H = pin.crba(model, data, q)
        H = np.triu(H) + np.triu(H, 1).T
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        G = np.zeros((model.nv, model.nv))
        for fid, _, _ in self._frames.values():
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            G += J.T @ J
        HiG = np.linalg.solve(H, G)
        return first_order_system(self.kp * HiG, self.kc * HiG)

    def mode_bound(self) -> float:
        """A bound [1/s] on every grip mode's ``|lambda|`` in every posture: ``k_c / m + sqrt(k_p / m)``.

        The virtual masses ``m`` sit on the grip points, so ``H >= m G`` and the eigenvalues ``mu`` of
        ``H^-1 G`` are at most ``1 / m``; each mode solves ``s^2 + k_c mu s + k_p mu = 0``, whose roots are at
        most ``k_c mu + sqrt(k_p mu)`` in size.
        """
        return self.kc / self.virtual_mass + math.sqrt(self.kp / self.virtual_mass)

    def check_step(self, q: np.ndarray, dt: float, t: float = 0.0) -> None:
        """Refuse a step ``dt`` at which RK4 is unstable on the grips' modes at ``q`` (:meth:`spring_system`, the
        swing starting at time ``t``), as :func:`reactionless.sim.phase.check_spring_step` does for one grip.

        :meth:`mode_bound` inside RK4's half-disc settles it for every posture without the modes (the paper's
        1000 kg: ``|lambda| dt <= 0.005``)."""
        longest = rk4_longest_step(lambda: np.linalg.eigvals(self.spring_system(q)), dt, bound=self.mode_bound())
        if longest is None:
            return
        fastest = np.abs(np.linalg.eigvals(self.spring_system(q))).max()  # for the message: a refusal's only cost
        raise ConfigError(
            f"simulation.dt: the grips' fastest mode (|lambda| = {fastest:.3g} 1/s at "
            f"t = {t:g} s, the grippers' virtual mass {self.virtual_mass:g} kg on k_p and k_c) makes RK4 unstable at "
            f"dt = {dt:g} s; it needs simulation.dt of at most {floor_digits(longest):.3g} s, or more virtual mass in "
            f"the grippers (the robot file's [grip] mass), or a softer grip.kc and grip.kp")

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """One RK4 step on the configuration manifold, ``tau`` held over it."""
        m = self.model
        a1 = self.acceleration(q, v, tau)
        v2 = v + 0.5 * dt * a1
        a2 = self.acceleration(pin.integrate(m, q, 0.5 * dt * v), v2, tau)
        v3 = v + 0.5 * dt * a2
        a3 = self.acceleration(pin.integrate(m, q, 0.5 * dt * v2), v3, tau)
        v4 = v + dt * a3
        a4 = self.acceleration(pin.integrate(m, q, dt * v3), v4, tau)
        q_next = pin.integrate(m, q, (dt / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4))
        return q_next, v + (dt / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)


# --------------------------------------------------------------------------- law
@dataclass
class CrawlCommand:
    """One control step's answer: torques (canonical order), the accelerations and grip forces the law expects
    (``forces``: world components, one row per support gripper), the desired rates, or why there is none."""

    tau: np.ndarray | None
    a: np.ndarray | None
    forces: np.ndarray | None
    v_d: np.ndarray
    sigma: float
    tip: np.ndarray
    failure: str = ""
    solved: bool = False


class CrawlLaw:
    """The crawl's whole-body law (module docstring): ``no-rns`` or ``qp``."""

    def __init__(self, fm: FloatingModel, cfg: CrawlConfig, gravity, limits: GripLimits):
        self.fm = fm
        self.model = pin.Model(fm.model)
        self.model.gravity = pin.Motion(np.asarray(gravity, dtype=float), np.zeros(3))
        self.data = self.model.createData()
        self.name = cfg.control.controller
        self.K = np.asarray(cfg.control.gains, dtype=float)
        self.kb = float(cfg.base_gain)
        self.kv = float(cfg.servo.kv)
        self.limits = limits
        self.dt = cfg.simulation.dt
        self.max_rate = cfg.simulation.max_joint_rate
        self.qp = laws.make("qp", K=(1.0,) * 3, **cfg.control.params()) if self.name == "qp" else None
        self.mu = CRAWL_MU if cfg.control.mu is None else float(cfg.control.mu)
        tree = fm.tree
        self.gain = spring_force_gain(tree.grip_mass, cfg.grip.kp, cfg.grip.kc) if self.qp else 1.0
        self.joint_limits = self.qp.damped_limits(tree.joint_limits()) if self.qp else None

    def _kinematics(self, q, v, frames):
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        drift = [pin.getFrameClassicalAcceleration(model, data, f, pin.LOCAL_WORLD_ALIGNED).linear for f in frames]
        pin.computeJointJacobians(model, data, q)
        J = [pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)[:3] for f in frames]
        return J, drift

    def __call__(self, q, v, supports, tip, tip_des, base_des, surfaces) -> CrawlCommand:
        """The command at ``(q, v)``: ``supports`` grip, ``tip`` swings; ``tip_des = (p, v)`` and
        ``base_des = (p, R, v, w)`` in world axes; ``surfaces`` each support's surface frame (t1, t2, n)."""
        model, data = self.model, self.data
        frames = [self.fm.grip_frames[g] for g in supports] + [self.fm.grip_frames[tip]]
        J, drift = self._kinematics(q, v, frames)
        Jc, Jt = np.vstack(J[:-1]), J[-1]
        nv = model.nv
        Eb = np.eye(6, nv)
        R = pin.Quaternion(q[3:7]).normalized().matrix()  # base orientation; v[:6] is its twist in its own axes
        p_b = q[:3]
        p_des, R_des, vb_des, wb_des = base_des
        e_p = p_des - p_b
        e_R = pin.log3(R_des @ R.T)
        vb = np.concatenate([R.T @ (vb_des + self.kb * e_p), R.T @ (wb_des + self.kb * e_R)])
        tip_p = data.oMf[frames[-1]].translation.copy()
        vt = tip_des[1] + self.K * (tip_des[0] - tip_p)
        A = np.vstack([Jc, Eb, Jt])
        r = np.concatenate([np.zeros(Jc.shape[0]), vb, vt])
        sv = np.linalg.svd(A, compute_uv=False)
        sigma = float(sv[-1] / sv[0])
        if not sigma > 1e-9:
            return CrawlCommand(None, None, None, np.full(nv, np.nan), sigma, tip_p)
        v_d = np.linalg.solve(A, r)
        d = np.concatenate([np.concatenate(drift[:-1]), np.zeros(6), drift[-1]])
        a_nom = np.linalg.solve(A, self.kv * (r - A @ v) - d)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(model, data, q, v)
        b = M @ a_nom + h
        Jcb_T = Jc[:, :6].T
        lam, *_ = np.linalg.lstsq(Jcb_T, b[:6], rcond=None)
        if self.qp is None:
            return CrawlCommand(self._torque(b, Jc, lam), a_nom, lam.reshape(-1, 3), v_d, sigma, tip_p)
        problem = self.problem(q, v, M, h, Jc, Jt, drift, a_nom, lam, surfaces)
        x_nom = np.concatenate([a_nom, lam])
        if problem.feasible(x_nom):
            x, why, solved = x_nom, "", False
        else:
            (x, why), solved = problem.solve(self.qp.solver), True
        if x is None or not np.all(np.isfinite(x)):
            return CrawlCommand(None, None, None, v_d, sigma, tip_p,
                                failure=why or "the QP solver gave a non-finite answer")
        a, lam = x[:nv], x[nv:]
        return CrawlCommand(self._torque(M @ a + h, Jc, lam), a, lam.reshape(-1, 3), v + self.dt * a, sigma, tip_p,
                            solved=solved)

    def _torque(self, b, Jc, lam) -> np.ndarray:
        return self.fm.joints_from_pinocchio(b - Jc.T @ lam)

    def problem(self, q, v, M, h, Jc, Jt, drift, a_nom, lam_nom, surfaces) -> QPProblem:
        """This step's QP over ``x = (a, lambda)`` (module docstring)."""
        nv, k = M.shape[0], Jc.shape[0]
        n = nv + k
        qp = self.qp
        Eb = np.eye(6, nv)
        P = np.zeros((n, n))
        P[:nv, :nv] = 2.0 * (Jt.T @ Jt + BASE_WEIGHT * Eb.T @ Eb + self.mu * np.eye(nv))
        P[nv:, nv:] = 2.0 * self.mu * np.eye(k)
        x_nom = np.concatenate([a_nom, lam_nom])
        A_eq = np.zeros((k + 6, n))
        A_eq[:k, :nv] = Jc
        A_eq[k:, :nv] = M[:6]
        A_eq[k:, nv:] = -Jc[:, :6].T
        b_eq = np.concatenate([Jc @ a_nom, -h[:6]])  # a_nom meets the contact rows: kv damping and drift included
        G6, g_lo, g_hi = grip_bounds(self.limits, 6, qp.margin / self.gain, spring=True)
        G, g_lo, g_hi = G6[:5, :3], g_lo[:5], g_hi[:5]  # the force rows: a point contact has no moment
        rows, lo, hi = [], [], []
        for i, S in enumerate(surfaces):
            row = np.zeros((5, n))
            row[:, nv + 3 * i: nv + 3 * i + 3] = G @ S.T
            rows.append(row)
            lo.append(g_lo)
            hi.append(g_hi)
        nj = nv - 6
        rate = qp.rate_fraction * self.max_rate
        rate_lo, rate_hi = np.full(nj, -rate), np.full(nj, rate)
        phi = self.fm.joint_angles(q)
        phid = self.fm.joints_from_pinocchio(v)
        if self.joint_limits is not None:
            jl = self.joint_limits
            with np.errstate(invalid="ignore"):
                rate_lo = np.maximum(rate_lo, np.minimum(0.0, (jl[:, 0] - phi) / qp.horizon))
                rate_hi = np.minimum(rate_hi, np.maximum(0.0, (jl[:, 1] - phi) / qp.horizon))
        row = np.zeros((nj, n))
        row[np.arange(nj), 6 + np.argsort(self.fm.order)] = self.dt  # canonical joint j is Pinocchio's 6 + inv(order)[j]
        rows.append(row)
        lo.append(rate_lo - phid)
        hi.append(rate_hi - phid)
        return QPProblem(P=P, q=-P @ x_nom, A_eq=A_eq, b_eq=b_eq, A=np.vstack(rows), lo=np.concatenate(lo),
                         hi=np.concatenate(hi))


# --------------------------------------------------------------------------- records
@dataclass
class CrawlSeries:
    """One swing's samples (N rows). ``force``/``surface``/``commanded``: (N, k, 3) for the k grippers of the
    robot (zero where one does not grip): the spring's force in world and surface components (t1, t2, n), and
    the force the law asked for (world); ``frames`` (k, 3, 3) each gripper's surface frame (t1, t2, n as
    columns) while it grips in this swing (the identity for the swinging one)."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    force: np.ndarray
    surface: np.ndarray
    commanded: np.ndarray
    gripping: np.ndarray
    tip: np.ndarray
    tip_des: np.ndarray
    base: np.ndarray
    base_des: np.ndarray
    sigma: np.ndarray
    solved: np.ndarray
    frames: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class CrawlResult:
    config: CrawlConfig
    tree: RobotTree
    seed: int
    terrain: FacetTerrain
    order: tuple[str, ...]
    steps: list[dict]
    phases: list[CrawlSeries]
    outcome: Outcome
    reason: str
    engine: str = "reference"
    run: int | None = None

    def gripper_peaks(self) -> dict[str, dict[str, float]]:
        """Every gripper's peak spring force while it held (surface frame, newtons): tangential, normal,
        pull-out ``max(0, -F_n)``, moment (0: a point contact)."""
        out = {}
        for k, g in enumerate(self.tree.gripper_names):
            rows = [p.surface[p.gripping[:, k], k] for p in self.phases if len(p)]
            F = np.concatenate(rows) if rows else np.zeros((0, 3))
            out[g] = grip_peaks(np.hstack([F, np.zeros((len(F), 3))]))
        return out

    def record(self) -> dict[str, Any]:
        peaks = self.gripper_peaks()
        limits = self.config.grip.limits()
        margins = []
        for k in range(len(self.tree.gripper_names)):
            for p in self.phases:
                for F in p.surface[p.gripping[:, k], k]:
                    margins.append(limits.margin(np.concatenate([F, np.zeros(3)])))
        return {
            "robot": self.tree.name, "seed": self.seed, "gait": "crawl", "order": list(self.order),
            "controller": self.config.control.controller, "engine": self.engine,
            "outcome": self.outcome.value, "reason": self.reason,
            "steps_completed": sum(1 for s in self.steps if s["outcome"] == "completed"),
            "steps_planned": len(self.order) * self.config.cycles, "run": self.run,
            "peak_tangential": max((p["tangential"] for p in peaks.values()), default=0.0),
            "peak_pull_out": max((p["pull_out"] for p in peaks.values()), default=0.0),
            "peak_normal": max((p["normal"] for p in peaks.values()), default=0.0),
            "min_grip_margin": min(margins) if margins and limits.limited else None,
            "max_final_tip_error_m": max((s.get("final_tip_error_m", 0.0) for s in self.steps
                                          if s["outcome"] == "completed"), default=0.0),
            "qp_steps_solved": int(sum(int(np.sum(p.solved)) for p in self.phases)),
        }

    def write(self, out_dir: str | Path, *, figures: bool = True, log_every: int = 1) -> Path:
        """``summary.json`` (the record, every gripper's peaks, the steps, the configuration),
        ``timeseries.parquet`` (every ``log_every``-th sample) and, with ``figures``, ``grip_forces.png``."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        log_every = check_whole(log_every, "log_every", minimum=1)
        out = write_summary(out_dir, self.record() | {"grippers": self.gripper_peaks(), "steps": self.steps,
                                                      "config": to_dict(self.config)})
        cols: dict[str, list] = {}
        names = self.tree.joint_names
        grippers = self.tree.gripper_names
        for i, (step, s) in enumerate(zip(self.steps, self.phases)):
            part: dict[str, Any] = {"t": s.t, "step": np.full(len(s), i), "swing": np.full(len(s), step["tip"])}
            for k, name in enumerate("xyz"):
                part[f"base_{name}"], part[f"base_desired_{name}"] = s.base[:, k], s.base_des[:, k]
                part[f"tip_{name}"], part[f"tip_desired_{name}"] = s.tip[:, k], s.tip_des[:, k]
            for j, name in enumerate(names):
                part[f"tau_{name}"] = s.tau[:, j]
            for k, g in enumerate(grippers):
                part[f"grip_{g}"] = s.gripping[:, k]
                for c, axis in enumerate(("t1", "t2", "n")):
                    part[f"force_{g}_{axis}"] = s.surface[:, k, c]
                for c, axis in enumerate("xyz"):
                    part[f"commanded_{g}_{axis}"] = s.commanded[:, k, c]
            for key, val in part.items():
                cols.setdefault(key, []).append(np.asarray(val))
        pq.write_table(pa.table({k: np.concatenate(v)[::log_every] for k, v in cols.items()} if cols else {}),
                       out / "timeseries.parquet")
        if figures and any(len(p) for p in self.phases):
            from .plotting import crawl_figure

            crawl_figure(self, out / "grip_forces.png")
        return out


# --------------------------------------------------------------------------- the gait
def _leg_ik(fm: FloatingModel, data: pin.Data, base: pin.SE3, phi: np.ndarray, gripper: str, target: np.ndarray,
            lim: np.ndarray | None) -> tuple[np.ndarray, float]:
    """``phi`` with ``gripper``'s limb joints moved so that its grip point is at ``target`` (least squares,
    scipy, within the limits kept ``PLACE_CLEARANCE_DEG`` inside where possible); and the distance left."""
    from scipy.optimize import least_squares

    joints = fm.tree.limb_joints(gripper)
    fid = fm.grip_frames[gripper]

    def residual(x):
        p = phi.copy()
        p[joints] = x
        pin.framesForwardKinematics(fm.model, data, fm.configuration(base, p))
        return data.oMf[fid].translation - target

    best = None
    for bounds in ([None] if lim is None else [limits_inside(lim, math.radians(PLACE_CLEARANCE_DEG))[joints],
                                               lim[joints]]):
        b = (-np.inf, np.inf) if bounds is None else (bounds[:, 0], bounds[:, 1])
        if bounds is not None and not np.all(bounds[:, 0] < bounds[:, 1]):
            continue
        x0 = phi[joints] if bounds is None else np.clip(phi[joints], b[0], b[1])
        sol = least_squares(residual, x0, bounds=b, xtol=1e-15, ftol=1e-15, gtol=1e-15)
        err = float(np.linalg.norm(residual(sol.x)))
        if best is None or err < best[1]:
            best = (sol.x, err)
        if err <= 1e-6:
            break
    out = phi.copy()
    out[joints] = best[0]
    return out, best[1]


def crawl_start(cfg: CrawlConfig, seed: int = 0, run: int | None = None):
    """``(tree, fm, terrain, order, base, phi, anchors)``: where a crawl starts (module docstring), checked:
    the floating model, the swing order, the base's pose, the joint angles and every grip point."""
    from .gait import terrain_rng
    from .model.terrain import generate_terrain_3d

    tree = load_tree(cfg.robot)
    if tree.planar:
        raise ConfigError(f"robot {tree.name!r} is planar: `reactionless walk` walks the planar robots")
    if len(tree.grippers) < 3:
        raise ConfigError(f"robot {tree.name!r} has {len(tree.grippers)} grippers; a crawl grips with all but one, "
                          "so it needs at least 3 (a two-gripper robot walks with `reactionless walk`)")
    if tree.initial_joints is None:
        raise ConfigError(f"robot {tree.name!r} has no initial posture")
    odd = [g for g in tree.gripper_names if len(tree.limb_joints(g)) != 3]
    if odd or tree.n_joints != 3 * len(tree.grippers):
        raise ConfigError(f"robot {tree.name!r}: a crawl needs every limb of 3 joints and no other joint "
                          f"(point grips and the tip's position then fix the rates: 3 per limb, 6 for the base); "
                          f"limb(s) {', '.join(odd) or 'none'} differ, and the robot has {tree.n_joints} joints")
    fm = build_floating(tree)
    order = tuple(cfg.order) if cfg.order is not None else default_order(tree, fm)
    unknown = [g for g in order if g not in tree.gripper_names]
    if unknown or len(order) != len(tree.gripper_names):
        raise ConfigError(f"order: give every gripper of {tree.name!r} once ({', '.join(tree.gripper_names)}), "
                          f"got {list(order)!r}")
    terrain = generate_terrain_3d(cfg.terrain, terrain_rng(seed, run))
    data = fm.create_data()
    phi = np.asarray(tree.initial_joints, dtype=float).copy()
    pin.framesForwardKinematics(fm.model, data, fm.configuration(pin.SE3.Identity(), phi))
    nominal = {g: data.oMf[fm.grip_frames[g]].translation.copy() for g in tree.gripper_names}
    targets = {g: terrain.point(*terrain.grip_point(*nominal[g][:2])) for g in tree.gripper_names}
    depth = float(np.mean([-nominal[g][2] for g in nominal]))
    base = pin.SE3(np.eye(3), np.array([0.0, 0.0, float(np.mean([p[2] for p in targets.values()])) + depth]))
    lim = tree.joint_limits()
    for g in tree.gripper_names:
        phi, err = _leg_ik(fm, data, base, phi, g, targets[g], lim)
        if err > 1e-4:
            raise ConfigError(f"walk: gripper {g!r} cannot reach the terrain at ({targets[g][0]:.3f}, "
                              f"{targets[g][1]:.3f}) m from the starting posture ({1000 * err:.2f} mm short)")
    pin.framesForwardKinematics(fm.model, data, fm.configuration(base, phi))
    anchors = {g: data.oMf[fm.grip_frames[g]].translation.copy() for g in tree.gripper_names}
    return tree, fm, terrain, order, base, phi, anchors


def _min_jerk(s: float) -> tuple[float, float]:
    """The minimum-jerk profile and its rate at ``s`` in [0, 1] (clamped)."""
    s = min(max(s, 0.0), 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4


def _grip_impact(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, frame: int) -> np.ndarray:
    """The velocity after the grip ``frame`` grips: a plastic impact (its point stops with the least change of
    kinetic energy), on ``model``: the plant's, whose gripping grippers keep their virtual masses (so that they
    barely move at the impact: on the real inertias alone the other grips' dampers felt the impulse, 0.1 N at a
    short test swing's swap)."""
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
    MiJt = np.linalg.solve(M, J.T)
    return v - MiJt @ np.linalg.solve(J @ MiJt, J @ v)


def crawl(config: CrawlConfig | None = None, *, seed: int = 0, run: int | None = None, progress=None) -> CrawlResult:
    """Crawl ``config.cycles`` cycles over terrain ``run`` of ``seed`` (module docstring); the reference loop.

    ``progress(step_index, steps_planned)``, if given, is called as each swing ends.
    """
    with single_threaded():
        cfg = config or CrawlConfig()
        tree, fm, terrain, order, base, phi, anchors = crawl_start(cfg, seed, run)
        engine = engines.choose(cfg.simulation.engine, supported=False)  # no compiled crawl: the reference loop
        limits = cfg.grip.limits()
        spring = SpringDamperGrip(kp=cfg.grip.kp, kc=cfg.grip.kc)
        settings = SimSettings(dt=cfg.simulation.dt, max_joint_rate=cfg.simulation.max_joint_rate,
                               min_w=cfg.simulation.min_w, gravity=cfg.simulation.gravity)
        gravity = np.asarray(settings.gravity, dtype=float)
        law = CrawlLaw(fm, cfg, gravity, limits)
        joint_limits = tree.joint_limits()  # a joint past its limit ends the crawl, as every loop
        dt = cfg.simulation.dt
        q = fm.configuration(base, phi)
        v = np.zeros(fm.model.nv)
        data = fm.create_data()
        names = tree.gripper_names
        base_p, base_R = base.translation.copy(), base.rotation.copy()
        offset = base_p[2] - float(np.mean([a[2] for a in anchors.values()]))
        grips = dict(anchors)
        steps: list[dict] = []
        phases: list[CrawlSeries] = []
        outcome, reason = Outcome.COMPLETED, ""
        t = 0.0
        n_steps = int(round((cfg.step_time + cfg.settle_time) / dt))
        planned = len(order) * cfg.cycles
        for i in range(planned):
            tip = order[i % len(order)]
            grips.pop(tip)
            supports = tuple(g for g in names if g in grips)
            pin.framesForwardKinematics(fm.model, data, q)
            start = data.oMf[fm.grip_frames[tip]]
            try:
                swing, p1, _ = plan_step(cfg, terrain, pin.SE3(start.rotation, start.translation.copy()), t)
            except TrajectoryError as exc:
                outcome, reason = Outcome.TARGET_NOT_REACHED, f"step {i + 1} ({tip}): no swing trajectory: {exc}"
                steps.append({"index": i, "tip": tip, "outcome": outcome.value, "reason": reason, "t_end": t})
                break
            after = [grips[g] for g in supports] + [p1]
            base_next = base_p + np.array([cfg.stride / len(order), 0.0, 0.0])
            base_next[2] = float(np.mean([p[2] for p in after])) + offset
            plant = CrawlPlant(fm, grips, spring, gravity, tree.grip_mass)
            plant.check_step(q, dt, t)
            surfaces = [surface_frame(terrain.normal(*grips[g][:2])) for g in supports]
            cols = [names.index(g) for g in supports]
            k = len(names)
            rec = {key: [] for key in ("t", "q", "v", "tau", "force", "surface", "commanded", "tip", "tip_des", "base",
                                       "base_des", "sigma", "solved")}
            step_outcome, step_reason = Outcome.COMPLETED, ""
            for n in range(n_steps):
                s, sd = _min_jerk((t - swing.t0) / cfg.step_time)
                b_des = base_p + s * (base_next - base_p)
                vb_des = (sd / cfg.step_time) * (base_next - base_p)
                p_des, _ = swing.desired(t)
                v_des = swing.desired_velocity(t)[:3]
                cmd = law(q, v, supports, tip, (p_des, v_des), (b_des, base_R, vb_des, np.zeros(3)), surfaces)
                forces = plant.forces(q, v)
                F = np.zeros((k, 3))
                Fs = np.zeros((k, 3))
                C = np.zeros((k, 3))
                for j, (g, S) in enumerate(zip(supports, surfaces)):
                    F[cols[j]] = forces[g]
                    Fs[cols[j]] = S.T @ forces[g]
                    if cmd.forces is not None:
                        C[cols[j]] = cmd.forces[j]
                rec["t"].append(t)
                rec["q"].append(q.copy())
                rec["v"].append(v.copy())
                rec["tau"].append(np.zeros(tree.n_joints) if cmd.tau is None else cmd.tau)
                rec["force"].append(F)
                rec["surface"].append(Fs)
                rec["commanded"].append(C)
                rec["tip"].append(cmd.tip)
                rec["tip_des"].append(p_des)
                rec["base"].append(q[:3].copy())
                rec["base_des"].append(b_des)
                rec["sigma"].append(cmd.sigma)
                rec["solved"].append(cmd.solved)
                if not np.all(np.isfinite(q)) or not np.all(np.isfinite(v)):
                    step_outcome, step_reason = nonfinite_verdict(t)
                    break
                if cmd.failure:
                    step_outcome, step_reason = failure_verdict(t, cmd.failure)
                    break
                if cmd.tau is None:
                    step_outcome, step_reason = Outcome.DIVERGED, (f"the support and swing limbs are singular at "
                                                                   f"t = {t:.3f} s (sigma {cmd.sigma:.3g})")
                    break
                held = next(((g, why) for g, col in zip(supports, cols)  # the surface components logged above
                             if (why := limits.exceeded(np.concatenate([Fs[col], np.zeros(3)])))), None)
                if held is not None:
                    step_outcome, step_reason = Outcome.DETACHED, f"gripper {held[0]}: {held[1]} at t = {t:.3f} s"
                    break
                verdict = (rate_verdict(t, v[6:], cmd.v_d[6:], cmd.sigma, settings)
                           or posture_verdict(t, math.inf, fm.joint_angles(q), joint_limits, settings))
                if verdict is not None:
                    step_outcome, step_reason = verdict
                    break
                q, v = plant.step(q, v, cmd.tau, dt)
                t += dt
            frames = np.repeat(np.eye(3)[None], k, axis=0)
            frames[cols] = surfaces
            series = CrawlSeries(**{key: np.array(val) for key, val in rec.items()}, frames=frames,
                                 gripping=np.zeros((len(rec["t"]), k), dtype=bool) | np.isin(np.arange(k), cols))
            phases.append(series)
            err = float(np.linalg.norm(series.tip[-1] - p1)) if len(series) else math.inf
            if step_outcome == Outcome.COMPLETED and err > cfg.pos_tol:
                step_outcome = Outcome.TARGET_NOT_REACHED
                step_reason = (f"step {i + 1} ({tip}): the tip ended {1000 * err:.2f} mm from its target "
                               f"(tolerance {1000 * cfg.pos_tol:g} mm)")
            steps.append({"index": i, "tip": tip, "supports": list(supports), "outcome": step_outcome.value,
                          "reason": step_reason, "t_end": t, "final_tip_error_m": err, "target": p1.tolist(),
                          "final_base_error_m": float(np.linalg.norm(series.base[-1] - base_next)) if len(series)
                          else None})
            if progress is not None:
                progress(i + 1, planned)
            if step_outcome != Outcome.COMPLETED:
                outcome, reason = step_outcome, step_reason
                break
            v = _grip_impact(plant.model, plant.data, q, v, fm.grip_frames[tip])
            pin.framesForwardKinematics(fm.model, data, q)
            grips[tip] = data.oMf[fm.grip_frames[tip]].translation.copy()
            grips = {g: grips[g] for g in names if g in grips}
            base_p = base_next
        return CrawlResult(config=cfg, tree=tree, seed=seed, terrain=terrain, order=order, steps=steps,
                           phases=phases, outcome=outcome, reason=reason, engine=engine, run=run)
